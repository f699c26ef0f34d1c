"""Output heads on the LLM's hidden states: F_action (next actions) and F_reward (return-to-go)."""

from __future__ import annotations

import torch
from torch import nn

from lerobot_muvla.constants import NUM_ACTIONS


class ActionHead(nn.Module):
    """F_action: the chunk a_0..a_{K-1}, autoregressive, teacher-forced on A_<i during training.

    The steps are extra positions of the LLM sequence: position i carries the embedding of a_{i-1}
    (a learned "start" embedding for i = 0) and the LLM's hidden state there gives the logits of a_i,
    so the LLM itself models A_<i. Its own small embedding table, rather than LLM vocabulary tokens,
    keeps it independent of the LLM and tokenizer.
    """

    def __init__(self, hidden_size: int, n_actions: int = NUM_ACTIONS):
        super().__init__()
        self.n_actions = n_actions
        self.start_index = n_actions
        self.embed = nn.Embedding(n_actions + 1, hidden_size)
        self.out = nn.Linear(hidden_size, n_actions)
        nn.init.normal_(self.embed.weight, std=0.02)
        nn.init.trunc_normal_(self.out.weight, std=0.02)
        nn.init.zeros_(self.out.bias)

    def teacher_forcing_inputs(self, actions: torch.Tensor) -> torch.Tensor:
        """(B, K) action ids a_0..a_{K-1} -> (B, K, H) step inputs [start, a_0, ..., a_{K-2}]."""
        start = actions.new_full((actions.shape[0], 1), self.start_index)
        return self.embed(torch.cat([start, actions[:, :-1]], dim=1))

    def start_inputs(self, batch_size: int, device: torch.device) -> torch.Tensor:
        """(B, 1, H): the input of the first step."""
        return self.embed(torch.full((batch_size, 1), self.start_index, dtype=torch.long, device=device))

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        """Hidden states at the action positions -> (…, n_actions) logits."""
        return self.out(hidden)


class RewardHead(nn.Sequential):
    """F_reward: (B, H) pooled hidden state -> (B,) predicted RTG. Stage 3 only, never used to act."""

    def __init__(self, hidden_size: int, inner_size: int = 128):
        super().__init__(nn.Linear(hidden_size, inner_size), nn.GELU(), nn.Linear(inner_size, 1))
        for m in self:
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)

    def forward(self, pooled: torch.Tensor) -> torch.Tensor:
        return super().forward(pooled).squeeze(-1)
