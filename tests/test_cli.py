"""The command-line tools: muvla-eval's JSON contract and muvla-bench's honest subcommand list."""

import json
import subprocess
import sys

import pytest

from lerobot_muvla.bench.cli import build_parser as bench_parser
from lerobot_muvla.eval.cli import main as eval_main
from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file, save_episodes


def test_muvla_eval_json_and_rows(tmp_path, capsys):
    assert eval_main(["--agent", "oracle", "--episodes", "3", "--json", "--out", str(tmp_path)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    summary = json.loads(last)
    assert summary["n_episodes"] == 3 and summary["agent"] == "oracle"
    assert {"success", "spl", "soft_spl", "distance_to_goal"} <= set(summary)
    assert summary["success"] == 1.0
    rows = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert len(rows) == 3 and all(r["success"] == 1.0 for r in rows)
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert (
        eval_main(
            ["--agent", "oracle", "--first", "498", "--episodes", "2", "--json", "--out", str(tmp_path)]
        )
        == 0
    )
    ids = [json.loads(line)["episode_id"] for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert ids == ["val_100049_8", "val_100049_9"]  # the last two of the 500
    assert summary["split"] == "val" and summary["first"] == 0 and "episode_file" not in summary


def test_muvla_eval_on_an_episode_file_claims_no_split(tmp_path, capsys):
    path = tmp_path / "two.json.gz"
    save_episodes(path, load_episodes(pinned_episode_file("val_open_plan"))[:2])
    assert eval_main(["--agent", "oracle", "--episode-file", str(path), "--first", "1", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["split"] is None and summary["episode_file"] == str(path)
    assert summary["first"] == 1 and summary["n_episodes"] == 1


def test_muvla_eval_bad_input_is_a_clear_error(tmp_path, capsys):
    assert eval_main(["--agent", "oracle", "--episode-file", str(tmp_path / "missing.json.gz")]) == 2
    assert "missing.json.gz" in capsys.readouterr().err
    assert eval_main(["--agent", "oracle", "--episodes", "0"]) == 2
    assert eval_main(["--agent", "oracle", "--first", "500"]) == 2
    assert "--first must lie in [0, 499], got 500" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        eval_main(["--agent", "walker"])


def test_muvla_bench_lists_its_subcommands():
    help_text = bench_parser().format_help()
    assert "sim" in help_text and "mapping" in help_text
    out = subprocess.run(
        [sys.executable, "-m", "lerobot_muvla.bench.cli", "nonsense"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode != 0 and "invalid choice" in out.stderr and "sim" in out.stderr


def test_write_text_atomic_makes_its_folder_and_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    import os

    from lerobot_muvla.atomic_write import write_text_atomic

    path = tmp_path / "a" / "b" / "result.json"
    write_text_atomic(path, "old\n")
    assert path.read_text() == "old\n"

    def refuse(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError, match="disk full"):
        write_text_atomic(path, "new\n")
    assert path.read_text() == "old\n" and list(path.parent.iterdir()) == [path]
