"""P: the two-layer MLP that maps visual tokens into the LLM's embedding space (LLaVA-style)."""

from __future__ import annotations

from torch import nn


class Projector(nn.Sequential):
    """(B, T, in_dim) -> (B, T, llm_hidden)."""

    def __init__(self, in_dim: int, out_dim: int):
        super().__init__(nn.Linear(in_dim, out_dim), nn.GELU(), nn.Linear(out_dim, out_dim))
        for m in self:
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)
