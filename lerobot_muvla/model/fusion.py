"""F: map-observation fusion. Observation tokens query the map patch features by cross-attention.

The output lives in the map encoder's width, so the projector reads the same feature space in both
routes: fused tokens (stages 2-3) and bare map tokens (stage 1, map only). With ``use_map=False`` the
blocks keep only their MLPs: same token count and width, no map parameters, no map compute.
"""

from __future__ import annotations

import torch
from torch import nn

from lerobot_muvla.model.blocks import AttentionBlock, init_transformer_weights


class MapObservationFusion(nn.Module):
    """(B, T, obs_dim) observation tokens [+ (B, M, dim) map tokens] -> (B, T, dim)."""

    def __init__(
        self,
        obs_dim: int,
        dim: int,
        n_tokens: int,
        depth: int = 2,
        n_heads: int = 4,
        use_map: bool = True,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
    ):
        super().__init__()
        self.use_map = use_map
        self.obs_in = nn.Linear(obs_dim, dim)
        # Token identity (history query i / current-frame cell j), which the map lookup depends on.
        self.token_embed = nn.Parameter(torch.zeros(1, n_tokens, dim))
        self.blocks = nn.ModuleList(
            AttentionBlock(
                dim,
                n_heads,
                self_attention=False,
                cross_attention=use_map,
                mlp_ratio=mlp_ratio,
                dropout=dropout,
            )
            for _ in range(depth)
        )
        self.norm = nn.LayerNorm(dim)
        init_transformer_weights(self)
        nn.init.trunc_normal_(self.token_embed, std=0.02)

    def forward(self, obs_tokens: torch.Tensor, map_tokens: torch.Tensor | None = None) -> torch.Tensor:
        if self.use_map and map_tokens is None:
            raise ValueError("fusion was built with use_map=True and needs map tokens")
        if not self.use_map and map_tokens is not None:
            raise ValueError("fusion was built with use_map=False; do not pass map tokens")
        if obs_tokens.shape[1] != self.token_embed.shape[1]:
            raise ValueError(
                f"fusion expects {self.token_embed.shape[1]} observation tokens, got {obs_tokens.shape[1]}"
            )
        x = self.obs_in(obs_tokens) + self.token_embed
        for block in self.blocks:
            x = block(x, map_tokens)
        return self.norm(x)
