"""What a map-based agent does when a move is blocked (the env gives no collision flag: a forward
action that leaves the GPS unchanged was blocked).

1. Mark a short wall across the heading in the agent's extra-obstacle layer and replan, so the
   dilated map closes that way.
2. After a second blocked move within 12 steps, search the action lattice on the map (lattice.py)
   to a waypoint along the path: in a gap barely wider than the body, steering at a point ahead
   may graze an edge on every try, while an exact lattice plan threads it.
3. After three blocked moves in a row, retrace the last forward moves backwards: each reversed
   move is a segment already driven, so it is collision-free, and headings stay on the start's
   turn-angle lattice, so the reverse heading is always reachable by turning.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_muvla.agents import planner
from lerobot_muvla.agents.lattice import lattice_actions
from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_TURN_LEFT, ACTION_TURN_RIGHT, CELL_SIZE
from lerobot_muvla.mapping.grid import CH_OBSTACLE


class RecoveryMixin:
    """Collision handling for ExplorerAgent (which owns the state these methods use)."""

    def _check_collision(self, x: float, y: float, yaw: float) -> None:
        if self.last_action != ACTION_MOVE_FORWARD or self.last_pose is None:
            return
        if math.hypot(x - self.last_pose[0], y - self.last_pose[1]) > 0.01:
            self.collisions_in_row = 0
            if not self.escape:  # retraced moves are not recorded again
                self.moves.append(yaw)
            return
        # Blocked: the body touched something within ~0.45 m ahead. Mark a short wall across the
        # heading so the dilated map closes that way, and replan.
        cfg = self.config
        self.stats["collisions"] += 1
        self.collisions_in_row += 1
        c, s, fwd = math.cos(yaw), math.sin(yaw), cfg.collision_mark_ahead_m
        for lat in np.linspace(-cfg.collision_mark_half_width_m, cfg.collision_mark_half_width_m, 5):
            row, col = self.mapper.pose_to_cell(x + fwd * c - lat * s, y + fwd * s + lat * c)
            if 0 <= row < cfg.map_size and 0 <= col < cfg.map_size:
                self.extra_obstacles[row, col] = 1
        self.next_replan = self.steps
        self.escape = []  # a manoeuvre that bumps is abandoned
        if self.collisions_in_row >= cfg.max_collisions_before_escape:
            self._start_escape()
            self.collisions_in_row = 0
        else:
            self.recent_collisions = [t for t in self.recent_collisions if self.steps - t < 12] + [self.steps]
            if len(self.recent_collisions) >= cfg.lattice_after_collisions and self.plan is not None:
                self._lattice_escape(x, y, yaw)

    def _lattice_escape(self, x: float, y: float, yaw: float) -> None:
        """Search the action lattice on the map (lattice.py) to a waypoint ~1.5 m along the path."""
        cfg = self.config
        r, c = self._cont_cell(x, y)
        path = self.plan.path
        i, _ = self._nearest_on_path(r, c)
        ahead = np.cumsum(np.r_[0.0, np.hypot(*np.diff(path[i:], axis=0).T)])
        j = i + int(np.searchsorted(ahead, cfg.lattice_waypoint_m / CELL_SIZE))
        gr, gc = path[min(j, len(path) - 1)]
        pad = 20
        w0, v0 = max(int(min(r, gr)) - pad, 0), max(int(min(c, gc)) - pad, 0)
        w1 = min(int(max(r, gr)) + pad, cfg.map_size)
        v1 = min(int(max(c, gc)) + pad, cfg.map_size)
        obstacle = self.mapper.map[0, CH_OBSTACLE, w0:w1, v0:v1] | self.extra_obstacles[w0:w1, v0:v1]
        free = planner.traversible_map(
            obstacle, cfg.lattice_radius_m / CELL_SIZE, clear_at=(int(r) - w0, int(c) - v0)
        )
        actions = lattice_actions(
            free, r - w0, c - v0, yaw, gr - w0, gc - v0, 0.2 / CELL_SIZE, self._step / CELL_SIZE, self._turn
        )
        if actions:
            self.stats["lattice"] += 1
            self.escape = actions
            self.next_replan = self.steps + len(actions)

    def _start_escape(self) -> None:
        """Stuck despite replanning (an obstacle the map cannot see, or boxed in by marks): retrace
        the last forward moves backwards (see the module docstring)."""
        self.stats["escapes"] += 1
        moves = self.moves[-self.config.backtrack_moves :][::-1]
        actions: list[int] = []
        yaw = self.last_pose[2] if self.last_pose else 0.0
        for heading in moves:
            back = heading + math.pi
            k = int(round(_wrap(back - yaw) / self._turn))
            actions += [ACTION_TURN_LEFT] * k if k > 0 else [ACTION_TURN_RIGHT] * (-k)
            actions.append(ACTION_MOVE_FORWARD)
            yaw = back
        if moves:
            del self.moves[-len(moves) :]
        else:  # nothing driven yet: turn away to a random side
            turn = ACTION_TURN_LEFT if self.rng.random() < 0.5 else ACTION_TURN_RIGHT
            actions = [turn, turn, turn, ACTION_MOVE_FORWARD]
        self.escape = actions
        self.next_replan = self.steps + len(actions)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))
