"""Outputs of a frozen encoder per dataset frame, kept across training steps.

E_obs never trains and E_map is frozen in stages 2 and 3, so a frame's encoder output is the same
every time the frame comes back (each frame is read four times per epoch as t, t-1, t-2, t-3 of
some sample, and several epochs run). Keyed by the dataset's global ``index``; bounded in bytes,
least recently used first out. Stored as computed (float32), so cached and fresh outputs are
identical.
"""

from __future__ import annotations

from collections import OrderedDict

import torch


class FrozenFeatureCache:
    """index -> tensor of one frame's features, at most ``max_bytes`` in all (LRU)."""

    def __init__(self, max_bytes: int):
        if max_bytes < 0:
            raise ValueError(f"max_bytes must be >= 0, got {max_bytes}")
        self.max_bytes = max_bytes
        self._store: OrderedDict[int, torch.Tensor] = OrderedDict()
        self.bytes = 0
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._store)

    def lookup(self, keys: list[int], encode) -> torch.Tensor:
        """Features of every key (stacked in order); ``encode(positions)`` computes the missing ones
        from the positions (into ``keys``) it is given, once per distinct key, and returns them
        stacked. misses counts encoded frames, hits every other key served."""
        found: dict[int, torch.Tensor] = {}
        first_missing: dict[int, int] = {}
        for pos, key in enumerate(keys):
            if key in found or key in first_missing:
                continue
            feat = self._store.get(key)
            if feat is None:
                first_missing[key] = pos
            else:
                found[key] = feat
                self._store.move_to_end(key)
        if first_missing:  # read hits first: storing the new ones may evict them
            for key, feat in zip(first_missing, encode(list(first_missing.values())), strict=True):
                found[key] = feat
                self._put(key, feat)
        self.misses += len(first_missing)
        self.hits += len(keys) - len(first_missing)
        return torch.stack([found[k] for k in keys])

    def _put(self, key: int, feat: torch.Tensor) -> None:
        if self.max_bytes == 0 or key in self._store:
            return
        feat = feat.detach().clone()  # own the memory: a view would keep its whole batch alive
        size = feat.numel() * feat.element_size()
        while self._store and self.bytes + size > self.max_bytes:
            _, old = self._store.popitem(last=False)
            self.bytes -= old.numel() * old.element_size()
        if size <= self.max_bytes:
            self._store[key] = feat
            self.bytes += size

    def clear(self) -> None:
        self._store.clear()
        self.bytes = 0

    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 0.0
