import math

import numpy as np
import pytest

from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_STOP, ACTION_TURN_LEFT, AGENT_RADIUS
from lerobot_muvla.sim.episodes import Episode
from lerobot_muvla.sim.navigation import NavGrid
from lerobot_muvla.sim.simulator import ObjectNavSimulator
from lerobot_muvla.sim.world import World
from tests.scenes import open_room, wall_room


def _world(house):
    return World(house=house, nav=NavGrid(house))


def _episode(x, y, yaw=0.0, goal="chair"):
    return Episode("t_0", -1, "test", goal, x, y, yaw, 0.0)


def test_navigable_respects_agent_radius():
    nav = NavGrid(open_room())
    # Cells within the agent radius of the 0.1 m border walls are not navigable.
    assert not nav.is_navigable(0.1 + AGENT_RADIUS - 0.03, 3.0)
    assert nav.is_navigable(0.1 + AGENT_RADIUS + 0.05, 3.0)
    # The chair at (7, 3), 0.4 m wide, blocks its footprint plus the radius.
    assert not nav.is_navigable(7.0, 3.0)
    assert not nav.is_navigable(7.0 - 0.2 - AGENT_RADIUS + 0.03, 3.0)
    assert nav.is_navigable(7.0 - 0.2 - AGENT_RADIUS - 0.06, 3.0)


def test_geodesic_equals_straight_line_in_open_room():
    nav = NavGrid(open_room())
    # View points: navigable cells within 1 m of the chair's footprint (edge at x = 6.8).
    d = nav.geodesic_distance(2.0, 3.0, "chair")
    assert d == pytest.approx(6.8 - 1.0 - 2.0, abs=0.08)


def test_geodesic_goes_around_a_wall():
    nav = NavGrid(wall_room())
    x0, y0 = 2.0, 1.0
    d = nav.geodesic_distance(x0, y0, "chair")
    straight = 6.0 - 0.2 - 1.0 - x0
    assert straight == pytest.approx(2.8)
    # Around the wall's end at y = 4.9 (+ radius): up ~4 m, across, down again.
    assert d > 2 * (4.9 + AGENT_RADIUS - y0) - 1.0
    assert d > 2.5 * straight


def test_view_points_need_line_of_sight():
    # Chair 0.25 m east of the wall (x = 4.05): cells west of the wall lie within 1 m but cannot see it.
    nav = NavGrid(wall_room(chair_at=(4.5, 1.0)))
    vp = nav.view_points("chair")
    r = nav.cell_of(4.5, 1.0)[0]
    west = vp[r, : nav.cell_of(3.95, 1.0)[1]]
    east = vp[r, nav.cell_of(4.05, 1.0)[1] :]
    assert not west.any()
    assert east.any()
    assert nav.navigable[r, nav.cell_of(3.6, 1.0)[1]]  # the west cell is free floor, just not a view point


def test_distance_field_is_cached_and_inf_for_missing_category():
    nav = NavGrid(open_room())
    assert nav.distance_field("chair") is nav.distance_field("chair")
    assert math.isinf(nav.geodesic_distance(2.0, 3.0, "bed"))


def test_blocked_move_keeps_pose():
    house = open_room()
    sim = ObjectNavSimulator()
    # Facing the west wall, 0.35 m from it: one 0.25 m step would bring the body into the wall.
    sim.reset(_episode(0.1 + AGENT_RADIUS + 0.17, 3.0, math.pi), world=_world(house))
    x, y = sim.x, sim.y
    sim.step(ACTION_MOVE_FORWARD)
    assert sim.collided and (sim.x, sim.y) == (x, y) and sim.path_length == 0.0
    sim.step(ACTION_TURN_LEFT)
    assert sim.yaw == pytest.approx(-math.pi + math.radians(30))
    sim.step(ACTION_TURN_LEFT)
    sim.step(ACTION_TURN_LEFT)
    sim.step(ACTION_MOVE_FORWARD)  # now facing -y (south) ... still room to move
    assert not sim.collided and sim.path_length == pytest.approx(0.25)


def _walk(sim, n):
    for _ in range(n):
        sim.step(ACTION_MOVE_FORWARD)
        assert not sim.collided


def test_success_only_on_stop_within_radius():
    house = open_room()
    # View points start 1 m before the chair's edge (x = 6.8): the cell [5.80, 5.85). Twelve forward
    # steps of 0.25 m from x = 2.801 end at x = 5.801, just inside.
    sim = ObjectNavSimulator()
    sim.reset(_episode(2.801, 3.0), world=_world(house))
    _walk(sim, 12)
    assert sim.distance_to_goal <= 0.1
    assert sim.metrics()["success"] == 0.0  # no STOP yet
    sim.step(ACTION_STOP)
    m = sim.metrics()
    assert m["success"] == 1.0 and sim.done
    assert m["spl"] == pytest.approx(sim.start_distance / max(sim.path_length, sim.start_distance))
    with pytest.raises(RuntimeError, match="episode is over"):
        sim.step(ACTION_MOVE_FORWARD)


def test_stop_just_outside_radius_fails():
    house = open_room()
    sim = ObjectNavSimulator()
    # Stop 0.25 m short of the view points: geodesic ~0.2 m > 0.1 m.
    sim.reset(_episode(2.801, 3.0), world=_world(house))
    _walk(sim, 11)
    assert 0.1 < sim.distance_to_goal < 0.35
    sim.step(ACTION_STOP)
    m = sim.metrics()
    assert m["success"] == 0.0 and m["spl"] == 0.0
    assert 0.0 < m["soft_spl"] < 1.0


def test_step_limit_ends_episode():
    sim = ObjectNavSimulator(max_steps=5)
    sim.reset(_episode(2.0, 3.0), world=_world(open_room()))
    for _ in range(5):
        sim.step(ACTION_TURN_LEFT)
    assert sim.done and not sim.called_stop and sim.metrics()["success"] == 0.0


@pytest.mark.parametrize("bad", [4, -1, 7, 1.5])
def test_simulator_rejects_non_action_ids(bad):
    sim = ObjectNavSimulator()
    sim.reset(_episode(2.0, 3.0), world=_world(open_room()))
    with pytest.raises(ValueError, match="not a Habitat ObjectNav action"):
        sim.step(bad)


def test_gps_compass_is_relative_to_start():
    sim = ObjectNavSimulator()
    sim.reset(_episode(2.0, 3.0, yaw=math.pi / 2), world=_world(open_room()))
    sim.step(ACTION_MOVE_FORWARD)  # moves +y in the world = forward in the episode frame
    np.testing.assert_allclose(sim.gps_compass(), [0.25, 0.0, 0.0], atol=1e-6)
    sim.step(ACTION_TURN_LEFT)
    np.testing.assert_allclose(sim.gps_compass()[2], math.radians(30), atol=1e-6)
