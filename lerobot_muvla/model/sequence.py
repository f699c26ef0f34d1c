"""Assemble the LLM input from segments and pack out the padding.

Segments (BOS, multimodal tokens, instruction, action inputs / text target) each carry a validity
mask; instructions and targets are padded per sample, so concatenating them leaves holes in the
middle. Packing moves every sample's valid tokens together (stable order), so positions are
contiguous, next-token shifting is exact and the same sample gets the same positions whatever the
batch it is in. ``align="left"`` (padding at the end) suits training; ``align="right"`` (padding at
the start) suits generation, where every sample's next token goes at the same column.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class PackedSequence:
    embeds: torch.Tensor  # (B, L, H)
    valid: torch.Tensor  # (B, L) bool
    position_ids: torch.Tensor  # (B, L) long: 0.. over the valid tokens
    order: torch.Tensor  # (B, L) source column of each packed column
    source_to_packed: torch.Tensor  # (B, L_source) packed column of each source column (or -1 if trimmed)

    @property
    def all_valid(self) -> bool:
        return bool(self.valid.all())

    @property
    def attention_mask(self) -> torch.Tensor | None:
        """The 2-D mask for the LLM, or None when nothing is padded (lets the LLM skip mask building)."""
        return None if self.all_valid else self.valid.long()

    def gather(self, source: torch.Tensor) -> torch.Tensor:
        """Reorder a per-source-column tensor (B, L_source, ...) like the embeddings."""
        index = self.order.view(*self.order.shape, *([1] * (source.ndim - 2))).expand(
            *self.order.shape, *source.shape[2:]
        )
        return torch.gather(source, 1, index)


def pack_segments(
    segments: list[tuple[torch.Tensor, torch.Tensor | None]], align: str = "left"
) -> PackedSequence:
    """Concatenate (embeds (B, n_i, H), valid (B, n_i) bool or None = all valid) and pack them."""
    embeds = torch.cat([e for e, _ in segments], dim=1)
    b, length, _ = embeds.shape
    valid = torch.cat(
        [
            torch.ones(e.shape[:2], dtype=torch.bool, device=e.device) if v is None else v.bool()
            for e, v in segments
        ],
        dim=1,
    )
    columns = torch.arange(length, device=embeds.device).expand(b, length)
    if bool(valid.all()):
        return PackedSequence(embeds, valid, columns, columns, columns)
    if align == "left":
        key = (~valid).to(torch.int8)
    elif align == "right":
        key = valid.to(torch.int8)
    else:
        raise ValueError(f"align must be 'left' or 'right', got {align!r}")
    order = torch.argsort(key, dim=1, stable=True)
    source_to_packed = torch.empty_like(order).scatter_(1, order, columns)
    packed_valid = torch.gather(valid, 1, order)
    packed_embeds = torch.gather(embeds, 1, order[..., None].expand(b, length, embeds.shape[-1]))
    if align == "left":  # drop the columns that are padding in every sample
        keep = int(packed_valid.sum(dim=1).max())
        order, packed_valid, packed_embeds = order[:, :keep], packed_valid[:, :keep], packed_embeds[:, :keep]
        source_to_packed = torch.where(source_to_packed < keep, source_to_packed, -1)
    position_ids = (packed_valid.long().cumsum(dim=1) - 1).clamp(min=0)
    return PackedSequence(packed_embeds, packed_valid, position_ids, order, source_to_packed)
