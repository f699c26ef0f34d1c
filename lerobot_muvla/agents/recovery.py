"""What a map-based agent does when a move is blocked (the env gives no collision flag: a forward
action that leaves the GPS unchanged was blocked).

1. Remember the blocked move (GPS pose and heading): the simulator is deterministic and does not
   slide, so the same forward move from the same pose is blocked again; path following turns to
   the free heading nearest the path instead (a retry of a known-blocked move used to loop
   forever: bump, retrace, come back, bump). Mark a short wall across the heading in the agent's
   collision layer and replan, so the dilated map closes that way. A mark is a guess (the body
   often grazed a mapped wall or door jamb) and lasts mark_ttl steps, so a doorway it
   closed opens again; a real obstacle is bumped and marked again.
2. After a second blocked move within 12 steps, search the action lattice on the map (lattice.py)
   to a waypoint along the path: in a gap barely wider than the body, steering at a point ahead
   may graze an edge on every try, while an exact lattice plan threads it.
3. After three blocked moves in a row, retrace the last forward moves backwards: each reversed
   move is a segment already driven, so it is collision-free, and headings stay on the start's
   turn-angle lattice, so the reverse heading is always reachable by turning.
4. With nothing left to explore, the explorer forgets its blacklist and collision marks and plans
   once more before it gives up (``_forget_failures``): what was given up on may be the only way on.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_muvla.agents import planner
from lerobot_muvla.agents.lattice import lattice_actions, same_heading
from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_TURN_LEFT, ACTION_TURN_RIGHT, CELL_SIZE
from lerobot_muvla.mapping.grid import CH_OBSTACLE


class RecoveryMixin:
    """Collision handling for ExplorerAgent (which owns the state these methods use)."""

    @property
    def extra_obstacles(self) -> np.ndarray:
        """Close-obstacle marks and the collision marks still in force (whole map, for pictures)."""
        return self._extra(0, self.config.map_size, 0, self.config.map_size)

    def _extra(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        t = self._mark_threshold()
        active = (self.collision_stamp[r0:r1, c0:c1] > t) | (self.close_stamp[r0:r1, c0:c1] > t)
        return active.view(np.uint8)

    def _mark_threshold(self) -> int:
        """Marks with a stamp above this are in force (stamp = 1 + the step a mark was made or last
        seen, 0 = no mark): a mark lasts mark_ttl steps."""
        return max(self.steps - self.config.mark_ttl + 1, 0)

    def _forget_failures(self) -> bool:
        """Drop the blacklist and the collision marks; False when there was nothing to drop (close
        marks stay: they are seen, not guessed from a bump)."""
        if not self.blacklist and not (self.collision_stamp > self._mark_threshold()).any():
            return False
        self.blacklist.clear()
        self.collision_stamp[:] = 0
        self.stats["forgets"] += 1
        return True

    def _blocked_headings(self, x: float, y: float) -> list[float]:
        """Headings of the forward moves found blocked from (about) this very pose."""
        return [h for bx, by, h in self.blocked_moves if abs(bx - x) < 0.03 and abs(by - y) < 0.03]

    def _steer_unblocked(self, dr: float, dc: float, yaw: float, blocked: list[float]) -> int:
        """Turn to (or move along) the heading reachable by turning that is nearest the target
        bearing among those not known to be blocked from this pose."""
        bearing = math.atan2(dr, dc)
        n = int(round(2 * math.pi / self._turn))
        best, best_err = None, math.inf
        for k in sorted(range(-(n // 2), n // 2 + 1), key=lambda k: (abs(k), -k)):
            h = yaw + k * self._turn
            if any(same_heading(h, b) for b in blocked):
                continue
            err = abs(_wrap(h - bearing))
            if err < best_err - 1e-6:
                best, best_err = k, err
        if best is None:
            return ACTION_TURN_LEFT
        if best == 0:
            return ACTION_MOVE_FORWARD
        return ACTION_TURN_LEFT if best > 0 else ACTION_TURN_RIGHT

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
        if not any(same_heading(yaw, h) for h in self._blocked_headings(x, y)):
            self.blocked_moves.append((x, y, yaw))
        c, s, fwd = math.cos(yaw), math.sin(yaw), cfg.collision_mark_ahead_m
        for lat in np.linspace(-cfg.collision_mark_half_width_m, cfg.collision_mark_half_width_m, 5):
            row, col = self.mapper.pose_to_cell(x + fwd * c - lat * s, y + fwd * s + lat * c)
            if 0 <= row < cfg.map_size and 0 <= col < cfg.map_size:
                self.collision_stamp[row, col] = self.steps + 1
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
        half = cfg.map_size // 2
        w0, v0 = max(int(min(r, gr)) - pad, 0), max(int(min(c, gc)) - pad, 0)
        w1 = min(int(max(r, gr)) + pad, cfg.map_size)
        v1 = min(int(max(c, gc)) + pad, cfg.map_size)
        obstacle = self.mapper.map[0, CH_OBSTACLE, w0:w1, v0:v1] | self._extra(w0, w1, v0, v1)
        free = planner.traversible_map(
            obstacle, cfg.lattice_radius_m / CELL_SIZE, clear_at=(int(r) - w0, int(c) - v0)
        )
        blocked = [
            (by / CELL_SIZE + half - w0, bx / CELL_SIZE + half - v0, h)
            for bx, by, h in self.blocked_moves
            if abs(bx - x) < (pad * CELL_SIZE + 3.0) and abs(by - y) < (pad * CELL_SIZE + 3.0)
        ]
        actions = lattice_actions(
            free, r - w0, c - v0, yaw, gr - w0, gc - v0, 0.2 / CELL_SIZE, self._step / CELL_SIZE, self._turn,
            blocked=blocked,
        )  # fmt: skip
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
