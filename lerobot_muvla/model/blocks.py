"""Attention building blocks shared by the map encoder, the Q-Former and the fusion module.

One pre-norm block type with optional self- and cross-attention keeps the three transformer-shaped
parts small and consistent (same init, same masking convention: ``True`` = may be attended).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class MultiHeadAttention(nn.Module):
    """Multi-head attention of ``x`` over ``memory`` via SDPA; masked keys get exactly zero weight."""

    def __init__(self, dim: int, n_heads: int, memory_dim: int | None = None, dropout: float = 0.0):
        super().__init__()
        if dim % n_heads:
            raise ValueError(f"attention dim {dim} is not divisible by n_heads {n_heads}")
        self.n_heads = n_heads
        self.dropout = dropout
        self.q_proj = nn.Linear(dim, dim)
        self.kv_proj = nn.Linear(memory_dim or dim, 2 * dim)
        self.out_proj = nn.Linear(dim, dim)

    def forward(
        self, x: torch.Tensor, memory: torch.Tensor, key_valid: torch.Tensor | None = None
    ) -> torch.Tensor:
        b, n, d = x.shape
        m = memory.shape[1]
        h = self.n_heads
        q = self.q_proj(x).view(b, n, h, d // h).transpose(1, 2)
        k, v = self.kv_proj(memory).view(b, m, 2, h, d // h).permute(2, 0, 3, 1, 4)
        mask = None if key_valid is None else key_valid[:, None, None, :]
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )
        return self.out_proj(y.transpose(1, 2).reshape(b, n, d))


class FeedForward(nn.Sequential):
    """Position-wise MLP of a transformer block."""

    def __init__(self, dim: int, mlp_ratio: float = 4.0, dropout: float = 0.0):
        hidden = int(dim * mlp_ratio)
        super().__init__(nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim))


class AttentionBlock(nn.Module):
    """Pre-norm block: [self-attention] -> [cross-attention to a memory] -> MLP, each residual.

    With both attentions off only the MLP remains: this is how the fusion module drops the map
    cleanly for the "map input off" ablation (same shapes, no map parameters, no map compute).
    """

    def __init__(
        self,
        dim: int,
        n_heads: int,
        self_attention: bool,
        cross_attention: bool,
        memory_dim: int | None = None,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
    ):
        super().__init__()
        self.self_norm = nn.LayerNorm(dim) if self_attention else None
        self.self_attn = MultiHeadAttention(dim, n_heads, dropout=dropout) if self_attention else None
        self.cross_norm = nn.LayerNorm(dim) if cross_attention else None
        self.memory_norm = nn.LayerNorm(memory_dim or dim) if cross_attention else None
        self.cross_attn = MultiHeadAttention(dim, n_heads, memory_dim, dropout) if cross_attention else None
        self.mlp_norm = nn.LayerNorm(dim)
        self.mlp = FeedForward(dim, mlp_ratio, dropout)
        self.residual_dropout = nn.Dropout(dropout)

    def forward(
        self,
        x: torch.Tensor,
        memory: torch.Tensor | None = None,
        memory_valid: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if self.self_attn is not None:
            y = self.self_norm(x)
            x = x + self.residual_dropout(self.self_attn(y, y))
        if self.cross_attn is not None:
            if memory is None:
                raise ValueError("this block cross-attends and needs a memory tensor")
            x = x + self.residual_dropout(
                self.cross_attn(self.cross_norm(x), self.memory_norm(memory), memory_valid)
            )
        return x + self.residual_dropout(self.mlp(self.mlp_norm(x)))


def init_transformer_weights(module: nn.Module, std: float = 0.02) -> None:
    """Truncated-normal linear weights and zero biases (ViT/BERT practice), LayerNorm to identity."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.trunc_normal_(m.weight, std=std)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
