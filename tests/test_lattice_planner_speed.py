"""The numba lattice A* (plan_actions) plans exactly what the pure-Python reference does (its speed
is measured by `muvla-bench data`, not asserted here).

plan_actions serves the oracle and validates every generated episode, so a plan that differed in
one action would change the pinned episode files and the recorded demonstrations. Here both
planners run on many start poses and goals in houses of both styles, with reachable and
unreachable goals, the expansion cap, other weights and lattices, and poses on cell borders, in
walls and off the grid; every plan must be the same list (or both None).
"""

import math

import numpy as np
import pytest

from lerobot_muvla.constants import CATEGORY_INDEX, GOAL_CATEGORIES, SUCCESS_DISTANCE
from lerobot_muvla.sim.lattice_planner import plan_actions, plan_actions_reference
from lerobot_muvla.sim.world import load_world

RADIUS = SUCCESS_DISTANCE / 2
HOUSES = [(100_003, "default"), (100_017, "default"), (200_005, "open_plan"), (42, "default")]


def _same(nav, goal, x, y, yaw, radius=RADIUS, **kw):
    fast = plan_actions(nav, goal, x, y, yaw, radius, **kw)
    ref = plan_actions_reference(nav, goal, x, y, yaw, radius, **kw)
    assert fast == ref, (goal, x, y, yaw, radius, kw)
    assert fast is None or all(type(a) is int for a in fast)
    return fast


def _starts(nav, goal, rng, n, reachable=True):
    field = nav.distance_field(goal)
    ok = nav.navigable & (np.isfinite(field) if reachable else ~np.isfinite(field))
    cells = np.flatnonzero(ok)
    if len(cells) == 0:
        return []
    picks = cells[rng.integers(len(cells), size=n)]
    out = []
    for cell in picks:
        r, c = np.unravel_index(cell, field.shape)
        # Cell centres (as episodes start) and arbitrary points inside the cell (as the oracle replans).
        jitter = (0.5, 0.5) if len(out) % 2 == 0 else tuple(rng.uniform(0.0, 1.0, 2))
        out.append(
            ((c + jitter[1]) * nav.cell, (r + jitter[0]) * nav.cell, float(rng.uniform(-math.pi, math.pi)))
        )
    return out


@pytest.mark.parametrize("house_seed,style", HOUSES)
def test_fast_planner_equals_reference_on_reachable_goals(house_seed, style):
    nav = load_world(house_seed, style).nav
    rng = np.random.default_rng(house_seed)
    goals = [g for g in GOAL_CATEGORIES if nav.view_points(g).any()]
    assert goals
    found = 0
    for goal in goals:
        for x, y, yaw in _starts(nav, goal, rng, 4):
            found += _same(nav, goal, x, y, yaw) is not None
    assert found > 0
    # Other goal radii, a weighted search, another lattice (0.1 m, 15 degrees) and the expansion cap.
    goal = goals[0]
    for x, y, yaw in _starts(nav, goal, rng, 2):
        _same(nav, goal, x, y, yaw, radius=0.0)
        _same(nav, goal, x, y, yaw, radius=0.5)
        _same(nav, goal, x, y, yaw, weight=1.5)
        _same(nav, goal, x, y, yaw, forward_step=0.1, turn_angle=math.radians(15.0))
        for cap in (0, 1, 2, 13, 200):
            _same(nav, goal, x, y, yaw, max_expansions=cap)


@pytest.mark.parametrize("house_seed,style", HOUSES[:2])
def test_fast_planner_equals_reference_when_there_is_no_plan(house_seed, style):
    nav = load_world(house_seed, style).nav
    rng = np.random.default_rng(house_seed + 1)
    goals = [g for g in GOAL_CATEGORIES if nav.view_points(g).any()]
    # A goal category the house does not have: the field is inf everywhere (capped: the search
    # would otherwise visit the whole reachable lattice, slowly in the reference).
    absent = next(c for c in CATEGORY_INDEX if not nav.view_points(c).any())
    for x, y, yaw in _starts(nav, goals[0], rng, 2):
        assert _same(nav, absent, x, y, yaw, max_expansions=3000) is None
    # Navigable starts that no path connects to the goal, where the house has some.
    for goal in goals:
        for x, y, yaw in _starts(nav, goal, rng, 1, reachable=False):
            _same(nav, goal, x, y, yaw, max_expansions=3000)
    # Starts inside an obstacle (a blocked cell): no forward move, twelve turns, then no plan.
    blocked = np.flatnonzero(~nav.navigable & nav.interior)
    for cell in blocked[rng.integers(len(blocked), size=3)]:
        r, c = np.unravel_index(cell, nav.shape)
        assert _same(nav, goals[0], (c + 0.5) * nav.cell, (r + 0.5) * nav.cell, 0.3) is None


def test_fast_planner_equals_reference_on_edge_poses():
    nav = load_world(*HOUSES[0]).nav
    goal = next(g for g in GOAL_CATEGORIES if nav.view_points(g).any())
    field = nav.distance_field(goal)
    # Starting on a view point: just STOP.
    r, c = np.argwhere(nav.view_points(goal))[0]
    assert _same(nav, goal, (c + 0.5) * nav.cell, (r + 0.5) * nav.cell, 1.0) == [0]
    # Poses exactly on cell borders and corners (Python's float // decides the cell), numpy scalars
    # as the episode sampler passes them, and yaws that are multiples of the turn angle.
    r, c = np.argwhere(nav.navigable & np.isfinite(field) & (field > 2.0))[7]
    for x, y in [
        (c * nav.cell, r * nav.cell),
        ((c + 1) * 0.05, (r + 0.5) * 0.05),
        (np.float64(c * nav.cell), r * 0.05),
    ]:
        for yaw in (0.0, math.pi / 6, -math.pi, math.pi / 2, 1e-12):
            _same(nav, goal, x, y, yaw)
    # Off the grid and non-finite poses take the reference: the same answer (or the same error).
    rows, cols = nav.shape
    for x, y in [(-0.01, 1.0), (1.0, -0.2), (cols * nav.cell + 0.3, 1.0), (1.0, rows * nav.cell)]:
        try:
            ref = plan_actions_reference(nav, goal, x, y, 0.0, RADIUS)
        except IndexError:
            with pytest.raises(IndexError):
                plan_actions(nav, goal, x, y, 0.0, RADIUS)
        else:
            assert plan_actions(nav, goal, x, y, 0.0, RADIUS) == ref
    assert _same(nav, goal, (c + 0.5) * nav.cell, (r + 0.5) * nav.cell, float("nan")) is None
    # A grid of another shape in between (the reused per-state arrays) changes nothing.
    other = load_world(*HOUSES[2]).nav
    assert other.shape != nav.shape
    og = next(g for g in GOAL_CATEGORIES if other.view_points(g).any())
    for x, y, yaw in _starts(other, og, np.random.default_rng(3), 2):
        _same(other, og, x, y, yaw)
        _same(nav, goal, (c + 0.5) * nav.cell, (r + 0.5) * nav.cell, yaw)


def test_fast_planner_equals_reference_along_oracle_episodes():
    """The oracle's calls: an episode's start, then replans from wherever the replay got to."""
    from lerobot_muvla.data.plan import house_episodes
    from lerobot_muvla.sim.simulator import ObjectNavSimulator

    sim = ObjectNavSimulator()
    for ep in house_episodes(3, 0, 4, first_house=40):
        sim.reset(ep)
        nav = sim.world.nav
        plan = _same(nav, ep.goal, ep.start_x, ep.start_y, ep.start_yaw, turn_angle=sim.turn_angle)
        assert plan is not None and plan[-1] == 0
        for action in plan[: len(plan) // 2]:
            sim.step(action)
        _same(nav, ep.goal, sim.x, sim.y, sim.yaw, turn_angle=sim.turn_angle)
        # A pose the plan did not foresee (a deduplicated state's drift): off the cell centre.
        _same(nav, ep.goal, sim.x + 0.013, sim.y - 0.021, sim.yaw + 0.2)
