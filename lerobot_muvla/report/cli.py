"""``python -m lerobot_muvla.report OUT --results docs/RESULTS.md --images docs/images/results``.

Writes RESULTS.md from whatever OUT holds (a partial run gives a partial report with "not run"
rows) and its plots as PNGs; the replayed trajectories need the simulator (and torch for the MUVLA
panel), ``--no-replay`` leaves them out.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from pathlib import Path

from lerobot_muvla.atomic_write import write_text_atomic
from lerobot_muvla.report import figures, plots, shipped, tables, targets
from lerobot_muvla.report.results import OutTree
from lerobot_muvla.sim.episodes import EVAL_SPLITS

REPO = Path(__file__).resolve().parents[2]


def _agent_names(tree: OutTree) -> list[tuple[str, str]]:
    names = list(tables.TABLE1_AGENTS)
    for split in EVAL_SPLITS:
        names += [n for n in tree.eval_names(split) if n in tables.AGENT_LABELS and n not in names]
    muvlas = [("MUVLA", "muvla_full")] + [  # the navigator and the shipped checkpoint, where evaluated
        (label, n)
        for label, n in (("MUVLA navigator", "muvla_navigator"), ("MUVLA shipped", "muvla_shipped"))
        if any(n in tree.eval_names(split) for split in EVAL_SPLITS)
    ]
    return [(tables.AGENT_LABELS[n].replace(" (privileged)", ""), n) for n in names] + muvlas


def _saved(image, path: Path, caption: str, absent: str) -> tuple[Path | None, str]:
    return (plots.save_png(image, path), caption) if image is not None else (None, absent)


def draw_figures(tree: OutTree, images: Path, replay: bool = True, episode_id: str | None = None,
                 muvla: str = "full", log=print) -> dict[str, tuple[Path | None, str]]:  # fmt: skip
    """{figure: (png path or None, caption or why it is absent)}."""
    out: dict[str, tuple[Path | None, str]] = {}
    names = _agent_names(tree)
    for split in EVAL_SPLITS:
        out[f"bars_{split}"] = _saved(figures.bars(tree, split, names), images / f"bars_{split}.png",
                                      f"SR and SPL per agent on {split}", f"no evaluation on {split}")  # fmt: skip
        out[f"success_vs_distance_{split}"] = _saved(
            figures.distance_chart(tree, split, names), images / f"success_vs_distance_{split}.png",
            f"success rate against geodesic start distance on {split} (bins in m; n = episodes per bin)",
            f"no per-episode rows on {split}")  # fmt: skip
    if replay:
        out["trajectories"] = _trajectories(tree, images, episode_id, muvla, log)
    else:
        out["trajectories"] = (None, "not drawn (--no-replay)")
    seq = figures.map_sequence(tree.out / "stages" / "stage2")
    if seq is None:
        out["map_sequence"] = (None, "no stage-2 dataset under OUT/stages/stage2")
    else:
        img, info = seq
        caption = (f"egocentric map images of stage-2 episode {info['episode_index']} at steps "
                   f"{', '.join(map(str, info['steps']))}")  # fmt: skip
        out["map_sequence"] = _saved(img, images / "map_sequence.png", caption, "")
    return out


def _trajectories(tree: OutTree, images: Path, episode_id: str | None, muvla: str, log):
    """One val episode replayed by FBE and, when its checkpoint exists, by MUVLA (``muvla`` ablation)."""
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.report.results import command_arg

    episode = figures.pick_episode(tree, episode_id)
    fbe = tree.eval("val", "fbe")
    seed = int(command_arg(fbe.command if fbe else None, "--seed") or 0)
    players: list[tuple[str, object]] = [("FBE", make_agent("fbe", seed=seed))]
    ckpt = figures.muvla_checkpoint(tree, REPO, muvla)
    if ckpt is not None:
        import shlex

        from lerobot_muvla.eval.cli import split_policy_overrides
        from lerobot_muvla.eval.policy_agent import PolicyAgent

        # Replay with the evaluation's own --policy.* settings (e.g. its decoding) and seed.
        evaluated = tree.eval("val", f"muvla_{muvla}")
        command = evaluated.command if evaluated is not None and evaluated.command else ""
        _, overrides = split_policy_overrides(shlex.split(command))
        policy_seed = int(command_arg(command or None, "--seed") or 0)
        players.append((f"MUVLA ({muvla})", PolicyAgent(ckpt, overrides=overrides, seed=policy_seed)))
        shown = tree.portable(str(ckpt.resolve()))
        settings = "".join(f" --policy.{k}={v}" for k, v in overrides.items())
        note = f"; MUVLA checkpoint {shown}{settings}"
    else:
        note = f"; no MUVLA checkpoint under OUT/runs/{muvla}, so FBE only"
    log(f"report: replaying {episode.episode_id} with {', '.join(p for p, _ in players)}")
    img, _ = figures.trajectories(episode, players)
    path = plots.save_png(img, images / "trajectories.png")
    return path, f"val episode {episode.episode_id} replayed (agent seed {seed}){note}"


def render(
    tree: OutTree,
    figs: dict[str, tuple[Path | None, str]],
    results: Path,
    command: str,
    notes: list[str] | None = None,
    shipped_text: str = shipped.NOT_RUN,
) -> str:
    descriptions = tree.ablation_descriptions()
    t2, s2 = tables.ablation_table(tree, tables.TABLE2, descriptions)
    t3, s3 = tables.ablation_table(tree, tables.TABLE3, descriptions)
    t4, s4 = tables.ablation_table(tree, tables.TABLE4, descriptions)
    lines = [
        "# Results",
        "",
        f"Generated by `{tree.portable(command)}` on {time.strftime('%Y-%m-%d %H:%M')}, OUT being the output "
        "folder of `make reproduce` (`outputs/reproduce` by default); commands below name their paths "
        "relative to OUT or to the repository. Every number below "
        "is read from a file the pipeline (`python -m lerobot_muvla.reproduce`, docs/reproduce.md) wrote, "
        "with the command that made it; a row without a result reads *not run*. SR = success rate, "
        "SPL = success weighted by path length, SoftSPL = progress weighted by path length, DTG = distance "
        "to goal at the end (m); all on the pinned episodes of `envs/`.",
        "",
        "## What ran, at what scale",
        "",
        tables.scale_section(tree),
        f"Rows with results: Table 2 {s2}. Table 3 {s3}. Table 4 {s4}.",
        "",
        "## The shipped checkpoint",
        "",
        shipped_text,
        "## Table 1: agents and MUVLA",
        "",
        tables.table1(tree),
        "## Table 2: stage combinations",
        "",
        t2,
        "## Table 3: map and text targets",
        "",
        t3,
        "## Table 4: reward variants",
        "",
        t4,
        "",
        "## Is the map understood? (stage 1)",
        "",
        "Facts (category, direction, distance bucket) the stage-1 model states about held-out maps, against "
        "the truth, with controls: another frame's map (`shuffled`), an empty map (`blank`) and, where "
        "recorded, no model at all (`prior_matched` / `prior_best`: the most frequent true facts stated "
        "for every frame, as many as the model states / as many as give the best F1) (docs/policy.md).",
        "",
        tables.map_table(tree),
        "## Targets",
        "",
        "Computed from the tables above (a > b: a's mean is higher; the paired difference over the same "
        "episodes and its standard error say whether it is beyond noise).",
        "",
    ]
    verdicts = [targets.beats_demonstrators(tree, s) for s in EVAL_SPLITS] + [
        targets.stage_ordering(tree, "val")
    ]
    verdicts += [
        targets.beats_demonstrators(tree, s, "muvla_navigator", "the MUVLA navigator", "traj_navigator")
        for s in EVAL_SPLITS
    ]
    for v in verdicts:
        lines += [f"- **{v.claim}: {v.answer}**", *[f"  - {line}" for line in v.lines]]
    lines += ["", "## Plots", ""]
    for key, (path, caption) in figs.items():
        if path is None:
            lines += [f"- {key}: not drawn — {caption}", ""]
        else:
            rel = os.path.relpath(path, results.parent)
            lines += [f"![{caption}]({rel})", "", f"*{caption}.*", ""]
    lines += ["## Wall time", "", tables.timing_section(tree)]
    lines += ["", *(notes or [])]
    return "\n".join(lines).rstrip() + "\n"


def notes_section(paths: list[str], results: Path) -> list[str]:
    """Links to the --notes files and their level-2 sections: runs outside OUT and diagnoses written by
    hand, which a regenerated report must point to without copying them. Read before anything is
    written, so a missing file changes nothing."""
    lines = []
    for name in paths:
        path = Path(name)
        if not path.is_file():
            raise FileNotFoundError(f"--notes {name}: no such file")
        rel = os.path.relpath(path, results.parent)
        heads = [line[3:].strip() for line in path.read_text().splitlines() if line.startswith("## ")]
        lines += [f"Written by hand in [{path.name}]({rel}):", ""]
        lines += [f"- [{h}]({rel}#{github_anchor(h)})" for h in heads] + [""]
    return ["## Notes by hand", "", *lines] if lines else []


def profile_notes(tree: OutTree) -> list[str]:
    """The notes the run's profile names (report.notes, repository-relative): the default of --notes,
    so that `make reproduce` and a report run by hand link the same hand-written pages."""
    report = ((tree.profile() or {}).get("profile") or {}).get("report") or {}
    return [str(REPO / name) for name in report.get("notes", [])]


def github_anchor(heading: str) -> str:
    """The fragment GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    kept = "".join(c for c in heading.lower() if c.isalnum() or c in " -_")
    return kept.replace(" ", "-")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m lerobot_muvla.report", description=__doc__.splitlines()[0])
    p.add_argument("out", help="the reproduce output folder")
    p.add_argument("--results", default="docs/RESULTS.md", help="Markdown file to write")
    p.add_argument("--images", default="docs/images/results", help="folder for the PNG plots")
    p.add_argument(
        "--no-replay",
        action="store_true",
        help="skip the replays: the trajectory figure and the shipped checkpoint's failure breakdown",
    )
    p.add_argument("--episode", default=None, help="val episode id of the trajectory figure")
    p.add_argument("--muvla", default="full", help="ablation whose checkpoint the trajectory figure replays")
    p.add_argument(
        "--notes",
        action="append",
        default=None,
        metavar="FILE",
        help="Markdown written by hand to link, with its sections, at the end (repeatable; default: the "
        "run profile's report.notes)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    try:
        tree = OutTree(args.out)
        results, images = Path(args.results), Path(args.images)
        notes = notes_section(profile_notes(tree) if args.notes is None else args.notes, results)
        figs = draw_figures(tree, images, not args.no_replay, args.episode, args.muvla)
        shipped_text, shipped_charts = shipped.section(tree, images, results, not args.no_replay)
        command = shlex.join(["python", "-m", "lerobot_muvla.report", *argv])
        text = render(tree, figs, results, command, notes, shipped_text)
    except (FileNotFoundError, ValueError) as e:
        print(f"report: {e}", file=sys.stderr)
        return 2
    write_text_atomic(results, text)
    drawn = [str(p) for p, _ in figs.values() if p is not None] + [str(p) for p in shipped_charts]
    print(f"report: wrote {results} and {len(drawn)} plots under {images}")
    return 0
