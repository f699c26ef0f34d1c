"""Action strings in the evaluation rows, and report.actions' counts over them."""

from __future__ import annotations

import json

import pytest

from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_STOP, ACTION_TURN_LEFT, ACTION_TURN_RIGHT
from lerobot_muvla.report.actions import action_stats, main
from lerobot_muvla.sim.episodes import Episode
from lerobot_muvla.sim.navigation import NavGrid
from lerobot_muvla.sim.simulator import ObjectNavSimulator
from lerobot_muvla.sim.world import World
from tests.scenes import open_room


def test_the_row_spells_the_actions_taken():
    house = open_room()
    sim = ObjectNavSimulator()
    sim.reset(
        Episode("t_0", -1, "test", "chair", 1.0, 3.0, 0.0, 0.0), world=World(house=house, nav=NavGrid(house))
    )
    for a in (ACTION_TURN_LEFT, ACTION_TURN_RIGHT, ACTION_MOVE_FORWARD, ACTION_TURN_RIGHT, ACTION_STOP):
        sim.step(a)
    row = sim.episode_row()
    assert row["actions"] == "LRFRS" and len(row["actions"]) == row["num_steps"]


def test_counts_by_hand(tmp_path, capsys):
    # "LRLF": reversals at LR and RL (2 of 4 steps); "L"*12 + "FS": one spin; "" (no steps)
    stats = action_stats(["LRLF", "L" * 12 + "FS", ""])
    assert stats["episodes"] == 3 and stats["steps_per_episode"] == pytest.approx(18 / 3)
    assert stats["forward_share"] == pytest.approx(2 / 18)
    assert stats["turn_reversal_share"] == pytest.approx(2 / 18)
    assert stats["spins_per_episode"] == pytest.approx(1 / 3)
    with pytest.raises(ValueError, match="no episodes"):
        action_stats([])

    folder = tmp_path / "eval"
    folder.mkdir()
    rows = [{"episode_id": str(i), "success": 1.0, "spl": 0.5, "soft_spl": 0.5, "distance_to_goal": 0.0,
             "geodesic_distance": 2.0, "actions": a} for i, a in enumerate(["LRLF", "FFS"])]  # fmt: skip
    keys = ("success", "spl", "soft_spl", "distance_to_goal")
    (folder / "summary.json").write_text(json.dumps({k: 0.5 for k in keys} | {"n_episodes": 2}))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert main([f"A={folder}"]) == 0
    assert "| A | 2 | 3.5 | 0.429 | 0.286 | 0.00 |" in capsys.readouterr().out

    del rows[1]["actions"]  # an evaluation written before the rows carried actions
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert main([f"A={folder}"]) == 1
    assert "1 rows (first 1) have no 'actions'" in capsys.readouterr().err
