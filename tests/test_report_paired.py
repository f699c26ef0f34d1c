"""python -m lerobot_muvla.report.paired: paired differences by episode, shards joined with '+'."""

from __future__ import annotations

import json

import pytest

from lerobot_muvla.report.paired import compare, main


def _eval(folder, rows):
    folder.mkdir(parents=True)
    keys = ("success", "spl", "soft_spl", "distance_to_goal")
    summary = {k: sum(r[k] for r in rows) / len(rows) for k in keys} | {"n_episodes": len(rows)}
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def _row(i, success, spl):
    return {"episode_id": str(i), "success": success, "spl": spl, "soft_spl": spl, "distance_to_goal": 1.0 - success,
            "geodesic_distance": 3.0}  # fmt: skip


def test_paired_difference_by_hand_and_shards(tmp_path, capsys):
    a = [_row(i, float(i % 2), 0.5 * (i % 2)) for i in range(4)]  # 0 1 0 1
    b = [_row(i, 1.0, 0.5) for i in range(4)]
    _eval(tmp_path / "a0", a[:2])
    _eval(tmp_path / "a1", a[2:])
    _eval(tmp_path / "b", b)
    out = compare(f"A={tmp_path / 'a0'}+{tmp_path / 'a1'}", [f"B={tmp_path / 'b'}"])
    assert out["n"] == 4 and out["metrics"]["success"] == 0.5
    r = out["against"]["B"]["success"]
    # differences -1, 0, -1, 0: mean -0.5, sd sqrt(1/3), se sqrt(1/3) / 2
    assert r["diff"] == pytest.approx(-0.5) and r["se"] == pytest.approx((1 / 3) ** 0.5 / 2) and r["n"] == 4
    assert main([f"A={tmp_path / 'a0'}+{tmp_path / 'a1'}", f"B={tmp_path / 'b'}"]) == 0
    assert "| A − B (paired, ± SE) | -0.500 ± 0.289" in capsys.readouterr().out
    with pytest.raises(ValueError, match="more than one shard"):
        compare(f"A={tmp_path / 'a0'}+{tmp_path / 'a0'}", [f"B={tmp_path / 'b'}"])
    assert main([str(tmp_path / "missing"), str(tmp_path / "b")]) == 1


def test_an_interrupted_evaluation_counts_its_finished_episodes(tmp_path):
    b = [_row(i, 1.0, 0.5) for i in range(4)]
    _eval(tmp_path / "b", b)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "episodes.jsonl.partial").write_text(
        "".join(json.dumps(_row(i, 0.0, 0.0)) + "\n" for i in range(3))
    )
    out = compare(f"A={tmp_path / 'a'}", [f"B={tmp_path / 'b'}"])
    assert (
        out["n"] == 3
        and out["against"]["B"]["success"]["n"] == 3
        and out["against"]["B"]["success"]["diff"] == -1.0
    )
