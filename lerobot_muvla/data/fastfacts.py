"""MapFacts equal to mapping.mapper_facts, computed faster for per-frame dataset text.

``mapping.facts.find_objects`` labels each category's components over the whole explored box
(~7 ms per frame on a mid-size house, most of a collection step's budget). Here each category is
labelled inside its own bounding box plus the merge margin, which gives the same components, and
the trajectory summary is kept incrementally instead of re-walking every pose each frame (O(T) per
frame, O(T^2) per episode). Same arithmetic in the same order, so the facts are identical; the
tests hold the two implementations together on real episodes.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from lerobot_muvla.constants import CATEGORIES
from lerobot_muvla.mapping.facts import (
    MERGE_RADIUS_CELLS,
    MapFacts,
    TrajectoryFact,
    describe_space,
    direction_of,
    group_objects,
)
from lerobot_muvla.mapping.grid import CH_CATEGORY0

_KERNEL = np.ones((2 * MERGE_RADIUS_CELLS + 1,) * 2, np.uint8)


def find_objects_cropped(
    semantic_map: np.ndarray, pose, cell_size: float, bounds: tuple[int, int, int, int]
) -> list[tuple[str, float, float]]:
    """Same result as mapping.facts.find_objects(semantic_map, pose, cell_size, bounds)."""
    _, m, _ = semantic_map.shape
    r0, r1, c0, c1 = bounds
    half = m // 2
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    found: list[tuple[str, float, float]] = []
    for c, name in enumerate(CATEGORIES):
        ch = semantic_map[CH_CATEGORY0 + c, r0:r1, c0:c1]
        if not ch.any():
            continue
        rows_any, cols_any = np.flatnonzero(ch.any(1)), np.flatnonzero(ch.any(0))
        a0 = max(int(rows_any[0]) - MERGE_RADIUS_CELLS, 0)
        a1 = min(int(rows_any[-1]) + MERGE_RADIUS_CELLS + 1, ch.shape[0])
        b0 = max(int(cols_any[0]) - MERGE_RADIUS_CELLS, 0)
        b1 = min(int(cols_any[-1]) + MERGE_RADIUS_CELLS + 1, ch.shape[1])
        mask = (ch[a0:a1, b0:b1] > 0).astype(np.uint8)
        _, comp = cv2.connectedComponents(cv2.dilate(mask, _KERNEL), connectivity=8)
        rows, cols = np.nonzero(mask)
        ids = comp[rows, cols]
        px = (cols + (b0 + c0) - half + 0.5) * cell_size - x
        py = (rows + (a0 + r0) - half + 0.5) * cell_size - y
        dist = np.hypot(px, py)
        order = np.lexsort((dist, ids))
        ids_sorted = ids[order]
        first = np.flatnonzero(np.r_[True, ids_sorted[1:] != ids_sorted[:-1]])
        for f in first:
            i = order[f]
            bearing = math.atan2(py[i], px[i]) - yaw
            found.append((name, float(dist[i]), math.atan2(math.sin(bearing), math.cos(bearing))))
    return found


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
            segments=tuple((k, round(v, 3)) for k, v in self.segments),
            start_distance_m=round(start_d, 3),
            start_direction=start_dir,
        )


def fast_mapper_facts(
    mapper, summary: TrajectorySummary, env_id: int = 0, goal: str | None = None
) -> MapFacts:
    """mapping.mapper_facts(mapper, env_id, goal), given the env's up-to-date TrajectorySummary."""
    if goal is not None and goal not in CATEGORIES:
        raise ValueError(f"unknown goal category {goal!r}; expected one of {CATEGORIES}")
    semantic_map = mapper.map[env_id]
    pose = np.asarray(summary.last if summary.last is not None else (0.0, 0.0, 0.0), np.float64)
    objects = find_objects_cropped(semantic_map, pose, mapper.cell_size, mapper.bounds(env_id))
    return MapFacts(
        objects=group_objects(objects),
        sectors=describe_space(semantic_map, pose, mapper.cell_size),
        trajectory=summary.fact(),
        goal=goal,
    )
