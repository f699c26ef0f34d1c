"""report.failures: replaying evaluation rows from their actions, and the failure kinds."""

from __future__ import annotations

import json

import pytest

from lerobot_muvla.eval.cli import main as eval_main
from lerobot_muvla.report.failures import chart, failure_stats, main, replay, stats_of


def _rows(folder) -> list[dict]:
    return [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]


def test_replays_what_the_run_played_and_sorts_its_failures(tmp_path, capsys):
    run = tmp_path / "oracle"
    assert eval_main(["--agent", "oracle", "--episodes", "3", "--json", "--out", str(run)]) == 0
    capsys.readouterr()
    label, stats = stats_of(f"oracle={run}")
    assert label == "oracle" and stats["episodes"] == 3 and stats["failures"] == 0
    assert stats["goal_seen_share"] == 1.0  # the oracle walks up to the goal and looks at it
    assert main([f"oracle={run}", "--chart", str(tmp_path / "ended.png")]) == 0
    assert "| oracle | 3 | 0 | 0 | 0 | 0 | 0 | 1.000 |" in capsys.readouterr().out
    assert (tmp_path / "ended.png").stat().st_size > 0

    # The same episodes played otherwise: a spin in place (the goal can only be seen from the
    # start), and forward moves without a STOP.
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv

    env = ObjectNavEnv(split="val", render_mode=None)
    rows = []
    for row, actions in zip(_rows(run), ["L" * 12, "F" * 40, "LS"], strict=True):
        env.reset(options={"episode_id": row["episode_id"]})
        for letter in actions:
            env.step("SFLR".index(letter))
        rows.append(env.sim.episode_row())
    replays = [replay(env, r) for r in rows]
    spin = replays[0]
    assert spin["nearest"] == pytest.approx(rows[0]["geodesic_distance"])  # it never moved
    assert spin["failure"] == ("seen_never_near" if spin["first_seen"] is not None else "goal_never_seen")
    assert all(p["failure"] in {"goal_never_seen", "seen_never_near", "near_not_stopped"} for p in replays)
    assert replays[2]["first_seen"] in (None, 0, 1)  # two frames only: seen there or not at all
    stats = failure_stats(rows, replays)
    assert stats["failures"] == 3 and stats["failures_ended_by_stop"] == 1
    assert sum(stats[k] for k in ("goal_never_seen", "seen_never_near", "near_not_stopped")) == 3

    # A row that the episode file does not explain is refused, naming the episode.
    bad = dict(rows[1], distance_to_goal=rows[1]["distance_to_goal"] + 1.0)
    with pytest.raises(ValueError, match=rows[1]["episode_id"]):
        replay(env, bad)


def test_failure_kinds_counted_by_hand():
    rows = [
        {"success": 1.0, "called_stop": True},
        {"success": 0.0, "called_stop": True},
        {"success": 0.0, "called_stop": False},
        {"success": 0.0, "called_stop": False},
    ]
    replays = [
        {"first_seen": 5, "first_mapped": 6, "failure": None},
        {"first_seen": 10, "first_mapped": None, "failure": "near_not_stopped"},
        {"first_seen": 30, "first_mapped": 31, "failure": "seen_never_near"},
        {"first_seen": None, "first_mapped": None, "failure": "goal_never_seen"},
    ]
    stats = failure_stats(rows, replays)
    assert chart({"A": stats, "B": stats}, "t").size == (960, 520)
    assert (stats["goal_never_seen"], stats["seen_never_near"], stats["near_not_stopped"]) == (1, 1, 1)
    assert stats["failures"] == 3 and stats["failures_ended_by_stop"] == 1
    assert stats["seen_never_near_mapped"] == 1
    assert stats["goal_seen_share"] == 0.75 and stats["median_first_seen_step"] == 10
    assert stats["sr_when_seen"] == pytest.approx(1 / 3) and stats["goal_mapped_share"] == 0.5


def test_a_run_without_actions_or_episode_file_is_refused(tmp_path, capsys):
    run = tmp_path / "old"
    run.mkdir()
    row = {"episode_id": "val_0", "success": 0.0, "spl": 0.0, "soft_spl": 0.0, "distance_to_goal": 3.0,
           "geodesic_distance": 3.0}  # fmt: skip
    (run / "summary.json").write_text(json.dumps({"success": 0.0, "spl": 0.0, "soft_spl": 0.0,
                                                   "distance_to_goal": 3.0, "n_episodes": 1}))  # fmt: skip
    (run / "episodes.jsonl").write_text(json.dumps(row) + "\n")
    assert main([str(run)]) == 1
    assert "have no 'actions'" in capsys.readouterr().err
    (run / "episodes.jsonl").write_text(json.dumps(row | {"actions": "F"}) + "\n")
    assert main([str(run)]) == 1
    assert "neither an episode file nor a split" in capsys.readouterr().err
