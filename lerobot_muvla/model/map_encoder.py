"""E_map: turns the egocentric semantic map image into patch-level features (a small ViT, or a CNN).

Patch tokens (no pooling, no class token) keep where things are on the map, which the observation
queries of the fusion module then look up by cross-attention.
"""

from __future__ import annotations

import torch
from torch import nn

from lerobot_muvla.model.blocks import AttentionBlock, init_transformer_weights
from lerobot_muvla.model.settings import MAP_ENCODERS


class MapEncoder(nn.Module):
    """(B, 3, S, S) map image in [0, 1] -> (B, (S / patch)^2, dim) patch features."""

    def __init__(
        self,
        image_size: int = 128,
        patch_size: int = 16,
        dim: int = 128,
        depth: int = 3,
        n_heads: int = 4,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
    ):
        super().__init__()
        if image_size % patch_size:
            raise ValueError(f"map image_size {image_size} is not a multiple of patch_size {patch_size}")
        self.image_size = image_size
        self.dim = dim
        self.n_tokens = (image_size // patch_size) ** 2
        self.patch_embed = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)
        self.pos_embed = nn.Parameter(torch.zeros(1, self.n_tokens, dim))
        self.blocks = nn.ModuleList(
            AttentionBlock(
                dim, n_heads, self_attention=True, cross_attention=False, mlp_ratio=mlp_ratio, dropout=dropout
            )
            for _ in range(depth)
        )
        self.norm = nn.LayerNorm(dim)
        init_transformer_weights(self)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)

    def forward(self, map_image: torch.Tensor) -> torch.Tensor:
        # The palette image is in [0, 1]; centring it is all the normalisation a rendered map needs.
        x = self.patch_embed(map_image * 2.0 - 1.0).flatten(2).transpose(1, 2) + self.pos_embed
        for block in self.blocks:
            x = block(x)
        return self.norm(x)


class ConvMapEncoder(nn.Module):
    """(B, 3, S, S) map image in [0, 1] -> (B, (S / patch)^2, dim): the same patch-level tokens as
    MapEncoder, from a small CNN (``map_encoder="conv"``).

    Why: the map image is a rendered palette picture where what matters is local (a frontier edge, a
    wall gap, the goal mark a few cells wide); convolutions see that from the first layer, a ViT
    trained from scratch has to learn it from 16x16 patches. A 4x4 stride-4 stem, then per halving a
    stride-2 and a stride-1 3x3 convolution (channel LayerNorm, GELU): about the ViT's cost per sample.
    Learned position embeddings, as the ViT's: the fusion's cross-attention is blind to token order,
    and where a thing lies on the egocentric map is what the policy acts on.
    """

    def __init__(self, image_size: int = 128, patch_size: int = 16, dim: int = 128):
        super().__init__()
        if image_size % patch_size:
            raise ValueError(f"map image_size {image_size} is not a multiple of patch_size {patch_size}")
        halvings = (patch_size // 4).bit_length() - 1
        if patch_size < 4 or 4 << halvings != patch_size:
            raise ValueError(f"map_encoder 'conv' needs patch_size 4 * 2^k, got {patch_size}")
        self.image_size = image_size
        self.dim = dim
        self.n_tokens = (image_size // patch_size) ** 2
        width = max(dim * 3 // 8, 8) if halvings else dim
        layers = [*_conv_block(3, width, kernel=4, stride=4)]
        for i in range(halvings):
            out = dim if i == halvings - 1 else min(2 * width, dim)
            layers += [
                *_conv_block(width, out, kernel=3, stride=2),
                *_conv_block(out, out, kernel=3, stride=1),
            ]
            width = out
        self.convs = nn.Sequential(*layers)
        self.pos_embed = nn.Parameter(torch.zeros(1, self.n_tokens, dim))
        self.norm = nn.LayerNorm(dim)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)

    def forward(self, map_image: torch.Tensor) -> torch.Tensor:
        x = self.convs(map_image * 2.0 - 1.0).flatten(2).transpose(1, 2) + self.pos_embed
        return self.norm(x)


def _conv_block(c_in: int, c_out: int, kernel: int, stride: int) -> list[nn.Module]:
    padding = 0 if kernel == stride else kernel // 2
    return [nn.Conv2d(c_in, c_out, kernel, stride, padding), ChannelNorm(c_out), nn.GELU()]


class ChannelNorm(nn.LayerNorm):
    """LayerNorm over the channels of each position of a (B, C, H, W) map: unlike BatchNorm it
    does not depend on the batch, unlike GroupNorm it keeps a position's features from depending on
    what lies far away on the map."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


def build_map_encoder(
    kind: str,
    image_size: int,
    patch_size: int,
    dim: int,
    depth: int,
    n_heads: int,
    mlp_ratio: float,
    dropout: float,
) -> nn.Module:
    """E_map by name: "vit" (MapEncoder) or "conv" (ConvMapEncoder; depth / heads / mlp_ratio unused)."""
    if kind == "vit":
        return MapEncoder(image_size, patch_size, dim, depth, n_heads, mlp_ratio, dropout)
    if kind == "conv":
        return ConvMapEncoder(image_size, patch_size, dim)
    raise ValueError(f"unknown map_encoder {kind!r}; expected one of {', '.join(MAP_ENCODERS)}")
