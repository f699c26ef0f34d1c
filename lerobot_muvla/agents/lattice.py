"""A* over the agent's action lattice on its own map: the way out of tight spots.

Path following steers at a point ahead and moves along the nearest of the 12 headings the turns
allow; in a gap barely wider than the body that heading may graze an edge every time. Once stuck
(repeated blocked moves), the agent searches (cell, heading) states, as the oracle does on the true
grid, but on its map: a forward move is allowed when its whole segment stays in cells the body's
centre may occupy (mapped obstacles and marks dilated by the body radius). The result is a short
action sequence to a waypoint a little way along the planned path.
"""

from __future__ import annotations

import math

from lerobot_muvla.agents.planner import line_is_free
from lerobot_muvla.sim.lattice_planner import lattice_search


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
    headings are yaw + k * turn. The oracle's lattice search (sim/lattice_planner.lattice_search)
    on the agent's map: states deduplicated by cell and heading, the straight-line distance in
    forward moves as the heuristic (admissible). blocked: (row, col, heading) of forward moves known
    to be blocked (the map may not show why); no plan repeats one from within 0.6 cells (3 cm) of
    its pose.
    """
    n_headings = int(round(2 * math.pi / turn))

    def forward_free(rr: float, cc: float, nr: float, nc: float, k: int) -> bool:
        return line_is_free(free, rr, cc, nr, nc) and not _is_blocked(blocked, rr, cc, yaw + k * turn)

    return lattice_search(
        (r, c),
        [step_cells * math.sin(yaw + k * turn) for k in range(n_headings)],
        [step_cells * math.cos(yaw + k * turn) for k in range(n_headings)],
        key_of=lambda rr, cc, k: (int(rr), int(cc), k),
        forward_free=forward_free,
        cost_to_go=lambda rr, cc: max(math.hypot(rr - goal_r, cc - goal_c) - goal_radius, 0.0) / step_cells,
        at_goal=lambda rr, cc, key: math.hypot(rr - goal_r, cc - goal_c) <= goal_radius,
        max_expansions=max_expansions,
    )


def same_heading(a: float, b: float) -> bool:
    """Two headings (radians) are one lattice heading: within 0.05 rad, modulo a full turn."""
    d = a - b
    return abs(math.atan2(math.sin(d), math.cos(d))) < 0.05


def _is_blocked(blocked, r: float, c: float, heading: float) -> bool:
    return any(abs(br - r) < 0.6 and abs(bc - c) < 0.6 and same_heading(heading, bh) for br, bc, bh in blocked)
