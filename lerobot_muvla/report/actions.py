"""``python -m lerobot_muvla.report.actions [LABEL=]FOLDER ...``: how agents move, from the action
strings of their muvla-eval rows (episodes.jsonl "actions", one letter per step: S stop, F forward,
L left, R right). A policy can lose success by dithering rather than by heading the wrong way; these
counts tell the two apart:

- ``forward_share``: forward moves over all steps;
- ``turn_reversal_share``: steps that turn back the way the previous step turned (L after R or R
  after L): a 30° move undone at once, which a planner following a path almost never makes;
- ``spins_per_episode``: runs of 12 turns one way (a full 360° in place), per episode;
- ``steps_per_episode``: the mean episode length (the step limit ends a failed search).

FOLDER takes the same ``LABEL=`` and ``+`` forms as report.paired.
"""

from __future__ import annotations

import argparse
import json
import re
import sys

from lerobot_muvla.constants import TURN_ANGLE_DEG
from lerobot_muvla.report.paired import load_spec

SPIN_TURNS = round(360 / TURN_ANGLE_DEG)


def action_stats(action_strings: list[str]) -> dict[str, float]:
    """The counts above over a list of per-episode action strings."""
    if not action_strings:
        raise ValueError("no episodes")
    steps = sum(len(s) for s in action_strings)
    reversals = sum(len(re.findall(r"(?=LR|RL)", s)) for s in action_strings)
    spins = sum(len(re.findall(rf"L{{{SPIN_TURNS}}}|R{{{SPIN_TURNS}}}", s)) for s in action_strings)
    return {
        "episodes": len(action_strings),
        "steps_per_episode": steps / len(action_strings),
        "forward_share": sum(s.count("F") for s in action_strings) / max(steps, 1),
        "turn_reversal_share": reversals / max(steps, 1),
        "spins_per_episode": spins / len(action_strings),
    }


def load_with_actions(spec: str):
    """load_spec(spec), refusing an evaluation whose rows do not carry their actions."""
    label, result = load_spec(spec)
    missing = [r["episode_id"] for r in result.rows if "actions" not in r]
    if missing:
        raise ValueError(
            f"{spec}: {len(missing)} rows (first {missing[0]}) have no 'actions': evaluated before muvla-eval "
            "recorded them; evaluate again"
        )
    return label, result


def stats_of(spec: str) -> tuple[str, dict[str, float]]:
    label, result = load_with_actions(spec)
    return label, action_stats([r["actions"] for r in result.rows])


def markdown(stats: dict[str, dict[str, float]]) -> str:
    lines = [
        "| | episodes | steps / episode | forward share | turn reversals / step | 360° spins / episode |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, s in stats.items():
        lines.append(
            f"| {label} | {s['episodes']} | {s['steps_per_episode']:.1f} | {s['forward_share']:.3f} | "
            f"{s['turn_reversal_share']:.3f} | {s['spins_per_episode']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m lerobot_muvla.report.actions", description=__doc__.splitlines()[0]
    )
    p.add_argument("folders", nargs="+", help="[LABEL=]FOLDER of each muvla-eval --out folder")
    p.add_argument("--json", action="store_true", help="print JSON instead of the markdown table")
    args = p.parse_args(argv)
    try:
        stats = dict(stats_of(spec) for spec in args.folders)
    except (FileNotFoundError, ValueError) as err:
        print(f"actions: {err}", file=sys.stderr)
        return 1
    print(json.dumps(stats, indent=2) if args.json else markdown(stats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
