"""Detector-like corruption of ground-truth semantic images, so maps can be built as a real
segmenter would see the scene: missed objects (drops) and confusions (flips to another category).

Two granularities: ``"instance"`` draws one decision per object segment in the frame (a 4-connected
region of equal label, the image-space stand-in for an instance), as a detector misses or mislabels
a whole object; ``"pixel"`` draws per pixel. A label is dropped with probability ``drop_prob``;
otherwise it is flipped with probability ``flip_prob`` to a uniformly chosen *other* category.
Random streams are per environment, seeded from (seed, env_id), so results do not depend on how
many environments share a batch.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lerobot_muvla.constants import NUM_CATEGORIES

NOISE_MODES = ("instance", "pixel")


@njit(cache=True)
def label_segments(semantic):
    """4-connected regions of equal non-zero label: (segment id per pixel, 0 = none; segment values)."""
    h, w = semantic.shape
    seg = np.zeros((h, w), np.int32)
    values = np.zeros(h * w + 1, np.uint8)
    stack = np.empty(h * w, np.int64)
    n = 0
    for i0 in range(h):
        for j0 in range(w):
            v = semantic[i0, j0]
            if v == 0 or seg[i0, j0] != 0:
                continue
            n += 1
            values[n] = v
            seg[i0, j0] = n
            top = 0
            stack[top] = i0 * w + j0
            top += 1
            while top > 0:
                top -= 1
                p = stack[top]
                i = p // w
                j = p - i * w
                for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    a = i + di
                    b = j + dj
                    if 0 <= a < h and 0 <= b < w and seg[a, b] == 0 and semantic[a, b] == v:
                        seg[a, b] = n
                        stack[top] = a * w + b
                        top += 1
    return seg, values[: n + 1]


@njit(cache=True)
def _apply_segment_labels(seg, new_values):
    h, w = seg.shape
    out = np.zeros((h, w), np.uint8)
    for i in range(h):
        for j in range(w):
            s = seg[i, j]
            if s > 0:
                out[i, j] = new_values[s]
    return out


def _other_category(labels: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Semantic ids 1..C shifted by 1..C-1 (mod C): always a different category."""
    return (1 + (labels.astype(np.int64) - 1 + offsets) % NUM_CATEGORIES).astype(np.uint8)


class SemanticNoise:
    """Seeded drop/flip corruption of semantic images (ids = category + 1, 0 = nothing)."""

    def __init__(self, drop_prob: float = 0.0, flip_prob: float = 0.0, mode: str = "instance", seed: int = 0):
        for name, p in (("semantic_drop_prob", drop_prob), ("semantic_flip_prob", flip_prob)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {p}")
        if mode not in NOISE_MODES:
            raise ValueError(f"semantic noise mode must be one of {NOISE_MODES}, got {mode!r}")
        self.drop_prob = float(drop_prob)
        self.flip_prob = float(flip_prob)
        self.mode = mode
        self.seed = int(seed)
        self._rngs: dict[int, np.random.Generator] = {}

    @property
    def active(self) -> bool:
        return self.drop_prob > 0.0 or self.flip_prob > 0.0

    def rng(self, env_id: int) -> np.random.Generator:
        if env_id not in self._rngs:
            self._rngs[env_id] = np.random.default_rng([self.seed, env_id])
        return self._rngs[env_id]

    def reseed(self, seed: int | None = None) -> None:
        """Restart every environment's stream (from ``seed`` when given)."""
        if seed is not None:
            self.seed = int(seed)
        self._rngs.clear()

    def apply(self, semantic: np.ndarray, env_id: int = 0) -> np.ndarray:
        """A corrupted copy of one (H, W) uint8 semantic image."""
        if not self.active:
            return semantic
        rng = self.rng(env_id)
        if self.mode == "pixel":
            u_drop = rng.random(semantic.shape)
            u_flip = rng.random(semantic.shape)
            offsets = rng.integers(1, NUM_CATEGORIES, semantic.shape)
            labelled = semantic > 0
            drop = labelled & (u_drop < self.drop_prob)
            flip = labelled & ~drop & (u_flip < self.flip_prob)
            out = semantic.copy()
            out[drop] = 0
            out[flip] = _other_category(semantic[flip], offsets[flip])
            return out
        seg, values = label_segments(np.ascontiguousarray(semantic, dtype=np.uint8))
        n = len(values) - 1
        if n == 0:
            return semantic
        u_drop = rng.random(n)
        u_flip = rng.random(n)
        offsets = rng.integers(1, NUM_CATEGORIES, n)
        new = values.copy()
        vals = values[1:]
        drop = u_drop < self.drop_prob
        flip = ~drop & (u_flip < self.flip_prob)
        vals_new = vals.copy()
        vals_new[drop] = 0
        vals_new[flip] = _other_category(vals[flip], offsets[flip])
        new[1:] = vals_new
        return _apply_segment_labels(seg, new)
