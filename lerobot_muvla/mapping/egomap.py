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

With ``horizon_px`` > 0 the image's outermost ``horizon_px`` pixels are a **horizon ring**: a coarse
view of what lies beyond the crop, by bearing. Each of HORIZON_BINS bearings around the agent is
drawn in HORIZON_GOAL_COLOR where the goal category is mapped beyond the crop in that bearing (when
the goal is marked), else in a green whose brightness falls with the distance to the nearest frontier
cluster beyond the crop there (HORIZON_NEAR_COLOR just past the edge, HORIZON_FAR_COLOR from
HORIZON_FAR_M on), else HORIZON_EMPTY_COLOR. Why: the explorers leave a finished room for the
nearest frontier, which is often beyond the 4 m the crop shows, while a wider crop halves the
scale the STOP is learnt at; the ring gives the direction and keeps the local view as it is.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lerobot_muvla.constants import CATEGORY_INDEX, CELL_SIZE
from lerobot_muvla.mapping.frontiers import frontier_cells, frontier_clusters
from lerobot_muvla.mapping.palette import AGENT_COLOR, GOAL_COLOR, PALETTE
from lerobot_muvla.mapping.projection import (
    LABEL_CATEGORY0,
    LABEL_EXPLORED,
    LABEL_TRAJECTORY,
    LABEL_UNEXPLORED,
    label_layer,
)

DEFAULT_CROP_M = 8.0
DEFAULT_IMAGE_SIZE = 128
HORIZON_BINS = 32  # bearings of the horizon ring (11.25 degrees each)
HORIZON_FAR_M = 16.0  # a frontier this far (or farther) gets the ring's faintest green
HORIZON_EMPTY_COLOR = (0, 0, 0)
HORIZON_NEAR_COLOR = (0, 255, 0)
HORIZON_FAR_COLOR = (0, 80, 0)
HORIZON_GOAL_COLOR = GOAL_COLOR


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


@njit(cache=True)
def _horizon_bins(frontier, labels, goal_code, r0, c0, row, col, yaw, half_cells, n_bins):
    """Per bearing bin, beyond the crop (a square of half side half_cells around (row, col), turned
    by yaw): the distance (cells) to the nearest frontier cell (inf: none) and whether a cell of
    label goal_code lies there (goal_code < 0: no goal). frontier is a mask of labels[r0:, c0:]."""
    dist = np.full(n_bins, np.inf)
    goal = np.zeros(n_bins, np.bool_)
    c = math.cos(yaw)
    s = math.sin(yaw)
    h, w = frontier.shape
    for i in range(h):
        dy = r0 + i + 0.5 - row
        for j in range(w):
            f = frontier[i, j]
            g = goal_code >= 0 and labels[r0 + i, c0 + j] == goal_code
            if not (f or g):
                continue
            dx = c0 + j + 0.5 - col
            fwd = dx * c + dy * s
            left = -dx * s + dy * c
            if max(abs(fwd), abs(left)) <= half_cells:
                continue
            b = int((math.atan2(left, fwd) + math.pi) / (2.0 * math.pi) * n_bins) % n_bins
            if f:
                d = math.sqrt(dx * dx + dy * dy)
                if d < dist[b]:
                    dist[b] = d
            if g:
                goal[b] = True
    return dist, goal


def _frontier_clusters(region: np.ndarray) -> np.ndarray:
    """Bool mask of a label region's frontier clusters (mapping/frontiers.py; outside the region
    counts as unexplored, and there is no traversability: the ring shows where the unexplored space
    opens, not a plan)."""
    free = (region == LABEL_EXPLORED) | (region == LABEL_TRAJECTORY)
    mask = frontier_cells(free, region == LABEL_UNEXPLORED, outside_unknown=True)
    labels, keep, _ = frontier_clusters(mask)
    return keep[labels]


def ring_layout(size: int, width_px: int, n_bins: int = HORIZON_BINS) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the horizon ring's pixels and each one's bearing bin (the bins of
    _horizon_bins: bearing atan2(left, forward) from -pi, heading up, the agent's left on the left)."""
    v, u = np.mgrid[0:size, 0:size]
    edge = np.minimum(np.minimum(u, v), np.minimum(size - 1 - u, size - 1 - v))
    rows, cols = np.nonzero(edge < width_px)
    centre = size / 2.0
    fwd, left = centre - (rows + 0.5), centre - (cols + 0.5)
    bins = ((np.arctan2(left, fwd) + np.pi) / (2 * np.pi) * n_bins).astype(np.int64) % n_bins
    return (rows, cols), bins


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
        horizon_px: int = 0,
    ):
        if crop_m <= 0 or size < 8 or supersample < 1:
            raise ValueError(
                f"need crop_m > 0, size >= 8, supersample >= 1; got {crop_m}, {size}, {supersample}"
            )
        if not 0 <= horizon_px < size // 4:
            raise ValueError(f"horizon_px must be in [0, {size // 4}) for a {size} px image, got {horizon_px}")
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
        self.horizon_px = int(horizon_px)
        self._ring = ring_layout(self.size, self.horizon_px) if self.horizon_px else None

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
        bounds: tuple[int, int, int, int] | None = None,
    ) -> np.ndarray:
        """labels (M, M) uint8 drawing labels, pose (3,) episode frame -> (size, size, 3) uint8;
        with ``goal`` (a category name) that category's cells are drawn in GOAL_COLOR. ``crop_m``
        (default: crop_for the map) is the side shown; ``bounds`` (row0, row1, col0, col1), a box
        holding every mapped cell, only speeds up the horizon ring."""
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
        if self._ring is not None:
            self.draw_horizon(labels, pose, out, goal, float(crop_m), bounds)
        return out

    def draw_horizon(
        self,
        labels: np.ndarray,
        pose: np.ndarray,
        out: np.ndarray,
        goal: str | None,
        crop_m: float,
        bounds: tuple[int, int, int, int] | None = None,
    ) -> None:
        """Paint the horizon ring (module docstring) into out, in place."""
        m = labels.shape[0]
        r0, r1, c0, c1 = (0, m, 0, m) if bounds is None else bounds
        r0, r1, c0, c1 = max(r0 - 1, 0), min(r1 + 1, m), max(c0 - 1, 0), min(c1 + 1, m)
        frontier = _frontier_clusters(labels[r0:r1, c0:c1])
        goal_code = -1 if goal is None else LABEL_CATEGORY0 + CATEGORY_INDEX[goal]
        half = m // 2
        dist, goal_bins = _horizon_bins(
            frontier, labels, goal_code, r0, c0, pose[1] / self.cell_size + half,
            pose[0] / self.cell_size + half, pose[2], crop_m / 2.0 / self.cell_size, HORIZON_BINS,
        )  # fmt: skip
        near_m = crop_m / 2.0
        t = np.clip((dist * self.cell_size - near_m) / max(HORIZON_FAR_M - near_m, 1e-6), 0.0, 1.0)
        near, far = np.array(HORIZON_NEAR_COLOR, np.float64), np.array(HORIZON_FAR_COLOR, np.float64)
        colors = np.where(np.isfinite(dist)[:, None], near + (far - near) * np.nan_to_num(t)[:, None],
                          np.array(HORIZON_EMPTY_COLOR, np.float64))  # fmt: skip
        colors[goal_bins] = HORIZON_GOAL_COLOR
        (rows, cols), bins = self._ring
        out[rows, cols] = np.round(colors[bins]).astype(np.uint8)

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
            bounds = mapper.bounds(b) if traj else None
            crop = self.crop_for(labels, pose, bounds)
            self.last_crop_m[b] = crop
            self.render_labels(labels, pose, out[i], goals[i], crop, bounds)
        return out
