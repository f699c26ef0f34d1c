"""Procedural houses: determinism, sizes, doorways, navigability, furniture realism and colours."""

import dataclasses
from collections import Counter

import cv2
import numpy as np
import pytest

from lerobot_muvla.constants import AGENT_HEIGHT, AGENT_RADIUS, CATEGORIES, GOAL_CATEGORIES
from lerobot_muvla.sim import houses
from lerobot_muvla.sim.house_checks import (
    check_navigability,
    label_components,
    navigable_mask,
    room_index_grid,
)
from lerobot_muvla.sim.house_objects import CATEGORY_PALETTES
from lerobot_muvla.sim.houses import STYLES, generate_house
from lerobot_muvla.sim.scene import STRUCTURE, footprint_mask, interior_mask

SEEDS = range(30)


@pytest.fixture(scope="module")
def sample():
    return [generate_house(s) for s in SEEDS]


def _instances(house):
    """(instance id, category name, bounding box (6,), room kind of its centre) per object."""
    rooms = room_index_grid(house)
    out = []
    for inst in np.unique(house.box_instance[house.box_instance > 0]):
        sel = house.box_instance == inst
        b = house.boxes[sel]
        bbox = np.concatenate([b[:, :3].min(0), b[:, 3:].max(0)])
        cx, cy = 0.5 * (bbox[0] + bbox[3]), 0.5 * (bbox[1] + bbox[4])
        kind = house.rooms[rooms[int(cy / 0.05), int(cx / 0.05)]].kind
        out.append((int(inst), CATEGORIES[int(house.box_category[sel][0])], bbox, kind))
    return out


def test_same_seed_same_house_and_different_seeds_differ():
    a, b = generate_house(123), generate_house(123)
    for name in ("boxes", "box_category", "box_instance", "box_color", "room_floor_color", "ceiling_color"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.rooms == b.rooms and a.doors == b.doors and a.wall_height == b.wall_height
    c = generate_house(124)
    assert (a.width, a.depth, len(a.boxes)) != (c.width, c.depth, len(c.boxes))
    assert generate_house(123, "default").boxes.tobytes() == a.boxes.tobytes()


def test_unknown_style_is_rejected_by_name():
    with pytest.raises(ValueError, match="'mansion'"):
        generate_house(0, "mansion")


def test_a_registered_style_changes_the_distribution(monkeypatch):
    small = dataclasses.replace(STYLES["default"], name="small", area_range=(60.0, 70.0), max_rooms=5)
    monkeypatch.setitem(houses.STYLES, "small", small)
    areas = [generate_house(s, "small").area for s in range(5)]
    assert all(55.0 <= a <= 75.0 for a in areas), areas
    assert all(len(generate_house(s, "small").rooms) <= 5 for s in range(5))


def test_area_and_room_counts_in_range(sample):
    areas = np.array([h.area for h in sample])
    counts = np.array([len(h.rooms) for h in sample])
    assert areas.min() >= 60 and areas.max() <= 250, (areas.min(), areas.max())
    assert areas.max() - areas.min() > 80, "houses should range from small to large"
    assert counts.min() >= 4 and counts.max() <= 12
    assert len(set(counts.tolist())) >= 5, "room counts should vary"
    for h in sample:
        assert h.area == pytest.approx(h.width * h.depth, abs=1e-6), "rooms tile the footprint"
        kinds = {r.kind for r in h.rooms}
        assert {"living_room", "kitchen", "bedroom", "bathroom"} <= kinds, (h.seed, kinds)
        assert 2.4 <= h.wall_height <= 2.8
    all_kinds = {r.kind for h in sample for r in h.rooms}
    assert {"dining_room", "office", "corridor"} <= all_kinds


def test_geometry_arrays_are_consistent(sample):
    for h in sample:
        assert h.boxes.dtype == np.float32 and h.box_category.dtype == np.int16
        assert h.boxes[:, [0, 1]].min() >= -1e-6 and h.boxes[:, 3].max() <= h.width + 1e-5
        assert h.boxes[:, 4].max() <= h.depth + 1e-5 and h.boxes[:, 5].max() <= h.wall_height + 1e-5
        structure = h.box_category == STRUCTURE
        assert np.all(h.box_instance[structure] == 0) and np.all(h.box_instance[~structure] >= 1)
        for inst in np.unique(h.box_instance[~structure]):
            assert len(np.unique(h.box_category[h.box_instance == inst])) == 1, "one category per instance"
        walls = structure & (h.boxes[:, 2] == 0) & (h.boxes[:, 5] >= h.wall_height - 1e-5)
        thickness = np.minimum(h.boxes[walls, 3] - h.boxes[walls, 0], h.boxes[walls, 4] - h.boxes[walls, 1])
        assert set(np.round(thickness.astype(np.float64), 3).tolist()) <= {0.05, 0.1}, (
            "half walls 0.05 m, outside walls 0.1 m"
        )


def test_doorways_are_wide_open_and_clear(sample):
    widths = []
    for h in sample:
        assert len(h.doors) >= len(h.rooms) - 1, "a spanning tree of doorways at least"
        obstacles = h.boxes[h.box_category != STRUCTURE]
        low = obstacles[obstacles[:, 2] < AGENT_HEIGHT]
        walls = h.boxes[(h.box_category == STRUCTURE) & (h.boxes[:, 2] < 1.9)]
        for d in h.doors:
            widths.append(d.width)
            # the opening itself: no wall below the lintel
            if d.axis == "x":
                opening = (d.coord - 0.06, d.lo, d.coord + 0.06, d.hi)
                clear = (d.coord - 0.7, d.lo, d.coord + 0.7, d.hi)
            else:
                opening = (d.lo, d.coord - 0.06, d.hi, d.coord + 0.06)
                clear = (d.lo, d.coord - 0.7, d.hi, d.coord + 0.7)
            assert not _any_overlap(walls, opening), f"house {h.seed}: wall across doorway {d}"
            assert not _any_overlap(low, clear), f"house {h.seed}: furniture within 0.7 m of doorway {d}"
    widths = np.array(widths)
    assert widths.min() >= 0.8 - 1e-6 and widths.max() <= 1.2 + 1e-6
    assert np.mean(widths >= 0.9 - 1e-6) > 0.9, "most doorways are 0.9-1.2 m"


def _any_overlap(boxes, rect) -> bool:
    x0, y0, x1, y1 = rect
    return bool(np.any((boxes[:, 0] < x1) & (boxes[:, 3] > x0) & (boxes[:, 1] < y1) & (boxes[:, 4] > y0)))


def test_free_floor_is_connected_and_every_object_is_approachable(sample):
    for h in sample:
        report = check_navigability(h, same_room=True)
        assert report.largest_fraction >= 0.99, (h.seed, report)
        assert report.unreachable_instances == (), (h.seed, report)
        # the simulator's navigable floor (navigation.navigable_cells) is one piece: no sliver at all
        _, count = label_components(navigable_mask(h))
        assert count == 1, f"house {h.seed}: {count} navigable components"


def test_navigability_agrees_with_an_exact_distance_transform(sample):
    """navigation's rule written with OpenCV's exact L2 distance transform and scipy's labelling: a
    cell is navigable when its centre lies at least the agent radius from every occupied cell's edge
    (centre distance minus half a cell)."""
    ndimage = pytest.importorskip("scipy.ndimage")
    for h in sample[:10]:
        occupied = footprint_mask(h, 0.0, AGENT_HEIGHT) | ~interior_mask(h)
        dist = cv2.distanceTransform((~occupied).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        nav = interior_mask(h) & (dist.astype(np.float64) * 0.05 - 0.025 >= AGENT_RADIUS)
        np.testing.assert_array_equal(nav, navigable_mask(h))  # centre distances are sqrt(integers): no ties
        labels, count = ndimage.label(navigable_mask(h))
        sizes = np.bincount(labels.ravel())[1:]
        assert sizes.max() / sizes.sum() >= 0.99, (h.seed, count, sizes.max() / sizes.sum())
        assert label_components(navigable_mask(h))[1] == count


def test_the_check_catches_a_blocked_house(sample):
    h = sample[0]
    d = h.doors[0]
    x, y = d.center
    plug = np.array([[x - 0.6, y - 0.6, 0.0, x + 0.6, y + 0.6, 1.0]], np.float32)
    blocked = dataclasses.replace(
        h,
        boxes=np.concatenate([h.boxes, plug]),
        box_category=np.concatenate([h.box_category, [STRUCTURE]]).astype(np.int16),
        box_instance=np.concatenate([h.box_instance, [0]]).astype(np.int32),
        box_color=np.concatenate([h.box_color, [[0, 0, 0]]]).astype(np.uint8),
    )
    assert check_navigability(blocked).largest_fraction < 0.99


def test_room_kind_predicts_objects_but_not_perfectly(sample):
    where = Counter()
    totals = Counter()
    for h in sample:
        for _, cat, _, kind in _instances(h):
            where[(cat, kind)] += 1
            totals[cat] += 1
    share = {key: n / totals[key[0]] for key, n in where.items()}
    assert share[("bed", "bedroom")] >= 0.85
    assert share[("toilet", "bathroom")] >= 0.95
    assert share[("sofa", "living_room")] >= 0.7
    assert share.get(("chest_of_drawers", "bedroom"), 0) >= 0.5
    assert (
        share.get(("bathtub", "bathroom"), 0) >= 0.95 and share.get(("fireplace", "living_room"), 0) >= 0.95
    )
    movable = ("bed", "sofa", "chair", "chest_of_drawers", "tv_monitor")
    usual = {"bed": "bedroom", "sofa": "living_room", "chest_of_drawers": "bedroom"}
    elsewhere = sum(n for (cat, kind), n in where.items() if cat in usual and kind != usual[cat])
    assert 0.03 < elsewhere / sum(totals[c] for c in usual) < 0.3, "some noise, not much"
    assert all(totals[c] > 0 for c in movable)


def test_goal_categories_are_common_and_all_categories_occur(sample):
    present = Counter()
    for h in sample:
        for c in {CATEGORIES[i] for i in np.unique(h.box_category) if i != STRUCTURE}:
            present[c] += 1
    for goal in GOAL_CATEGORIES:
        assert present[goal] >= 0.75 * len(sample), (goal, present[goal])
    assert all(present[c] > 0 for c in CATEGORIES), present
    assert present["stairs"] <= 0.2 * len(sample), "stairs are rare"


def test_object_sizes_are_realistic(sample):
    for h in sample:
        for inst, cat, b, _ in _instances(h):
            w, top = sorted([b[3] - b[0], b[4] - b[1]]), b[5]
            if cat == "bed":
                assert 1.9 <= w[1] <= 2.2 and 0.85 <= w[0] <= 1.85 and top <= 1.2, (h.seed, inst, b)
            elif cat == "chair":
                assert 0.4 <= w[0] <= 0.95 and 0.8 <= top <= 0.96, (h.seed, inst, b)
            elif cat == "table":
                assert 0.4 <= top <= 0.8, (h.seed, inst, b)
            elif cat == "toilet":
                assert top <= 0.85 and w[1] <= 0.75, (h.seed, inst, b)
            elif cat == "towel":
                assert w[0] <= 0.05 and b[2] >= 0.6, (h.seed, inst, b)
            elif cat == "tv_monitor":
                assert b[2] >= 0.45 and w[0] <= 0.3, (h.seed, inst, b)


def test_colours_vary_per_instance_and_palettes_overlap(sample):
    colors = {c: [] for c in CATEGORIES}
    for h in sample:
        for inst in np.unique(h.box_instance[h.box_instance > 0]):
            sel = np.flatnonzero(h.box_instance == inst)
            colors[CATEGORIES[int(h.box_category[sel[0]])]].append(tuple(h.box_color[sel[0]]))
    for cat in GOAL_CATEGORIES:  # dining chairs come in matching sets, hence a quarter, not all
        distinct, total = len(set(colors[cat])), len(colors[cat])
        assert distinct >= max(10, 0.25 * total), f"{cat}: {distinct} colours over {total} instances"
    shared = {tuple(c) for c in CATEGORY_PALETTES["chair"]} & {tuple(c) for c in CATEGORY_PALETTES["sofa"]}
    assert shared, "chair and sofa palettes share base colours"
    chair, sofa = np.array(colors["chair"], float), np.array(colors["sofa"], float)
    nearest = np.linalg.norm(chair[:, None] - sofa[None], axis=2).min()
    assert nearest < 20, (
        f"some chair and sofa instances should look alike, closest pair differs by {nearest:.1f}"
    )
    rooms = np.concatenate([h.room_floor_color for h in sample])
    assert len({tuple(c) for c in rooms}) > 0.5 * len(rooms), "floors vary per room"
    walls = np.concatenate([h.room_wall_color for h in sample])
    assert len({tuple(c) for c in walls}) > 0.5 * len(walls), "walls vary per room"


def test_topdown_shows_rooms_goal_and_path(tmp_path, sample):
    from PIL import Image

    from lerobot_muvla.sim.topdown import (
        GOAL_OUTLINE,
        MARGIN_PX,
        START_COLOR,
        WALL_COLOR,
        draw_topdown,
        save_topdown_png,
    )

    h = sample[1]
    ppm = 20
    plain = draw_topdown(h, pixels_per_m=ppm)
    assert plain.dtype == np.uint8 and plain.ndim == 3 and plain.shape[2] == 3
    assert plain.shape[0] >= h.depth * ppm and plain.shape[1] >= h.width * ppm + 100, "map plus legend"
    assert not (plain == GOAL_OUTLINE).all(axis=2).any(), "no goal highlight without a goal"
    path = [(r.x0 + 0.5 * (r.x1 - r.x0), r.y0 + 0.5 * (r.y1 - r.y0)) for r in h.rooms[:3]]
    img = draw_topdown(h, path=path, goal_category="bed", pixels_per_m=ppm)
    assert (img == GOAL_OUTLINE).all(axis=2).sum() > 50
    assert (img == WALL_COLOR).all(axis=2).sum() > 0.1 * (h.width + h.depth) * ppm
    x, y = path[0]  # the start marker sits at the first path point, north up
    r, c = int(MARGIN_PX + (h.depth - y) * ppm), int(MARGIN_PX + x * ppm)
    assert tuple(img[r, c]) == START_COLOR
    out = save_topdown_png(tmp_path / "house.png", h, goal_category="chair")
    np.testing.assert_array_equal(
        np.asarray(Image.open(out).convert("RGB")), draw_topdown(h, goal_category="chair")
    )
    with pytest.raises(ValueError, match="'lamp'"):
        draw_topdown(h, goal_category="lamp")
