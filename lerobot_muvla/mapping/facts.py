"""Structured facts read off a semantic map around the agent: the ground truth that the map
description I_t, the CoT and any later fact-checking of the model's text are generated from.

Everything is relative to the agent: a bearing of 0 is the heading, positive to the left. Directions
are 45° sectors centred on ahead, ahead-left, left, ..., ahead-right; distances are coarse buckets
because the text only ever states them approximately.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from lerobot_muvla.constants import CATEGORIES, CELL_SIZE
from lerobot_muvla.mapping.grid import CH_CATEGORY0, CH_EXPLORED, CH_OBSTACLE
from lerobot_muvla.mapping.projection import LABEL_CATEGORY0, label_layer

# Counter-clockwise from the heading: sector k is centred on bearing 45°·k.
DIRECTIONS: tuple[str, ...] = (
    "ahead",
    "ahead-left",
    "left",
    "behind-left",
    "behind",
    "behind-right",
    "right",
    "ahead-right",
)
# (upper bound in metres, phrase); the last bucket is open-ended.
DISTANCE_BUCKETS: tuple[tuple[float, str], ...] = (
    (1.5, "about 1 m"),
    (2.5, "about 2 m"),
    (3.5, "about 3 m"),
    (6.5, "4 to 6 m"),
    (math.inf, "far"),
)
UNEXPLORED_LEVELS: tuple[tuple[float, str], ...] = ((0.05, "none"), (0.5, "some"), (math.inf, "mostly"))
SPACE_RANGE_M = 6.5  # free-space rays stop here ("open")
UNEXPLORED_RANGE_M = 4.0  # radius of the per-sector unexplored fraction
MERGE_RADIUS_CELLS = 2  # fragments of one category closer than this many cells count as one object


def view_radius_m(crop_m: float) -> float:
    """Radius of the disc around the agent that an egocentric map image of side ``crop_m`` shows
    whole. A dataset's object facts (and so its texts) are limited to this disc: stage 1 asks the
    model to state what its map input shows, not objects mapped beyond the crop."""
    if not crop_m > 0:
        raise ValueError(f"crop_m must be > 0, got {crop_m}")
    return crop_m / 2.0


def objects_in_view(
    found: list[tuple[str, float, float]], radius_m: float | None
) -> list[tuple[str, float, float]]:
    """The instances (category, nearest distance, bearing) with a cell closer than ``radius_m``;
    all of them for None. The nearest cell decides, so an object is kept iff part of it is in view."""
    if radius_m is None:
        return found
    return [f for f in found if f[1] < radius_m]


def direction_of(bearing_rad: float) -> str:
    """Sector name of a bearing (radians, counter-clockwise from the heading)."""
    k = int(math.floor(math.degrees(bearing_rad) / 45.0 + 0.5)) % 8
    return DIRECTIONS[k]


def distance_bucket(distance_m: float) -> str:
    for bound, phrase in DISTANCE_BUCKETS:
        if distance_m < bound:
            return phrase
    return DISTANCE_BUCKETS[-1][1]


@dataclass(frozen=True)
class ObjectFact:
    """Objects of one category seen in one direction and distance bucket (count of them)."""

    category: str
    direction: str
    distance: str
    count: int
    distance_m: float  # nearest of them, to its nearest cell
    bearing_deg: float  # bearing of that nearest cell

    @property
    def key(self) -> tuple[str, str, str]:
        return self.category, self.direction, self.distance


@dataclass(frozen=True)
class SectorFact:
    """What lies in one direction: how far it is free, what ends it, how much is unexplored."""

    direction: str
    free_m: float  # median over the sector's rays of the free run from the agent
    ends: str  # "obstacle", "unexplored" or "open" (free up to SPACE_RANGE_M)
    unexplored_fraction: float  # within UNEXPLORED_RANGE_M
    unexplored: str  # "none", "some" or "mostly"

    @property
    def free(self) -> str:
        """Phrase for the free run: "blocked" when under 0.5 m, else a distance bucket."""
        if self.free_m < 0.5:
            return "blocked"
        if self.ends == "open":
            return "more than 6 m"
        return distance_bucket(self.free_m)


@dataclass(frozen=True)
class TrajectoryFact:
    """The pose history, summarised: total steps and distance, and the recent moves."""

    steps: int
    distance_m: float
    segments: tuple[tuple[str, float], ...]  # ("forward", metres) or ("turn", signed degrees, left > 0)
    start_distance_m: float
    start_direction: str  # where the start lies now, relative to the agent


@dataclass(frozen=True)
class MapFacts:
    objects: tuple[ObjectFact, ...]
    sectors: tuple[SectorFact, ...]
    trajectory: TrajectoryFact
    goal: str | None = None

    @property
    def goal_objects(self) -> tuple[ObjectFact, ...]:
        """Objects of the goal category, nearest first."""
        return tuple(sorted((o for o in self.objects if o.category == self.goal), key=lambda o: o.distance_m))

    def sector(self, direction: str) -> SectorFact:
        return self.sectors[DIRECTIONS.index(direction)]

    def object_keys(self) -> set[tuple[str, str, str]]:
        """{(category, direction, distance bucket)}: what a correct description states about objects."""
        return {o.key for o in self.objects}


# --------------------------------------------------------------------------- objects
_KERNEL = np.ones((2 * MERGE_RADIUS_CELLS + 1,) * 2, np.uint8)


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
    given (row-major) order on ties: what a stable lexsort by (id, distance) picks. libm's hypot,
    atan2, sin and cos, as numpy and math call them, so a numpy scan gives the same floats."""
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


def find_objects(
    semantic_map: np.ndarray,
    pose,
    cell_size: float = CELL_SIZE,
    bounds: tuple[int, int, int, int] | None = None,
    labels: np.ndarray | None = None,
    cache: dict | None = None,
) -> list[tuple[str, float, float]]:
    """Object instances on the map as (category, nearest distance m, bearing rad of the nearest cell).

    An instance is a connected group of cells of one category, fragments within MERGE_RADIUS_CELLS
    joined (a dilation, then 8-connected components). ``bounds`` (row0, row1, col0, col1) restricts
    the search (SemanticMapper.bounds); ``labels`` is the mapper's drawing-label layer (built from
    the map when not given). The category cells are found from the labels (a cell's label is the
    top code marked there, 4 + category for a category cell), each category is labelled inside its
    own box plus the merge margin, and the nearest cell of every component is one numba pass.
    ``cache``: a dict kept for one map between its frames and emptied whenever the map is reset;
    a category's components are reused while its cell count and box stay the same (the map only
    gains cells until a reset, so an equal count in an equal box is the same cells).
    """
    _, m, _ = semantic_map.shape
    r0, r1, c0, c1 = bounds if bounds is not None else (0, m, 0, m)
    if r1 <= r0 or c1 <= c0:
        return []
    if labels is None:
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


def group_objects(found: list[tuple[str, float, float]]) -> tuple[ObjectFact, ...]:
    """Group instances by (category, direction, bucket); nearest groups first."""
    groups: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    for name, dist, bearing in found:
        key = (name, direction_of(bearing), distance_bucket(dist))
        groups.setdefault(key, []).append((dist, bearing))
    facts = []
    for (name, direction, bucket), items in groups.items():
        dist, bearing = min(items)
        facts.append(
            ObjectFact(name, direction, bucket, len(items), round(dist, 3), round(math.degrees(bearing), 1))
        )
    facts.sort(key=lambda o: (o.distance_m, CATEGORIES.index(o.category), o.direction))
    return tuple(facts)


# --------------------------------------------------------------------------- space
_RAY_OFFSETS_DEG = (-18.0, -9.0, 0.0, 9.0, 18.0)
# describe_space's angles: sector centre yaw + radians(45 k), rays + radians(o).
_SECTOR_RAD = tuple(math.radians(45.0 * k) for k in range(len(DIRECTIONS)))
_OFFSET_RAD = tuple(math.radians(o) for o in _RAY_OFFSETS_DEG)
_HALF_SECTOR = math.radians(22.5)
_ENDS = ("open", "obstacle", "unexplored")


@njit(cache=True)
def _cast(explored, obstacle, x, y, angle, max_m, cell):
    """Free run along a ray from (x, y): (metres, end code 0 open / 1 obstacle / 2 unexplored)."""
    m = explored.shape[0]
    half = m // 2
    step = 0.5 * cell
    dx = math.cos(angle)
    dy = math.sin(angle)
    n = int(max_m / step)
    for k in range(1, n + 1):
        t = k * step
        col = int(math.floor((x + t * dx) / cell)) + half
        row = int(math.floor((y + t * dy) / cell)) + half
        if row < 0 or row >= m or col < 0 or col >= m:
            return t, 2
        if obstacle[row, col] > 0:
            return t, 1
        if explored[row, col] == 0:
            return t, 2
    return max_m, 0


@njit(cache=True)
def _unexplored_fraction(explored, obstacle, x, y, centre, half_width, radius, cell):
    """Share of the sector's disc that is unexplored and not hidden behind a mapped obstacle.

    Space behind a wall is unknown too, but it is no reason to head that way; rays therefore stop
    at the first obstacle and the samples beyond count as not unexplored.
    """
    m = explored.shape[0]
    half = m // 2
    step = 0.5 * cell  # fine enough not to jump through a one-cell diagonal wall
    n_r = int(radius / step)
    n_a = max(3, int(2 * half_width * radius / (2 * cell)))
    unknown = 0
    for j in range(n_a):
        a = centre - half_width + (j + 0.5) * 2 * half_width / n_a
        ca = math.cos(a)
        sa = math.sin(a)
        for i in range(1, n_r + 1):
            r = i * step
            col = int(math.floor((x + r * ca) / cell)) + half
            row = int(math.floor((y + r * sa) / cell)) + half
            if row < 0 or row >= m or col < 0 or col >= m:
                break
            if obstacle[row, col] > 0:
                break
            if explored[row, col] == 0:
                unknown += 1
    return unknown / (n_a * n_r)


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


def describe_space(semantic_map: np.ndarray, pose, cell_size: float = CELL_SIZE) -> tuple[SectorFact, ...]:
    """Per direction: the free run (median of 5 rays across the sector), its end, unexplored share;
    the 40 ray casts and 8 discs in one numba call."""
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


# --------------------------------------------------------------------------- trajectory
class TrajectorySummary:
    """Runs of forward motion and of turning, from consecutive poses (collisions move nothing):
    fed pose by pose (the map stream keeps one per environment), read any time."""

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


def summarize_trajectory(poses: np.ndarray) -> TrajectoryFact:
    """The TrajectoryFact of a whole pose sequence."""
    summary = TrajectorySummary()
    for pose in np.asarray(poses, np.float64).reshape(-1, 3):
        summary.add(pose)
    return summary.fact()


def extract_facts(
    semantic_map: np.ndarray,
    pose: np.ndarray,
    trajectory: np.ndarray | None = None,
    goal: str | None = None,
    cell_size: float = CELL_SIZE,
    bounds: tuple[int, int, int, int] | None = None,
    labels: np.ndarray | None = None,
    view_radius: float | None = None,
) -> MapFacts:
    """All facts of one environment's (K, M, M) map at an episode-frame pose (x, y, yaw); with
    ``view_radius`` (metres, see view_radius_m) only the objects within it."""
    semantic_map = np.asarray(semantic_map)
    if semantic_map.ndim != 3 or semantic_map.shape[0] != CH_CATEGORY0 + len(CATEGORIES):
        raise ValueError(
            f"semantic_map must be (K={CH_CATEGORY0 + len(CATEGORIES)}, M, M), got {semantic_map.shape}"
        )
    pose = np.asarray(pose, np.float64).ravel()
    if pose.shape != (3,):
        raise ValueError(f"pose must be (x, y, yaw) of length 3, got shape {np.shape(pose)}")
    if goal is not None and goal not in CATEGORIES:
        raise ValueError(f"unknown goal category {goal!r}; expected one of {CATEGORIES}")
    traj = pose[None] if trajectory is None or len(trajectory) == 0 else np.asarray(trajectory, np.float64)
    return MapFacts(
        objects=group_objects(
            objects_in_view(find_objects(semantic_map, pose, cell_size, bounds, labels), view_radius)
        ),
        sectors=describe_space(semantic_map, pose, cell_size),
        trajectory=summarize_trajectory(traj),
        goal=goal,
    )


def mapper_facts(
    mapper,
    env_id: int = 0,
    goal: str | None = None,
    view_radius: float | None = None,
    summary: TrajectorySummary | None = None,
    cache: dict | None = None,
) -> MapFacts:
    """extract_facts for one environment of a SemanticMapper, at its latest pose.

    A map stream passes the env's TrajectorySummary, fed every pose, and its find_objects cache, so
    that a frame costs what changed on the map; without them the whole trajectory is summarised.
    """
    if goal is not None and goal not in CATEGORIES:
        raise ValueError(f"unknown goal category {goal!r}; expected one of {CATEGORIES}")
    if summary is None:
        summary = TrajectorySummary()
        for pose in mapper.trajectory(env_id):
            summary.add(pose)
    if cache is not None and cache.get("poses") is not mapper._poses[env_id]:
        # SemanticMapper.reset gives the env a new pose list: a reset the caller did not mention.
        cache.clear()
        cache["poses"] = mapper._poses[env_id]
    semantic_map = mapper.map[env_id]
    pose = summary.last if summary.last is not None else (0.0, 0.0, 0.0)
    objects = find_objects(
        semantic_map, pose, mapper.cell_size, mapper.bounds(env_id), mapper.labels[env_id], cache
    )
    return MapFacts(
        objects=group_objects(objects_in_view(objects, view_radius)),
        sectors=describe_space(semantic_map, pose, mapper.cell_size),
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
