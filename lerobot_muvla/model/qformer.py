"""G_H: a Q-Former that condenses the previous frames' observation tokens into a few query tokens.

A fixed number of learned queries keeps the LLM sequence short however many history tokens there
are. Missing frames (episode start) are masked out of the cross-attention; a learned "no history"
memory slot that is always visible keeps the softmax defined when every frame is missing.
"""

from __future__ import annotations

import torch
from torch import nn

from lerobot_muvla.model.blocks import AttentionBlock, init_transformer_weights


class HistoryQFormer(nn.Module):
    """(B, F, N, D) history tokens + (B, F) pad mask (True = missing) -> (B, n_queries, D)."""

    def __init__(
        self,
        dim: int,
        tokens_per_frame: int,
        n_frames: int = 3,
        n_queries: int = 8,
        depth: int = 2,
        n_heads: int = 4,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
    ):
        super().__init__()
        self.n_frames = n_frames
        self.n_queries = n_queries
        self.queries = nn.Parameter(torch.zeros(1, n_queries, dim))
        # Which frame (oldest first) and which grid cell a memory token comes from.
        self.frame_embed = nn.Parameter(torch.zeros(1, n_frames, 1, dim))
        self.cell_embed = nn.Parameter(torch.zeros(1, 1, tokens_per_frame, dim))
        self.no_history = nn.Parameter(torch.zeros(1, 1, dim))
        self.blocks = nn.ModuleList(
            AttentionBlock(
                dim, n_heads, self_attention=True, cross_attention=True, mlp_ratio=mlp_ratio, dropout=dropout
            )
            for _ in range(depth)
        )
        self.norm = nn.LayerNorm(dim)
        init_transformer_weights(self)
        for p in (self.queries, self.frame_embed, self.cell_embed, self.no_history):
            nn.init.trunc_normal_(p, std=0.02)

    def forward(self, history_tokens: torch.Tensor, history_pad: torch.Tensor) -> torch.Tensor:
        b, f, n, d = history_tokens.shape
        if f != self.n_frames or history_pad.shape != (b, f):
            raise ValueError(
                f"history: expected tokens (B, {self.n_frames}, N, D) and pad (B, {self.n_frames}), "
                f"got {tuple(history_tokens.shape)} and {tuple(history_pad.shape)}"
            )
        memory = (history_tokens + self.frame_embed + self.cell_embed).reshape(b, f * n, d)
        memory = torch.cat([self.no_history.expand(b, 1, d), memory], dim=1)
        frame_valid = (~history_pad.bool())[:, :, None].expand(b, f, n).reshape(b, f * n)
        memory_valid = torch.cat([frame_valid.new_ones(b, 1), frame_valid], dim=1)
        x = self.queries.expand(b, -1, -1)
        for block in self.blocks:
            x = block(x, memory, memory_valid)
        return self.norm(x)
