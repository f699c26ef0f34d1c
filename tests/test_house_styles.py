"""The second house style ("open_plan") and its zero-shot split: valid houses, a distribution that
really differs from "default", default houses untouched, the pinned file, and the split plumbing."""

import hashlib
import json

import numpy as np
import pytest

from lerobot_muvla.constants import AGENT_HEIGHT, CATEGORIES, GOAL_CATEGORIES
from lerobot_muvla.eval.split_stats import house_measures
from lerobot_muvla.sim.episodes import (
    EVAL_SPLITS,
    SPLIT_SEED_RANGES,
    SPLIT_STYLES,
    TRAIN_SPLIT,
    load_episodes,
    pinned_episode_file,
    sample_house_episodes,
    split_of_seed,
    split_seed,
)
from lerobot_muvla.sim.house_checks import check_navigability, label_components, navigable_mask
from lerobot_muvla.sim.houses import STYLES, generate_house
from lerobot_muvla.sim.scene import STRUCTURE
from lerobot_muvla.sim.world import load_world
from tests.pinned_files import check_pinned_file

SPLIT = "val_open_plan"
N = 20  # houses per style for the distribution comparison


@pytest.fixture(scope="module")
def open_houses():
    return [generate_house(split_seed(SPLIT, i), "open_plan") for i in range(N)]


@pytest.fixture(scope="module")
def default_houses():
    return [generate_house(split_seed("val", i)) for i in range(N)]


@pytest.fixture(scope="module")
def open_episodes():
    return load_episodes(pinned_episode_file(SPLIT))


def _digest(house) -> str:
    m = hashlib.sha256()
    for a in (house.boxes, house.box_category, house.box_instance, house.box_color, house.room_floor_color):
        m.update(a.tobytes())
    m.update(house.ceiling_color.tobytes())
    return m.hexdigest()[:16]


def test_default_houses_are_bit_identical_to_before_the_second_style():
    """Digests taken before the style existed: adding it must not move one default box or colour."""
    expected = {0: "f340e05bf22ecf2d", 7: "ff1a593b307c0455", 100_000: "351c104b5d819066"}
    assert {s: _digest(generate_house(s)) for s in expected} == expected
    assert all(not d.open for d in generate_house(7).doors)


def test_open_plan_is_deterministic_and_not_default():
    a, b = generate_house(200_003, "open_plan"), generate_house(200_003, "open_plan")
    assert _digest(a) == _digest(b) and a.rooms == b.rooms and a.doors == b.doors
    assert a.style == "open_plan" and _digest(a) != _digest(generate_house(200_003))


def test_open_plan_houses_are_connected_and_every_object_approachable(open_houses):
    present = set()
    for h in open_houses:
        report = check_navigability(h, same_room=True)
        assert report.largest_fraction >= 0.99 and report.unreachable_instances == (), (h.seed, report)
        _, count = label_components(navigable_mask(h))  # the simulator's floor, one piece
        assert count == 1, f"house {h.seed}: {count} navigable components"
        assert set(STYLES["open_plan"].required_kinds) <= {r.kind for r in h.rooms}, h.seed
        assert 110.0 <= h.area <= 290.0 and 2.6 <= h.wall_height <= 3.2
        present |= {CATEGORIES[c] for c in np.unique(h.box_category) if c != STRUCTURE}
    assert set(GOAL_CATEGORIES) <= present


def test_open_walls_are_wide_floor_to_ceiling_and_clear(open_houses):
    n_open = 0
    for h in open_houses:
        walls = h.boxes[h.box_category == STRUCTURE]
        low = h.boxes[(h.box_category != STRUCTURE) & (h.boxes[:, 2] < AGENT_HEIGHT)]
        for d in h.doors:
            if d.axis == "x":
                opening, clear = (
                    (d.coord - 0.06, d.lo, d.coord + 0.06, d.hi),
                    (d.coord - 0.7, d.lo, d.coord + 0.7, d.hi),
                )
            else:
                opening, clear = (
                    (d.lo, d.coord - 0.06, d.hi, d.coord + 0.06),
                    (d.lo, d.coord - 0.7, d.hi, d.coord + 0.7),
                )
            blocking = walls if d.open else walls[walls[:, 2] < 1.9]  # an open wall has no lintel either
            assert not _overlaps(blocking, opening), f"house {h.seed}: structure across {d}"
            assert not _overlaps(low, clear), f"house {h.seed}: furniture within 0.7 m of {d}"
            if d.open:
                n_open += 1
                kinds = {h.rooms[d.room_a].kind, h.rooms[d.room_b].kind}
                assert kinds <= {"living_room", "kitchen", "dining_room"} and d.width >= 1.5 - 1e-6, (
                    h.seed,
                    d,
                )
            else:
                assert 0.8 - 1e-6 <= d.width <= 1.0 + 1e-6, (h.seed, d)
    assert n_open >= N, "most open-plan houses merge their public rooms"


def _overlaps(boxes, rect) -> bool:
    x0, y0, x1, y1 = rect
    return bool(np.any((boxes[:, 0] < x1) & (boxes[:, 3] > x0) & (boxes[:, 1] < y1) & (boxes[:, 4] > y0)))


def test_the_two_distributions_differ_where_navigation_cares(open_houses, default_houses):
    op = [house_measures(h) for h in open_houses]
    de = [house_measures(h) for h in default_houses]

    def mean(ms, key):
        return float(np.mean([m[key] for m in ms]))

    assert mean(op, "area") > 1.1 * mean(de, "area"), "bigger homes (1.4x in expectation)"
    assert mean(op, "open_spaces") < mean(op, "rooms") - 1.0 and mean(de, "open_spaces") == mean(de, "rooms")
    assert mean(op, "largest_space") > 1.8 * mean(de, "largest_space"), "a merged living/kitchen/dining space"
    assert mean(op, "furniture_share") > 1.2 * mean(de, "furniture_share"), "denser clutter"
    assert mean(op, "navigable_share") < mean(de, "navigable_share") - 0.03
    ensuite = sum(m["ensuite_bathrooms"] for m in op) / sum(m["bathrooms"] for m in op)
    assert ensuite > 0.25 > sum(m["ensuite_bathrooms"] for m in de) / sum(m["bathrooms"] for m in de)


def test_each_style_paints_with_its_own_palettes(open_houses, default_houses):
    for houses, style in ((open_houses, STYLES["open_plan"]), (default_houses, STYLES["default"])):
        palette = np.array(style.wall_palette, float)
        walls = np.concatenate([h.room_wall_color for h in houses]).astype(float)
        nearest = np.abs(walls[:, None, :] - palette[None]).max(axis=2).min(axis=1)
        assert nearest.max() <= 8, "every wall colour is a palette entry of its own style, ±8"
    op = np.concatenate([h.room_floor_color for h in open_houses]).astype(float)
    de = np.concatenate([h.room_floor_color for h in default_houses]).astype(float)
    assert np.abs(op.mean(0) - de.mean(0)).max() > 20, "floors look different on average"


def test_pinned_open_plan_file(open_episodes):
    assert len(open_episodes) >= 500 and len({e.episode_id for e in open_episodes}) == len(open_episodes)
    lo, hi = SPLIT_SEED_RANGES[SPLIT]
    seeds = {e.house_seed for e in open_episodes}
    assert len(seeds) >= 50 and all(lo <= s < hi for s in seeds)
    assert all(split_of_seed(s) == SPLIT for s in seeds)
    assert {e.style for e in open_episodes} == {"open_plan"} == {SPLIT_STYLES[SPLIT]}
    assert {e.goal for e in open_episodes} == set(GOAL_CATEGORIES)
    assert all(1.0 <= e.geodesic_distance <= 30.0 for e in open_episodes)
    for e in open_episodes[::25]:
        nav = load_world(e.house_seed, e.style).nav
        assert nav.is_navigable(e.start_x, e.start_y), e.episode_id
        assert nav.geodesic_distance(e.start_x, e.start_y, e.goal) == pytest.approx(
            e.geodesic_distance, abs=1e-3
        )


def test_pinned_open_plan_file_matches_its_generator_for_the_first_houses(open_episodes):
    """make_episodes.py's rule (rng [seed 0, house seed]) for two houses; the full byte check is slow."""
    for seed in sorted({e.house_seed for e in open_episodes})[:2]:
        mine = sample_house_episodes(seed, "open_plan", 10, np.random.default_rng([0, seed]), f"{SPLIT}_")
        assert mine == [e for e in open_episodes if e.house_seed == seed]


@pytest.mark.slow
def test_pinned_open_plan_file_regenerates_bit_identically():
    out = check_pinned_file(SPLIT, timeout=600)
    assert out.returncode == 0 and "identical" in out.stdout, out.stdout + out.stderr


def test_split_ranges_are_disjoint_and_training_only_uses_train():
    ranges = sorted(SPLIT_SEED_RANGES.values())
    assert all(a[1] <= b[0] for a, b in zip(ranges, ranges[1:], strict=False))
    assert set(EVAL_SPLITS) == set(SPLIT_SEED_RANGES) - {TRAIN_SPLIT}
    from lerobot_muvla.data import plan

    assert plan.SPLIT == TRAIN_SPLIT and SPLIT_STYLES[TRAIN_SPLIT] == "default"
    with pytest.raises(ValueError, match="outside split 'train'"):
        split_seed(plan.SPLIT, SPLIT_SEED_RANGES[TRAIN_SPLIT][1])  # no index reaches past train


def test_env_and_config_accept_the_split_and_reject_unknown_ones(capsys):
    from lerobot_muvla.envs.objectnav_config import ObjectNavEnvConfig
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.eval.cli import main as eval_main

    assert ObjectNavEnvConfig(split=SPLIT).gym_kwargs["split"] == SPLIT
    env = ObjectNavEnv(split=SPLIT, render_mode=None)
    obs, _ = env.reset(seed=3)
    assert env.episode.style == "open_plan" and obs["pixels"]["rgb"].shape == (128, 128, 3)
    assert env.step(2)[0]["agent_pos"].shape == (3,)
    for bad in ("gibson", "train"):
        with pytest.raises(ValueError, match=f"'{bad}'.*val, val_open_plan"):
            ObjectNavEnvConfig(split=bad)
        with pytest.raises(ValueError, match=f"'{bad}'"):
            ObjectNavEnv(split=bad)
    ObjectNavEnvConfig(split="anything", episode_file="mine.json.gz")  # an explicit file: split is a label
    cli = _parse_env_flags(["--env.type=objectnav", f"--env.split={SPLIT}"])  # what lerobot-eval parses
    assert isinstance(cli.env, ObjectNavEnvConfig) and cli.env.gym_kwargs["split"] == SPLIT
    with pytest.raises(Exception) as err:
        _parse_env_flags(["--env.type=objectnav", "--env.split=gibson"])
    assert "unknown evaluation split 'gibson'" in str(err.value.__cause__ or err.value)
    assert eval_main(["--agent", "oracle", "--split", "gibson"]) == 2
    assert "unknown evaluation split 'gibson'; valid splits: val, val_open_plan" in capsys.readouterr().err


def _parse_env_flags(args):
    """lerobot-eval's way of reading --env.* flags: draccus over a config with an EnvConfig field."""
    from dataclasses import dataclass

    import draccus
    from lerobot.envs.configs import EnvConfig

    import lerobot_muvla

    lerobot_muvla.register_with_lerobot()

    @dataclass
    class Flags:
        env: EnvConfig

    return draccus.parse(config_class=Flags, args=args)


def test_muvla_eval_and_split_stats_on_the_new_split(capsys):
    from lerobot_muvla.eval.cli import main as eval_main
    from lerobot_muvla.eval.split_stats import main as stats_main
    from lerobot_muvla.eval.split_stats import split_stats

    assert eval_main(["--agent", "oracle", "--split", SPLIT, "--episodes", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["split"] == SPLIT and summary["n_episodes"] == 3 and summary["success"] == 1.0
    stats = split_stats(SPLIT, agents=("oracle",), max_episodes=20)
    assert (stats.n_houses, stats.n_episodes, stats.style) == (2, 20, "open_plan")
    assert stats.agents["oracle"]["success"] == 1.0 and 0.8 < stats.agents["oracle"]["spl"] <= 1.0
    assert stats.open_spaces_per_house < stats.rooms_per_house and stats.geodesic_start_m >= 1.0
    assert stats_main(["--splits", "val", SPLIT, "--episodes", "10", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [r["split"] for r in doc["splits"]] == ["val", SPLIT] and doc["styles"][SPLIT] == "open_plan"
    assert stats_main(["--splits", "gibson"]) == 2 and "'gibson'" in capsys.readouterr().err
