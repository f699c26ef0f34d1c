"""Structured facts read off a semantic map around the agent: the ground truth that the map
description I_t, the CoT and any later fact-checking of the model's text are generated from.

Everything is relative to the agent: a bearing of 0 is the heading, positive to the left. Directions
are 45° sectors centred on ahead, ahead-left, left, ..., ahead-right; distances are coarse buckets
because the text only ever states them approximately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from lerobot_muvla.constants import CATEGORIES, CELL_SIZE
from lerobot_muvla.mapping.grid import CH_CATEGORY0, CH_EXPLORED, CH_OBSTACLE
from lerobot_muvla.mapping.projection import LABEL_CATEGORY0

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
@njit(cache=True)
def _category_cells(semantic_map, r0, r1, c0, c1):
    """(rows, cols, category) of every category cell in a window.

    Channel by channel (channels are M * M bytes apart: reading all channels of one cell at a time
    thrashes the cache); a counting pass sizes the output and tells which channels to revisit.
    """
    k_all = semantic_map.shape[0]
    counts = np.zeros(k_all, np.int64)
    for k in range(CH_CATEGORY0, k_all):
        n = 0
        for r in range(r0, r1):
            for c in range(c0, c1):
                if semantic_map[k, r, c] != 0:
                    n += 1
        counts[k] = n
    total = counts.sum()
    rows = np.empty(total, np.int64)
    cols = np.empty(total, np.int64)
    cats = np.empty(total, np.int64)
    i = 0
    for k in range(CH_CATEGORY0, k_all):
        if counts[k] == 0:
            continue
        for r in range(r0, r1):
            for c in range(c0, c1):
                if semantic_map[k, r, c] != 0:
                    rows[i] = r
                    cols[i] = c
                    cats[i] = k - CH_CATEGORY0
                    i += 1
    return rows, cols, cats


def find_objects(
    semantic_map: np.ndarray,
    pose: np.ndarray,
    cell_size: float = CELL_SIZE,
    bounds: tuple[int, int, int, int] | None = None,
    min_cells: int = 1,
    labels: np.ndarray | None = None,
) -> list[tuple[str, float, float]]:
    """Object instances on the map as (category, nearest distance m, bearing rad of the nearest cell).

    An instance is a connected group of cells of one category, fragments within MERGE_RADIUS_CELLS
    joined. ``bounds`` (row0, row1, col0, col1) restricts the search (SemanticMapper.bounds);
    ``labels``, a mapper's drawing-label layer, finds the category cells with one read per cell.
    """
    k, m, _ = semantic_map.shape
    r0, r1, c0, c1 = bounds if bounds is not None else (0, m, 0, m)
    half = m // 2
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    if labels is None:
        all_rows, all_cols, all_cats = _category_cells(semantic_map, r0, r1, c0, c1)
    else:
        rr, cc = np.nonzero(labels[r0:r1, c0:c1] >= LABEL_CATEGORY0)
        rr, cc = rr + r0, cc + c0
        ks, idx = np.nonzero(semantic_map[CH_CATEGORY0:, rr, cc])
        all_rows, all_cols, all_cats = rr[idx], cc[idx], ks
    kernel = np.ones((2 * MERGE_RADIUS_CELLS + 1,) * 2, np.uint8)
    pad = MERGE_RADIUS_CELLS + 1
    found: list[tuple[str, float, float]] = []
    for c in np.unique(all_cats):
        sel = all_cats == c
        rows, cols = all_rows[sel], all_cols[sel]
        br, bc = rows.min() - pad, cols.min() - pad
        mask = np.zeros((rows.max() - br + pad + 1, cols.max() - bc + pad + 1), np.uint8)
        mask[rows - br, cols - bc] = 1
        _, comp = cv2.connectedComponents(cv2.dilate(mask, kernel), connectivity=8)
        ids = comp[rows - br, cols - bc]
        px = (cols - half + 0.5) * cell_size - x
        py = (rows - half + 0.5) * cell_size - y
        dist = np.hypot(px, py)
        order = np.lexsort((dist, ids))  # by component, nearest first
        ids_sorted = ids[order]
        first = np.flatnonzero(np.r_[True, ids_sorted[1:] != ids_sorted[:-1]])
        sizes = np.diff(np.r_[first, len(ids_sorted)])
        for f, size in zip(first, sizes, strict=True):
            if size < min_cells:
                continue
            i = order[f]
            bearing = math.atan2(py[i], px[i]) - yaw
            found.append(
                (CATEGORIES[int(c)], float(dist[i]), math.atan2(math.sin(bearing), math.cos(bearing)))
            )
    return found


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


def describe_space(
    semantic_map: np.ndarray, pose: np.ndarray, cell_size: float = CELL_SIZE
) -> tuple[SectorFact, ...]:
    """Per direction: the free run (median of 5 rays across the sector), its end, unexplored share."""
    explored = np.ascontiguousarray(semantic_map[CH_EXPLORED])
    obstacle = np.ascontiguousarray(semantic_map[CH_OBSTACLE])
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    out = []
    for k, name in enumerate(DIRECTIONS):
        centre = yaw + math.radians(45.0 * k)
        runs = [
            _cast(explored, obstacle, x, y, centre + math.radians(o), SPACE_RANGE_M, cell_size)
            for o in _RAY_OFFSETS_DEG
        ]
        runs.sort()
        free_m, end = runs[len(runs) // 2]
        frac = _unexplored_fraction(
            explored, obstacle, x, y, centre, math.radians(22.5), UNEXPLORED_RANGE_M, cell_size
        )
        level = next(p for bound, p in UNEXPLORED_LEVELS if frac < bound)
        out.append(
            SectorFact(
                name, round(float(free_m), 3), ("open", "obstacle", "unexplored")[end], round(frac, 3), level
            )
        )
    return tuple(out)


# --------------------------------------------------------------------------- trajectory
def summarize_trajectory(poses: np.ndarray) -> TrajectoryFact:
    """Runs of forward motion and of turning, from consecutive poses (collisions move nothing)."""
    poses = np.asarray(poses, np.float64).reshape(-1, 3)
    segments: list[list] = []
    total = 0.0
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        step = math.hypot(b[0] - a[0], b[1] - a[1])
        turn = math.degrees(math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2])))
        if step > 1e-3:
            total += step
            if segments and segments[-1][0] == "forward":
                segments[-1][1] += step
            else:
                segments.append(["forward", step])
        if abs(turn) > 1e-3:
            if segments and segments[-1][0] == "turn":
                segments[-1][1] += turn
            else:
                segments.append(["turn", turn])
    if len(poses):
        x, y, yaw = poses[-1]
        sx, sy = poses[0][0] - x, poses[0][1] - y
        start_d = math.hypot(sx, sy)
        start_dir = direction_of(math.atan2(sy, sx) - yaw) if start_d > 1e-6 else "ahead"
    else:
        start_d, start_dir = 0.0, "ahead"
    return TrajectoryFact(
        steps=max(len(poses) - 1, 0),
        distance_m=round(total, 3),
        segments=tuple((k, round(v, 3)) for k, v in segments),
        start_distance_m=round(start_d, 3),
        start_direction=start_dir,
    )


def extract_facts(
    semantic_map: np.ndarray,
    pose: np.ndarray,
    trajectory: np.ndarray | None = None,
    goal: str | None = None,
    cell_size: float = CELL_SIZE,
    bounds: tuple[int, int, int, int] | None = None,
    min_cells: int = 1,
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
            objects_in_view(
                find_objects(semantic_map, pose, cell_size, bounds, min_cells, labels), view_radius
            )
        ),
        sectors=describe_space(semantic_map, pose, cell_size),
        trajectory=summarize_trajectory(traj),
        goal=goal,
    )


def mapper_facts(
    mapper, env_id: int = 0, goal: str | None = None, view_radius: float | None = None
) -> MapFacts:
    """extract_facts for one environment of a SemanticMapper, at its latest pose."""
    traj = mapper.trajectory(env_id)
    pose = traj[-1] if len(traj) else np.zeros(3)
    return extract_facts(
        mapper.map[env_id],
        pose,
        traj,
        goal,
        mapper.cell_size,
        mapper.bounds(env_id),
        labels=mapper.labels[env_id],
        view_radius=view_radius,
    )
