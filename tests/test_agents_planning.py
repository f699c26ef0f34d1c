"""Frontier extraction and the fast-marching local planner on hand-made maps."""

import math

import numpy as np
import pytest

from lerobot_muvla.agents import planner
from lerobot_muvla.agents.frontier import extract_frontiers, frontier_mask
from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_TURN_LEFT, ACTION_TURN_RIGHT, CELL_SIZE


def _room_map():
    """40 x 60 map: columns 0..29 explored, a wall (obstacle) along row 20 from column 0 to 14,
    and one isolated unexplored cell inside the explored part (a fill gap, not a frontier)."""
    explored = np.zeros((40, 60), np.uint8)
    explored[:, :30] = 1
    obstacle = np.zeros_like(explored)
    obstacle[20, :15] = 1
    explored[5, 5] = 0
    return explored, obstacle


def test_frontier_cells_are_free_explored_cells_beside_unexplored_ones():
    explored, obstacle = _room_map()
    mask = frontier_mask(explored, obstacle)
    # The boundary column 29 (beside unexplored column 30), minus nothing: 40 cells.
    assert mask[:, 29].all()
    # The gap at (5, 5) makes its 4 neighbours frontier cells too; nothing else is.
    assert mask[4, 5] and mask[6, 5] and mask[5, 4] and mask[5, 6]
    assert mask.sum() == 40 + 4
    # Obstacle cells are never frontier cells, even beside unexplored space.
    explored2 = explored.copy()
    explored2[19, :15] = 0
    assert not frontier_mask(explored2, obstacle)[20, :15].any()


def test_frontiers_cluster_and_drop_tiny_clusters():
    explored, obstacle = _room_map()
    frontiers = extract_frontiers(explored, obstacle, min_cells=10)
    assert len(frontiers) == 1  # the 4-cell gap cluster is dropped
    f = frontiers[0]
    assert f.size == 40
    assert f.centroid == pytest.approx((19.5, 29.0))
    assert set(f.cells[:, 1].tolist()) == {29}
    # With min_cells 1 the gap's ring is its own cluster (4 diagonal neighbours are 8-connected).
    assert sorted(fr.size for fr in extract_frontiers(explored, obstacle, min_cells=1)) == [4, 40]


def test_frontier_restricted_to_traversible_cells():
    explored, obstacle = _room_map()
    trav = np.ones(explored.shape, bool)
    trav[:10] = False  # e.g. too close to a wall for the agent
    (f,) = extract_frontiers(explored, obstacle, traversible=trav, min_cells=10)
    assert f.size == 30 and f.cells[:, 0].min() == 10


def test_dilation_uses_the_radius_and_clears_the_agent():
    obstacle = np.zeros((21, 21), np.uint8)
    obstacle[10, 10] = 1
    trav = planner.traversible_map(obstacle, 3.0)
    assert not trav[10, 13] and trav[10, 14] and not trav[12, 12] and trav[13, 13]
    cleared = planner.traversible_map(obstacle, 3.0, clear_at=(10, 12))
    assert cleared[10, 10] and cleared[10, 12]


def test_fast_marching_distance_matches_open_space_and_goes_around_a_wall():
    trav = np.ones((60, 60), bool)
    d = planner.distance_from(trav, (30, 10))
    assert d[30, 10] == 0.0
    assert d[30, 50] == pytest.approx(40.0, abs=0.6)
    assert d[0, 10] == pytest.approx(30.0, abs=0.6)
    # A wall at column 30 from row 0 to 49: the way to (10, 50) passes its end at row 50.
    trav[:50, 30] = False
    d = planner.distance_from(trav, (10, 10))
    around = math.hypot(50 - 10, 30 - 10) + math.hypot(50 - 10, 50 - 30)
    assert d[10, 50] == pytest.approx(around, rel=0.05)  # first-order fast marching: a few % long
    assert np.isinf(d[20, 30])  # blocked cells are inf
    # A sealed-off pocket is unreachable.
    trav[55:, 55:] = False
    trav[58, 58] = True
    assert np.isinf(planner.distance_from(trav, (10, 10))[58, 58])


def test_coarse_field_path_runs_from_agent_to_goal_through_free_cells():
    trav = np.ones((80, 80), bool)
    trav[:60, 40:42] = False
    field = planner.AgentField(trav, (10, 10), scale=2)
    assert field.at(np.array([10]), np.array([70]))[0] > 2 * 50  # must detour below the wall
    path = field.path_to(10, 70)
    assert np.hypot(*(path[0] - (10.5, 10.5))) <= 1.5
    assert np.hypot(*(path[-1] - (10.5, 70.5))) <= 1.5
    cells = np.floor(path).astype(int)
    assert trav[cells[:, 0], cells[:, 1]].all()
    assert cells[:, 0].max() >= 60  # it went around the wall's end
    steps = np.hypot(*np.diff(path, axis=0).T)
    assert steps.max() <= 2 * math.sqrt(2) + 1e-9  # 8-connected coarse steps


def _drive(trav, body_free, start, yaw, goal, max_steps=400):
    """A robot with Habitat's actions (0.25 m = 5 cells, 30 deg) following the planner; every
    forward segment must keep its body (body_free: cells its centre may occupy) off the wall."""
    r, c = start
    field = planner.AgentField(trav, (int(r), int(c)), scale=2)
    path = field.path_to(*goal)
    idx = 0
    for step in range(max_steps):
        if math.hypot(goal[0] + 0.5 - r, goal[1] + 0.5 - c) < 5:
            return step, (r, c)
        seg = path[idx : idx + 40]
        idx += int(np.argmin(((seg - (r, c)) ** 2).sum(1)))
        i = planner.lookahead_index(path, idx, trav, r, c, 20.0)
        tr, tc = path[min(max(i, idx + 1), len(path) - 1)]
        action = planner.steer(tr - r, tc - c, yaw, math.radians(16))
        if action == ACTION_MOVE_FORWARD:
            nr, nc = r + 5 * math.sin(yaw), c + 5 * math.cos(yaw)
            assert planner.line_is_free(body_free, r, c, nr, nc), f"collision at step {step}"
            r, c = nr, nc
        elif action == ACTION_TURN_LEFT:
            yaw += math.radians(30)
        else:
            assert action == ACTION_TURN_RIGHT
            yaw -= math.radians(30)
    raise AssertionError("goal not reached")


def test_steering_reaches_a_goal_around_a_wall():
    obstacle = np.zeros((100, 100), np.uint8)
    obstacle[:70, 50] = 1  # wall with a gap below row 70
    trav = planner.traversible_map(obstacle, 4.6)  # radius 0.18 m + 5 cm margin, in 5 cm cells
    body_free = planner.traversible_map(obstacle, 3.6)
    steps, _ = _drive(trav, body_free, (20.5, 20.5), 0.0, (20, 80))
    # Straight-line 60 cells = 12 forward steps; around the wall ~2 x 60 cells + turns.
    assert 20 < steps < 60


def test_steer_turns_towards_the_target():
    assert planner.steer(0.0, 10.0, 0.0, math.radians(16)) == ACTION_MOVE_FORWARD
    assert planner.steer(10.0, 0.0, 0.0, math.radians(16)) == ACTION_TURN_LEFT  # +row = +y = left
    assert planner.steer(-10.0, 0.0, 0.0, math.radians(16)) == ACTION_TURN_RIGHT
    assert planner.steer(-10.0, -10.0, math.pi, math.radians(16)) == ACTION_TURN_LEFT


def test_lattice_search_threads_a_gap_and_knows_when_there_is_none():
    from lerobot_muvla.agents.lattice import lattice_actions

    free = np.ones((60, 60), bool)
    free[30, :] = False
    free[30, 40:43] = True  # a 3-cell gap in a wall across the map
    start_yaw = math.radians(10)  # headings 10 + 30k deg: 100 deg crosses the wall almost square
    actions = lattice_actions(free, 20.5, 20.5, start_yaw, 45.0, 41.5, 2.0, 5.0, math.radians(30))
    assert actions is not None and ACTION_MOVE_FORWARD in actions
    # Replay: every forward segment stays in free cells and the end is at the goal.
    r, c, yaw = 20.5, 20.5, start_yaw
    for a in actions:
        if a == ACTION_MOVE_FORWARD:
            nr, nc = r + 5 * math.sin(yaw), c + 5 * math.cos(yaw)
            assert planner.line_is_free(free, r, c, nr, nc)
            r, c = nr, nc
        else:
            yaw += math.radians(30) if a == ACTION_TURN_LEFT else -math.radians(30)
    assert math.hypot(r - 45.0, c - 41.5) <= 2.0
    free[30, 40:43] = False
    assert lattice_actions(free, 20.5, 20.5, start_yaw, 45.0, 41.5, 2.0, 5.0, math.radians(30)) is None


def test_lattice_search_never_repeats_a_known_blocked_move():
    from lerobot_muvla.agents.lattice import lattice_actions

    free = np.ones((60, 60), bool)  # the map shows nothing ahead, yet this move was blocked
    args = (free, 30.5, 10.5, 0.0, 30.5, 45.5, 2.0, 5.0, math.radians(30))
    assert lattice_actions(*args)[0] == ACTION_MOVE_FORWARD  # straight ahead
    actions = lattice_actions(*args, blocked=[(30.5, 10.5, 0.0)])
    assert actions is not None and actions[0] != ACTION_MOVE_FORWARD  # turns first
    # The block is of that pose and heading only: from a pose 5 cells on the move is allowed.
    assert lattice_actions(*args, blocked=[(30.5, 15.5, 0.0)])[0] == ACTION_MOVE_FORWARD


def test_coarse_all_and_cached_disk_match_their_plain_versions():
    """The explorer's fast paths (planner.coarse_all, the cached disk) are the plain computations."""
    rng = np.random.default_rng(3)
    for h, w, s in [(7, 9, 2), (8, 8, 2), (13, 10, 3), (1, 1, 2)]:
        mask = rng.random((h, w)) < 0.8
        hh, ww = -(-h // s), -(-w // s)
        padded = np.zeros((hh * s, ww * s), bool)
        padded[:h, :w] = mask
        assert np.array_equal(planner.coarse_all(mask, s), padded.reshape(hh, s, ww, s).all(axis=(1, 3)))
    for radius in (0.0, 3.6, 4.6, 0.75 / 0.05):
        r = math.ceil(radius)
        yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
        assert np.array_equal(planner.disk(radius), (xx**2 + yy**2) <= radius**2 + 1e-9)
        assert planner.disk(radius) is planner.disk(radius) and not planner.disk(radius).flags.writeable


def _object_target_full_window(agent, goal, trav, field, origin):
    """The explorer's object target as it was computed before the view points were cropped to the
    goal's box and shared between planning levels (the reference for the test below)."""
    import cv2
    from scipy import ndimage

    from lerobot_muvla.agents.explorer import _grow
    from lerobot_muvla.agents.layers import filter_visible

    near = cv2.dilate(goal.astype(np.uint8), planner.disk(agent.config.approach_radius_m / CELL_SIZE)) > 0
    near &= trav
    if not near.any():
        return None
    _, (nearest_r, nearest_c) = ndimage.distance_transform_edt(~goal, return_indices=True)
    w0, v0 = origin
    view = agent.view_blockers[w0 : w0 + goal.shape[0], v0 : v0 + goal.shape[1]]
    blockers = _grow(view, agent.config.blocker_growth_cells)
    rows, cols = np.nonzero(filter_visible(near, nearest_r, nearest_c, blockers))
    if agent.blacklist:
        keep = agent._far_from_blacklist(rows + w0, cols + v0)
        rows, cols = rows[keep], cols[keep]
    if len(rows) == 0:
        return None
    d = field.at(rows, cols)
    i = int(np.argmin(d))
    return None if not np.isfinite(d[i]) else ("object", (int(rows[i]), int(cols[i])))


def test_cropped_view_points_choose_the_full_window_object_target():
    """Random goal cells, walls, view blockers and blacklists: the cropped, level-shared view points
    give the very target the full-window computation gave, on every planning level."""
    from lerobot_muvla.agents.explorer import ExplorerAgent, _LazyViewPoints

    rng = np.random.default_rng(0)
    agent = ExplorerAgent()
    agent.view_blockers = np.zeros((120, 130), np.uint8)
    same = 0
    for trial in range(60):
        h, w = int(rng.integers(30, 100)), int(rng.integers(30, 110))
        origin = (int(rng.integers(0, 120 - h + 1)), int(rng.integers(0, 130 - w + 1)))
        agent.view_blockers[:] = rng.random(agent.view_blockers.shape) < 0.03
        goal = np.zeros((h, w), bool)
        for _ in range(int(rng.integers(1, 4))):
            r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
            goal[r : r + int(rng.integers(1, 6)), c : c + int(rng.integers(1, 6))] = True
        obstacle = (rng.random((h, w)) < 0.02).astype(np.uint8)
        spot = (origin[0] + int(rng.integers(0, h)), origin[1] + int(rng.integers(0, w)))
        agent.blacklist = [spot] if trial % 2 else []
        views = _LazyViewPoints(agent, goal, origin)
        a = (h // 2, w // 2)
        for radius in (4.6, 3.6, 1.6):
            trav = planner.traversible_map(obstacle, radius, clear_at=a)
            field = planner.AgentField(trav, a, 2)
            expected = _object_target_full_window(agent, goal, trav, field, origin)
            assert agent._object_target(views, trav, field) == expected
            same += expected is not None
    assert same > 50  # most cases have a target to agree on
