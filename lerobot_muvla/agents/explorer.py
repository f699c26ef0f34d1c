"""The map-based exploring agent shared by FBE and the L3MVN-style agent.

Per step: fuse the frame into a SemExp-style semantic map (mapping.SemanticMapper) and the agent's
own layers (layers.py), detect a blocked move from the GPS, STOP when a mapped goal cell is within
stop_radius_m, otherwise follow a fast-marching path (planner.py) to the long-term goal: the
nearest reachable cell near the goal object once it is mapped, else the frontier with the highest
``frontier_utility`` (the one thing subclasses change). Only observations are read; from the
simulator, ``reset`` takes the sensor settings, the turn angle and the goal category, as a robot
would be told them.

Why the defaults (tuned on train-split episodes, see docs/agents.md):
- map_size 960 (48 m): the episode frame starts at the map centre and a house may extend ~24 m from
  the start in any direction; the mapper's default 480 would clip the far half of big houses.
- planning dilation = radius + 5 cm: the simulator blocks a move when the body (0.18 m) would touch
  an occupied cell; the margin absorbs mapping quantisation, and is dropped (radius, then less)
  when no path exists with it, as doorways may be tight. The simulator has the final say.
- stop 0.9 m from a mapped goal cell that is in sight: success needs a navigable cell within 1.0 m
  of the object that sees it past any wall (ObjectNav's view points); mapped cells sit on the
  object's surface, at most ~7 cm off after the two grid quantisations, and walls are told from
  furniture by the agent's own layer of structure above the camera (layers.py). 0.95 m when the
  last forward move was blocked: the object stands behind or above something (a TV over a
  cabinet) and bumping on used to run out the 500 steps at a view point.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from lerobot_muvla.agents import planner
from lerobot_muvla.agents.frontier import Frontier, extract_frontiers
from lerobot_muvla.agents.layers import (
    filter_visible,
    mark_close_obstacles,
    nearest_visible,
    project_label,
    project_tall_structure,
)
from lerobot_muvla.agents.recovery import RecoveryMixin
from lerobot_muvla.constants import (
    ACTION_STOP,
    ACTION_TURN_LEFT,
    AGENT_RADIUS,
    CATEGORY_INDEX,
    CELL_SIZE,
    FORWARD_STEP,
    TURN_ANGLE_DEG,
)
from lerobot_muvla.mapping.frontiers import MIN_FRONTIER_CELLS
from lerobot_muvla.mapping.grid import CH_CATEGORY0, CH_EXPLORED, CH_OBSTACLE
from lerobot_muvla.mapping.mapper import DEPTH_EPS, SemanticMapper, focal_length


@dataclass
class ExplorerConfig:
    map_size: int = 960
    planning_margin_m: float = 0.05  # added to the agent radius when dilating obstacles
    min_planning_radius_m: float = 0.08  # last resort in tight spots
    field_scale: int = 2  # fast marching on 10 cm cells (planner.AgentField)
    stop_radius_m: float = 0.9  # STOP when a mapped goal cell is this close
    blocked_stop_radius_m: float = 0.95  # ... or this close when the move towards it was blocked
    approach_radius_m: float = 0.75  # path target: traversable cells this close to a goal cell
    replan_every: int = 6  # steps between replans (also on collision, new goal cells, deviation)
    lookahead_m: float = 1.0  # farthest path point steered at (its straight line must be free)
    heading_tolerance_deg: float = 16.0  # go forward when the target bearing is this close
    min_frontier_cells: int = MIN_FRONTIER_CELLS
    frontier_reached_m: float = 0.35  # a long-term goal this close is reached: choose another
    stickiness_m: float = 2.5  # the current frontier's utility bonus (no dithering between two)
    progress_timeout: int = 40  # steps without getting closer to a target before it is blacklisted
    blacklist_radius_m: float = 1.0
    window_pad_cells: int = 24  # planning window = explored bounding box + this
    initial_spin: int = 12  # turns in place at the start (12 x 30 deg: a full look around)
    close_obstacles: bool = True  # depth clipped at its minimum marks an obstacle (layers.py)
    collision_mark_ahead_m: float = 0.3  # a blocked move marks a short wall this far ahead
    collision_mark_half_width_m: float = 0.1
    mark_ttl: int = 100  # steps a collision / close-obstacle mark lasts (guesses; a doorway must reopen)
    max_collisions_before_escape: int = 3
    backtrack_moves: int = 3  # an escape retraces this many of the last forward moves
    lattice_after_collisions: int = 2  # blocked moves within 12 steps that start a lattice search
    lattice_waypoint_m: float = 1.5
    lattice_radius_m: float = AGENT_RADIUS + 0.02  # body clearance for lattice moves
    blocker_growth_cells: int = 1  # view blockers grown by this for line-of-sight checks


@dataclass
class _Plan:
    """One replan's result: where to go and the maps it was computed on (window coordinates)."""

    kind: str  # "object" or "frontier"
    target: tuple[int, int]  # map cell
    path: np.ndarray  # (n, 2) continuous map coordinates, agent first
    traversible: np.ndarray  # window mask the path was planned on (for line-of-sight checks)
    origin: tuple[int, int]  # window offset in the map


class ExplorerAgent(RecoveryMixin):
    """Map-based ObjectNav agent; subclasses define frontier_utility (higher is better)."""

    name = "explorer"

    def __init__(self, seed: int = 0, config: ExplorerConfig | None = None, **overrides):
        self.seed = seed
        self.config = config or ExplorerConfig()
        for k, v in overrides.items():
            if not hasattr(self.config, k):
                raise ValueError(f"unknown {type(self).__name__} option {k!r}")
            setattr(self.config, k, v)
        self.mapper: SemanticMapper | None = None
        self.stats: dict[str, int] = {}

    # ------------------------------------------------------------------ episode
    def reset(self, sim) -> None:
        cfg, s = self.config, sim.sensors
        size = (cfg.map_size, cfg.map_size)
        if self.mapper is None or (self.mapper.image_height, self.mapper.image_width) != (s.height, s.width):
            self.mapper = SemanticMapper(
                1, map_size=cfg.map_size, image_height=s.height, image_width=s.width, hfov_deg=s.hfov_deg,
                camera_height=s.camera_height, min_depth=s.min_depth, max_depth=s.max_depth,
            )  # fmt: skip
            self.goal_map = np.zeros(size, np.uint8)
            self.close_stamp = np.zeros(size, np.int32)  # 1 + the step a close obstacle was last seen
            self.collision_stamp = np.zeros(size, np.int32)  # 1 + the step a collision mark was made
            self.view_blockers = np.zeros(size, np.uint8)  # structure above the camera
        else:
            self.mapper.reset()
            self.goal_map[:] = 0
            self.close_stamp[:] = 0
            self.collision_stamp[:] = 0
            self.view_blockers[:] = 0
        self._camera_height = s.camera_height
        self._focal = focal_length(s.width, s.hfov_deg)
        self._depth_valid = (s.min_depth + DEPTH_EPS, s.max_depth - DEPTH_EPS)
        self._turn = float(getattr(sim, "turn_angle", math.radians(TURN_ANGLE_DEG)))
        self._step = float(getattr(sim, "forward_step", FORWARD_STEP))
        self.goal = sim.episode.goal
        self.goal_index = CATEGORY_INDEX[self.goal]
        self.rng = np.random.default_rng([self.seed, zlib.crc32(sim.episode.episode_id.encode())])
        self.steps = 0
        self.spin_left = cfg.initial_spin
        self.last_action: int | None = None
        self.last_pose: tuple[float, float, float] | None = None
        self.escape: list[int] = []
        self.moves: list[float] = []  # headings of the successful forward moves, for backtracking
        self.collisions_in_row = 0
        self.recent_collisions: list[int] = []  # steps of the blocked moves lately
        self.blocked_moves: list[tuple[float, float, float]] = []  # (x, y, yaw) of blocked forward moves
        self.goal_pixels = 0
        self.blacklist: list[tuple[int, int]] = []
        self.plan: _Plan | None = None
        self.path_index = 0
        self.best_target_dist = math.inf
        self.steps_since_progress = 0
        self.next_replan = 0
        self.stats = {"replans": 0, "collisions": 0, "escapes": 0, "lattice": 0, "forgets": 0}

    # --------------------------------------------------------------------- step
    def act(self, observation: dict) -> int:
        pose = np.asarray(observation["agent_pos"], np.float64)
        depth = np.asarray(observation["depth"], np.float32)
        semantic = np.asarray(observation["semantic"], np.uint8)
        self.mapper.update(depth, semantic, pose)
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        lo, hi = self._depth_valid
        n_goal = project_label(
            depth, semantic, self.goal_index + 1, x, y, yaw, self.goal_map, self._focal, lo, hi, CELL_SIZE
        )
        project_tall_structure(
            depth, semantic, x, y, yaw, self.view_blockers, self._focal, self._camera_height,
            self._camera_height + 0.15, lo, hi, CELL_SIZE, 2,
        )  # fmt: skip
        if self.config.close_obstacles:
            mark_close_obstacles(
                depth, x, y, yaw, self.close_stamp, self._focal, lo, lo, CELL_SIZE, 2, self.steps + 1
            )
        self._check_collision(x, y, yaw)
        action = self._decide(x, y, yaw, n_goal)
        self.steps += 1
        self.last_action, self.last_pose = action, (x, y, yaw)
        return action

    def _decide(self, x: float, y: float, yaw: float, n_goal: int) -> int:
        r, c = self._cont_cell(x, y)
        if self._in_reach(r, c):
            return ACTION_STOP
        if self.spin_left > 0:
            self.spin_left -= 1
            return ACTION_TURN_LEFT
        if self.escape:
            return self.escape.pop(0)
        if n_goal > self.goal_pixels and (self.plan is None or self.plan.kind != "object"):
            self.next_replan = self.steps  # the goal just came into view
        self.goal_pixels = max(self.goal_pixels, n_goal)
        if self.steps >= self.next_replan or self.plan is None or self._off_path(r, c):
            self._replan(r, c)
        if self.plan is not None:
            self._track_progress(r, c)  # may blacklist the target and replan
        if self.plan is not None and self._reached(r, c):
            self._replan(r, c)  # reached the long-term goal: choose the next one now
        if self.escape:
            return self.escape.pop(0)
        if self.plan is None:
            return ACTION_STOP  # nothing left to explore and no reachable goal: give up honestly
        return self._follow(r, c, yaw)

    # ------------------------------------------------------------------ planning
    def _cont_cell(self, x: float, y: float) -> tuple[float, float]:
        half = self.config.map_size // 2
        return y / CELL_SIZE + half, x / CELL_SIZE + half

    def _cell_pose(self, r: float, c: float) -> tuple[float, float]:
        """(x, y) of continuous map coordinates (the inverse of _cont_cell)."""
        half = self.config.map_size // 2
        return (c - half) * CELL_SIZE, (r - half) * CELL_SIZE

    def _in_reach(self, r: float, c: float) -> bool:
        """A mapped goal cell is in sight and within stop_radius_m, or within blocked_stop_radius_m
        right after a blocked move (bumped on the way in: it gets no closer from here)."""
        d, cfg = self._goal_distance_m(r, c), self.config
        return d <= cfg.stop_radius_m or (d <= cfg.blocked_stop_radius_m and self.collisions_in_row > 0)

    def _goal_distance_m(self, r: float, c: float) -> float:
        """Distance to the nearest mapped goal cell if it is in sight (inf otherwise), in metres."""
        cfg = self.config
        radius = int(math.ceil(max(cfg.stop_radius_m, cfg.blocked_stop_radius_m) / CELL_SIZE)) + 1
        m = self.config.map_size
        r0, r1 = max(int(r) - radius, 0), min(int(r) + radius + 1, m)
        c0, c1 = max(int(c) - radius, 0), min(int(c) + radius + 1, m)
        goal = self.goal_map[r0:r1, c0:c1] | self.mapper.map[0, CH_CATEGORY0 + self.goal_index, r0:r1, c0:c1]
        if not goal.any():
            return math.inf  # what nearest_visible says of no goal cell, without growing blockers
        blockers = _grow(self.view_blockers[r0:r1, c0:c1], self.config.blocker_growth_cells)
        return nearest_visible(np.ascontiguousarray(goal), blockers, r - r0, c - c0, radius) * CELL_SIZE

    def _window(self, r: int, c: int) -> tuple[int, int, int, int]:
        """Explored bounding box (padded), always containing the agent."""
        m, pad = self.config.map_size, self.config.window_pad_cells
        b0, b1, b2, b3 = self.mapper.bounds()
        explored = self.mapper.map[0, CH_EXPLORED, b0:b1, b2:b3]
        rows, cols = np.flatnonzero(explored.any(1)), np.flatnonzero(explored.any(0))
        r0, r1, c0, c1 = r, r + 1, c, c + 1
        if len(rows):
            r0, r1 = min(r0, b0 + rows[0]), max(r1, b0 + rows[-1] + 1)
            c0, c1 = min(c0, b2 + cols[0]), max(c1, b2 + cols[-1] + 1)
        return max(r0 - pad, 0), min(r1 + pad, m), max(c0 - pad, 0), min(c1 + pad, m)

    def _planning_levels(self) -> tuple[tuple[float, bool], ...]:
        """(dilation radius m, include collision / close-obstacle marks), tried in order until a
        target is found: the marks are guesses and can close a doorway, so the last levels drop
        them (only the very last) and trust the mapped obstacles alone."""
        cfg = self.config
        full = AGENT_RADIUS + cfg.planning_margin_m
        low = cfg.min_planning_radius_m
        return ((full, True), (AGENT_RADIUS, True), (low, True), (low, False))

    def _replan(self, r: float, c: float, retry: bool = False) -> None:
        cfg = self.config
        self.stats["replans"] += 1
        self.next_replan = self.steps + cfg.replan_every
        w0, w1, v0, v1 = self._window(int(r), int(c))
        grid = self.mapper.map[0]
        mapped = grid[CH_OBSTACLE, w0:w1, v0:v1]
        marked = mapped | self._extra(w0, w1, v0, v1)
        explored = grid[CH_EXPLORED, w0:w1, v0:v1]
        goal = (grid[CH_CATEGORY0 + self.goal_index, w0:w1, v0:v1] | self.goal_map[w0:w1, v0:v1]) > 0
        agent = (int(r) - w0, int(c) - v0)
        choice, sealed = None, True
        views = _LazyViewPoints(self, goal, (w0, v0)) if goal.any() else None
        for radius_m, with_marks in self._planning_levels():
            radius = radius_m / CELL_SIZE
            obstacle = marked if with_marks else mapped
            trav = planner.traversible_map(obstacle, radius, clear_at=agent)
            field = planner.AgentField(trav, agent, cfg.field_scale)
            # Sealed: little beyond the cleared footprint is reachable (a tight spot, or collision
            # marks across a doorway); a smaller radius may open it.
            sealed = field.reachable_area < 2 * int(planner.disk(radius).sum())
            if sealed:
                continue
            if views is not None:
                choice = self._object_target(views, trav, field)
            if choice is None:
                choice = self._frontier_target(explored, obstacle, trav, field, (w0, w1, v0, v1), agent)
            if choice is not None:
                break
        if choice is None:
            if not sealed and not retry and self._forget_failures():
                return self._replan(r, c, retry=True)  # try again what was given up on before STOP
            self.plan = None
            if sealed:
                self._start_escape()
            return
        kind, (tr, tc) = choice
        target = (tr + w0, tc + v0)
        old = self.plan
        # A new frontier restarts the progress clock; an object target that merely moves as more of
        # the object is mapped does not (else an unreachable object is chased forever).
        if (
            old is None
            or kind != old.kind
            or (kind == "frontier" and abs(target[0] - old.target[0]) + abs(target[1] - old.target[1]) > 10)
        ):
            self.best_target_dist, self.steps_since_progress = math.inf, 0
        path = field.path_to(tr, tc) + np.array([w0, v0])
        self.plan = _Plan(kind, target, path, trav, (w0, v0))
        self.path_index = 0

    def _far_from_blacklist(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        ok = np.ones(np.broadcast(rows, cols).shape, bool)
        rad2 = (self.config.blacklist_radius_m / CELL_SIZE) ** 2
        for br, bc in self.blacklist:
            ok &= (rows - br) ** 2 + (cols - bc) ** 2 > rad2
        return ok

    def _object_target(self, views: _LazyViewPoints, trav, field) -> tuple[str, tuple[int, int]] | None:
        """The reachable traversable cell nearest the agent within approach_radius_m of a goal cell
        (and seeing it: ObjectNav's view-point rule, see _view_points)."""
        rows, cols = views.on(trav)
        if len(rows) == 0:
            return None
        d = field.at(rows, cols)
        i = int(np.argmin(d))
        if not np.isfinite(d[i]):
            return None
        return "object", (int(rows[i]), int(cols[i]))

    def _view_points(
        self, goal: np.ndarray, origin: tuple[int, int]
    ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """The cells within approach_radius_m of a goal cell of the window that see their nearest
        goal cell, not near a blacklisted target: (mask, its box (r0, r1, c0, c1) in the window).

        None of it depends on the planning level (filter_visible is per cell, so it commutes with
        the traversability mask applied after), so a replan computes it once, and only on the goal
        cells' bounding box padded by the approach radius: no cell farther can be near, and the
        nearest-goal indices there are the window's (the feature transform only sees goal cells,
        all inside the box; tests/test_agents_planning.py holds it to the full-window version).
        """
        kernel = planner.disk(self.config.approach_radius_m / CELL_SIZE)
        pad = kernel.shape[0] // 2
        h, w = goal.shape
        rows, cols = np.flatnonzero(goal.any(1)), np.flatnonzero(goal.any(0))
        r0, r1 = max(int(rows[0]) - pad, 0), min(int(rows[-1]) + 1 + pad, h)
        c0, c1 = max(int(cols[0]) - pad, 0), min(int(cols[-1]) + 1 + pad, w)
        sub = np.ascontiguousarray(goal[r0:r1, c0:c1])
        near = cv2.dilate(sub.astype(np.uint8), kernel) > 0
        nearest_r, nearest_c = ndimage.distance_transform_edt(
            ~sub, return_distances=False, return_indices=True
        )
        # Blockers grown inside the window as before: grow a box one margin larger, then cut.
        g = self.config.blocker_growth_cells
        w0, v0 = origin
        b0, b1, e0, e1 = max(r0 - g, 0), min(r1 + g, h), max(c0 - g, 0), min(c1 + g, w)
        grown = _grow(self.view_blockers[w0 + b0 : w0 + b1, v0 + e0 : v0 + e1], g)
        blockers = np.ascontiguousarray(grown[r0 - b0 : r1 - b0, c0 - e0 : c1 - e0])
        visible = filter_visible(near, nearest_r, nearest_c, blockers)
        if self.blacklist:
            rr, cc = np.nonzero(visible)
            keep = self._far_from_blacklist(rr + (w0 + r0), cc + (v0 + c0))
            visible[rr[~keep], cc[~keep]] = False
        return visible, (r0, r1, c0, c1)

    def _frontier_target(self, explored, obstacle, trav, field, window, agent):
        origin = (window[0], window[2])
        frontiers = extract_frontiers(explored, obstacle, trav, self.config.min_frontier_cells)
        reach2 = (self.config.frontier_reached_m / CELL_SIZE) ** 2
        kept: list[Frontier] = []
        dists, targets = [], []
        for f in frontiers:
            rr, cc = f.cells[:, 0], f.cells[:, 1]
            d = field.at(rr, cc).copy()
            # Cells at the agent are being explored by standing there: not a target.
            d[(rr - agent[0]) ** 2 + (cc - agent[1]) ** 2 <= reach2] = np.inf
            if self.blacklist:
                d[~self._far_from_blacklist(rr + origin[0], cc + origin[1])] = np.inf
            i = int(np.argmin(d))
            if np.isfinite(d[i]):
                kept.append(f)
                dists.append(float(d[i]) * CELL_SIZE)
                targets.append((int(rr[i]), int(cc[i])))
        if not kept:
            return None
        utility = np.asarray(self.frontier_utility(kept, np.asarray(dists), window), np.float64)
        if self.plan is not None and self.plan.kind == "frontier":
            cur = np.array(self.plan.target) - np.array(origin)
            for i, f in enumerate(kept):
                if np.abs(f.cells - cur).sum(1).min() <= 10:
                    utility[i] += self.config.stickiness_m
        return "frontier", targets[int(np.argmax(utility))]

    def frontier_utility(
        self, frontiers: list[Frontier], distances_m: np.ndarray, window: tuple[int, int, int, int]
    ) -> np.ndarray:
        """Utility of each frontier (higher is better). distances_m: geodesic on the map from the
        agent; frontier cells are in the coordinates of window = (row0, row1, col0, col1) of the map."""
        raise NotImplementedError

    # ----------------------------------------------------------------- following
    def _nearest_on_path(self, r: float, c: float) -> tuple[int, float]:
        seg = self.plan.path[self.path_index : self.path_index + 40]
        d2 = (seg[:, 0] - r) ** 2 + (seg[:, 1] - c) ** 2
        i = int(np.argmin(d2))
        return self.path_index + i, float(d2[i])

    def _off_path(self, r: float, c: float) -> bool:
        return self.plan is None or self._nearest_on_path(r, c)[1] > (0.5 / CELL_SIZE) ** 2

    def _track_progress(self, r: float, c: float) -> None:
        tr, tc = self.plan.target
        d = math.hypot(tr + 0.5 - r, tc + 0.5 - c)
        if d < self.best_target_dist - 2:
            self.best_target_dist, self.steps_since_progress = d, 0
        else:
            self.steps_since_progress += 1
        if self.steps_since_progress > self.config.progress_timeout:
            self.blacklist.append(self.plan.target)
            self.best_target_dist, self.steps_since_progress = math.inf, 0
            self._replan(r, c)

    def _reached(self, r: float, c: float) -> bool:
        end = self.plan.path[-1]
        return math.hypot(end[0] - r, end[1] - c) * CELL_SIZE <= self.config.frontier_reached_m

    def _follow(self, r: float, c: float, yaw: float) -> int:
        cfg, plan = self.config, self.plan
        self.path_index = self._nearest_on_path(r, c)[0]  # advance, never backwards
        w0, v0 = plan.origin
        i = planner.lookahead_index(
            plan.path - np.array([w0, v0]), self.path_index, plan.traversible, r - w0, c - v0,
            cfg.lookahead_m / CELL_SIZE,
        )  # fmt: skip
        tr, tc = plan.path[min(max(i, self.path_index + 1), len(plan.path) - 1)]
        if math.hypot(tr - r, tc - c) < 0.5:
            return ACTION_TURN_LEFT  # degenerate path (target under the agent): look around
        blocked = self._blocked_headings(*self._cell_pose(r, c))
        if blocked:  # a forward move from here was blocked: never retry it (recovery.py)
            return self._steer_unblocked(tr - r, tc - c, yaw, blocked)
        return planner.steer(tr - r, tc - c, yaw, math.radians(cfg.heading_tolerance_deg))


class _LazyViewPoints:
    """A replan's view points (ExplorerAgent._view_points), computed on first use: the first
    planning level that is not sealed asks for them, sealed ones never do."""

    def __init__(self, agent: ExplorerAgent, goal: np.ndarray, origin: tuple[int, int]):
        self._agent, self._goal, self._origin = agent, goal, origin
        self._result: tuple[np.ndarray, tuple[int, int, int, int]] | None = None

    def on(self, trav: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) in window coordinates, row-major as np.nonzero of the window would give,
        of the view points that are traversable in trav (window-sized)."""
        if self._result is None:
            self._result = self._agent._view_points(self._goal, self._origin)
        visible, (r0, r1, c0, c1) = self._result
        rows, cols = np.nonzero(visible & trav[r0:r1, c0:c1])
        return rows + r0, cols + c0


def _grow(blockers: np.ndarray, cells: int) -> np.ndarray:
    """Blockers grown by a margin: mapped walls may sit a cell off, a sight line that grazes a
    door jamb counts as blocked, and standing under a door's lintel hides everything (the
    simulator's line of sight starts in the agent's own cell)."""
    k = 2 * cells + 1
    return cv2.dilate(np.ascontiguousarray(blockers), np.ones((k, k), np.uint8))
