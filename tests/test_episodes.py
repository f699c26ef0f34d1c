"""Episode rules, the pinned val file's integrity and bit-identical regeneration, and the oracle."""

import gzip
import json

import numpy as np
import pytest

from lerobot_muvla.constants import GOAL_CATEGORIES
from lerobot_muvla.sim.episodes import (
    SPLIT_SEED_RANGES,
    load_episodes,
    pinned_episode_file,
    split_of_seed,
    split_seed,
)
from lerobot_muvla.sim.metrics import aggregate
from lerobot_muvla.sim.world import load_world
from tests.pinned_files import check_pinned_file, run_make_episodes


@pytest.fixture(scope="module")
def val_episodes():
    return load_episodes(pinned_episode_file("val"))


def test_split_ranges_never_overlap():
    (a0, a1), (b0, b1) = SPLIT_SEED_RANGES["train"], SPLIT_SEED_RANGES["val"]
    assert a1 <= b0 or b1 <= a0
    assert split_of_seed(split_seed("val", 3)) == "val"
    with pytest.raises(ValueError, match="unknown split 'tset'"):
        split_seed("tset", 0)


def test_pinned_val_file_integrity(val_episodes):
    assert len(val_episodes) >= 500
    assert len({e.house_seed for e in val_episodes}) >= 50
    assert len({e.episode_id for e in val_episodes}) == len(val_episodes)
    assert all(split_of_seed(e.house_seed) == "val" for e in val_episodes)
    assert {e.goal for e in val_episodes} <= set(GOAL_CATEGORIES)
    assert len({e.goal for e in val_episodes}) == len(GOAL_CATEGORIES)
    assert all(1.0 <= e.geodesic_distance <= 30.0 for e in val_episodes)
    # Every 10th episode: the start is navigable and the stored distance is what the grid says.
    for e in val_episodes[::10]:
        nav = load_world(e.house_seed, e.style).nav
        assert nav.is_navigable(e.start_x, e.start_y), e.episode_id
        assert nav.geodesic_distance(e.start_x, e.start_y, e.goal) == pytest.approx(
            e.geodesic_distance, abs=1e-3
        )


@pytest.mark.slow  # as the other splits' regenerations; the file's integrity stays in the default run
def test_pinned_val_file_regenerates_bit_identically():
    out = check_pinned_file("val", timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "identical" in out.stdout


def test_load_episodes_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.json.gz"):
        load_episodes(tmp_path / "nope.json.gz")
    bad = tmp_path / "bad.json.gz"
    bad.write_bytes(b"not gzip")
    with pytest.raises(ValueError, match="bad.json.gz"):
        load_episodes(bad)
    wrong = tmp_path / "wrong.json.gz"
    with gzip.open(wrong, "wt") as f:
        f.write('{"version": 1, "episodes": [{"episode_id": "x", "colour": 3}]}')
    with pytest.raises(ValueError, match="entry 0"):
        load_episodes(wrong)


def test_oracle_succeeds_on_pinned_episodes(val_episodes):
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.eval.run import evaluate

    subset = val_episodes[::17]  # ~30 episodes over many houses; the full 500 are in docs/RESULTS.md
    summary = aggregate(evaluate(make_agent("oracle"), subset, progress=False))
    assert summary["success"] >= 0.98
    assert summary["spl"] >= 0.9


def test_random_rarely_succeeds(val_episodes):
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.eval.run import evaluate

    rows = evaluate(make_agent("random", seed=0), val_episodes[:40], progress=False)
    assert aggregate(rows)["success"] <= 0.05
    # Deterministic given the seed.
    again = evaluate(make_agent("random", seed=0), val_episodes[:40], progress=False)
    assert [r["num_steps"] for r in rows] == [r["num_steps"] for r in again]
    assert np.mean([r["num_steps"] for r in rows]) < 20  # STOP is drawn 1 time in 4


def test_tuning_episodes_from_unused_train_houses(tmp_path):
    out = tmp_path / "tune.json.gz"
    train = ("--split", "train", "--first-house")
    res = run_make_episodes(*train, "30000", "--houses", "2", "--per-house", "2", "--out", str(out), timeout=300)
    assert res.returncode == 0, res.stderr
    episodes = load_episodes(out)
    assert {e.house_seed for e in episodes} == {split_seed("train", 30000), split_seed("train", 30001)}
    assert json.loads(gzip.decompress(out.read_bytes()))["meta"]["first_house"] == 30000
    bad = run_make_episodes(*train, "-1", "--out", str(tmp_path / "x.json.gz"), timeout=60)
    assert bad.returncode == 2 and "--first-house must be >= 0" in bad.stderr
    assert not (tmp_path / "x.json.gz").exists()
