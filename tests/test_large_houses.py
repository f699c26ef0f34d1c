"""The third house style ("large") and its harder split val_large: valid houses that fit the
agents' map, start rules (>= 4 m, goal not in sight), the pinned file, and the split plumbing. The
default style and the two older pinned files are guarded by test_house_styles.py / test_episodes.py."""

import dataclasses
import json
import math

import numpy as np
import pytest

from lerobot_muvla.agents.explorer import ExplorerConfig
from lerobot_muvla.constants import CATEGORY_INDEX, CELL_SIZE, GOAL_CATEGORIES
from lerobot_muvla.sim.episodes import (
    EVAL_SPLITS,
    SPLIT_SEED_RANGES,
    SPLIT_START_RULES,
    SPLIT_STYLES,
    check_eval_split,
    load_episodes,
    pinned_episode_file,
    sample_house_episodes,
    split_of_seed,
    split_seed,
)
from lerobot_muvla.sim.house_checks import check_navigability, label_components, navigable_mask
from lerobot_muvla.sim.houses import STYLES, _draw_rooms, generate_house
from lerobot_muvla.sim.render import Renderer
from lerobot_muvla.sim.world import load_world
from tests.pinned_files import check_pinned_file

SPLIT = "val_large"
N = 6  # houses checked in full


@pytest.fixture(scope="module")
def large_houses():
    return [generate_house(split_seed(SPLIT, i), "large") for i in range(N)]


@pytest.fixture(scope="module")
def large_episodes():
    return load_episodes(pinned_episode_file(SPLIT))


def test_large_is_the_default_style_but_for_size_and_room_programme():
    large, default = STYLES["large"], STYLES["default"]
    changed = {
        f.name for f in dataclasses.fields(large) if getattr(large, f.name) != getattr(default, f.name)
    }
    assert changed == {"name", "area_range", "max_side", "min_rooms", "max_rooms", "extra_kinds"}
    assert default.max_side is None and STYLES["open_plan"].max_side is None  # no cap: draws unchanged
    assert large.extra_kinds[: len(default.extra_kinds)] == default.extra_kinds
    assert large.area_range == (180.0, 420.0) and (large.min_rooms, large.max_rooms) == (9, 18)
    assert large.area_range[1] <= large.max_side**2


def test_large_is_deterministic_and_not_default():
    a, b = generate_house(300_004, "large"), generate_house(300_004, "large")
    assert a.rooms == b.rooms and a.doors == b.doors and np.array_equal(a.boxes, b.boxes)
    assert a.style == "large" and not np.array_equal(a.boxes, generate_house(300_004).boxes)


def test_large_houses_are_connected_and_every_object_approachable(large_houses):
    for h in large_houses:
        report = check_navigability(h, same_room=True)
        assert report.largest_fraction >= 0.99 and report.unreachable_instances == (), (h.seed, report)
        _, count = label_components(navigable_mask(h))  # the simulator's floor, one piece
        assert count == 1, f"house {h.seed}: {count} navigable components"
        assert set(STYLES["large"].required_kinds) <= {r.kind for r in h.rooms}, h.seed
        assert 180.0 <= h.area <= 425.0 and 9 <= len(h.rooms) <= 18, (h.seed, h.area, len(h.rooms))
        assert all(not d.open for d in h.doors)


def test_every_large_footprint_fits_the_agents_map_from_any_start():
    """The map (960 cells, 48 m) is centred on the start, so each side must stay under 24 m; the cap
    is 22 m. Footprints are cheap, so many are drawn, the largest areas included."""
    half_map = ExplorerConfig().map_size * CELL_SIZE / 2
    style = STYLES["large"]
    sides, areas = [], []
    for seed in range(300):
        rooms, _ = _draw_rooms(style, np.random.default_rng(seed))
        width, depth = max(r.x1 for r in rooms), max(r.y1 for r in rooms)
        sides.append(max(width, depth))
        areas.append(sum(r.area for r in rooms))
    assert max(sides) <= style.max_side + 1e-9 < half_map - 1.0
    assert max(areas) > 380.0 and min(areas) >= 180.0 - 1e-6, "the whole area range is drawn"
    assert sum(s == pytest.approx(style.max_side) for s in sides) > 10, "the cap does act"


def test_sees_category_matches_the_renderer_and_the_view_points():
    """From a view point the goal is in sight; from a start the test calls hidden, a 360° look-around
    (renderer, unlimited depth) shows no pixel of it."""
    world = load_world(split_seed(SPLIT, 0), "large")
    nav = world.nav
    rng = np.random.default_rng(0)
    renderer = Renderer(world.house, width=64, height=64, max_depth=60.0)
    n_hidden = 0
    for goal in GOAL_CATEGORIES:
        vp = np.argwhere(nav.view_points(goal))
        for r, c in vp[rng.choice(len(vp), size=min(5, len(vp)), replace=False)]:
            assert nav.sees_category((c + 0.5) * nav.cell, (r + 0.5) * nav.cell, goal), (goal, r, c)
        free = np.argwhere(nav.navigable)
        for r, c in free[rng.choice(len(free), size=20, replace=False)]:
            x, y = (c + 0.5) * nav.cell, (r + 0.5) * nav.cell
            if nav.sees_category(x, y, goal):
                continue
            n_hidden += 1
            for k in range(12):
                semantic = renderer.render(x, y, k * math.pi / 6)[2]
                assert not (semantic == CATEGORY_INDEX[goal] + 1).any(), (goal, x, y, k)
    assert n_hidden > 30


def test_start_rules_apply_to_val_large_only():
    assert SPLIT_START_RULES == {SPLIT: {"min_distance": 4.0, "hidden_goal": True}}
    seed = split_seed(SPLIT, 1)
    episodes = sample_house_episodes(
        seed, "large", 6, np.random.default_rng([0, seed]), **SPLIT_START_RULES[SPLIT]
    )
    nav = load_world(seed, "large").nav
    assert len(episodes) == 6
    for e in episodes:
        assert e.geodesic_distance >= 4.0 and not nav.sees_category(e.start_x, e.start_y, e.goal)


def test_pinned_val_large_file(large_episodes):
    assert len(large_episodes) == 500 and len({e.episode_id for e in large_episodes}) == 500
    lo, hi = SPLIT_SEED_RANGES[SPLIT]
    seeds = {e.house_seed for e in large_episodes}
    assert seeds == set(range(lo, lo + 50)) and all(split_of_seed(s) == SPLIT for s in seeds)
    assert {e.style for e in large_episodes} == {"large"} == {SPLIT_STYLES[SPLIT]}
    assert {e.goal for e in large_episodes} == set(GOAL_CATEGORIES)
    assert all(4.0 <= e.geodesic_distance <= 30.0 for e in large_episodes)
    for e in large_episodes[::50]:
        nav = load_world(e.house_seed, e.style).nav
        assert nav.is_navigable(e.start_x, e.start_y), e.episode_id
        assert nav.geodesic_distance(e.start_x, e.start_y, e.goal) == pytest.approx(
            e.geodesic_distance, abs=1e-3
        )
        assert not nav.sees_category(e.start_x, e.start_y, e.goal), e.episode_id


def test_pinned_val_large_file_matches_its_generator_for_the_first_house(large_episodes):
    """make_episodes.py's rule (rng [seed 0, house seed], the split's start rules) for one house; the
    full byte check is the slow test below (about a minute)."""
    seed = SPLIT_SEED_RANGES[SPLIT][0]
    rng = np.random.default_rng([0, seed])
    mine = sample_house_episodes(seed, "large", 10, rng, f"{SPLIT}_", **SPLIT_START_RULES[SPLIT])
    assert mine == [e for e in large_episodes if e.house_seed == seed]


@pytest.mark.slow
def test_pinned_val_large_file_regenerates_bit_identically():
    out = check_pinned_file(SPLIT, timeout=600)
    assert out.returncode == 0 and "identical" in out.stdout, out.stdout + out.stderr


def test_val_large_is_an_evaluation_split_everywhere(capsys):
    from lerobot_muvla.envs.objectnav_config import ObjectNavEnvConfig
    from lerobot_muvla.eval.cli import main as eval_main
    from lerobot_muvla.eval.split_stats import main as stats_main

    assert SPLIT in EVAL_SPLITS and check_eval_split(SPLIT) == SPLIT
    assert ObjectNavEnvConfig(split=SPLIT).gym_kwargs["split"] == SPLIT
    assert eval_main(["--agent", "oracle", "--split", SPLIT, "--episodes", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["split"] == SPLIT and summary["n_episodes"] == 2 and summary["success"] == 1.0
    assert stats_main(["--splits", SPLIT, "--episodes", "10", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    row = doc["splits"][0]
    assert doc["styles"] == {SPLIT: "large"} and row["n_houses"] == 1 and row["geodesic_start_m"] >= 4.0
    assert row["house_area_m2"] >= 180.0 and row["rooms_per_house"] >= 9
