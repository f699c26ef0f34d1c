"""Map accuracy against the house's ground truth, on real renders, and the test trajectories."""

import math

import numpy as np
import pytest

from lerobot_muvla.constants import ACTION_STOP, CATEGORY_INDEX, FORWARD_STEP
from lerobot_muvla.mapping.accuracy import evaluate_episode, ground_truth, iou, map_accuracy, visible_area
from lerobot_muvla.mapping.trajectories import GridAgent, goal_directed_walk, navigable_grid, random_walk
from lerobot_muvla.sim.scene import STRUCTURE, House, Room, category_map, footprint_mask, interior_mask


def box_house() -> House:
    """One 6 x 5 m room with walls, a bed, a table, a chair, a towel above the band."""
    t, h = 0.1, 2.5
    boxes = [
        (0, 0, 0, 6, t, h),
        (0, 5 - t, 0, 6, 5, h),
        (0, 0, 0, t, 5, h),
        (6 - t, 0, 0, 6, 5, h),
        (4.0, 3.0, 0.0, 5.9, 4.9, 0.5),  # bed
        (1.0, 3.5, 0.70, 2.2, 4.3, 0.75),  # table top (no legs)
        (2.5, 0.5, 0.0, 2.95, 0.95, 0.45),  # chair seat
        (2.5, 0.5, 0.45, 2.55, 0.95, 0.9),  # chair back
        (5.85, 1.0, 0.95, 5.9, 1.5, 1.4),  # towel on the wall, above the band
    ]
    cats = (
        [STRUCTURE] * 4
        + [CATEGORY_INDEX["bed"], CATEGORY_INDEX["table"]]
        + [CATEGORY_INDEX["chair"]] * 2
        + [CATEGORY_INDEX["towel"]]
    )
    inst = [0, 0, 0, 0, 1, 2, 3, 3, 4]
    rng = np.random.default_rng(0)
    return House(
        seed=0,
        style="test",
        width=6.0,
        depth=5.0,
        wall_height=h,
        rooms=[Room("living_room", t, t, 6 - t, 5 - t)],
        boxes=np.array(boxes, np.float32),
        box_category=np.array(cats, np.int16),
        box_instance=np.array(inst, np.int32),
        box_color=rng.integers(0, 255, (len(boxes), 3)).astype(np.uint8),
    )


def spin_and_walk(start, turns=12, forward=6, turn_deg=30.0):
    """World poses: turn in place, then walk forward."""
    x, y, yaw = start
    poses = [start]
    for _ in range(turns):
        yaw += math.radians(turn_deg)
        poses.append((x, y, yaw))
    for _ in range(forward):
        x, y = x + FORWARD_STEP * math.cos(yaw), y + FORWARD_STEP * math.sin(yaw)
        poses.append((x, y, yaw))
    return np.array(poses)


def test_ground_truth_matches_scene_helpers_at_aligned_start():
    house = box_house()
    start = (1.0, 1.5, 0.0)  # cell-aligned: map col c <-> world col c - 240 + 20, row r <-> r - 240 + 30
    gt = ground_truth(house, start)
    rows, cols = house.grid_shape()
    sl = (slice(240 - 30, 240 - 30 + rows), slice(240 - 20, 240 - 20 + cols))
    assert np.array_equal(gt.interior[sl], interior_mask(house))
    assert np.array_equal(gt.obstacle[sl], footprint_mask(house, 0.25, 0.89))
    assert np.array_equal(gt.categories[:, sl[0], sl[1]], category_map(house, 0.25, 0.89))
    assert gt.obstacle.sum() == footprint_mask(house, 0.25, 0.89).sum()  # nothing outside the window
    assert not gt.categories[CATEGORY_INDEX["towel"]].any()  # above the band


def test_ground_truth_rotates_with_start_yaw():
    house = box_house()
    gt = ground_truth(house, (3.0, 2.0, math.pi / 2))  # facing +y: world +y is episode +x
    # The bed (world x 4..5.9, y 3..4.9) is ahead-right: episode x = y - 2 in [1, 2.9], y = 3 - x in [-2.9, -1].
    rows, cols = np.nonzero(gt.categories[CATEGORY_INDEX["bed"]])
    xs, ys = (cols - 240 + 0.5) * 0.05, (rows - 240 + 0.5) * 0.05
    assert xs.min() == pytest.approx(1.025, abs=0.03) and xs.max() == pytest.approx(2.875, abs=0.03)
    assert ys.min() == pytest.approx(-2.875, abs=0.03) and ys.max() == pytest.approx(-1.025, abs=0.03)


@pytest.mark.parametrize("yaw0", [0.0, 0.4, -2.2])
def test_real_render_accuracy(yaw0):
    house = box_house()
    # Start on a cell centre, as the simulator's starts are: with an axis-aligned start on a cell
    # corner, faces fall exactly on cell boundaries and float rounding picks the side.
    poses = spin_and_walk((2.025, 2.025, yaw0), forward=4)
    r = evaluate_episode(house, poses)
    assert r["explored_iou"] > 0.93
    assert r["obstacle_iou"] > 0.9 and r["obstacle_precision"] > 0.98
    assert r["category_precision"] > 0.98
    assert r["seen_instances"] == 3 and r["category_recall"] == 1.0  # bed, table, chair; not the towel
    assert set(r["per_category"]) == {"bed", "table", "chair"}


def test_accuracy_can_fail():
    house = box_house()
    poses = spin_and_walk((2.0, 2.0, 0.3), forward=4)
    r = evaluate_episode(house, poses)
    good = map_accuracy(r["mapper"].map[0], r["ground_truth"], r["visible"], r["surfaces_seen"])
    mirrored = r["mapper"].map[0][:, ::-1, :]  # y flipped: what a left/right sign error would give
    bad = map_accuracy(mirrored, r["ground_truth"], r["visible"], r["surfaces_seen"])
    shifted = np.roll(r["mapper"].map[0], (6, 6), axis=(1, 2))  # 30 cm off in x and y
    off = map_accuracy(shifted, r["ground_truth"], r["visible"], r["surfaces_seen"])
    assert good["obstacle_iou"] > 0.9
    assert bad["obstacle_iou"] < 0.3 and bad["explored_iou"] < 0.7 and bad["category_precision"] < 0.5
    assert off["obstacle_iou"] < 0.5 and off["obstacle_precision"] < 0.7
    assert iou(np.zeros(3, bool), np.zeros(3, bool)) == 1.0


def test_visible_area_stops_at_walls():
    house = box_house()
    gt = ground_truth(house, (3.0, 2.5, 0.0))
    vis = visible_area(gt, np.array([[0.0, 0.0, 0.0]]))
    # Ahead is the wall at world x = 5.9, episode x = 2.9: seen up to it, nothing beyond.
    assert vis[240, 240:297].all() and not vis[240, 300:].any()
    assert not vis[240, :238].any()  # behind the camera


def test_random_walk_stays_navigable():
    house = box_house()
    nav = navigable_grid(house)
    poses, actions = random_walk(house, 200, seed=1, navigable=nav)
    agent = GridAgent(nav)
    assert len(poses) == 201 and len(actions) == 200
    assert all(agent.free(x, y) for x, y, _ in poses)
    moves = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert np.all((np.abs(moves - FORWARD_STEP) < 1e-9) | (moves < 1e-9))
    assert np.count_nonzero(moves > 0) > 40  # it explores: a fifth of its steps move it (47 here)
    assert np.array_equal(random_walk(house, 50, seed=1, navigable=nav)[0], poses[:51])


def test_goal_directed_walk_reaches_far_target():
    house = box_house()
    nav = navigable_grid(house)
    poses, actions = goal_directed_walk(house, seed=2, navigable=nav)
    assert actions[-1] == ACTION_STOP and len(actions) < 200
    travelled = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    assert travelled > 2.0
    agent = GridAgent(nav)
    assert all(agent.free(x, y) for x, y, _ in poses)


def test_generated_house_episode():
    from lerobot_muvla.sim.houses import generate_house

    house = generate_house(3)
    poses, _ = goal_directed_walk(house, seed=3, max_steps=120)
    r = evaluate_episode(house, poses)
    assert r["explored_iou"] > 0.9 and r["obstacle_precision"] > 0.97 and r["obstacle_iou"] > 0.8
    assert r["category_precision"] > 0.97 and r["category_recall"] > 0.8
