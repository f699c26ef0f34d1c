"""E_map: a small ViT that turns the egocentric semantic map image into patch-level features.

Patch tokens (no pooling, no class token) keep where things are on the map, which the observation
queries of the fusion module then look up by cross-attention.
"""

from __future__ import annotations

import torch
from torch import nn

from lerobot_muvla.model.blocks import AttentionBlock, init_transformer_weights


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
