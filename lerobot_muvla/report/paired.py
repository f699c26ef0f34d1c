"""``python -m lerobot_muvla.report.paired A B [B ...]``: one evaluation against others on the same
episodes, as a markdown table: A's SR, SPL, SoftSPL and DTG, and A − B on each with its paired
standard error (matched by episode id), so that a difference inside the noise reads as such.

A and B are muvla-eval ``--out`` folders (summary.json + episodes.jsonl); name one ``LABEL=FOLDER``
to choose its label in the table, and join shards of one evaluation (``--first`` / ``--episodes``
slices of the same episode file) with ``+``: ``LABEL=FOLDER1+FOLDER2`` (their rows together, the
means recomputed; an episode in two shards is an error). An interrupted evaluation (no summary.json
yet, its finished episodes in episodes.jsonl.partial) counts with the episodes it finished.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lerobot_muvla.report.results import load_eval
from lerobot_muvla.report.targets import paired

METRICS = (("success", "SR"), ("spl", "SPL"), ("soft_spl", "SoftSPL"), ("distance_to_goal", "DTG (m)"))


def load_spec(spec: str):
    """A `[LABEL=]FOLDER[+FOLDER...]` argument: its label and its (joined) evaluation."""
    label, sep, folders = spec.partition("=")
    if not sep:
        label, folders = Path(spec).name, spec
    from dataclasses import replace

    from lerobot_muvla.sim.metrics import aggregate

    shards = []
    for folder in folders.split("+"):
        result = load_eval(Path(folder), "", label) or _interrupted(Path(folder), label)
        if result is None:
            raise FileNotFoundError(f"{folder}/summary.json not found: not a muvla-eval --out folder")
        shards.append(result)
    if len(shards) == 1:
        return label, shards[0]

    rows = [r for s in shards for r in s.rows]
    ids = [r["episode_id"] for r in rows]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{spec}: an episode appears in more than one shard")
    return label, replace(shards[0], summary={**shards[0].summary, **aggregate(rows)}, rows=rows)


def _interrupted(folder: Path, label: str):
    """An interrupted muvla-eval's finished episodes (episodes.jsonl.partial), or None."""
    from lerobot_muvla.report.results import EvalResult
    from lerobot_muvla.sim.metrics import aggregate

    partial = folder / "episodes.jsonl.partial"
    if not partial.is_file():
        return None
    rows = [json.loads(line) for line in partial.read_text().splitlines() if line.strip()]
    if not rows:
        return None
    return EvalResult("", label, aggregate(rows), rows, None, folder)


def compare(a_spec: str, b_specs: list[str]) -> dict:
    """{label, n, metrics, against: {label_b: {metric: {b, diff, se, n}}}}."""
    label, a = load_spec(a_spec)
    out = {"label": label, "n": a.n, "metrics": {m: a.value(m) for m, _ in METRICS}, "against": {}}
    for spec in b_specs:
        label_b, b = load_spec(spec)
        rows = {}
        for metric, _ in METRICS:
            diff, se, n = paired(a, b, metric)
            rows[metric] = {"b": b.value(metric), "diff": diff, "se": se, "n": n}
        out["against"][label_b] = rows
    return out


def markdown(result: dict) -> str:
    head = ["", *[name for _, name in METRICS]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines.append(
        f"| {result['label']} ({result['n']} episodes) | "
        + " | ".join(f"{result['metrics'][m]:.3f}" for m, _ in METRICS)
        + " |"
    )
    for label_b, rows in result["against"].items():
        lines.append(f"| {label_b} | " + " | ".join(f"{rows[m]['b']:.3f}" for m, _ in METRICS) + " |")
        cells = []
        for m, _ in METRICS:
            r = rows[m]
            cells.append("—" if r["diff"] is None else f"{r['diff']:+.3f} ± {r['se']:.3f}")
        lines.append(f"| {result['label']} − {label_b} (paired, ± SE) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m lerobot_muvla.report.paired", description=__doc__.splitlines()[0]
    )
    p.add_argument("a", help="[LABEL=]FOLDER of the evaluation to report")
    p.add_argument("b", nargs="+", help="[LABEL=]FOLDER of each evaluation to compare it with")
    p.add_argument("--json", action="store_true", help="print JSON instead of the markdown table")
    args = p.parse_args(argv)
    try:
        result = compare(args.a, args.b)
    except (FileNotFoundError, ValueError) as err:
        print(f"paired: {err}", file=sys.stderr)
        return 1
    print(json.dumps(result, indent=2) if args.json else markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
