"""MapFacts equal to mapping.mapper_facts, computed ~8x faster for per-frame dataset text.

``mapping.facts.find_objects`` scans every category channel of the explored box and lexsorts every
category cell (~1-4 ms per frame as the map grows). Here:
- the category cells are found from the label layer (a cell's label is the top code marked there,
  4 + category for a category cell) in one vectorised numba pass, each channel read only there;
- each category is labelled (dilation and cv2 components, as there) inside its own bounding box
  plus the merge margin, which gives the same components, and the labelling is kept while the
  category's cell count and box stay the same: the map only gains cells until a reset, so an
  equal count in an equal box is the same cells (most frames change no category, or one);
- the nearest cell and bearing of every component is one numba pass (a stable lexsort's pick);
- the sectors' 48 ray casts are one numba call; the trajectory summary is incremental (each
  finished run is rounded once);
- facts_json writes json.dumps(asdict(facts)) without asdict's deep copies.
Same arithmetic in the same order, so the facts are identical; tests hold the implementations
together frame by frame on real episodes.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
from numba import njit

from lerobot_muvla.constants import CATEGORIES
from lerobot_muvla.mapping.facts import (
    _RAY_OFFSETS_DEG,
    DIRECTIONS,
    MERGE_RADIUS_CELLS,
    SPACE_RANGE_M,
    UNEXPLORED_LEVELS,
    UNEXPLORED_RANGE_M,
    MapFacts,
    SectorFact,
    TrajectoryFact,
    _cast,
    _unexplored_fraction,
    direction_of,
    group_objects,
    objects_in_view,
)
from lerobot_muvla.mapping.grid import CH_CATEGORY0, CH_EXPLORED, CH_OBSTACLE
from lerobot_muvla.mapping.projection import LABEL_CATEGORY0

_KERNEL = np.ones((2 * MERGE_RADIUS_CELLS + 1,) * 2, np.uint8)
# describe_space's angles, as it computes them: sector centre yaw + radians(45 k), rays + radians(o).
_SECTOR_RAD = tuple(math.radians(45.0 * k) for k in range(len(DIRECTIONS)))
_OFFSET_RAD = tuple(math.radians(o) for o in _RAY_OFFSETS_DEG)
_HALF_SECTOR = math.radians(22.5)
_ENDS = ("open", "obstacle", "unexplored")


@njit(cache=True)
def _category_boxes(labels, semantic_map, r0, r1, c0, c1):
    """(C, 5) int64 per category: cell count, then row0, row1, col0, col1 (inclusive, window coords)
    of its cells inside the window. A cell's label is the top code marked there (4 + category for
    a category cell), so only cells labelled >= 4 are visited, its top category needs no read and
    only the channels below it are read."""
    n_cat = semantic_map.shape[0] - CH_CATEGORY0
    out = np.zeros((n_cat, 5), np.int64)
    for r in range(r0, r1):
        row = labels[r, c0:c1]  # a slice from 0: numba vectorises the loops below (~10x)
        top = np.uint8(0)
        for j in range(row.shape[0]):
            top = max(top, row[j])
        if top < LABEL_CATEGORY0:
            continue
        for j in range(row.shape[0]):
            code = row[j]
            if code < LABEL_CATEGORY0:
                continue
            k_top = code - LABEL_CATEGORY0
            for k in range(k_top + 1):
                if k < k_top and semantic_map[CH_CATEGORY0 + k, r, c0 + j] == 0:
                    continue
                if out[k, 0] == 0:
                    out[k, 1] = r - r0
                    out[k, 3] = j
                    out[k, 4] = j
                out[k, 0] += 1
                out[k, 2] = r - r0  # rows come in increasing order
                if j < out[k, 3]:
                    out[k, 3] = j
                if j > out[k, 4]:
                    out[k, 4] = j
    return out


@njit(cache=True)
def _nearest_per_component(rows, cols, ids, n_comp, half, cell, x, y, yaw):
    """Per component id (0..n_comp-1): distance and bearing of its nearest cell, the first in the
    given (row-major) order on ties: what a stable lexsort by (id, distance) picks. Same
    expressions as find_objects (libm's hypot, atan2, sin and cos, as numpy and math call)."""
    best = np.full(n_comp, np.inf)
    bx = np.zeros(n_comp)
    by = np.zeros(n_comp)
    for j in range(rows.shape[0]):
        px = (cols[j] - half + 0.5) * cell - x
        py = (rows[j] - half + 0.5) * cell - y
        d = np.hypot(px, py)
        i = ids[j]
        if d < best[i]:
            best[i] = d
            bx[i] = px
            by[i] = py
    bearing = np.empty(n_comp)
    for i in range(n_comp):
        b = math.atan2(by[i], bx[i]) - yaw
        bearing[i] = math.atan2(math.sin(b), math.cos(b))
    return best, bearing


def _components(semantic_map, c: int, key: tuple, cache: dict | None):
    """(rows, cols, component ids from 0, n_comp) of category c's cells in the box key[1:] (map
    coordinates): the components of the dilated mask, as find_objects labels them. With ``cache``,
    reused while the category's cell count and box (``key``) are unchanged: the map only gains
    cells between resets (element-wise max), so an equal count in an equal box is the same cells."""
    hit = cache.get(c) if cache is not None else None
    if hit is not None and hit[0] == key:
        return hit[1]
    _, r0, r1, c0, c1 = key
    mask = (semantic_map[CH_CATEGORY0 + c, r0:r1, c0:c1] > 0).view(np.uint8)
    n_comp, comp = cv2.connectedComponents(cv2.dilate(mask, _KERNEL), connectivity=8)
    rows, cols = np.nonzero(mask)
    value = (rows + r0, cols + c0, comp[rows, cols] - 1, n_comp - 1)
    if cache is not None:
        cache[c] = (key, value)
    return value


def _all_components(semantic_map, keys: tuple, cache: dict | None):
    """Every present category's cells concatenated in category order, component ids made global,
    and each component's category name; rebuilt only when some category's key changed."""
    hit = cache.get("all") if cache is not None else None
    if hit is not None and hit[0] == keys:
        return hit[1]
    rows, cols, ids, names = [], [], [], []
    for c, key in keys:
        r, q, i, n = _components(semantic_map, c, key, cache)
        rows.append(r)
        cols.append(q)
        ids.append(i + len(names))
        names += [CATEGORIES[c]] * n
    value = (np.concatenate(rows), np.concatenate(cols), np.concatenate(ids), names)
    if cache is not None:
        cache["all"] = (keys, value)
    return value


def find_objects_cropped(
    semantic_map: np.ndarray,
    pose,
    cell_size: float,
    bounds: tuple[int, int, int, int],
    labels: np.ndarray | None = None,
    cache: dict | None = None,
) -> list[tuple[str, float, float]]:
    """Same result as mapping.facts.find_objects(semantic_map, pose, cell_size, bounds). ``labels``:
    the mapper's drawing-label layer (built from the map when not given); ``cache``: a dict kept
    for one map between its frames, emptied whenever the map is reset (see fast_mapper_facts)."""
    _, m, _ = semantic_map.shape
    r0, r1, c0, c1 = bounds
    if r1 <= r0 or c1 <= c0:
        return []
    if labels is None:
        from lerobot_muvla.mapping.projection import label_layer

        labels = label_layer(semantic_map, np.zeros((m, m), np.uint8))
    boxes = _category_boxes(labels, semantic_map, r0, r1, c0, c1)
    h, w = r1 - r0, c1 - c0
    keys = tuple(
        (c, (n, r0 + max(ra - MERGE_RADIUS_CELLS, 0), r0 + min(rb + MERGE_RADIUS_CELLS + 1, h),
             c0 + max(ca - MERGE_RADIUS_CELLS, 0), c0 + min(cb + MERGE_RADIUS_CELLS + 1, w)))
        for c, (n, ra, rb, ca, cb) in enumerate(boxes.tolist())
        if n
    )  # fmt: skip
    if not keys:
        return []
    rows, cols, ids, names = _all_components(semantic_map, keys, cache)
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    dist, bearing = _nearest_per_component(rows, cols, ids, len(names), m // 2, cell_size, x, y, yaw)
    return list(zip(names, dist.tolist(), bearing.tolist(), strict=True))


@njit(cache=True)
def _space_rays(explored, obstacle, x, y, centres, offsets, half_width, space_m, unexplored_m, cell):
    """describe_space's ray casts in one call: per sector the runs (metres, end code) of its rays
    and the unexplored fraction of its disc."""
    n_s, n_r = centres.shape[0], offsets.shape[0]
    runs = np.empty((n_s, n_r))
    ends = np.empty((n_s, n_r), np.int64)
    frac = np.empty(n_s)
    for k in range(n_s):
        for j in range(n_r):
            runs[k, j], ends[k, j] = _cast(explored, obstacle, x, y, centres[k] + offsets[j], space_m, cell)
        frac[k] = _unexplored_fraction(explored, obstacle, x, y, centres[k], half_width, unexplored_m, cell)
    return runs, ends, frac


def describe_space_fast(semantic_map: np.ndarray, pose, cell_size: float) -> tuple[SectorFact, ...]:
    """Same result as mapping.facts.describe_space(semantic_map, pose, cell_size)."""
    explored = np.ascontiguousarray(semantic_map[CH_EXPLORED])
    obstacle = np.ascontiguousarray(semantic_map[CH_OBSTACLE])
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    centres = np.array([yaw + a for a in _SECTOR_RAD])
    runs, ends, frac = _space_rays(
        explored, obstacle, x, y, centres, np.array(_OFFSET_RAD), _HALF_SECTOR, SPACE_RANGE_M,
        UNEXPLORED_RANGE_M, cell_size,
    )  # fmt: skip
    out = []
    mid = len(_OFFSET_RAD) // 2
    for k, name in enumerate(DIRECTIONS):
        free_m, end = sorted(zip(runs[k].tolist(), ends[k].tolist(), strict=True))[mid]
        f = float(frac[k])
        level = next(p for bound, p in UNEXPLORED_LEVELS if f < bound)
        out.append(SectorFact(name, round(free_m, 3), _ENDS[end], round(f, 3), level))
    return tuple(out)


class TrajectorySummary:
    """Incremental mapping.facts.summarize_trajectory: feed poses one by one, read the fact any time."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.first: tuple[float, float, float] | None = None
        self.last: tuple[float, float, float] | None = None
        self.count = 0
        self.total = 0.0
        self.segments: list[list] = []
        self._rounded: list[tuple[str, float]] = []  # the rounded segments but the last (final)

    def add(self, pose) -> None:
        b = (float(pose[0]), float(pose[1]), float(pose[2]))
        a = self.last
        self.last = b
        self.count += 1
        if a is None:
            self.first = b
            return
        step = math.hypot(b[0] - a[0], b[1] - a[1])
        turn = math.degrees(math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2])))
        segs = self.segments
        if step > 1e-3:
            self.total += step
            if segs and segs[-1][0] == "forward":
                segs[-1][1] += step
            else:
                segs.append(["forward", step])
        if abs(turn) > 1e-3:
            if segs and segs[-1][0] == "turn":
                segs[-1][1] += turn
            else:
                segs.append(["turn", turn])

    def _rounded_segments(self) -> tuple[tuple[str, float], ...]:
        """tuple((k, round(v, 3)) for k, v in self.segments): add() only ever grows the last
        segment or appends one, so every earlier segment is rounded once and kept."""
        segs, done = self.segments, self._rounded
        while len(done) < len(segs) - 1:
            k, v = segs[len(done)]
            done.append((k, round(v, 3)))
        if not segs:
            return ()
        k, v = segs[-1]
        return (*done, (k, round(v, 3)))

    def fact(self) -> TrajectoryFact:
        if self.last is None:
            start_d, start_dir = 0.0, "ahead"
        else:
            x, y, yaw = self.last
            sx, sy = self.first[0] - x, self.first[1] - y
            start_d = math.hypot(sx, sy)
            start_dir = direction_of(math.atan2(sy, sx) - yaw) if start_d > 1e-6 else "ahead"
        return TrajectoryFact(
            steps=max(self.count - 1, 0),
            distance_m=round(self.total, 3),
            segments=self._rounded_segments(),
            start_distance_m=round(start_d, 3),
            start_direction=start_dir,
        )


def fast_mapper_facts(
    mapper,
    summary: TrajectorySummary,
    env_id: int = 0,
    goal: str | None = None,
    cache: dict | None = None,
    view_radius: float | None = None,
) -> MapFacts:
    """mapping.mapper_facts(mapper, env_id, goal, view_radius), given the env's up-to-date
    TrajectorySummary (and optionally a per-env find_objects_cropped cache)."""
    if goal is not None and goal not in CATEGORIES:
        raise ValueError(f"unknown goal category {goal!r}; expected one of {CATEGORIES}")
    semantic_map = mapper.map[env_id]
    pose = summary.last if summary.last is not None else (0.0, 0.0, 0.0)
    if cache is not None and cache.get("poses") is not mapper._poses[env_id]:
        # SemanticMapper.reset gives the env a new pose list: a reset the caller did not mention.
        cache.clear()
        cache["poses"] = mapper._poses[env_id]
    bounds = mapper.bounds(env_id)
    objects = find_objects_cropped(semantic_map, pose, mapper.cell_size, bounds, mapper.labels[env_id], cache)
    return MapFacts(
        objects=group_objects(objects_in_view(objects, view_radius)),
        sectors=describe_space_fast(semantic_map, pose, mapper.cell_size),
        trajectory=summary.fact(),
        goal=goal,
    )


def facts_json(facts: MapFacts) -> str:
    """json.dumps(dataclasses.asdict(facts), separators=(",", ":")) without asdict's deep copies:
    the frozen fact records' __dict__ hold their fields in declaration order, as asdict writes them."""
    d = {
        "objects": [vars(o) for o in facts.objects],
        "sectors": [vars(s) for s in facts.sectors],
        "trajectory": vars(facts.trajectory),
        "goal": facts.goal,
    }
    return json.dumps(d, separators=(",", ":"))
