"""Test trajectories for map accuracy: a random walk and a goal-directed (shortest-path) walk.

Both move like the Habitat agent (0.25 m forward, 30° turns, a blocked move leaves the pose) on a
navigable grid of the house (the simulator's: the agent's centre at least its radius from every
obstacle), in WORLD coordinates. They exist so the mapper can be checked on realistic viewpoints
without the agents; they are not the project's agents.
"""

from __future__ import annotations

import math

import numpy as np
import skfmm

from lerobot_muvla.constants import (
    ACTION_MOVE_FORWARD,
    ACTION_STOP,
    ACTION_TURN_LEFT,
    ACTION_TURN_RIGHT,
    AGENT_RADIUS,
    CELL_SIZE,
    FORWARD_STEP,
    TURN_ANGLE_DEG,
)
from lerobot_muvla.sim.navigation import navigable_cells
from lerobot_muvla.sim.scene import House

TURN = math.radians(TURN_ANGLE_DEG)


def navigable_grid(house: House, agent_radius: float = AGENT_RADIUS, cell: float = CELL_SIZE) -> np.ndarray:
    """World grid (rows = y, cols = x) of cells where the agent's centre may stand: the simulator's
    own rule (sim.navigation.navigable_cells)."""
    return navigable_cells(house, agent_radius, cell)[2]


class GridAgent:
    """Habitat-style motion with collision checking on a navigable grid (world frame)."""

    def __init__(self, navigable: np.ndarray, cell: float = CELL_SIZE):
        self.nav = navigable
        self.cell = cell

    def free(self, x: float, y: float) -> bool:
        r, c = int(math.floor(y / self.cell)), int(math.floor(x / self.cell))
        return 0 <= r < self.nav.shape[0] and 0 <= c < self.nav.shape[1] and bool(self.nav[r, c])

    def step(self, pose: tuple[float, float, float], action: int) -> tuple[float, float, float]:
        x, y, yaw = pose
        if action == ACTION_TURN_LEFT:
            return x, y, math.remainder(yaw + TURN, 2 * math.pi)
        if action == ACTION_TURN_RIGHT:
            return x, y, math.remainder(yaw - TURN, 2 * math.pi)
        if action == ACTION_MOVE_FORWARD:
            n = int(math.ceil(FORWARD_STEP / (0.5 * self.cell)))
            for k in range(1, n + 1):
                t = FORWARD_STEP * k / n
                if not self.free(x + t * math.cos(yaw), y + t * math.sin(yaw)):
                    return pose
            return x + FORWARD_STEP * math.cos(yaw), y + FORWARD_STEP * math.sin(yaw), yaw
        return pose

    def random_start(self, rng: np.random.Generator) -> tuple[float, float, float]:
        rows, cols = np.nonzero(self.nav)
        i = int(rng.integers(len(rows)))
        return (cols[i] + 0.5) * self.cell, (rows[i] + 0.5) * self.cell, float(rng.uniform(-math.pi, math.pi))


def random_walk(
    house: House,
    num_steps: int = 300,
    seed: int = 0,
    forward_prob: float = 0.7,
    navigable: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(poses (T+1, 3) world, actions (T,)): forward with forward_prob, else a random turn."""
    rng = np.random.default_rng(seed)
    agent = GridAgent(navigable_grid(house) if navigable is None else navigable)
    pose = agent.random_start(rng)
    poses, actions = [pose], []
    for _ in range(num_steps):
        u = rng.random()
        a = (
            ACTION_MOVE_FORWARD
            if u < forward_prob
            else (ACTION_TURN_LEFT if rng.random() < 0.5 else ACTION_TURN_RIGHT)
        )
        nxt = agent.step(pose, a)
        if a == ACTION_MOVE_FORWARD and nxt == pose:  # blocked: turn away next time
            a = ACTION_TURN_LEFT if rng.random() < 0.5 else ACTION_TURN_RIGHT
            nxt = agent.step(pose, a)
        pose = nxt
        poses.append(pose)
        actions.append(a)
    return np.array(poses), np.array(actions, np.int64)


def geodesic_field(navigable: np.ndarray, row: int, col: int, cell: float = CELL_SIZE) -> np.ndarray:
    """Geodesic distance (m) from one cell over the navigable grid; inf where unreachable."""
    phi = np.ones(navigable.shape)
    phi[row, col] = -1.0
    d = skfmm.distance(np.ma.MaskedArray(phi, ~navigable), dx=cell)
    out = np.asarray(np.ma.filled(d, np.inf), np.float64)
    out[~navigable] = np.inf
    out[row, col] = 0.0
    return np.where(out < 0, 0.0, out)


def goal_directed_walk(
    house: House, seed: int = 0, max_steps: int = 500, navigable: np.ndarray | None = None, legs: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """(poses (T+1, 3), actions (T,)) of a shortest-path follower from a random start to a far cell.

    The target is drawn among the 20 % of reachable cells farthest from the start (``legs`` > 1: a
    new far target from where the previous leg ended, STOP only at the last). Each step the
    follower scores the headings reachable by turning (yaw + k * 30°) by the geodesic distance after
    one forward move from them (blocked moves excluded, a small cost per turn) and turns towards the
    best, or moves when it already faces it: consistent from step to step, so it does not dither.
    """
    rng = np.random.default_rng(seed)
    nav = navigable_grid(house) if navigable is None else navigable
    agent = GridAgent(nav)
    pose = agent.random_start(rng)
    n_turns = int(round(360 / TURN_ANGLE_DEG))
    poses, actions = [pose], []
    for leg in range(legs):
        field = _far_target_field(nav, pose, rng)
        while len(actions) < max_steps:
            x, y, yaw = pose
            if field[int(y / CELL_SIZE), int(x / CELL_SIZE)] <= 2 * FORWARD_STEP:
                if leg == legs - 1:
                    actions.append(ACTION_STOP)
                    poses.append(pose)
                break
            best_k, best_cost = 0, math.inf
            for k in range(-(n_turns // 2) + 1, n_turns // 2 + 1):
                moved = agent.step((x, y, yaw + k * TURN), ACTION_MOVE_FORWARD)
                if moved[:2] == (x, y):
                    continue
                cost = field[int(moved[1] / CELL_SIZE), int(moved[0] / CELL_SIZE)] + 0.02 * abs(k)
                if cost < best_cost:
                    best_k, best_cost = k, cost
            if best_k == 0:
                a = ACTION_MOVE_FORWARD
            else:
                a = ACTION_TURN_LEFT if best_k > 0 else ACTION_TURN_RIGHT
            pose = agent.step(pose, a)
            poses.append(pose)
            actions.append(a)
    return np.array(poses), np.array(actions, np.int64)


def _far_target_field(nav: np.ndarray, pose, rng: np.random.Generator) -> np.ndarray:
    """Geodesic field to a random cell among the 20 % reachable cells farthest from pose."""
    from_here = geodesic_field(nav, int(pose[1] / CELL_SIZE), int(pose[0] / CELL_SIZE))
    reach = np.isfinite(from_here)
    far = np.flatnonzero(reach.ravel() & (from_here.ravel() >= np.quantile(from_here[reach], 0.8)))
    tr, tc = np.unravel_index(int(rng.choice(far)), nav.shape)
    return geodesic_field(nav, int(tr), int(tc))
