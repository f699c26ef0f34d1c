"""How close the mapper's map is to the house's ground truth, over what the agent could have seen.

Ground truth follows scene.py's definitions (interior_mask: a cell whose centre is on a room's floor;
footprint_mask / category_map: a cell that overlaps a box having some part in the height band
[0.25, 0.89] m), evaluated directly on the episode's rotated map grid: resampling the world grid
instead would move one-cell surfaces by up to a cell at arbitrary start yaws. At yaw0 = 0 and a
cell-aligned start the result equals scene.py's helpers cell for cell (tested).

What "seen" means, per layer:

- explored: V, the cells in view, from the ground truth alone: per pose, 2-D rays over the
  horizontal field of view out to forward distance max_depth, stopped by the first occluder; the
  occluding cell itself is seen. A place occludes when its boxes together cover the whole obstacle
  band (a wall, a counter with its top: the camera is inside the band, so every line of sight to a
  band point behind passes through it), or when one box spans the camera height (its top and bottom
  faces are both hidden, so only its near side can ever be seen). Occlusion is tested on a 4x finer
  grid so that a cell grazing a wall does not stop rays that pass beside it.
  explored_iou = IoU(explored channel, V).
- obstacles: the ground-truth obstacle cells whose surface a reference camera saw, the reference
  being the same renderer at REFERENCE_FACTOR (4) x the mapper's resolution on the same poses (exact
  ray casting; its band points binned per cell). obstacle_iou counts those cells plus every false
  obstacle anywhere; a true obstacle the mapper inferred beyond what the reference saw lies outside
  the area seen and counts neither way (obstacle_iou_strict counts it as false). obstacle_precision
  is against all ground-truth obstacles, obstacle_recall against the reference-seen ones.
- categories: an instance is *seen* when in some frame at least ``min_pixels`` pixels (20 at
  128 x 128, scaled by image area) show it with a valid depth inside the band (attributed by
  back-projecting each pixel into the instance's boxes); it is *recalled* when its category channel
  marks at least one cell of its footprint. category_precision: share of category cells that lie on
  a ground-truth footprint of that category.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lerobot_muvla.constants import CAMERA_HEIGHT, CATEGORIES, CELL_SIZE, HFOV_DEG, MAX_DEPTH, NUM_CATEGORIES
from lerobot_muvla.mapping.grid import (
    CH_CATEGORY0,
    CH_EXPLORED,
    CH_OBSTACLE,
    DEFAULT_MAP_SIZE,
    cell_to_pose,
    world_to_episode,
)
from lerobot_muvla.mapping.mapper import DEPTH_EPS, OBSTACLE_Z_MIN, SemanticMapper
from lerobot_muvla.sim.scene import House

OBSTACLE_Z_MAX = 0.89
MIN_PIXELS_128 = 20
# Occlusion is tested on a 4x finer grid: at 5 cm, a cell that only grazes a wall would stop rays
# that in fact pass beside the wall and see its face further on.
OCCLUDER_FACTOR = 4
REFERENCE_FACTOR = 4  # resolution of the reference camera for seen obstacle surfaces


@njit(cache=True)
def _raster_boxes(out, corners, cell, eps):
    """Mark cells of out (M, M) overlapping each rotated rectangle; corners (N, 4, 2) map metres."""
    m = out.shape[0]
    half = m // 2
    for b in range(corners.shape[0]):
        p0x, p0y = corners[b, 0, 0], corners[b, 0, 1]
        ux, uy = corners[b, 1, 0] - p0x, corners[b, 1, 1] - p0y
        vx, vy = corners[b, 3, 0] - p0x, corners[b, 3, 1] - p0y
        lu = math.hypot(ux, uy)
        lv = math.hypot(vx, vy)
        if lu <= 0 or lv <= 0:
            continue
        ux, uy, vx, vy = ux / lu, uy / lu, vx / lv, vy / lv
        xmin = min(corners[b, 0, 0], corners[b, 1, 0], corners[b, 2, 0], corners[b, 3, 0])
        xmax = max(corners[b, 0, 0], corners[b, 1, 0], corners[b, 2, 0], corners[b, 3, 0])
        ymin = min(corners[b, 0, 1], corners[b, 1, 1], corners[b, 2, 1], corners[b, 3, 1])
        ymax = max(corners[b, 0, 1], corners[b, 1, 1], corners[b, 2, 1], corners[b, 3, 1])
        c0 = max(int(math.floor(xmin / cell)) + half, 0)
        c1 = min(int(math.floor(xmax / cell)) + half, m - 1)
        r0 = max(int(math.floor(ymin / cell)) + half, 0)
        r1 = min(int(math.floor(ymax / cell)) + half, m - 1)
        ru = 0.5 * cell * (abs(ux) + abs(uy))
        rv = 0.5 * cell * (abs(vx) + abs(vy))
        for r in range(r0, r1 + 1):
            cy = (r - half + 0.5) * cell
            if not (cy - 0.5 * cell < ymax - eps and ymin + eps < cy + 0.5 * cell):
                continue
            for c in range(c0, c1 + 1):
                cx = (c - half + 0.5) * cell
                if not (cx - 0.5 * cell < xmax - eps and xmin + eps < cx + 0.5 * cell):
                    continue
                pu = (cx - p0x) * ux + (cy - p0y) * uy
                pv = (cx - p0x) * vx + (cy - p0y) * vy
                if pu - ru < lu - eps and 0.0 + eps < pu + ru and pv - rv < lv - eps and 0.0 + eps < pv + rv:
                    out[r, c] = True


@njit(cache=True)
def _visible(occluder_fine, factor, poses, hfov, max_depth, cell, n_rays, out):
    """2-D rays on the coarse grid, stopped by the fine occluder grid (cell / factor)."""
    m = out.shape[0]
    half = m // 2
    mf = occluder_fine.shape[0]
    half_f = mf // 2
    fine = cell / factor
    step = 0.5 * fine
    for p in range(poses.shape[0]):
        x, y, yaw = poses[p, 0], poses[p, 1], poses[p, 2]
        for k in range(n_rays):
            a = -0.5 * hfov + hfov * k / (n_rays - 1)
            length = max_depth / math.cos(a)
            dx = math.cos(yaw + a)
            dy = math.sin(yaw + a)
            n = int(length / step)
            for i in range(n + 1):
                px = x + i * step * dx
                py = y + i * step * dy
                col = int(math.floor(px / cell)) + half
                row = int(math.floor(py / cell)) + half
                if row < 0 or row >= m or col < 0 or col >= m:
                    break
                out[row, col] = True
                fc = int(math.floor(px / fine)) + half_f
                fr = int(math.floor(py / fine)) + half_f
                if 0 <= fr < mf and 0 <= fc < mf and occluder_fine[fr, fc]:
                    break


@njit(cache=True)
def _mark_band_points(depth, x, y, yaw, focal, camera_height, min_valid, max_valid, z_low, z_high, cell, out):
    """Cells holding a band point of a (high-resolution) depth frame at an episode-frame pose."""
    h, w = depth.shape
    m = out.shape[0]
    half = m // 2
    c = math.cos(yaw)
    s = math.sin(yaw)
    for i in range(h):
        up = (h * 0.5 - (i + 0.5)) / focal
        for j in range(w):
            d = float(depth[i, j])
            if not (min_valid < d < max_valid):
                continue
            z = camera_height + up * d
            if z < z_low or z > z_high:
                continue
            left = -((j + 0.5) - w * 0.5) / focal * d
            col = int(math.floor((x + d * c - left * s) / cell)) + half
            row = int(math.floor((y + d * s + left * c) / cell)) + half
            if 0 <= row < m and 0 <= col < m:
                out[row, col] = True


@dataclass
class GroundTruth:
    """Ground-truth layers on an episode's map grid (all (M, M) bool; categories (C, M, M))."""

    interior: np.ndarray
    obstacle: np.ndarray
    categories: np.ndarray
    occluder: np.ndarray  # on a grid OCCLUDER_FACTOR times finer than the map
    house: House
    start: tuple[float, float, float]
    cell_size: float
    z_low: float
    z_high: float

    def instance_footprint(self, instance: int) -> np.ndarray:
        """Cells of one object instance's boxes that reach into the height band."""
        idx = np.flatnonzero(
            (self.house.box_instance == instance) & _in_band(self.house, self.z_low, self.z_high)
        )
        return _raster(self.house, idx, self.start, self.interior.shape[0], self.cell_size)


def _in_band(house: House, z_low: float, z_high: float) -> np.ndarray:
    """The boxes footprint_mask counts for a band: some part strictly inside (z_low, z_high)."""
    return (house.boxes[:, 5] > z_low) & (house.boxes[:, 2] < z_high)


def _raster(house: House, idx: np.ndarray, start, m: int, cell: float) -> np.ndarray:
    out = np.zeros((m, m), bool)
    if len(idx) == 0:
        return out
    b = house.boxes[idx].astype(np.float64)
    xs = np.stack([b[:, 0], b[:, 3], b[:, 3], b[:, 0]], 1)
    ys = np.stack([b[:, 1], b[:, 1], b[:, 4], b[:, 4]], 1)
    ex, ey, _ = world_to_episode(xs, ys, 0.0, start)
    _raster_boxes(out, np.stack([ex, ey], -1), cell, 1e-6)
    return out


def ground_truth(
    house: House,
    start: tuple[float, float, float],
    map_size: int = DEFAULT_MAP_SIZE,
    cell_size: float = CELL_SIZE,
    z_low: float = OBSTACLE_Z_MIN,
    z_high: float = OBSTACLE_Z_MAX,
    camera_height: float = CAMERA_HEIGHT,
) -> GroundTruth:
    """scene.py's interior / footprint / category layers on the map grid of a world start pose."""
    start = tuple(float(v) for v in start)
    rows, cols = np.mgrid[0:map_size, 0:map_size]
    ex, ey = cell_to_pose(rows, cols, map_size, cell_size)
    x0, y0, yaw0 = start
    wx = x0 + math.cos(yaw0) * ex - math.sin(yaw0) * ey
    wy = y0 + math.sin(yaw0) * ex + math.cos(yaw0) * ey
    interior = np.zeros((map_size, map_size), bool)
    for r in house.rooms:
        interior |= (wx >= r.x0) & (wx < r.x1) & (wy >= r.y0) & (wy < r.y1)
    band = _in_band(house, z_low, z_high)
    obstacle = _raster(house, np.flatnonzero(band), start, map_size, cell_size)
    categories = np.zeros((NUM_CATEGORIES, map_size, map_size), bool)
    for c in range(NUM_CATEGORIES):
        categories[c] = _raster(
            house, np.flatnonzero(band & (house.box_category == c)), start, map_size, cell_size
        )
    fm, fcell = map_size * OCCLUDER_FACTOR, cell_size / OCCLUDER_FACTOR
    occluder = np.ones((fm, fm), bool)
    for z in np.linspace(z_low, z_high, int(math.ceil((z_high - z_low) / 0.05)) + 1):
        at_z = (house.boxes[:, 2] <= z) & (house.boxes[:, 5] >= z)
        occluder &= _raster(house, np.flatnonzero(at_z), start, fm, fcell)
    at_camera = (house.boxes[:, 2] <= camera_height) & (house.boxes[:, 5] >= camera_height)
    occluder |= _raster(house, np.flatnonzero(at_camera), start, fm, fcell)
    return GroundTruth(interior, obstacle, categories, occluder, house, start, cell_size, z_low, z_high)


def visible_area(
    gt: GroundTruth, poses: np.ndarray, hfov_deg: float = HFOV_DEG, max_depth: float = MAX_DEPTH
) -> np.ndarray:
    """(M, M) bool: cells seen from episode-frame poses (T, 3), from the ground truth only."""
    poses = np.ascontiguousarray(np.asarray(poses, np.float64).reshape(-1, 3))
    hfov = math.radians(hfov_deg)
    reach = max_depth / math.cos(hfov / 2)
    n_rays = int(math.ceil(hfov * reach / (0.25 * gt.cell_size))) + 1
    out = np.zeros(gt.interior.shape, bool)
    _visible(gt.occluder, OCCLUDER_FACTOR, poses, hfov, max_depth - DEPTH_EPS, gt.cell_size, n_rays, out)
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 1.0


def map_accuracy(
    semantic_map: np.ndarray, gt: GroundTruth, visible: np.ndarray, surfaces_seen: np.ndarray
) -> dict:
    """IoUs over the seen area plus obstacle precision / recall and category precision.

    visible: cells in view (visible_area); surfaces_seen: cells where a reference camera saw a point
    of the obstacle band (evaluate_episode renders it at REFERENCE_FACTOR x the mapper's resolution).
    """
    explored = semantic_map[CH_EXPLORED] > 0
    obstacle = semantic_map[CH_OBSTACLE] > 0
    gt_obs = gt.obstacle & surfaces_seen
    cats = semantic_map[CH_CATEGORY0:] > 0
    n_cat = int(np.count_nonzero(cats))
    return {
        "explored_iou": iou(explored, visible),
        # Over the area seen: the reference-seen obstacle cells, plus every false obstacle anywhere;
        # true obstacles inferred beyond what the reference saw are outside the evaluated area.
        "obstacle_iou": iou(obstacle & (gt_obs | ~gt.obstacle), gt_obs),
        "obstacle_iou_strict": iou(obstacle, gt_obs),
        "obstacle_precision": float(
            np.count_nonzero(obstacle & gt.obstacle) / max(np.count_nonzero(obstacle), 1)
        ),
        "obstacle_recall": float(np.count_nonzero(obstacle & gt_obs) / max(np.count_nonzero(gt_obs), 1)),
        "category_precision": float(np.count_nonzero(cats & gt.categories) / n_cat) if n_cat else 1.0,
        "explored_cells": int(np.count_nonzero(explored)),
        "visible_cells": int(np.count_nonzero(visible)),
        "obstacle_cells": int(np.count_nonzero(obstacle)),
        "seen_obstacle_cells": int(np.count_nonzero(gt_obs)),
    }


def _instance_pixels(
    house: House, depth, semantic, pose_w, fx, camera_height, min_d, max_d, z_low, z_high
) -> dict:
    """Pixels per instance in one frame (valid depth, inside the height band), by back-projection."""
    h, w = depth.shape
    ii, jj = np.nonzero((semantic > 0) & (depth > min_d) & (depth < max_d))
    if len(ii) == 0:
        return {}
    d = depth[ii, jj].astype(np.float64)
    left = -((jj + 0.5) - w / 2) / fx * d
    z = camera_height + (h / 2 - (ii + 0.5)) / fx * d
    keep = (z >= z_low) & (z <= z_high)
    ii, jj, d, left, z = ii[keep], jj[keep], d[keep], left[keep], z[keep]
    x0, y0, yaw = pose_w
    px = x0 + d * math.cos(yaw) - left * math.sin(yaw)
    py = y0 + d * math.sin(yaw) + left * math.cos(yaw)
    counts: dict[int, int] = {}
    labels = semantic[ii, jj].astype(np.int64) - 1
    eps = 0.02
    for c in np.unique(labels):
        sel = labels == c
        idx = np.flatnonzero(house.box_category == c)
        if len(idx) == 0:
            continue
        b = house.boxes[idx]
        p = np.stack([px[sel], py[sel], z[sel]], 1)
        inside = np.all(
            (p[:, None, :] >= b[None, :, :3] - eps) & (p[:, None, :] <= b[None, :, 3:] + eps), axis=2
        )
        hit = inside.any(1)
        owner = house.box_instance[idx[np.argmax(inside, 1)]][hit]
        for inst, n in zip(*np.unique(owner, return_counts=True), strict=True):
            counts[int(inst)] = counts.get(int(inst), 0) + int(n)
    return counts


def _reference_size(width: int, height: int, factor: int) -> tuple[int, int]:
    """The reference camera's size: ``factor`` x the mapper's, capped at the renderer's pixel limit."""
    from lerobot_muvla.sim.render import MAX_SIZE

    limit = MAX_SIZE[0] * MAX_SIZE[1]
    while factor > 1 and width * factor * height * factor > limit:
        factor -= 1
    return width * factor, height * factor


def evaluate_episode(
    house: House,
    world_poses: np.ndarray,
    start: tuple[float, float, float] | None = None,
    image_size: int = 128,
    map_size: int = DEFAULT_MAP_SIZE,
    min_pixels: int | None = None,
    renderer=None,
    reference_factor: int = REFERENCE_FACTOR,
    **mapper_kwargs,
) -> dict:
    """Render each world pose, map the frames, and score the map against the ground truth.

    world_poses (T, 3) world (x, y, yaw); start defaults to the first pose. Returns map_accuracy's
    keys plus category_recall (over seen instances; 1.0 when none was seen), seen / recalled
    instance counts, per-category counts, and the mapper itself (key "mapper").
    """
    from lerobot_muvla.sim.render import Renderer

    world_poses = np.asarray(world_poses, np.float64).reshape(-1, 3)
    start = tuple(world_poses[0]) if start is None else tuple(float(v) for v in start)
    renderer = renderer or Renderer(house, width=image_size, height=image_size)
    mapper = SemanticMapper(
        1, map_size=map_size, image_height=renderer.height, image_width=renderer.width, **mapper_kwargs
    )
    ref_w, ref_h = _reference_size(renderer.width, renderer.height, reference_factor)
    reference = Renderer(
        house,
        width=ref_w,
        height=ref_h,
        hfov_deg=mapper.hfov_deg,
        camera_height=mapper.camera_height,
        min_depth=mapper.min_depth,
        max_depth=mapper.max_depth,
    )
    ref_focal = reference.fx
    surfaces = np.zeros((map_size, map_size), bool)
    if min_pixels is None:
        min_pixels = max(1, round(MIN_PIXELS_128 * renderer.width * renderer.height / 128**2))
    ex, ey, eyaw = world_to_episode(world_poses[:, 0], world_poses[:, 1], world_poses[:, 2], start)
    ep_poses = np.stack([ex, ey, eyaw], 1)
    best: dict[int, int] = {}
    for pw, pe in zip(world_poses, ep_poses, strict=True):
        _, depth, semantic = renderer.render(*pw)
        mapper.update(depth, semantic, pe)
        _, ref_depth, _ = reference.render(*pw)
        _mark_band_points(
            ref_depth, pe[0], pe[1], pe[2], ref_focal, mapper.camera_height, mapper.min_depth + DEPTH_EPS,
            mapper.max_depth - DEPTH_EPS, mapper.z_low, mapper.z_high, mapper.cell_size, surfaces,
        )  # fmt: skip
        counts = _instance_pixels(
            house, depth, semantic, pw, mapper.focal, mapper.camera_height,
            mapper.min_depth + DEPTH_EPS, mapper.max_depth - DEPTH_EPS, mapper.z_low, mapper.z_high,
        )  # fmt: skip
        for inst, n in counts.items():
            best[inst] = max(best.get(inst, 0), n)
    gt = ground_truth(
        house, start, map_size, mapper.cell_size, mapper.z_low, mapper.z_high, mapper.camera_height
    )
    vis = visible_area(gt, ep_poses, mapper.hfov_deg, mapper.max_depth)
    result = map_accuracy(mapper.map[0], gt, vis, surfaces)
    seen = recalled = 0
    per_cat = {name: [0, 0] for name in CATEGORIES}
    for inst, n in sorted(best.items()):
        if n < min_pixels:
            continue
        c = int(house.box_category[np.flatnonzero(house.box_instance == inst)[0]])
        hit = bool(np.any(mapper.map[0, CH_CATEGORY0 + c] & gt.instance_footprint(inst)))
        seen += 1
        recalled += hit
        per_cat[CATEGORIES[c]][0] += 1
        per_cat[CATEGORIES[c]][1] += hit
    result.update(
        category_recall=recalled / seen if seen else 1.0,
        seen_instances=seen,
        recalled_instances=recalled,
        per_category={k: {"seen": v[0], "recalled": v[1]} for k, v in per_cat.items() if v[0]},
        steps=len(world_poses),
        mapper=mapper,
        ground_truth=gt,
        visible=vis,
        surfaces_seen=surfaces,
    )
    return result
