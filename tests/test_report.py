"""The results report on a hand-written OUT tree: table values, "not run" rows, target verdicts
computed from the numbers, and the plots as real PNGs (no pipeline run needed)."""

from __future__ import annotations

import io
import json
import os
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image

from lerobot_muvla.report import cli, figures, targets
from lerobot_muvla.report.results import REPO, OutTree
from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file
from lerobot_muvla.sim.metrics import aggregate

N = 20
POLICIES = REPO / "policies"
# name -> (SR, SPL) on val: the rows below realise exactly these means.
VAL = {
    "random": (0.0, 0.0),
    "fbe": (0.7, 0.35),
    "l3mvn": (0.6, 0.4),
    "oracle": (1.0, 0.95),
    "muvla_full": (0.8, 0.6),
    "muvla_stage1_stage2": (0.75, 0.5),
    "muvla_stage2_stage3": (0.5, 0.4),
    "muvla_only_stage2": (0.4, 0.3),
}
OPEN_PLAN = {"random": (0.0, 0.0), "fbe": (0.5, 0.25)}  # MUVLA not evaluated there
MIX = "oracle=0.5,fbe=0.3,l3mvn+eps:0.1=0.2"
MAP = {
    "map": {"fact_precision": 0.5, "fact_recall": 0.4, "fact_f1": 0.4444, "category_f1": 0.8,
            "facts_stated_per_frame": 2.5},
    "shuffled": {"fact_precision": 0.1, "fact_recall": 0.08, "fact_f1": 0.0889, "category_f1": 0.5,
                 "facts_stated_per_frame": 2.4},
    "blank": {"fact_precision": 0.05, "fact_recall": 0.02, "fact_f1": 0.0286, "category_f1": 0.3,
              "facts_stated_per_frame": 1.1},
}  # fmt: skip


def _rows(split: str, sr: float, spl: float) -> list[dict]:
    """N rows with mean success sr and mean SPL spl (successes carry the SPL), on real episode ids."""
    episodes = load_episodes(pinned_episode_file(split))[:N]
    k = round(sr * N)
    rows = []
    for i, e in enumerate(episodes):
        ok = i < k
        rows.append({"episode_id": e.episode_id, "house_seed": e.house_seed, "goal": e.goal,
                     "geodesic_distance": e.geodesic_distance, "success": float(ok),
                     "spl": spl * N / k if ok else 0.0, "soft_spl": 0.5 * (spl * N / k if ok else 0.1),
                     "distance_to_goal": 0.0 if ok else 3.0, "num_steps": 50, "path_length": 5.0,
                     "called_stop": ok})  # fmt: skip
    return rows


def write_eval(out: Path, split: str, name: str, sr: float, spl: float) -> dict:
    folder = out / "eval" / split / name
    folder.mkdir(parents=True, exist_ok=True)
    rows = _rows(split, sr, spl)
    summary = {"agent": name, "split": split, **aggregate(rows)}
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "command.txt").write_text(
        f"{sys.executable} -m lerobot_muvla.eval.cli --agent {name} --split {split} --episodes {N} "
        f"--seed 0 --out {folder.resolve()}\n"
    )
    return summary


def _png(color: int) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.full((32, 32, 3), color, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def write_stage2(root: Path) -> None:
    """A two-episode stage-2 data file: episode 0 with 5 frames, episode 1 with 12."""
    (root / "data" / "chunk-000").mkdir(parents=True)
    (root / "meta").mkdir()
    ep = [0] * 5 + [1] * 12
    fr = list(range(5)) + list(range(12))
    maps = [{"bytes": _png(20 * f), "path": None} for f in fr]
    table = pa.table({"episode_index": ep, "frame_index": fr, "task_index": [0] * len(ep),
                      "observation.images.map": maps})  # fmt: skip
    pq.write_table(table, root / "data" / "chunk-000" / "file-000.parquet")
    pq.write_table(pa.table({"task_index": [0], "task": ["Find a chair."]}), root / "meta" / "tasks.parquet")
    (root / "meta" / "info.json").write_text(json.dumps({"total_episodes": 2, "total_frames": 17}))


def make_tree(out: Path) -> None:
    for name, (sr, spl) in VAL.items():
        write_eval(out, "val", name, sr, spl)
    for name, (sr, spl) in OPEN_PLAN.items():
        write_eval(out, "val_open_plan", name, sr, spl)
    traj = out / "traj"
    traj.mkdir(parents=True)
    (traj / "collect.json").write_text(json.dumps({"mix": MIX, "first_house": 0}))
    (traj / "summary_shard0of1.json").write_text(
        json.dumps({"episodes": 240, "frames": 19000, "success": 0.8})
    )
    (traj / "command.txt").write_text("python dataset_scripts/collect.py --out OUT/traj --episodes 240\n")
    profile = {"profile_file": str(POLICIES / "reproduce_small.json"), "profile": {"name": "small"}}
    (out / "profile.json").write_text(json.dumps(profile))
    (out / "map_understanding").mkdir()
    doc = {"n_frames": 50, "conditions": MAP, "command": "python -m lerobot_muvla.eval.map_understanding X"}
    (out / "map_understanding" / "full.json").write_text(json.dumps(doc))
    write_stage2(out / "stages" / "stage2")
    (out / "timings.json").write_text(json.dumps({"steps": {
        "collect": {"phase": "collect", "status": "done", "seconds": 125.0},
        "eval/val/fbe": {"phase": "eval", "status": "done", "seconds": 60.0}}}))  # fmt: skip


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    make_tree(out)
    results = out / "docs" / "RESULTS.md"
    images = out / "docs" / "images"
    rc = cli.main([str(out), "--results", str(results), "--images", str(images), "--episode", "val_100000_0"])
    assert rc == 0
    return out, results.read_text(), images


def _row(text: str, label: str, after: str) -> str:
    """The first table row starting with label after the heading line `after`."""
    start = text.index(after)
    line = next(x for x in text[start:].splitlines() if x.startswith(f"| {label} |"))
    return line


def test_table1_values_from_the_summaries(report):
    _, text, _ = report
    assert _row(text, "FBE", "## Table 1") == "| FBE | 0.700 | 0.350 | 0.190 | 0.90 | 20 |"
    assert _row(text, "MUVLA 1 + 2 + 3", "## Table 1").startswith("| MUVLA 1 + 2 + 3 | 0.800 | 0.600 |")
    # the open-plan table: FBE has a result, MUVLA does not
    assert _row(text, "FBE", "**val_open_plan**").startswith("| FBE | 0.500 | 0.250 |")
    assert _row(text, "MUVLA 1 + 2 + 3", "**val_open_plan**") == "| MUVLA 1 + 2 + 3 | not run |  |  |  |  |"
    assert (
        "- FBE: `python -m lerobot_muvla.eval.cli --agent fbe --split val --episodes 20 --seed 0 --out OUT/eval/val/fbe`"
        in text
    )


def test_commands_name_paths_relative_to_out_or_the_repository(report):
    out, text, _ = report
    assert str(out) not in text and sys.executable not in text
    assert "python -m lerobot_muvla.eval.cli --agent fbe --split val" in text
    assert "--seed 0 --out OUT/eval/val/fbe" in text
    assert "Profile: `policies/reproduce_small.json` (`small`)" in text


def test_portable_command_rewrites_each_kind_of_path(tmp_path):
    from lerobot_muvla.report.results import REPO, portable_command

    out = tmp_path / "out"
    command = (
        f"{REPO}/.venv/bin/muvla-eval --checkpoint {out}/runs/a/stage2_x --data={REPO}/data/stages "
        f"--episode-file /elsewhere/eps.json.gz --mix 'fbe=0.5 x' {out}"
    )
    assert portable_command(command, out, REPO) == (
        "muvla-eval --checkpoint OUT/runs/a/stage2_x --data=data/stages "
        "--episode-file /elsewhere/eps.json.gz --mix 'fbe=0.5 x' OUT"
    )


def test_missing_rows_read_not_run(report):
    _, text, _ = report
    assert _row(text, "3", "## Table 2") == "| 3 | not run |  |  |  |  |"
    assert _row(text, "1 + 2", "## Table 2").startswith("| 1 + 2 | 0.750 | 0.500 |")
    for label in ("map input off", "stage 1 without CoT", "CoT-only stage 1, no stage 3"):
        assert _row(text, label, "## Table 3") == f"| {label} | not run |  |  |  |  |"
    for label in ("no reward head", "instant reward", "turning-penalised reward"):
        assert _row(text, label, "## Table 4") == f"| {label} | not run |  |  |  |  |"
    assert "Table 2 val: 4 of 5 rows (20 episodes)" in text
    assert "Table 3 val: 0 of 4 rows; val_open_plan: 0 of 4 rows" in text  # the reference row is not counted


def test_map_understanding_table(report):
    _, text, _ = report
    assert _row(text, "full", "## Is the map understood?") == (
        "| full | map | 0.500 | 0.400 | 0.444 | 0.800 | 2.50 | 50 |"
    )
    assert "fact F1 on the map minus the best control (shuffled) = +0.356 (higher on the true map" in text


def test_map_table_with_no_map_priors_and_intervals(tmp_path):
    from lerobot_muvla.report.tables import map_table

    prior = {"fact_precision": 0.45, "fact_recall": 0.5, "fact_f1": 0.4737, "category_f1": 0.6,
             "facts_stated_per_frame": 3.0}  # fmt: skip
    doc = {
        "n_frames": 50,
        "conditions": {**MAP, "prior_matched": prior},
        "difference": {
            "map - prior_matched": {"fact_f1_difference": -0.0293, "ci95_low": -0.08, "ci95_high": 0.02}
        },
    }
    (tmp_path / "map_understanding").mkdir()
    (tmp_path / "map_understanding" / "full.json").write_text(json.dumps(doc))
    text = map_table(OutTree(tmp_path))
    assert "| full | prior_matched | 0.450 | 0.500 | 0.474 | 0.600 | 3.00 | 50 |" in text
    assert "minus the best control (prior_matched) = -0.029 (not higher than a control)" in text
    assert "map - prior_matched: -0.029 (95 % bootstrap interval over frames -0.080 to +0.020)" in text


def test_target_verdicts_are_computed(report, tmp_path):
    out, text, _ = report
    # MUVLA 0.8 / 0.6 beats FBE (0.7 / 0.35) and L3MVN (0.6 / 0.4) but not the oracle (1.0 / 0.95)
    assert "**MUVLA (1+2+3) beats every demonstrator it learned from on SR and SPL (val): no**" in text
    assert "against the non-privileged demonstrators only (fbe, l3mvn): yes" in text
    assert "(val_open_plan): not evaluable**" in text
    # only_stage3 was not run: the ordering cannot be decided
    assert "**stage ordering 1+2+3 > 1+2 and 2+3 > 2 > 3 on SR and SPL (val): not evaluable**" in text
    assert "SR 2 > 3: not evaluable (3 not run)" in text
    tree = OutTree(out)
    v = targets.beats_demonstrators(tree, "val")
    sr_fbe = next(line for line in v.lines if line.startswith("SR MUVLA > fbe"))
    assert "0.800 vs 0.700, holds (paired +0.100 ± 0.069 over 20 episodes, within 2 SE" in sr_fbe
    # with only_stage3 below only_stage2 the ordering holds; above it on SR, it fails
    copy = tmp_path / "out"
    make_tree(copy)
    write_eval(copy, "val", "muvla_only_stage3", 0.2, 0.1)
    v = targets.stage_ordering(OutTree(copy), "val")
    assert v.answer == "yes" and v.lines[-1].endswith(
        "differences are within 2 SE: those hold on the means only"
    )
    write_eval(copy, "val", "muvla_only_stage3", 0.45, 0.1)
    v = targets.stage_ordering(OutTree(copy), "val")
    assert v.answer == "no"
    assert any(line.startswith("SR 2 > 3: 0.400 vs 0.450, does not hold") for line in v.lines)


def test_plots_are_valid_pngs(report):
    out, text, images = report
    expected = ["bars_val", "bars_val_open_plan", "success_vs_distance_val", "success_vs_distance_val_open_plan",
                "trajectories", "map_sequence"]  # fmt: skip
    for name in expected:
        path = images / f"{name}.png"
        assert path.is_file(), name
        with Image.open(path) as im:
            im.verify()
        with Image.open(path) as im:
            assert im.format == "PNG" and 400 <= im.width <= 4000 and 200 <= im.height <= 3000, (
                name,
                im.size,
            )
            assert len(np.unique(np.asarray(im.convert("L")))) > 5, f"{name} looks blank"
        assert f"](images/{name}.png)" in text
    assert "no MUVLA checkpoint under OUT/runs/full, so FBE only" in text


def test_charts_show_the_navigator_and_the_shipped_checkpoint_only_where_evaluated(tmp_path):
    write_eval(tmp_path, "val", "fbe", 0.7, 0.35)
    names = [n for _, n in cli._agent_names(OutTree(tmp_path))]
    assert "muvla_full" in names and "muvla_navigator" not in names and "muvla_shipped" not in names
    write_eval(tmp_path, "val_large", "muvla_shipped", 0.4, 0.2)
    labels = dict((n, label) for label, n in cli._agent_names(OutTree(tmp_path)))
    assert labels["muvla_shipped"] == "MUVLA shipped" and "muvla_navigator" not in labels


def test_distance_bins_and_map_sequence(tmp_path):
    rows = [{"geodesic_distance": d, "success": s} for d, s in [(1.0, 1), (1.5, 0), (3.0, 1), (20.0, 0)]]
    labels, rates, counts = figures.success_by_distance(rows)
    assert labels[:2] == ["0-2", "2-4"] and rates[:3] == [0.5, 1.0, None] and counts == [2, 1, 0, 0, 0, 0, 1]
    write_stage2(tmp_path / "stage2")
    image, info = figures.map_sequence(tmp_path / "stage2")
    assert info["episode_index"] == 1 and info["steps"] == [0, 2, 3, 5, 6, 8, 9, 11]
    assert info["task"] == "Find a chair." and image.width > 4 * 128


def test_malformed_summary_is_an_error_not_a_missing_row(tmp_path):
    folder = tmp_path / "eval" / "val" / "fbe"
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps({"success": 0.5, "n_episodes": 3}))
    rc = cli.main([str(tmp_path), "--results", str(tmp_path / "R.md"), "--images", str(tmp_path / "i"),
                   "--no-replay"])  # fmt: skip
    assert rc == 2 and not (tmp_path / "R.md").exists()


def test_notes_are_linked_by_section_and_every_link_resolves(tmp_path):
    make_tree(tmp_path)
    notes = tmp_path / "docs" / "notes.md"
    notes.parent.mkdir()
    notes.write_text("# Runs\n\n## Run X, by hand (stage 2, 1 000 x 32)\n\nA run outside OUT.\n")
    results, images = tmp_path / "docs" / "RESULTS.md", tmp_path / "docs" / "images" / "results"
    rc = cli.main([str(tmp_path), "--results", str(results), "--images", str(images), "--no-replay",
                   "--notes", str(notes)])  # fmt: skip
    assert rc == 0
    text = results.read_text()
    assert text.index("## Wall time") < text.index("## Notes by hand")
    assert (
        "- [Run X, by hand (stage 2, 1 000 x 32)](notes.md#run-x-by-hand-stage-2-1-000-x-32)"
        in text
    )
    assert "A run outside OUT." not in text
    links = [line.split("](", 1)[1].rstrip(")") for line in text.splitlines() if line.startswith("![")]
    assert links and all((results.parent / link).is_file() for link in links)


def test_missing_notes_file_is_an_error_and_keeps_the_old_report(tmp_path, capsys):
    make_tree(tmp_path)
    results = tmp_path / "RESULTS.md"
    results.write_text("old report\n")
    rc = cli.main([str(tmp_path), "--results", str(results), "--images", str(tmp_path / "i"), "--no-replay",
                   "--notes", str(tmp_path / "absent.md")])  # fmt: skip
    assert rc == 2 and results.read_text() == "old report\n"
    err = capsys.readouterr().err
    assert "--notes" in err and "absent.md" in err


def test_shipped_section_pairs_the_checkpoint_with_its_demonstrators_and_checks_the_floor(tmp_path):
    write_eval(tmp_path, "val", "fbe", 0.7, 0.35)
    write_eval(tmp_path, "val", "l3mvn", 0.6, 0.4)
    write_eval(tmp_path, "val", "muvla_shipped", 0.5, 0.2)
    write_eval(tmp_path, "val_large", "muvla_shipped", 0.3, 0.1)  # no explorers there
    results = tmp_path / "RESULTS.md"
    rc = cli.main([str(tmp_path), "--results", str(results), "--images", str(tmp_path / "i"), "--no-replay"])
    assert rc == 0
    text = results.read_text()
    section = text[text.index("## The shipped checkpoint") : text.index("## Table 1")]
    assert "**The floor (SR ≥ 0.5 and SPL ≥ 0.25 on val): not met** (SR 0.500 and SPL 0.200)" in section
    assert (
        "**The goal (at or above the demonstrators): not evaluable** (not run: val_open_plan: shipped, FBE, "
        "L3MVN-style; val_large: FBE, L3MVN-style)" in section
    )
    assert "| shipped (20 episodes) | 0.500 | 0.200 |" in section
    assert "| shipped − FBE (paired, ± SE) | -0.200 ± " in section and "| L3MVN-style | 0.600 | 0.400 |" in section
    large = section[section.index("**val_large**") :]
    assert "| shipped (20 episodes) | 0.300 | 0.100 |" in large and "paired" not in large  # nothing to pair with
    assert "`python -m lerobot_muvla.report.paired shipped=OUT/eval/val/muvla_shipped FBE=OUT/eval/val/fbe " in section
    assert "How the episodes ended: not computed (--no-replay)." in section
    for split in ("val", "val_open_plan", "val_large"):
        write_eval(tmp_path, split, "fbe", 0.4, 0.2)
        write_eval(tmp_path, split, "l3mvn", 0.5, 0.2)
        write_eval(tmp_path, split, "muvla_shipped", 0.5, 0.25)
    assert cli.main([str(tmp_path), "--results", str(results), "--images", str(tmp_path / "i"), "--no-replay"]) == 0
    text = results.read_text()
    assert "**The floor (SR ≥ 0.5 and SPL ≥ 0.25 on val): met**" in text
    assert "**The goal (at or above FBE and L3MVN-style on SR and SPL, every split): met**" in text
    assert "  - val_large SR: shipped 0.500, L3MVN-style 0.500 (paired +0.000 ± 0.000)" in text


def test_shipped_section_replays_the_failures_and_draws_them(tmp_path, capsys):
    from lerobot_muvla.eval.cli import main as eval_main

    played = tmp_path / "played"
    assert eval_main(["--agent", "oracle", "--episodes", "2", "--json", "--out", str(played)]) == 0
    capsys.readouterr()
    for name in ("muvla_shipped", "fbe", "l3mvn"):  # the same two val episodes under each name
        folder = tmp_path / "out" / "eval" / "val" / name
        folder.mkdir(parents=True)
        for f in ("summary.json", "episodes.jsonl"):
            (folder / f).write_bytes((played / f).read_bytes())
    results, images = tmp_path / "docs" / "RESULTS.md", tmp_path / "docs" / "images"
    assert cli.main([str(tmp_path / "out"), "--results", str(results), "--images", str(images)]) == 0
    text = results.read_text()
    assert "| shipped | 2 | 0 | 0 | 0 | 0 | 0 | 1.000 |" in text
    assert "Command: `python -m lerobot_muvla.report.failures shipped=OUT/eval/val/muvla_shipped" in text
    assert "](images/failures_val.png)" in text and Image.open(images / "failures_val.png").size[0] > 100


def test_notes_default_to_the_run_profiles_report_notes(tmp_path):
    make_tree(tmp_path)
    doc = json.loads((tmp_path / "profile.json").read_text())
    doc["profile"]["report"] = {"notes": ["docs/notes/navigator.md"]}
    (tmp_path / "profile.json").write_text(json.dumps(doc))
    results = tmp_path / "RESULTS.md"
    assert cli.main([str(tmp_path), "--results", str(results), "--images", str(tmp_path / "i"), "--no-replay"]) == 0
    text = results.read_text()
    link = Path(os.path.relpath(REPO / "docs" / "notes" / "navigator.md", tmp_path)).as_posix()
    assert f"Written by hand in [navigator.md]({link}):" in text
    assert f"- [What limits it]({link}#what-limits-it)" in text
