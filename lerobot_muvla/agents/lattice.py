"""A* over the agent's action lattice on its own map: the way out of tight spots.

Path following steers at a point ahead and moves along the nearest of the 12 headings the turns
allow; in a gap barely wider than the body that heading may graze an edge every time. Once stuck
(repeated blocked moves), the agent searches (cell, heading) states, as the oracle does on the true
grid, but on its map: a forward move is allowed when its whole segment stays in cells the body's
centre may occupy (mapped obstacles and marks dilated by the body radius). The result is a short
action sequence to a waypoint a little way along the planned path.
"""

from __future__ import annotations

import heapq
import math

from lerobot_muvla.agents.planner import line_is_free
from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_TURN_LEFT, ACTION_TURN_RIGHT

TURN_COST = 0.1  # in forward moves: only path length counts for SPL


def lattice_actions(
    free,
    r: float,
    c: float,
    yaw: float,
    goal_r: float,
    goal_c: float,
    goal_radius: float,
    step_cells: float,
    turn: float,
    max_expansions: int = 20_000,
    blocked=(),
) -> list[int] | None:
    """Actions (no STOP) that bring the pose within goal_radius cells of the goal, or None.

    Coordinates are continuous cells of ``free`` (row grows with +y, col with +x, as in grid.py);
    headings are yaw + k * turn. States are deduplicated by cell and heading; the heuristic is the
    straight-line distance in forward moves (admissible). blocked: (row, col, heading) of forward
    moves known to be blocked (the map may not show why); no plan repeats one from within 0.6
    cells (3 cm) of its pose.
    """
    n_headings = int(round(2 * math.pi / turn))
    dr = [step_cells * math.sin(yaw + k * turn) for k in range(n_headings)]
    dc = [step_cells * math.cos(yaw + k * turn) for k in range(n_headings)]

    def h(rr: float, cc: float) -> float:
        return max(math.hypot(rr - goal_r, cc - goal_c) - goal_radius, 0.0) / step_cells

    start_key = (int(r), int(c), 0)
    parents: dict[tuple, tuple] = {start_key: (None, None)}
    g_cost = {start_key: 0.0}
    heap = [(h(r, c), 0.0, start_key, r, c, 0)]
    expansions = 0
    while heap and expansions < max_expansions:
        _, g, key, rr, cc, k = heapq.heappop(heap)
        if g > g_cost[key]:
            continue
        expansions += 1
        if math.hypot(rr - goal_r, cc - goal_c) <= goal_radius:
            actions = []
            while parents[key][0] is not None:
                key, action = parents[key]
                actions.append(action)
            return actions[::-1]
        successors = [
            (ACTION_TURN_LEFT, rr, cc, (k + 1) % n_headings, TURN_COST),
            (ACTION_TURN_RIGHT, rr, cc, (k - 1) % n_headings, TURN_COST),
        ]
        nr, nc = rr + dr[k], cc + dc[k]
        if line_is_free(free, rr, cc, nr, nc) and not _is_blocked(blocked, rr, cc, yaw + k * turn):
            successors.append((ACTION_MOVE_FORWARD, nr, nc, k, 1.0))
        for action, sr, sc, sk, cost in successors:
            skey = (int(sr), int(sc), sk)
            ng = g + cost
            if ng < g_cost.get(skey, math.inf):
                g_cost[skey] = ng
                parents[skey] = (key, action)
                heapq.heappush(heap, (ng + h(sr, sc), ng, skey, sr, sc, sk))
    return None


def same_heading(a: float, b: float) -> bool:
    """Two headings (radians) are one lattice heading: within 0.05 rad, modulo a full turn."""
    d = a - b
    return abs(math.atan2(math.sin(d), math.cos(d))) < 0.05


def _is_blocked(blocked, r: float, c: float, heading: float) -> bool:
    return any(abs(br - r) < 0.6 and abs(bc - c) < 0.6 and same_heading(heading, bh) for br, bc, bh in blocked)
