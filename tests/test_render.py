"""The column ray caster against a brute-force per-pixel 3-D ray/box reference, and its conventions."""

import math

import numpy as np
import pytest

from lerobot_muvla.constants import CAMERA_HEIGHT, CATEGORY_INDEX, HFOV_DEG, MAX_DEPTH, MIN_DEPTH
from lerobot_muvla.sim.house_checks import navigable_mask
from lerobot_muvla.sim.houses import generate_house
from lerobot_muvla.sim.render import Renderer, benchmark_render
from lerobot_muvla.sim.scene import STRUCTURE, House, Room


def reference_render(house: House, width: int, height: int, x: float, y: float, yaw: float):
    """Nearest hit per pixel by intersecting every pixel's 3-D ray with every box, floor and ceiling.

    Returns (z-depth unclipped, semantic id). Written independently of the renderer: rays are built
    from the pinhole model, t is the ray parameter with unit forward component, so t is z-depth.
    """
    fx = (width / 2) / math.tan(math.radians(HFOV_DEG) / 2)
    u = (np.arange(width) + 0.5 - width / 2) / fx
    v = (np.arange(height) + 0.5 - height / 2) / fx
    uu, vv = np.meshgrid(u, v)
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    dirs = fwd[None] + uu.reshape(-1, 1) * right[None] - vv.reshape(-1, 1) * up[None]  # (P, 3)
    origin = np.array([x, y, CAMERA_HEIGHT])
    best = np.full(len(dirs), np.inf)
    sem = np.zeros(len(dirs), np.int64)
    dz = dirs[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        floor_t = np.where(dz < 0, -origin[2] / dz, np.inf)
        ceil_t = np.where(dz > 0, (house.wall_height - origin[2]) / dz, np.inf)
    best = np.minimum(floor_t, ceil_t)
    ids = np.where(house.box_category == STRUCTURE, 0, house.box_category.astype(np.int64) + 1)
    boxes = house.boxes.astype(np.float64)
    for start in range(0, len(boxes), 64):
        chunk = boxes[start : start + 64]
        t_near = np.full((len(dirs), len(chunk)), -np.inf)
        t_far = np.full((len(dirs), len(chunk)), np.inf)
        for axis in range(3):
            d = dirs[:, axis : axis + 1]
            lo, hi = chunk[None, :, axis], chunk[None, :, axis + 3]
            with np.errstate(divide="ignore", invalid="ignore"):
                ta, tb = (lo - origin[axis]) / d, (hi - origin[axis]) / d
            parallel = d == 0
            inside = (origin[axis] >= lo) & (origin[axis] <= hi)
            ta = np.where(parallel, np.where(inside, -np.inf, np.inf), ta)
            tb = np.where(parallel, np.where(inside, np.inf, -np.inf), tb)
            t_near = np.maximum(t_near, np.minimum(ta, tb))
            t_far = np.minimum(t_far, np.maximum(ta, tb))
        hit = (t_near < t_far) & (t_far > 0)
        t_hit = np.where(hit, np.maximum(t_near, 0.0), np.inf)
        j = np.argmin(t_hit, axis=1)
        t_min = t_hit[np.arange(len(dirs)), j]
        closer = t_min < best
        best = np.where(closer, t_min, best)
        sem = np.where(closer, ids[start + j], sem)
    return best.reshape(height, width), sem.reshape(height, width).astype(np.uint8)


def _poses(house: House, n: int, seed: int, aim: bool = False):
    """Poses on free floor; with aim, every other one looks at a random object's centre."""
    free = np.argwhere(navigable_mask(house))
    rng = np.random.default_rng(seed)
    objects = house.boxes[house.box_category != STRUCTURE]
    for i, (r, c) in enumerate(free[rng.integers(len(free), size=n)]):
        x, y = (c + 0.5) * 0.05, (r + 0.5) * 0.05
        yaw = float(rng.uniform(-math.pi, math.pi))
        if aim and i % 2 == 0:
            b = objects[rng.integers(len(objects))]
            yaw = math.atan2(0.5 * (b[1] + b[4]) - y, 0.5 * (b[0] + b[3]) - x)
        yield x, y, yaw


@pytest.mark.parametrize("seed", [3, 11, 27])
def test_matches_brute_force_reference(seed):
    house = generate_house(seed)
    width, height = 96, 72
    renderer = Renderer(house, width=width, height=height)
    seen = set()
    for x, y, yaw in _poses(house, 6, seed, aim=True):
        _, depth, semantic = renderer.render(x, y, yaw)
        ref_t, ref_sem = reference_render(house, width, height, x, y, yaw)
        agree = semantic == ref_sem
        assert agree.mean() >= 0.999, f"seed {seed} pose {(x, y, yaw)}: {agree.mean():.5f} semantic agreement"
        ref_depth = np.clip(ref_t, MIN_DEPTH, MAX_DEPTH)
        err = np.abs(depth.astype(np.float64) - ref_depth)[agree]
        assert err.max() < 1e-3, f"seed {seed} pose {(x, y, yaw)}: depth error {err.max():.2e} m"
        seen |= set(np.unique(semantic).tolist())
    assert len(seen - {0}) >= 2, f"the poses should see objects of several categories, saw ids {sorted(seen)}"


def _open_house(*objects: tuple[tuple[float, ...], str]) -> House:
    """A 10 m x 10 m floor with no walls and the given (box, category) objects."""
    boxes = np.array([b for b, _ in objects], np.float32).reshape(-1, 6)
    cats = np.array([CATEGORY_INDEX[c] for _, c in objects], np.int16)
    return House(
        seed=0,
        style="test",
        width=10.0,
        depth=10.0,
        wall_height=2.5,
        rooms=[Room("living_room", 0.0, 0.0, 10.0, 10.0)],
        boxes=boxes,
        box_category=cats,
        box_instance=np.arange(1, len(objects) + 1, dtype=np.int32),
        box_color=np.full((len(objects), 3), 128, np.uint8),
    )


def test_box_straight_ahead_reads_its_distance_at_the_centre_pixel():
    house = _open_house(((4.0, 4.5, 0.0, 4.5, 5.5, 2.0), "tv_monitor"))
    _, depth, semantic = Renderer(house, 128, 128).render(1.0, 5.0, 0.0)
    assert depth[64, 64] == pytest.approx(3.0, abs=1e-5)
    assert depth[63, 63] == pytest.approx(3.0, abs=1e-5)  # z-depth: the whole front face reads 3.0
    assert semantic[64, 64] == CATEGORY_INDEX["tv_monitor"] + 1
    # facing north from the south of the same box: the distance is now to its south face
    _, depth, semantic = Renderer(house, 128, 128).render(4.25, 1.5, math.pi / 2)
    assert depth[64, 64] == pytest.approx(3.0, abs=1e-5)
    assert semantic[64, 64] == CATEGORY_INDEX["tv_monitor"] + 1


def test_object_to_the_left_appears_in_the_left_half():
    house = _open_house(((4.0, 6.0, 0.0, 4.5, 6.5, 1.0), "plant"))  # north of a camera facing east
    _, _, semantic = Renderer(house, 128, 128).render(1.0, 5.0, 0.0)
    cols = np.flatnonzero((semantic == CATEGORY_INDEX["plant"] + 1).any(axis=0))
    assert len(cols) > 3
    assert cols.max() < 64
    # turning left (counter-clockwise) towards it brings it to the middle of the view
    _, _, semantic = Renderer(house, 128, 128).render(1.0, 5.0, math.atan2(1.25, 3.25))
    cols = np.flatnonzero((semantic == CATEGORY_INDEX["plant"] + 1).any(axis=0))
    assert cols.min() < 64 < cols.max()


def test_floor_depth_and_clipping_follow_the_pinhole_model():
    house = _open_house(((8.0, 0.0, 0.0, 8.5, 10.0, 2.5), "stairs"))
    height = 100
    _, depth, semantic = Renderer(house, 100, height).render(1.0, 5.0, 0.0)
    fx = 50 / math.tan(math.radians(HFOV_DEG) / 2)
    row = height - 1  # bottom row looks down the most: floor at z-depth h / slope
    expected = CAMERA_HEIGHT / ((row + 0.5 - height / 2) / fx)
    assert depth[row, 50] == pytest.approx(max(expected, MIN_DEPTH), abs=1e-5)
    assert semantic[row, 50] == 0
    assert depth.min() >= MIN_DEPTH and depth.max() <= MAX_DEPTH
    far = Renderer(house, 100, height, max_depth=10.0).render(1.0, 5.0, 0.0)[1]
    assert far[50, 50] == pytest.approx(7.0, abs=1e-5)  # the wall-high box 7 m ahead, unclipped at 10 m


def test_rendering_is_deterministic_and_depends_on_pose():
    house = generate_house(5)
    renderer = Renderer(house, 80, 64)
    x, y, yaw = next(_poses(house, 1, 0))
    a = renderer.render(x, y, yaw)
    b = Renderer(house, 80, 64).render(x, y, yaw)
    for first, second in zip(a, b, strict=True):
        np.testing.assert_array_equal(first, second)
    turned = renderer.render(x, y, yaw + 1.0)
    assert not np.array_equal(a[1], turned[1])
    rgb, depth, semantic = a
    assert rgb.dtype == np.uint8 and rgb.shape == (64, 80, 3)
    assert depth.dtype == np.float32 and depth.shape == (64, 80)
    assert semantic.dtype == np.uint8 and semantic.shape == (64, 80)
    assert rgb.std() > 5  # shading shows geometry: not a flat image


@pytest.mark.parametrize("size", [(64, 64), (640, 480), (480, 640), (100, 77)])
def test_supported_sizes_render(size):
    house = generate_house(2)
    rgb, depth, semantic = Renderer(house, *size).render(*next(_poses(house, 1, 1)))
    assert rgb.shape == (size[1], size[0], 3) and depth.shape == semantic.shape == (size[1], size[0])


@pytest.mark.parametrize(
    "size, shown",
    [
        ((32, 128), "32x128"),
        ((128, 63), "128x63"),
        ((641, 480), "641x480"),
        ((0, 128), "0x128"),
        ((128.0, 128), "128.0"),
    ],
)
def test_bad_size_is_rejected_with_its_value(size, shown):
    with pytest.raises(ValueError, match=shown):
        Renderer(generate_house(2), *size)


def test_benchmark_reports_a_rate():
    fps = benchmark_render(generate_house(2), 64, 64, 20)
    assert 0 < fps < 1e7
