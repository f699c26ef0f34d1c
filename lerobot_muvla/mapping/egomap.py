"""Egocentric map image: the model's view of the semantic map (paper: "enlarging and rotating the
semantic maps so that the arrow indicating the agent's current position always points upwards").

A square crop of ``crop_m`` metres (default 8 m: 4 m ahead, behind, left and right of the agent)
centred on the agent, rotated so that the heading points up (left of the agent = left of the image),
resampled to ``size`` x ``size`` RGB uint8 with the fixed palette (palette.py), the agent drawn as an
arrow at the centre pointing up. Each output pixel takes the highest-priority label among
``supersample``² samples, so that one-cell walls and objects survive the down-sampling (8 m / 128 px
= 6.25 cm per pixel, cells are 5 cm). Outside the global map counts as unexplored.

With ``crop_max_m`` > ``crop_m`` the crop is the paper's "dynamically enlarging" one: it grows with
the explored area, in steps of half ``crop_m``, to the smallest side whose inscribed disc holds
every explored cell (at most ``crop_max_m``), so that frontiers far from the agent stay in view.
Wherever a pixel spans more than two cells (an enlarged crop, or a fixed one wider than 12.8 m at
128 px) the samples per pixel grow with the scale, so that one-cell walls still show.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lerobot_muvla.constants import CATEGORY_INDEX, CELL_SIZE
from lerobot_muvla.mapping.palette import AGENT_COLOR, GOAL_COLOR, PALETTE
from lerobot_muvla.mapping.projection import LABEL_CATEGORY0, label_layer

DEFAULT_CROP_M = 8.0
DEFAULT_IMAGE_SIZE = 128


@njit(cache=True)
def _render(labels, x, y, yaw, crop_m, cell, supersample, palette, arrow, arrow_color, out):
    size = out.shape[0]
    m = labels.shape[0]
    half = m // 2
    mpp = crop_m / size
    c = math.cos(yaw)
    s = math.sin(yaw)
    # Continuous grid coordinates (col, row) are affine in the image coordinates (u right, v down):
    # forward = -(v - centre) * mpp, left = -(u - centre) * mpp.
    k = mpp / cell
    gc_u, gr_u = s * k, -c * k  # d(col)/du, d(row)/du
    gc_v, gr_v = -c * k, -s * k  # d(col)/dv, d(row)/dv
    centre = size * 0.5
    gc0 = x / cell + half - centre * (gc_u + gc_v)
    gr0 = y / cell + half - centre * (gr_u + gr_v)
    step = 1.0 / supersample
    for v in range(size):
        for u in range(size):
            if arrow[v, u]:
                out[v, u, 0] = arrow_color[0]
                out[v, u, 1] = arrow_color[1]
                out[v, u, 2] = arrow_color[2]
                continue
            best = np.uint8(0)  # the labels' type: max() below stays in one type
            for a in range(supersample):
                vv = v + (a + 0.5) * step
                for b in range(supersample):
                    uu = u + (b + 0.5) * step
                    # The 2 x 2 cells whose centres surround the sample: a one-cell wall drawn as
                    # an 8-connected staircase then shows without gaps at any rotation.
                    gc = gc0 + uu * gc_u + vv * gc_v - 0.5
                    gr = gr0 + uu * gr_u + vv * gr_v - 0.5
                    if gc >= -1.0 and gr >= -1.0:
                        col0 = int(gc + 1.0) - 1
                        row0 = int(gr + 1.0) - 1
                        if 0 <= row0 and row0 + 1 < m and 0 <= col0 and col0 + 1 < m:  # inside: 4 cells
                            best = max(
                                best, labels[row0, col0], labels[row0, col0 + 1],
                                labels[row0 + 1, col0], labels[row0 + 1, col0 + 1],
                            )  # fmt: skip
                            continue
                        for row in range(max(row0, 0), min(row0 + 2, m)):
                            for col in range(max(col0, 0), min(col0 + 2, m)):
                                code = labels[row, col]
                                if code > best:
                                    best = code
            out[v, u, 0] = palette[best, 0]
            out[v, u, 1] = palette[best, 1]
            out[v, u, 2] = palette[best, 2]


def arrow_mask(size: int, length_px: float | None = None) -> np.ndarray:
    """(size, size) bool: a triangle centred in the image, tip up."""
    import cv2

    length = max(5.0, size / 14.0) if length_px is None else float(length_px)
    c = size / 2.0
    pts = np.array(
        [[c, c - 0.6 * length], [c - 0.4 * length, c + 0.4 * length], [c + 0.4 * length, c + 0.4 * length]]
    )
    mask = np.zeros((size, size), np.uint8)
    cv2.fillPoly(mask, [np.round(pts * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


@njit(cache=True)
def _explored_radius_cells(labels, r0, r1, c0, c1, row, col):
    """Largest distance (cells) from (row, col) to an explored cell of labels[r0:r1, c0:c1]."""
    best = 0.0
    for r in range(r0, r1):
        dr = float(r - row)
        for c in range(c0, c1):
            if labels[r, c] != 0:
                dc = float(c - col)
                d = dr * dr + dc * dc
                if d > best:
                    best = d
    return math.sqrt(best)


def enlarged_crop_m(radius_m: float, crop_m: float, crop_max_m: float) -> float:
    """The enlarging crop's side for an explored radius: crop_m plus whole steps of crop_m / 2
    until its inscribed disc (side / 2) holds radius_m, at most crop_max_m (crop_m when that is
    not larger). Steps keep the scale from changing at every frame."""
    if crop_max_m <= crop_m:
        return crop_m
    step = crop_m / 2.0
    n = max(0, math.ceil((2.0 * radius_m - crop_m) / step - 1e-9))
    return min(crop_max_m, crop_m + n * step)


class EgoMapRenderer:
    """Renders egocentric map images from a mapper's label layer (or from any map)."""

    def __init__(
        self,
        crop_m: float = DEFAULT_CROP_M,
        size: int = DEFAULT_IMAGE_SIZE,
        cell_size: float = CELL_SIZE,
        supersample: int = 1,
        draw_agent: bool = True,
        crop_max_m: float = 0.0,
    ):
        if crop_m <= 0 or size < 8 or supersample < 1:
            raise ValueError(
                f"need crop_m > 0, size >= 8, supersample >= 1; got {crop_m}, {size}, {supersample}"
            )
        if crop_max_m and crop_max_m < crop_m:
            raise ValueError(f"crop_max_m must be 0 (a fixed crop) or >= crop_m={crop_m}, got {crop_max_m}")
        self.crop_m = float(crop_m)
        self.crop_max_m = float(crop_max_m)
        self.last_crop_m: dict[int, float] = {}  # env id -> side of its latest image (__call__)
        self.size = int(size)
        self.cell_size = float(cell_size)
        self.supersample = int(supersample)
        self.palette = PALETTE.copy()
        self.arrow = arrow_mask(self.size) if draw_agent else np.zeros((self.size, self.size), bool)
        self.arrow_color = np.array(AGENT_COLOR, np.uint8)

    @property
    def enlarging(self) -> bool:
        return self.crop_max_m > self.crop_m

    def crop_for(self, labels: np.ndarray, pose, bounds: tuple[int, int, int, int] | None = None) -> float:
        """Side (m) of the crop for this map and pose: crop_m, or with enlarging the crop that
        shows every explored cell (within ``bounds`` (row0, row1, col0, col1) when given)."""
        if not self.enlarging:
            return self.crop_m
        m = labels.shape[0]
        r0, r1, c0, c1 = (0, m, 0, m) if bounds is None else bounds
        half = m // 2
        row, col = pose[1] / self.cell_size + half, pose[0] / self.cell_size + half
        radius = _explored_radius_cells(labels, r0, r1, c0, c1, row, col) * self.cell_size
        return enlarged_crop_m(radius, self.crop_m, self.crop_max_m)

    def palette_for(self, goal: str | None) -> np.ndarray:
        """The palette with ``goal``'s category drawn in GOAL_COLOR (the palette itself for None)."""
        if goal is None:
            return self.palette
        if goal not in CATEGORY_INDEX:
            raise ValueError(f"unknown goal category {goal!r}; expected one of {sorted(CATEGORY_INDEX)}")
        palette = self.palette.copy()
        palette[LABEL_CATEGORY0 + CATEGORY_INDEX[goal]] = GOAL_COLOR
        return palette

    def render_labels(
        self,
        labels: np.ndarray,
        pose: np.ndarray,
        out: np.ndarray | None = None,
        goal: str | None = None,
        crop_m: float | None = None,
    ) -> np.ndarray:
        """labels (M, M) uint8 drawing labels, pose (3,) episode frame -> (size, size, 3) uint8;
        with ``goal`` (a category name) that category's cells are drawn in GOAL_COLOR. ``crop_m``
        (default: crop_for the map) is the side shown."""
        labels = np.asarray(labels)
        if labels.ndim != 2 or labels.shape[0] != labels.shape[1]:
            raise ValueError(f"labels must be a square (M, M) array, got shape {labels.shape}")
        pose = np.asarray(pose, np.float64).ravel()
        if pose.shape != (3,):
            raise ValueError(f"pose must be (x, y, yaw) of length 3, got shape {np.shape(pose)}")
        if out is None:
            out = np.empty((self.size, self.size, 3), np.uint8)
        labels = np.ascontiguousarray(labels, np.uint8)
        if crop_m is None:
            crop_m = self.crop_for(labels, pose)
        # Pixels wider than two cells (an enlarged or a wide fixed crop) get enough samples that
        # their 2 x 2 cells cover each pixel; the default 8 m crop (1.25 cells per pixel) needs one.
        supersample = max(self.supersample, math.ceil(crop_m / self.size / self.cell_size / 2 - 1e-9))
        _render(
            labels,
            pose[0],
            pose[1],
            pose[2],
            float(crop_m),
            self.cell_size,
            supersample,
            self.palette_for(goal),
            self.arrow,
            self.arrow_color,
            out,
        )
        return out

    def render_map(
        self, semantic_map: np.ndarray, pose: np.ndarray, visited: np.ndarray | None = None
    ) -> np.ndarray:
        """Same image from a (K, M, M) map and optional (M, M) visited layer (slower: builds labels)."""
        semantic_map = np.asarray(semantic_map)
        if visited is None:
            visited = np.zeros(semantic_map.shape[1:], np.uint8)
        return self.render_labels(label_layer(semantic_map, np.asarray(visited)), pose)

    def __call__(self, mapper, env_ids=None, goals=None) -> np.ndarray:
        """(B, size, size, 3) images of a SemanticMapper's environments at their latest poses;
        ``goals`` (one category name or None per env of ``env_ids``) marks each env's goal."""
        envs = mapper._env_list(env_ids)
        goals = [None] * len(envs) if goals is None else list(goals)
        if len(goals) != len(envs):
            raise ValueError(f"{len(goals)} goals for {len(envs)} environments")
        out = np.empty((len(envs), self.size, self.size, 3), np.uint8)
        for i, b in enumerate(envs):
            traj = mapper._poses[b]
            pose = np.asarray(traj[-1] if traj else (0.0, 0.0, 0.0), np.float64)
            labels = mapper.labels[b]
            crop = self.crop_for(labels, pose, mapper.bounds(b) if traj else None)
            self.last_crop_m[b] = crop
            self.render_labels(labels, pose, out[i], goals[i], crop)
        return out
