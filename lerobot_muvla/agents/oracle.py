"""The oracle: a shortest-path follower with privileged access to the house.

It plans with A* over the agent's own action lattice (0.25 m forward, 30 degree turns, the same
collision test as the simulator), so the plan is always executable; the heuristic is the geodesic
distance field to the goal's view points. It stops once the geodesic distance is within half the
success distance, as habitat-challenge recommends for shortest-path followers. Validating episodes
and metrics with it: on the pinned val episodes it must reach ~100 % success.
"""

from __future__ import annotations

import heapq
import math

from lerobot_muvla.agents.base import register_agent
from lerobot_muvla.constants import (
    ACTION_MOVE_FORWARD,
    ACTION_STOP,
    ACTION_TURN_LEFT,
    ACTION_TURN_RIGHT,
    SUCCESS_DISTANCE,
)
from lerobot_muvla.sim.navigation import segment_free

N_HEADINGS = 12  # 360 / 30 degrees


def plan_actions(
    sim, goal_radius: float, max_expansions: int = 400_000, weight: float = 1.5
) -> list[int] | None:
    """A* over (cell, heading) states from the simulator's current pose; None when no plan is found.

    Positions stay continuous (the plan replays exactly what the simulator will do); states are
    deduplicated by 5 cm cell and heading. The heuristic (geodesic / step length) ignores turns, so
    it is admissible and weight 1 gives a shortest action sequence; weight > 1 trades a few percent
    of SPL for speed (measured on 100 val episodes: w = 1.0 SPL 0.957, 39 ms/episode; w = 1.5 SPL
    0.891, 11 ms/episode).
    """
    nav = sim.world.nav
    field = nav.distance_field(sim.episode.goal)
    cell, step, turn = nav.cell, sim.forward_step, sim.turn_angle
    rows, cols = field.shape
    # Headings are multiples of the turn angle away from the current yaw.
    yaw0 = sim.yaw
    cos_h = [math.cos(yaw0 + k * turn) for k in range(N_HEADINGS)]
    sin_h = [math.sin(yaw0 + k * turn) for k in range(N_HEADINGS)]

    def h(x: float, y: float) -> float:
        r, c = int(y // cell), int(x // cell)
        return field[r, c] / step

    start = (sim.x, sim.y, 0)
    start_key = (int(sim.y // cell), int(sim.x // cell), 0)
    parents: dict[tuple, tuple] = {start_key: (None, None, start)}
    g_cost = {start_key: 0}
    heap = [(weight * h(sim.x, sim.y), 0, start_key, start)]
    expansions = 0
    while heap and expansions < max_expansions:
        _, g, key, (x, y, k) = heapq.heappop(heap)
        if g > g_cost.get(key, math.inf):
            continue
        expansions += 1
        r, c = key[0], key[1]
        if field[r, c] <= goal_radius:
            actions = [ACTION_STOP]
            while parents[key][0] is not None:
                key, action = parents[key][0], parents[key][1]
                actions.append(action)
            return actions[::-1]
        successors = [
            (ACTION_TURN_LEFT, x, y, (k + 1) % N_HEADINGS),
            (ACTION_TURN_RIGHT, x, y, (k - 1) % N_HEADINGS),
        ]
        nx, ny = x + step * cos_h[k], y + step * sin_h[k]
        if segment_free(nav.navigable, x, y, nx, ny, cell):
            successors.append((ACTION_MOVE_FORWARD, nx, ny, k))
        for action, sx, sy, sk in successors:
            skey = (int(sy // cell), int(sx // cell), sk)
            if not (0 <= skey[0] < rows and 0 <= skey[1] < cols):
                continue
            ng = g + 1
            if ng < g_cost.get(skey, math.inf):
                g_cost[skey] = ng
                parents[skey] = (key, action, (sx, sy, sk))
                heapq.heappush(heap, (ng + weight * h(sx, sy), ng, skey, (sx, sy, sk)))
    return None


@register_agent("oracle")
class OracleAgent:
    name = "oracle"

    def __init__(self, seed: int = 0, goal_radius: float = SUCCESS_DISTANCE / 2):
        self.seed = seed
        self.goal_radius = goal_radius
        self.plan: list[int] = []

    def reset(self, sim) -> None:
        self.sim = sim
        self.plan = []
        self.replans = 0

    def act(self, observation: dict) -> int:
        sim = self.sim
        # Replan when the executed pose drifted from the planned one (a deduplicated A* state may
        # carry a slightly different position inside its cell), i.e. on a collision or a STOP that
        # would not be within the goal radius.
        stale = sim.collided or (self.plan[:1] == [ACTION_STOP] and sim.distance_to_goal > self.goal_radius)
        if not self.plan or (stale and self.replans < 20):
            if self.plan:
                self.replans += 1
            plan = plan_actions(sim, self.goal_radius)
            # No plan (should not happen on valid episodes): give up honestly with STOP.
            self.plan = plan if plan else [ACTION_STOP]
        return self.plan.pop(0)
