"""Markdown tables of RESULTS.md: the paper's Tables 1-4 analogues, the map check and the scale.

Each metric table lists its rows in a fixed order; a row without a summary.json reads "not run",
and under each table every row's command (from its command.txt) is listed.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from lerobot_muvla.report.results import OutTree, finite
from lerobot_muvla.sim.episodes import EVAL_SPLITS

AGENT_LABELS = {"random": "random", "fbe": "FBE", "l3mvn": "L3MVN-style", "l3mvn_zs": "L3MVN-style (zero-shot)",
                "oracle": "oracle (privileged)"}  # fmt: skip
TABLE1_AGENTS = ("random", "fbe", "l3mvn", "oracle")
TABLE2 = (("only_stage3", "3"), ("only_stage2", "2"), ("stage2_stage3", "2 + 3"), ("stage1_stage2", "1 + 2"),
          ("full", "1 + 2 + 3 (full)"))  # fmt: skip
TABLE3 = (("no_map", "map input off"), ("no_cot", "stage 1 without CoT"),
          ("no_description", "stage 1 without description"),
          ("no_description_no_stage3", "CoT-only stage 1, no stage 3"), ("full", "full (reference)"))  # fmt: skip
TABLE4 = (("no_reward_head", "no reward head"), ("weight_none", "no reward weighting"),
          ("weight_exp", "exp(RTG) weighting"), ("reward_instant", "instant reward"),
          ("reward_turning", "turning-penalised reward"), ("grpo", "GRPO in place of stage 3"),
          ("full", "full (reference)"))  # fmt: skip
METRIC_HEADER = ["SR", "SPL", "SoftSPL", "DTG (m)", "episodes"]
MAP_CONDITIONS = ("map", "shuffled", "blank")  # always listed; the no-map priors when recorded
MAP_PRIORS = ("prior_matched", "prior_best")


def num(value, digits: int = 3) -> str:
    return f"{value:.{digits}f}" if finite(value) else "—"


def cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def code(command: str) -> str:
    return f"`{command}`" if "`" not in command else f"<code>{command}</code>"


def metric_table(tree: OutTree, split: str, rows: Sequence[tuple[str, str]]) -> tuple[str, list[str], int]:
    """(markdown table, command lines, rows with results) of eval folders ``name`` labelled ``label``."""
    body, commands, have = [], [], 0
    for label, name in rows:
        r = tree.eval(split, name)
        if r is None:
            body.append([label, "not run", "", "", "", ""])
            commands.append(f"- {label}: not run")
            continue
        have += 1
        s = r.summary
        body.append([label, num(s["success"]), num(s["spl"]), num(s["soft_spl"]), num(s["distance_to_goal"], 2),
                     str(r.n)])  # fmt: skip
        commands.append(f"- {label}: {code(tree.portable(r.command)) if r.command else '(no command.txt)'}")
    return md_table(["", *METRIC_HEADER], body), commands, have


def table1(tree: OutTree) -> str:
    names = list(TABLE1_AGENTS)
    for split in EVAL_SPLITS:  # agents evaluated beyond the four (e.g. l3mvn_zs) get rows too
        names += [n for n in tree.eval_names(split) if n in AGENT_LABELS and n not in names]
    rows = [(AGENT_LABELS[n], n) for n in names] + [
        ("MUVLA 1 + 2 + 3", "muvla_full"),
        ("MUVLA navigator (BC + DAgger)", "muvla_navigator"),
        ("MUVLA, the shipped checkpoint", "muvla_shipped"),
    ]
    out = []
    for split in EVAL_SPLITS:
        what = {
            "val": "the default house distribution",
            "val_open_plan": "open-plan houses, zero-shot: MUVLA is trained on default-style train houses only",
            "val_large": "large houses, starts at least 4 m from the goal and out of its sight, zero-shot",
        }[split]
        table, commands, _ = metric_table(tree, split, rows)
        out += [f"**{split}** ({what})", "", table, "", "Commands:", "", *commands, ""]
    return "\n".join(out)


def ablation_table(tree: OutTree, entries, descriptions: dict[str, str]) -> tuple[str, str]:
    """(markdown, one-line scale statement) of an ablation table over the splits that have results.
    The scale statement counts the table's own rows, not a "(reference)" row repeated from Table 2."""
    out, scale = [], []
    rows = [(label, f"muvla_{name}") for name, label in entries]
    own = [name for name, label in entries if "(reference)" not in label]
    for split in EVAL_SPLITS:
        table, commands, _ = metric_table(tree, split, rows)
        n = [r.n for name in own if (r := tree.eval(split, f"muvla_{name}")) is not None]
        sizes = sorted(set(n))
        size = (
            f" ({sizes[0]} episodes)"
            if len(sizes) == 1
            else (f" ({sizes[0]}–{sizes[-1]} episodes)" if n else "")
        )
        scale.append(f"{split}: {len(n)} of {len(own)} rows{size}")
        if split != "val" and not any(tree.eval(split, name) for _, name in rows):
            continue
        out += [f"**{split}**", "", table, "", "Commands:", "", *commands, ""]
    what = [f"- `{name}`: {re.sub(r'^Table [0-9/]+: ', '', descriptions.get(name, ''))}" for name in own]
    out += ["Ablations (policies/ablations.json):", "", *what, ""]
    return "\n".join(out), "; ".join(scale)


def map_table(tree: OutTree) -> str:
    docs = tree.map_understanding()
    if not docs:
        return "not run (no OUT/map_understanding/*.json)\n"
    rows, notes, commands = [], [], []
    for name, doc in docs.items():
        conds = doc["conditions"]
        for cond in (*MAP_CONDITIONS, *(c for c in MAP_PRIORS if c in conds)):
            s = conds.get(cond)
            if s is None:
                rows.append([name, cond, "not run", "", "", "", "", ""])
                continue
            rows.append([name, cond, num(s["fact_precision"]), num(s["fact_recall"]), num(s["fact_f1"]),
                         num(s["category_f1"]), num(s.get("facts_stated_per_frame"), 2),
                         str(doc.get("n_frames", "—"))])  # fmt: skip
        if all(c in conds for c in MAP_CONDITIONS):
            controls = [c for c in conds if c != "map"]
            best = max(controls, key=lambda c: conds[c]["fact_f1"])
            gap = conds["map"]["fact_f1"] - conds[best]["fact_f1"]
            verdict = (
                "higher on the true map than on every control" if gap > 0 else "not higher than a control"
            )
            notes.append(
                f"- `{name}`: fact F1 on the map minus the best control ({best}) = {gap:+.3f} ({verdict})"
            )
        for label, d in doc.get("difference", {}).items():
            notes.append(
                f"  - {label}: {d['fact_f1_difference']:+.3f} (95 % bootstrap interval over frames "
                f"{d['ci95_low']:+.3f} to {d['ci95_high']:+.3f})"
            )
        commands.append(
            f"- {name}: {code(tree.portable(doc['command'])) if doc.get('command') else '(no command recorded)'}"
        )
    header = ["ablation", "condition", "fact precision", "fact recall", "fact F1", "category F1",
              "facts / frame", "frames"]  # fmt: skip
    return "\n".join([md_table(header, rows), "", *notes, "", "Commands:", "", *commands, ""])


def hms(seconds) -> str:
    if not finite(seconds):
        return "—"
    s = int(round(seconds))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def scale_section(tree: OutTree) -> str:
    out = []
    profile = tree.profile()
    if profile:
        name = profile.get("profile", {}).get("name", "?")
        path = tree.portable(str(profile.get("profile_file")))
        out += [f"Profile: `{path}` (`{name}`), copied to OUT/profile.json.", ""]
    rows, commands = [], []
    for folder in ("traj", "traj_heldout"):
        c = tree.collection(folder)
        if c is None:
            rows.append([folder, "not run", "", "", ""])
            continue
        s = c["summary"]
        rows.append([folder, str(s.get("episodes")), str(s.get("frames")), num(s.get("success")),
                     str(c["config"].get("first_house", "—"))])  # fmt: skip
        commands.append(
            f"- {folder}: {code(tree.portable(c['command'])) if c['command'] else '(no command.txt)'}"
        )
    out += [
        "Demonstrations:",
        "",
        md_table(["collection", "episodes", "frames", "success", "first house"], rows),
        "",
    ]
    data = tree.datasets()
    if data:
        out += ["Stage datasets:", "",
                md_table(["dataset", "episodes", "frames"], [[d["name"], str(d["episodes"]), str(d["frames"])]
                                                             for d in data]), ""]  # fmt: skip
        seen = set()
        for d in data:
            if d["command"] and d["command"] not in seen:
                seen.add(d["command"])
                commands.append(f"- {d['name'].rsplit('/', 1)[0]}: {code(tree.portable(d['command']))}")
    runs = tree.runs()
    if runs:
        out += ["Training runs (lerobot-train through muvla-train):", "",
                md_table(["ablation", "stage", "steps", "batch", "seed", "finished", "wall time"],
                         [[r["ablation"], r["stage"], str(r["steps"] or "—"), str(r["batch_size"] or "—"),
                           str(r["seed"] if r["seed"] is not None else "—"), "yes" if r["finished"] else "no",
                           hms(r["seconds"])] for r in runs]), ""]  # fmt: skip
        seen = set()
        for r in runs:
            if r["command"] and r["ablation"] not in seen:
                seen.add(r["ablation"])
                commands.append(f"- train {r['ablation']}: {code(tree.portable(r['command']))}")
    else:
        out += ["Training runs: none under OUT/runs.", ""]
    if commands:
        out += ["Commands:", "", *commands, ""]
    return "\n".join(out)


def timing_section(tree: OutTree) -> str:
    steps = tree.timings().get("steps", {})
    if not steps:
        return "No OUT/timings.json: wall times were not recorded.\n"
    per_phase: dict[str, float] = {}
    for entry in steps.values():
        if entry.get("status") == "done" and finite(entry.get("seconds")):
            per_phase[entry["phase"]] = per_phase.get(entry["phase"], 0.0) + entry["seconds"]
    rows = [[phase, hms(sec)] for phase, sec in per_phase.items()]
    rows.append(["total", hms(sum(per_phase.values()))])
    detail = [[sid, e.get("status", "?"), hms(e.get("seconds"))] for sid, e in steps.items()]
    return "\n".join([
        "Measured wall time of the steps that ran (OUT/timings.json; a step found complete from an earlier "
        "run keeps its earlier time, one found without a record has none):", "",
        md_table(["phase", "wall time"], rows), "", "<details><summary>per step</summary>", "",
        md_table(["step", "status", "wall time"], detail), "", "</details>", ""])  # fmt: skip
