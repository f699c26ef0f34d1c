"""SemanticMapper: projection geometry, orientation, input checks, per-env reset, batching."""

import math

import numpy as np
import pytest

from lerobot_muvla.constants import CAMERA_HEIGHT, HFOV_DEG, MAX_DEPTH
from lerobot_muvla.mapping import (
    CH_CATEGORY0,
    CH_EXPLORED,
    CH_OBSTACLE,
    NUM_CHANNELS,
    SemanticMapper,
    cell_to_pose,
    episode_to_world,
    pose_to_cell,
    world_to_episode,
)

H = W = 128
F = (W / 2) / math.tan(math.radians(HFOV_DEG) / 2)


def expected_wall_cells(depth_m, pose, rows=None, m=480, cell=0.05):
    """Independent pinhole maths: the cells of a fronto-parallel wall's band pixels."""
    x, y, yaw = pose
    rows = range(H) if rows is None else rows
    cells = set()
    for i in rows:
        z = CAMERA_HEIGHT + (H / 2 - (i + 0.5)) / F * depth_m
        if not 0.25 <= z <= 0.89:
            continue
        for j in range(W):
            left = -((j + 0.5) - W / 2) / F * depth_m
            px = x + depth_m * math.cos(yaw) - left * math.sin(yaw)
            py = y + depth_m * math.sin(yaw) + left * math.cos(yaw)
            cells.add((int(math.floor(py / cell)) + m // 2, int(math.floor(px / cell)) + m // 2))
    return cells


def obstacle_cells(mapper, b=0):
    return {tuple(rc) for rc in np.argwhere(mapper.map[b, CH_OBSTACLE] > 0)}


def test_wall_straight_ahead_lands_in_one_column():
    mapper = SemanticMapper(1)
    mapper.update(np.full((H, W), 2.02, np.float32), np.zeros((H, W), np.uint8), (0.0, 0.0, 0.0))
    cells = obstacle_cells(mapper)
    assert cells == expected_wall_cells(2.02, (0.0, 0.0, 0.0))
    cols = {c for _, c in cells}
    assert cols == {240 + 40}  # x = 2.02 m -> col M/2 + floor(2.02 / 0.05)
    rows = sorted(r for r, _ in cells)
    half_width = 2.02 * math.tan(math.radians(HFOV_DEG) / 2)  # ~1.66 m each side
    assert rows[0] == 240 + math.floor(-half_width * (W / 2 - 0.5) / (W / 2) / 0.05)
    assert rows[-1] == 240 + math.floor(half_width * (W / 2 - 0.5) / (W / 2) / 0.05)
    # Free space between the camera and the wall is explored, behind the wall is not.
    assert mapper.map[0, CH_EXPLORED, 240, 241:280].all()
    assert not mapper.map[0, CH_EXPLORED, 240, 282:].any()


def test_wall_after_rotation_and_translation():
    pose = (1.0, -0.5, math.pi / 2)  # facing +y: the wall is at y = 1.52, spread along x
    mapper = SemanticMapper(1)
    mapper.update(np.full((H, W), 2.02, np.float32), None, pose)
    cells = obstacle_cells(mapper)
    assert cells == expected_wall_cells(2.02, pose)
    assert {r for r, _ in cells} == {240 + 30}


def test_height_band_excludes_rows_above_and_below():
    z = CAMERA_HEIGHT + (H / 2 - (np.arange(H) + 0.5)) / F * 2.02
    above = np.where((z > 0.89)[:, None], 2.02, MAX_DEPTH).astype(np.float32) * np.ones((1, W), np.float32)
    below = np.where((z < 0.25)[:, None], 2.02, MAX_DEPTH).astype(np.float32) * np.ones((1, W), np.float32)
    band = np.where(((z >= 0.25) & (z <= 0.89))[:, None], 2.02, MAX_DEPTH).astype(np.float32) * np.ones(
        (1, W)
    )
    for depth, n_expected in ((above, 0), (below, 0)):
        mapper = SemanticMapper(1)
        mapper.update(depth, np.full((H, W), 3, np.uint8), (0, 0, 0))
        assert mapper.map[0, CH_OBSTACLE].sum() == n_expected
        assert mapper.map[0, CH_CATEGORY0:].sum() == 0
    mapper = SemanticMapper(1)
    mapper.update(band.astype(np.float32), np.full((H, W), 3, np.uint8), (0, 0, 0))
    assert obstacle_cells(mapper) == expected_wall_cells(2.02, (0, 0, 0))
    # Semantic id 3 = category index 2 (plant) on exactly the obstacle cells.
    plant = {tuple(rc) for rc in np.argwhere(mapper.map[0, CH_CATEGORY0 + 2] > 0)}
    assert plant == obstacle_cells(mapper)


def test_max_depth_is_not_an_obstacle_but_min_depth_neither():
    for value in (MAX_DEPTH, 0.5):
        mapper = SemanticMapper(1)
        mapper.update(np.full((H, W), value, np.float32), np.ones((H, W), np.uint8), (0, 0, 0))
        assert mapper.map[0, CH_OBSTACLE].sum() == 0
        assert mapper.map[0, CH_CATEGORY0:].sum() == 0
    # Nothing within range at the horizon: the band is clear up to the range limit, so explored.
    mapper = SemanticMapper(1)
    mapper.update(np.full((H, W), MAX_DEPTH, np.float32), None, (0, 0, 0))
    assert mapper.map[0, CH_EXPLORED, 240, 240 : 240 + 95].all()


def test_semantic_right_half_maps_to_negative_y():
    depth = np.full((H, W), 2.02, np.float32)
    sem = np.zeros((H, W), np.uint8)
    sem[:, W // 2 :] = 1  # chair on the right half of the image
    mapper = SemanticMapper(1)
    mapper.update(depth, sem, (0, 0, 0))
    rows = np.argwhere(mapper.map[0, CH_CATEGORY0 + 0])[:, 0]
    assert len(rows) > 0 and rows.max() < 240  # right of the agent = negative y = rows below M/2


def test_pose_cell_conversions_round_trip():
    r, c = pose_to_cell(np.array([0.0, 0.049, -0.001, 2.02]), np.array([0.0, 0.0, 0.0, -1.0]))
    assert r.tolist() == [240, 240, 240, 220] and c.tolist() == [240, 240, 239, 280]
    x, y = cell_to_pose(240, 280)
    assert x == pytest.approx(2.025) and y == pytest.approx(0.025)
    start = (3.0, 4.0, 1.0)
    ex, ey, eyaw = world_to_episode(3.0 + math.cos(1.0), 4.0 + math.sin(1.0), 1.5, start)
    assert (ex, ey, eyaw) == pytest.approx((1.0, 0.0, 0.5))
    assert episode_to_world(ex, ey, eyaw, start) == pytest.approx(
        (3.0 + math.cos(1.0), 4.0 + math.sin(1.0), 1.5)
    )


def test_bad_inputs_raise_clear_errors():
    mapper = SemanticMapper(2)
    good = np.full((2, H, W), 2.0, np.float32)
    with pytest.raises(ValueError, match=r"depth must have shape .*\(128, 128\).*got \(2, 64, 64\)"):
        mapper.update(np.ones((2, 64, 64), np.float32), None, np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"depth must have shape"):
        mapper.update(np.ones((H,), np.float32), None, np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"pose must be \(x, y, yaw\) of length 3.*\(2, 2\)"):
        mapper.update(good, None, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"pose has batch size 1"):
        mapper.update(good, None, np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"semantic must have the same shape as depth"):
        mapper.update(good, np.zeros((2, H, W - 1), np.uint8), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"semantic ids must lie in 0..15"):
        mapper.update(good, np.full((2, H, W), 16, np.uint8), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"depth has batch size 2 but 1"):
        mapper.update(good, None, np.zeros((1, 3)), env_ids=[1])
    with pytest.raises(ValueError, match=r"env id 5 out of range"):
        mapper.reset(5)


def test_per_env_reset_and_batch_equals_single():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.6, 4.5, (2, H, W)).astype(np.float32)
    sem = rng.integers(0, 16, (2, H, W)).astype(np.uint8)
    pose = np.array([[0.0, 0.0, 0.3], [1.0, -2.0, -1.2]])
    batched = SemanticMapper(2)
    batched.update(depth, sem, pose)
    for b in range(2):
        single = SemanticMapper(1)
        single.update(depth[b], sem[b], pose[b])
        assert np.array_equal(batched.map[b], single.map[0])
    assert batched.map.shape == (2, NUM_CHANNELS, 480, 480) and batched.map.dtype == np.uint8
    kept = batched.map[1].copy()
    batched.reset(0)
    assert batched.map[0].sum() == 0 and batched.visited[0].sum() == 0 and batched.labels[0].sum() == 0
    assert batched.num_steps(0) == 0 and batched.num_steps(1) == 1
    assert np.array_equal(batched.map[1], kept)
    # A subset update touches only the named environment.
    batched.update(depth[:1], sem[:1], pose[:1], env_ids=[0])
    assert batched.map[0].sum() > 0 and np.array_equal(batched.map[1], kept)


def test_trajectory_and_visited_layer():
    mapper = SemanticMapper(1)
    depth = np.full((H, W), 3.0, np.float32)
    for k in range(5):
        mapper.update(depth, None, (0.25 * k, 0.0, 0.0))
    traj = mapper.trajectory(0)
    assert traj.shape == (5, 3) and traj[-1, 0] == pytest.approx(1.0)
    assert mapper.visited[0, 240, 240:261].all() and mapper.visited[0].sum() == 21
    assert mapper.agent_cell(0) == (240, 260)
