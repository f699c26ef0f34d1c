import math

import pytest

from lerobot_muvla.sim import metrics


def test_success_needs_stop_and_radius():
    assert metrics.is_success(True, 0.0)
    assert metrics.is_success(True, 0.1)
    assert not metrics.is_success(True, 0.1001)
    assert not metrics.is_success(False, 0.0)


def test_spl_hand_cases():
    assert metrics.spl(True, 5.0, 5.0) == 1.0
    assert metrics.spl(True, 5.0, 10.0) == 0.5
    # A path shorter than the geodesic (quantisation) is capped at 1.
    assert metrics.spl(True, 5.0, 4.0) == 1.0
    assert metrics.spl(False, 5.0, 5.0) == 0.0


def test_soft_spl_hand_cases():
    # Halfway there along an efficient path: progress 0.5, efficiency 1.
    assert metrics.soft_spl(2.5, 5.0, 2.5) == pytest.approx(0.5)
    # Moved away from the goal: progress floored at 0.
    assert metrics.soft_spl(7.0, 5.0, 3.0) == 0.0
    # Reached the goal with a path twice the geodesic.
    assert metrics.soft_spl(0.0, 5.0, 10.0) == pytest.approx(0.5)


def test_aggregate_means():
    rows = [
        {"success": 1.0, "spl": 0.8, "soft_spl": 0.9, "distance_to_goal": 0.0},
        {"success": 0.0, "spl": 0.0, "soft_spl": 0.3, "distance_to_goal": 4.0},
    ]
    out = metrics.aggregate(rows)
    assert out == {
        "success": 0.5,
        "spl": 0.4,
        "soft_spl": pytest.approx(0.6),
        "distance_to_goal": 2.0,
        "n_episodes": 2,
    }
    assert math.isnan(metrics.aggregate([])["spl"])


def test_success_counts_the_cells_exactly_at_the_success_distance():
    """Why <= and not habitat-lab's <: on the 5 cm grid some floor lies exactly 0.10 m from a view
    point (sim/metrics.py, is_success); those stops succeed."""
    import numpy as np

    from lerobot_muvla.constants import SUCCESS_DISTANCE
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file
    from lerobot_muvla.sim.simulator import ObjectNavSimulator

    episode = load_episodes(pinned_episode_file("val"))[10]
    sim = ObjectNavSimulator()
    sim.reset(episode)
    field = sim.world.nav.distance_field(episode.goal)
    at_boundary = np.flatnonzero(field == SUCCESS_DISTANCE)
    assert at_boundary.size > 0
    assert metrics.is_success(True, float(field.flat[at_boundary[0]]))
    assert not metrics.is_success(True, float(np.nextafter(SUCCESS_DISTANCE, 1.0)))
