"""Egocentric map image: heading up, left stays left, palette, arrow, sizes."""

import math

import numpy as np
import pytest

from lerobot_muvla.constants import CATEGORY_INDEX
from lerobot_muvla.data.map_config import MapConfig
from lerobot_muvla.mapping import (
    CH_CATEGORY0,
    CH_EXPLORED,
    CH_OBSTACLE,
    NUM_CHANNELS,
    PALETTE,
    EgoMapRenderer,
)
from lerobot_muvla.mapping.egomap import arrow_mask, enlarged_crop_m
from lerobot_muvla.mapping.palette import AGENT_COLOR, CATEGORY_COLORS, legend_image

M = 480


def map_with_object(pose, forward, left, category="chair", half_size=2):
    """A (K, M, M) map, explored around the agent, one square object at (forward, left) of the pose."""
    x, y, yaw = pose
    grid = np.zeros((NUM_CHANNELS, M, M), np.uint8)
    grid[CH_EXPLORED, 200:280, 200:280] = 1  # 2 m around the origin
    ox = x + forward * math.cos(yaw) - left * math.sin(yaw)
    oy = y + forward * math.sin(yaw) + left * math.cos(yaw)
    r, c = int(math.floor(oy / 0.05)) + M // 2, int(math.floor(ox / 0.05)) + M // 2
    sl = (slice(r - half_size, r + half_size + 1), slice(c - half_size, c + half_size + 1))
    grid[CH_OBSTACLE][sl] = 1
    grid[CH_CATEGORY0 + CATEGORY_INDEX[category]][sl] = 1
    return grid


def colour_centroid(img, colour):
    mask = np.all(img == np.array(colour, np.uint8), axis=-1)
    rows, cols = np.nonzero(mask)
    assert len(rows) > 0, "colour not found in the image"
    return rows.mean(), cols.mean()


@pytest.mark.parametrize("yaw", [0.0, 0.5, math.pi / 2, 2.3, math.pi, -2.0, -0.8])
def test_object_ahead_is_at_the_top_for_any_heading(yaw):
    pose = (0.4, -0.3, yaw)
    ego = EgoMapRenderer()  # 8 m crop, 128 px: 16 px per metre
    img = ego.render_map(map_with_object(pose, 2.0, 0.0), pose)
    row, col = colour_centroid(img, CATEGORY_COLORS["chair"])
    assert col == pytest.approx(64, abs=1.5)
    assert row == pytest.approx(64 - 2.0 * 16, abs=1.5)


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_left_stays_left(yaw):
    pose = (0.0, 0.0, yaw)
    img = EgoMapRenderer().render_map(map_with_object(pose, 0.0, 1.5, "bed"), pose)
    row, col = colour_centroid(img, CATEGORY_COLORS["bed"])
    assert row == pytest.approx(64, abs=1.5) and col == pytest.approx(64 - 1.5 * 16, abs=1.5)


def test_arrow_palette_and_unexplored():
    pose = (0.0, 0.0, 0.3)
    grid = map_with_object(pose, 2.0, 0.0)
    img = EgoMapRenderer().render_map(grid, pose)
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    arrow = np.all(img == np.array(AGENT_COLOR, np.uint8), axis=-1)
    rows, cols = np.nonzero(arrow)
    assert arrow.sum() > 10 and abs(cols.mean() - 64) < 1 and abs(rows.mean() - 64) < 3
    # The tip points up: the arrow is narrower in its top rows than in its bottom rows.
    widths = [np.count_nonzero(arrow[r]) for r in range(rows.min(), rows.max() + 1)]
    assert widths[0] < widths[-1]
    # Beyond the explored square (2 m around the origin) is unexplored.
    assert tuple(img[0, 0]) == tuple(PALETTE[0]) and tuple(img[5, 64]) == tuple(PALETTE[0])
    assert tuple(img[80, 64]) == tuple(PALETTE[1])


def test_palette_colours_are_distinct():
    colours = np.vstack([PALETTE, np.array(AGENT_COLOR, np.uint8)[None]]).astype(int)
    d = np.abs(colours[:, None, :] - colours[None, :, :]).sum(-1)
    np.fill_diagonal(d, 999)
    assert d.min() >= 60


def test_mapper_renderer_matches_map_renderer_and_sizes():
    from lerobot_muvla.mapping import SemanticMapper

    mapper = SemanticMapper(2)
    depth = np.full((2, 128, 128), 2.02, np.float32)
    sem = np.zeros((2, 128, 128), np.uint8)
    sem[:, 40:90, 60:70] = 4
    mapper.update(depth, sem, np.array([[0, 0, 0.2], [1, 1, -1.0]]))
    ego = EgoMapRenderer(crop_m=6.0, size=96)
    imgs = ego(mapper)
    assert imgs.shape == (2, 96, 96, 3)
    for b in range(2):
        direct = ego.render_map(mapper.map[b], mapper.trajectory(b)[-1], mapper.visited[b])
        assert np.array_equal(imgs[b], direct)
    assert arrow_mask(96).sum() > 10
    with pytest.raises(ValueError, match="pose must be"):
        ego.render_labels(mapper.labels[0], (0, 0))


def test_legend_image():
    img = legend_image()
    assert img.ndim == 3 and img.shape[2] == 3 and img.shape[0] > 19 * 18


def test_enlarged_crop_steps_by_half_the_base_crop_up_to_the_cap():
    assert enlarged_crop_m(3.0, 8.0, 32.0) == 8.0  # the 8 m crop already shows 4 m around
    assert enlarged_crop_m(4.0, 8.0, 32.0) == 8.0
    assert enlarged_crop_m(4.1, 8.0, 32.0) == 12.0
    assert enlarged_crop_m(9.5, 8.0, 32.0) == 20.0  # 2 * 9.5 = 19 -> 8 + 3 * 4
    assert enlarged_crop_m(40.0, 8.0, 32.0) == 32.0
    assert enlarged_crop_m(40.0, 8.0, 0.0) == 8.0  # 0: the fixed crop


def test_enlarging_crop_keeps_a_far_explored_object_in_view():
    """An object 9 m ahead lies outside the fixed 8 m crop; the enlarging crop grows to 20 m (its
    inscribed disc holds every explored cell) and draws it ahead at 128 / 20 px per metre."""
    pose = (0.0, 0.0, 0.0)
    grid = map_with_object(pose, 9.0, 0.0)
    grid[CH_EXPLORED, 230:250, 200:420] = 1  # explored up to 8.5 m ahead (the object lies beyond)
    fixed, enlarging = EgoMapRenderer(), EgoMapRenderer(crop_max_m=32.0)
    fixed_img = fixed.render_map(grid, pose)
    assert not np.all(fixed_img == np.array(CATEGORY_COLORS["chair"], np.uint8), axis=-1).any()
    img = enlarging.render_map(grid, pose)
    row, col = colour_centroid(img, CATEGORY_COLORS["chair"])
    assert col == pytest.approx(64, abs=1.5) and row == pytest.approx(64 - 9.0 * 128 / 20, abs=1.5)
    with pytest.raises(ValueError, match="crop_max_m"):
        EgoMapRenderer(crop_m=8.0, crop_max_m=6.0)


def test_enlarging_crop_still_draws_one_cell_walls():
    """At 32 m / 128 px a pixel spans 5 cells: the supersampling grows so a one-cell wall shows."""
    labels = np.zeros((M, M), np.uint8)
    labels[150:330, 150:330] = 1  # explored, 9 m square around the origin
    labels[150:330, 300] = 3  # a one-cell wall 3.0 m to the east (x), every row
    ego = EgoMapRenderer(crop_max_m=32.0)
    assert ego.crop_for(labels, (0.0, 0.0, 0.0)) == 16.0  # corners 6.4 m away: 2 * 6.4 -> 16
    for crop in (16.0, 32.0):
        img = ego.render_labels(labels, np.array([0.0, 0.0, math.pi / 2]), crop_m=crop)
        wall = np.all(img == PALETTE[3], axis=-1)
        rows = slice(64 - int(4 * 128 / crop), 64 + int(4 * 128 / crop))  # the wall's 9 m, less the ends
        assert wall.any(axis=1)[rows].all()  # facing +y (north), east is right: a vertical line


def test_wide_fixed_crop_still_draws_one_cell_walls():
    """A fixed 16 m crop (collect.py --map-crop-m 16) has 2.5-cell pixels: sampled like an enlarged
    crop's, a one-cell wall shows wherever it lies, not only where a pixel's centre falls on it."""
    ego = EgoMapRenderer(crop_m=16.0)
    for col in range(295, 300):  # the wall 2.75 ... 2.95 m to the east
        labels = np.zeros((M, M), np.uint8)
        labels[150:330, 150:330] = 1
        labels[150:330, col] = 3
        img = ego.render_labels(labels, np.array([0.0, 0.0, math.pi / 2]))
        wall = np.all(img == PALETTE[3], axis=-1)
        assert wall.any(axis=1)[64 - 32 : 64 + 32].all(), col


@pytest.mark.parametrize("crop_m", [0.0, -8.0])
def test_map_config_refuses_a_crop_that_is_not_positive(crop_m):
    with pytest.raises(ValueError, match="crop_m"):
        MapConfig(crop_m=crop_m)


def _ring_labels(m=400):
    """Drawing labels: explored around the agent at the map centre, an explored patch 5-7 m along +x
    (its edge a frontier beyond the 8 m crop) and a chair 5 m along +y."""
    from lerobot_muvla.mapping.projection import LABEL_CATEGORY0, LABEL_EXPLORED

    half = m // 2
    labels = np.zeros((m, m), np.uint8)
    labels[half - 20 : half + 20, half - 20 : half + 20] = LABEL_EXPLORED
    labels[half - 5 : half + 5, half + 100 : half + 140] = LABEL_EXPLORED
    labels[half + 100 : half + 104, half - 2 : half + 2] = LABEL_CATEGORY0 + CATEGORY_INDEX["chair"]
    return labels


def test_horizon_ring_shows_what_lies_beyond_the_crop_by_bearing():
    from lerobot_muvla.mapping.egomap import HORIZON_EMPTY_COLOR, HORIZON_GOAL_COLOR

    labels, ego = _ring_labels(), EgoMapRenderer(horizon_px=4)
    sides = {"top": (1, 64), "left": (64, 1), "right": (64, 126), "bottom": (126, 64)}

    def ring(yaw, goal):
        img = ego.render_labels(labels, np.array([0.0, 0.0, yaw]), goal=goal)
        return {side: tuple(int(v) for v in img[p]) for side, p in sides.items()}

    facing_x = ring(0.0, "chair")  # +x ahead, +y on the left
    assert facing_x["left"] == HORIZON_GOAL_COLOR
    assert facing_x["top"][0] == 0 and facing_x["top"][2] == 0 and facing_x["top"][1] > 200  # a near frontier
    assert facing_x["right"] == facing_x["bottom"] == HORIZON_EMPTY_COLOR
    facing_y = ring(math.pi / 2, "chair")  # the same map turned: the marks turn with the heading
    assert facing_y["top"] == HORIZON_GOAL_COLOR and facing_y["right"] == facing_x["top"]
    assert ring(0.0, None)["left"] == HORIZON_EMPTY_COLOR  # no goal marked: the chair is not shown
    # Inside the ring the image is the plain renderer's, pixel for pixel.
    inner = (slice(4, -4), slice(4, -4))
    plain = EgoMapRenderer().render_labels(labels, np.array([0.0, 0.0, 0.3]), goal="chair")
    assert np.array_equal(ego.render_labels(labels, np.array([0.0, 0.0, 0.3]), goal="chair")[inner], plain[inner])


def test_horizon_ring_fades_with_the_frontier_distance_and_ignores_specks():
    from lerobot_muvla.mapping.projection import LABEL_EXPLORED

    ego, m = EgoMapRenderer(horizon_px=4), 800
    half = m // 2

    def top_green(start_cells, rows=5, cols=40):
        """The green at the top of the ring for an explored patch start_cells ahead (+x)."""
        labels = np.zeros((m, m), np.uint8)
        labels[half - 20 : half + 20, half - 20 : half + 20] = LABEL_EXPLORED
        labels[half - rows : half + rows, half + start_cells : half + start_cells + cols] = LABEL_EXPLORED
        return int(ego.render_labels(labels, np.array([0.0, 0.0, 0.0]))[1, 64, 1])

    assert top_green(100) > top_green(200) > top_green(300) > top_green(340)  # 5, 10, 15, 17 m
    assert top_green(340) == top_green(380)  # from HORIZON_FAR_M on: the faintest green
    assert top_green(100, rows=1, cols=2) == 0  # a 2 x 2 speck is a gap in the fill, not a frontier


def test_horizon_ring_width_is_checked():
    with pytest.raises(ValueError, match="horizon_px"):
        MapConfig(horizon_px=32)  # a quarter of the 128 px image
    with pytest.raises(ValueError, match="horizon_px"):
        EgoMapRenderer(horizon_px=-1)
