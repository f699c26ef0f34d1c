"""RESULTS.md's "The shipped checkpoint" section, built from OUT like every other section.

The profile's ``eval.checkpoints`` entry ``shipped`` (checkpoints/muvla_objectnav, evaluated with the
decoding its config.json carries) is written to OUT/eval/SPLIT/muvla_shipped beside the explorers
it imitated. Per split the section gives its SR, SPL, SoftSPL and DTG with the paired differences
against FBE and L3MVN-style over the same episodes (report.paired), the failure breakdown of the
three (report.failures: a replay of every episode, skipped with ``--no-replay``) with its chart,
and the issue's targets as computed verdicts: the floor on val and the demonstrators' SR and SPL.
"""

from __future__ import annotations

import os
from pathlib import Path

from lerobot_muvla.report import failures, paired, plots
from lerobot_muvla.report.results import OutTree
from lerobot_muvla.report.tables import code
from lerobot_muvla.report.targets import compare
from lerobot_muvla.sim.episodes import EVAL_SPLITS

SHIPPED = "muvla_shipped"
EXPLORERS = (("FBE", "fbe"), ("L3MVN-style", "l3mvn"))  # the shipped navigator's demonstrators
FLOOR_SPLIT = "val"
FLOOR = (("success", "SR", 0.5), ("spl", "SPL", 0.25))  # the navigator's floor on val
FLOOR_TEXT = " and ".join(f"{label} ≥ {bound:g}" for _, label, bound in FLOOR) + f" on {FLOOR_SPLIT}"
NOT_RUN = "not run (no OUT/eval/SPLIT/muvla_shipped: the profile's eval.checkpoints entry `shipped`)\n"


def _specs(tree: OutTree, split: str) -> list[tuple[str, str, Path]]:
    """(label, eval name, folder) of the shipped checkpoint and the explorers evaluated on split."""
    out = [("shipped", SHIPPED, tree.out / "eval" / split / SHIPPED)]
    out += [(label, name, tree.out / "eval" / split / name) for label, name in EXPLORERS]
    return [(label, name, folder) for label, name, folder in out if tree.eval(split, name) is not None]


def _folder_arg(tree: OutTree, label: str, folder: Path) -> str:
    return f"{label}=OUT/{folder.relative_to(tree.out).as_posix()}"


def floor_lines(tree: OutTree) -> list[str]:
    """The floor (SR >= 0.5 and SPL >= 0.25 on val) and the goal (at or above FBE and L3MVN-style
    on SR and SPL on every split), each read from the evaluations, with the paired differences."""
    mine = tree.eval(FLOOR_SPLIT, SHIPPED)
    if mine is None:
        return [f"- **The floor ({FLOOR_TEXT}): not evaluable** (not run)"]
    met = all(mine.value(m) >= bound for m, _, bound in FLOOR)
    values = " and ".join(f"{label} {mine.value(m):.3f}" for m, label, _ in FLOOR)
    lines = [f"- **The floor ({FLOOR_TEXT}): {'met' if met else 'not met'}** ({values})"]
    comps, missing = [], []
    for split in EVAL_SPLITS:
        a = tree.eval(split, SHIPPED)
        runs = [("shipped", a)] + [(label, tree.eval(split, name)) for label, name in EXPLORERS]
        absent = [label for label, r in runs if r is None]
        if absent:
            missing.append(f"{split}: {', '.join(absent)}")
            continue
        for label, b in runs[1:]:
            comps += [(split, label, metric_label, compare(a, b, metric, SHIPPED, b.name))
                      for metric, metric_label, _ in FLOOR]  # fmt: skip
    if missing:
        lines.append(
            f"- **The goal (at or above the demonstrators): not evaluable** (not run: {'; '.join(missing)})"
        )
        return lines
    held = all(c.a_value >= c.b_value for *_, c in comps)
    lines.append(f"- **The goal (at or above FBE and L3MVN-style on SR and SPL, every split): "
                 f"{'met' if held else 'not met'}**")  # fmt: skip
    for split, label, metric_label, c in comps:
        pair = (
            "not paired: fewer than 2 common episodes"
            if c.diff is None
            else f"paired {c.diff:+.3f} ± {c.se:.3f}"
        )
        lines.append(f"  - {split} {metric_label}: shipped {c.a_value:.3f}, {label} {c.b_value:.3f} ({pair})")
    return lines


def section(tree: OutTree, images: Path, results: Path, replay: bool = True) -> tuple[str, list[Path]]:
    """(markdown, the charts drawn) of the shipped checkpoint on every split it played; the charts
    are written under images and linked relative to the results file."""
    lines, drawn = [], []
    splits = [s for s in EVAL_SPLITS if tree.eval(s, SHIPPED) is not None]
    if not splits:
        return NOT_RUN, drawn
    lines += [
        "`checkpoints/muvla_objectnav`, evaluated with the decoding its config.json carries, beside the "
        "explorers it imitated on the same episodes. Paired differences are over the same episodes, ± one "
        "standard error (`python -m lerobot_muvla.report.paired`).",
        "",
        *floor_lines(tree),
        "",
    ]
    for split in splits:
        specs = _specs(tree, split)
        folders = [(label, folder) for label, _, folder in specs]
        result = paired.compare(f"shipped={folders[0][1]}", [f"{lbl}={f}" for lbl, f in folders[1:]])
        lines += [f"**{split}**", "", paired.markdown(result), "", "Commands:", ""]
        for label, name, _ in specs:
            command = tree.eval(split, name).command
            lines.append(f"- {label}: {code(tree.portable(command)) if command else '(no command.txt)'}")
        args = " ".join(_folder_arg(tree, label, folder) for label, folder in folders)
        if len(folders) > 1:
            lines.append(f"- paired: `python -m lerobot_muvla.report.paired {args}`")
        lines.append("")
        if not replay:
            lines += ["How the episodes ended: not computed (--no-replay).", ""]
            continue
        stats = dict(failures.stats_of(f"{label}={folder}") for label, folder in folders)
        lines += [
            "How the episodes ended (each one replayed from its recorded actions: the goal never in view, "
            "in view but never within 1 m of a view point, within 1 m but not stopped at):",
            "",
            failures.markdown(stats),
            "",
            f"Command: `python -m lerobot_muvla.report.failures {args}`",
            "",
        ]
        caption = f"How the {split} episodes ended, the shipped checkpoint beside its demonstrators"
        png = plots.save_png(failures.chart(stats, caption), images / f"failures_{split}.png")
        drawn.append(png)
        lines += [f"![{caption}]({os.path.relpath(png, results.parent)})", ""]
    return "\n".join(lines), drawn
