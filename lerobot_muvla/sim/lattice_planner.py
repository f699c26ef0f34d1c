"""A* over the agent's own action lattice: the shortest executable action sequence to a goal.

Positions stay continuous and every forward move uses the simulator's collision test, so a plan
always replays exactly; it serves the oracle agent and validates generated episodes (a start that
is grid-connected to the goal but that no sequence of 0.25 m moves can leave is rejected, as
Habitat validates its episodes with a shortest-path follower).
"""

from __future__ import annotations

import heapq
import math

from lerobot_muvla.constants import (
    ACTION_MOVE_FORWARD,
    ACTION_STOP,
    ACTION_TURN_LEFT,
    ACTION_TURN_RIGHT,
    FORWARD_STEP,
    TURN_ANGLE_DEG,
)
from lerobot_muvla.sim.navigation import NavGrid, segment_free

N_HEADINGS = 12  # 360 / 30 degrees
TURN_COST = 0.1  # in forward steps: SPL counts path length only, so turns are nearly free


def plan_actions(
    nav: NavGrid,
    goal: str,
    x: float,
    y: float,
    yaw: float,
    goal_radius: float,
    forward_step: float = FORWARD_STEP,
    turn_angle: float = math.radians(TURN_ANGLE_DEG),
    max_expansions: int = 400_000,
    weight: float = 1.0,
) -> list[int] | None:
    """A* over (cell, heading) states from a pose to the goal's view points; None when no plan exists.

    Positions stay continuous (the plan replays exactly what the simulator will do); states are
    deduplicated by 5 cm cell and heading. The heuristic (geodesic / step length) ignores turns, so
    it is admissible and weight 1 gives a shortest action sequence; weight > 1 trades a few percent
    of SPL for speed (measured on 100 val episodes: w = 1.0 SPL 0.957, 39 ms/episode; w = 1.5 SPL
    0.891, 11 ms/episode).
    """
    field = nav.distance_field(goal)
    cell, step, turn = nav.cell, forward_step, turn_angle
    rows, cols = field.shape
    # Headings are multiples of the turn angle away from the current yaw.
    yaw0 = yaw
    cos_h = [math.cos(yaw0 + k * turn) for k in range(N_HEADINGS)]
    sin_h = [math.sin(yaw0 + k * turn) for k in range(N_HEADINGS)]

    def h(x: float, y: float) -> float:
        r, c = int(y // cell), int(x // cell)
        return field[r, c] / step

    start = (x, y, 0)
    start_key = (int(y // cell), int(x // cell), 0)
    parents: dict[tuple, tuple] = {start_key: (None, None, start)}
    g_cost = {start_key: 0.0}
    heap = [(weight * h(x, y), 0.0, start_key, start)]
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
            ng = g + (1.0 if action == ACTION_MOVE_FORWARD else TURN_COST)
            if ng < g_cost.get(skey, math.inf):
                g_cost[skey] = ng
                parents[skey] = (key, action, (sx, sy, sk))
                heapq.heappush(heap, (ng + weight * h(sx, sy), ng, skey, (sx, sy, sk)))
    return None
