"""A* over the agent's own action lattice: the shortest executable action sequence to a goal.

Positions stay continuous and every forward move uses the simulator's collision test, so a plan
always replays exactly; it serves the oracle agent and validates generated episodes (a start that
is grid-connected to the goal but that no sequence of 0.25 m moves can leave is rejected, as
Habitat validates its episodes with a shortest-path follower).

``plan_actions`` runs the search in numba (~100x faster than the pure-Python
``plan_actions_reference``, which is kept as the specification). It is the same search, step for
step: the same float64 arithmetic in the same order (cell keys by Python's float ``//``, the same
compiled ``segment_free``, headings' cos/sin computed by ``math`` outside), and the same pop order.
Heap entries are ``(f, g, key)`` tuples and the search pushes a key again only with a strictly
smaller g, so no two entries compare equal and any binary heap pops them in the same order as
``heapq``; the key ``(row, col, heading)`` is encoded as ``(row * cols + col) * 12 + heading``,
which orders the same. tests/test_lattice_planner_speed.py holds the two together.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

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
    0.891, 11 ms/episode, with the pure-Python search).

    The same plan as ``plan_actions_reference``, computed in numba; poses or settings outside what
    the compiled search reproduces exactly (a start outside the grid, non-finite numbers, a
    non-positive weight) take the reference.
    """
    field = nav.distance_field(goal)
    cell = nav.cell
    rows, cols = field.shape
    values = (x, y, yaw, goal_radius, forward_step, turn_angle, weight, cell)
    try:
        finite = all(math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError, OverflowError):
        finite = False
    if not finite or weight <= 0 or not isinstance(max_expansions, (int, np.integer)):
        return plan_actions_reference(
            nav, goal, x, y, yaw, goal_radius, forward_step, turn_angle, max_expansions, weight
        )
    x, y, yaw, cell = float(x), float(y), float(yaw), float(cell)
    r0, c0 = int(y // cell), int(x // cell)
    if not (0 <= r0 < rows and 0 <= c0 < cols):
        return plan_actions_reference(
            nav, goal, x, y, yaw, goal_radius, forward_step, turn_angle, max_expansions, weight
        )
    turn = turn_angle
    cos_h = np.array([math.cos(yaw + k * turn) for k in range(N_HEADINGS)], np.float64)
    sin_h = np.array([math.sin(yaw + k * turn) for k in range(N_HEADINGS)], np.float64)
    field = np.ascontiguousarray(field, dtype=np.float64)
    stamps, g_cost, parent, action = _workspace(rows * cols * N_HEADINGS)
    global _GENERATION
    _GENERATION += 1
    if _GENERATION >= 2**31 - 1:
        stamps[:] = 0
        _GENERATION = 1
    actions = _search(
        field, nav.navigable, cell, float(forward_step), cos_h, sin_h, x, y, float(goal_radius),
        int(max_expansions), float(weight), TURN_COST, stamps, g_cost, parent, action, _GENERATION,
    )  # fmt: skip
    return None if actions.size == 0 else actions.tolist()


# Per-state arrays reused across searches (a state is set in this search when its stamp is this
# search's generation), so a search costs its expansions, not a clear of every (cell, heading).
_WORKSPACE: list[np.ndarray] = []
_GENERATION = 0


def _workspace(n_states: int) -> list[np.ndarray]:
    global _WORKSPACE
    if not _WORKSPACE or _WORKSPACE[0].size < n_states:
        _WORKSPACE = [
            np.zeros(n_states, np.int32),  # stamp
            np.empty(n_states, np.float64),  # g cost
            np.empty(n_states, np.int32),  # parent state, -1 at the start
            np.empty(n_states, np.int8),  # action into the state
        ]
    return _WORKSPACE


@njit(cache=True, inline="always")
def _before(fa, ga, sa, fb, gb, sb) -> bool:
    """(fa, ga, sa) < (fb, gb, sb) as Python compares the tuples."""
    if fa != fb:
        return fa < fb
    if ga != gb:
        return ga < gb
    return sa < sb


@njit(cache=True)
def _search(
    field, navigable, cell, step, cos_h, sin_h, x, y, goal_radius, max_expansions, weight, turn_cost,
    stamps, g_cost, parent, action, generation,
):  # fmt: skip
    """plan_actions_reference's loop; the actions (STOP last), or an empty array for no plan."""
    rows, cols = field.shape
    n_headings = cos_h.size
    # Binary min-heap of (f, g, state) with the pose each entry was pushed with.
    cap = 1024
    hf = np.empty(cap, np.float64)
    hg = np.empty(cap, np.float64)
    hs = np.empty(cap, np.int64)
    hx = np.empty(cap, np.float64)
    hy = np.empty(cap, np.float64)
    r, c = int(y // cell), int(x // cell)
    start = (r * cols + c) * n_headings
    stamps[start] = generation
    g_cost[start] = 0.0
    parent[start] = -1
    hf[0] = weight * (field[r, c] / step)
    hg[0] = 0.0
    hs[0] = start
    hx[0] = x
    hy[0] = y
    n = 1
    expansions = 0
    while n > 0 and expansions < max_expansions:
        # heappop
        g, key, x, y = hg[0], hs[0], hx[0], hy[0]
        n -= 1
        if n > 0:
            lf, lg, ls, lx, ly = hf[n], hg[n], hs[n], hx[n], hy[n]
            i = 0
            while True:
                j = 2 * i + 1
                if j >= n:
                    break
                if j + 1 < n and _before(hf[j + 1], hg[j + 1], hs[j + 1], hf[j], hg[j], hs[j]):
                    j += 1
                if not _before(hf[j], hg[j], hs[j], lf, lg, ls):
                    break
                hf[i], hg[i], hs[i], hx[i], hy[i] = hf[j], hg[j], hs[j], hx[j], hy[j]
                i = j
            hf[i], hg[i], hs[i], hx[i], hy[i] = lf, lg, ls, lx, ly
        if g > g_cost[key]:  # pushed states always have this search's stamp
            continue
        expansions += 1
        k = key % n_headings
        cr = key // n_headings
        r, c = cr // cols, cr % cols
        if field[r, c] <= goal_radius:
            length = 1
            s = key
            while parent[s] >= 0:
                s = parent[s]
                length += 1
            out = np.empty(length, np.int64)
            out[length - 1] = 0  # ACTION_STOP
            s = key
            i = length - 2
            while parent[s] >= 0:
                out[i] = action[s]
                s = parent[s]
                i -= 1
            return out
        nx, ny = x + step * cos_h[k], y + step * sin_h[k]
        forward = segment_free(navigable, x, y, nx, ny, cell)
        for m in range(3 if forward else 2):
            # A turn keeps the pose, so its cell is this state's (the key was computed from it).
            if m == 0:
                act, sx, sy, sk, sr, sc = 2, x, y, (k + 1) % n_headings, r, c  # ACTION_TURN_LEFT
            elif m == 1:
                act, sx, sy, sk, sr, sc = 3, x, y, (k - 1) % n_headings, r, c  # ACTION_TURN_RIGHT
            else:
                act, sx, sy, sk = 1, nx, ny, k  # ACTION_MOVE_FORWARD
                sr, sc = int(sy // cell), int(sx // cell)
                if not (0 <= sr < rows and 0 <= sc < cols):
                    continue
            ng = g + (1.0 if act == 1 else turn_cost)
            skey = (sr * cols + sc) * n_headings + sk
            if stamps[skey] != generation or ng < g_cost[skey]:
                stamps[skey] = generation
                g_cost[skey] = ng
                parent[skey] = key
                action[skey] = act
                nf = ng + weight * (field[sr, sc] / step)
                # heappush
                if n == cap:
                    cap *= 2
                    hf2 = np.empty(cap, np.float64)
                    hg2 = np.empty(cap, np.float64)
                    hs2 = np.empty(cap, np.int64)
                    hx2 = np.empty(cap, np.float64)
                    hy2 = np.empty(cap, np.float64)
                    hf2[:n], hg2[:n], hs2[:n], hx2[:n], hy2[:n] = hf[:n], hg[:n], hs[:n], hx[:n], hy[:n]
                    hf, hg, hs, hx, hy = hf2, hg2, hs2, hx2, hy2
                i = n
                n += 1
                while i > 0:
                    p = (i - 1) // 2
                    if not _before(nf, ng, skey, hf[p], hg[p], hs[p]):
                        break
                    hf[i], hg[i], hs[i], hx[i], hy[i] = hf[p], hg[p], hs[p], hx[p], hy[p]
                    i = p
                hf[i], hg[i], hs[i], hx[i], hy[i] = nf, ng, skey, sx, sy
    return np.empty(0, np.int64)


def plan_actions_reference(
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
    """The pure-Python search plan_actions reproduces (its specification, kept for the tests):
    lattice_search on the true grid, states keyed by 5 cm cell, the goal's geodesic field as the
    heuristic and the goal test."""
    field = nav.distance_field(goal)
    cell = nav.cell
    rows, cols = field.shape

    def key_of(px: float, py: float, k: int) -> tuple[int, int, int] | None:
        r, c = int(py // cell), int(px // cell)
        return (r, c, k) if 0 <= r < rows and 0 <= c < cols else None

    actions = lattice_search(
        (x, y),
        [forward_step * math.cos(yaw + k * turn_angle) for k in range(N_HEADINGS)],
        [forward_step * math.sin(yaw + k * turn_angle) for k in range(N_HEADINGS)],
        key_of=key_of,
        forward_free=lambda px, py, nx, ny, k: segment_free(nav.navigable, px, py, nx, ny, cell),
        cost_to_go=lambda px, py: weight * (field[int(py // cell), int(px // cell)] / forward_step),
        at_goal=lambda px, py, key: field[key[0], key[1]] <= goal_radius,
        max_expansions=max_expansions,
        start_key=(int(y // cell), int(x // cell), 0),
    )
    return None if actions is None else [*actions, ACTION_STOP]


def lattice_search(
    start: tuple[float, float],
    step_a: list[float],
    step_b: list[float],
    key_of,
    forward_free,
    cost_to_go,
    at_goal,
    max_expansions: int,
    start_key: tuple | None = None,
) -> list[int] | None:
    """A* over (position, heading) states of the action lattice; the actions (no STOP) to the first
    state ``at_goal`` pops, or None. Both lattice planners run it: the oracle's reference on the
    true grid (above) and the agents' on their own map (agents/lattice.py).

    Positions (a, b) stay continuous; heading k moves by (step_a[k], step_b[k]) and the turns step k
    by one either way (len(step_a) headings). ``key_of(a, b, k)`` deduplicates states (None: off
    the grid, never entered); a forward move costs 1, a turn TURN_COST; ``cost_to_go(a, b)`` is the
    heuristic in forward moves. A key is pushed again only with a strictly smaller g, so the heap's
    (f, g, key) entries never tie and the pop order is the tuples' order.
    """
    n_headings = len(step_a)
    a, b = start
    start_key = key_of(a, b, 0) if start_key is None else start_key
    parents: dict[tuple, tuple | None] = {start_key: None}
    g_cost = {start_key: 0.0}
    heap = [(cost_to_go(a, b), 0.0, start_key, a, b, 0)]
    expansions = 0
    while heap and expansions < max_expansions:
        _, g, key, a, b, k = heapq.heappop(heap)
        if g > g_cost[key]:
            continue
        expansions += 1
        if at_goal(a, b, key):
            actions = []
            while parents[key] is not None:
                key, act = parents[key]
                actions.append(act)
            return actions[::-1]
        successors = [
            (ACTION_TURN_LEFT, a, b, (k + 1) % n_headings, TURN_COST),
            (ACTION_TURN_RIGHT, a, b, (k - 1) % n_headings, TURN_COST),
        ]
        na, nb = a + step_a[k], b + step_b[k]
        if forward_free(a, b, na, nb, k):
            successors.append((ACTION_MOVE_FORWARD, na, nb, k, 1.0))
        for act, sa, sb, sk, cost in successors:
            skey = key_of(sa, sb, sk)
            if skey is None:
                continue
            ng = g + cost
            if ng < g_cost.get(skey, math.inf):
                g_cost[skey] = ng
                parents[skey] = (key, act)
                heapq.heappush(heap, (ng + cost_to_go(sa, sb), ng, skey, sa, sb, sk))
    return None
