"""The paper's claims as computed verdicts: does MUVLA beat its demonstrators, do the stages stack?

A comparison "a > b" on a metric holds when a's mean is strictly higher. Because every agent plays
the same pinned episodes, the report also gives the paired difference over the episodes both
played, with its standard error, so a verdict inside the noise is visible as such.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lerobot_muvla.report.results import EvalResult, OutTree

# "1+2+3 > 1+2" and "2+3 > 2 > 3" of Table 2, as (better, worse) ablation pairs.
STAGE_ORDER = (("full", "stage1_stage2"), ("stage2_stage3", "only_stage2"), ("only_stage2", "only_stage3"))
STAGE_LABELS = {"full": "1+2+3", "stage1_stage2": "1+2", "stage2_stage3": "2+3", "only_stage2": "2",
                "only_stage3": "3"}  # fmt: skip
TARGET_METRICS = (("success", "SR"), ("spl", "SPL"))


@dataclass
class Comparison:
    """a vs b on one metric: the means, the paired difference and its standard error."""

    metric: str
    a: str
    b: str
    a_value: float | None
    b_value: float | None
    diff: float | None = None
    se: float | None = None
    n_paired: int = 0

    @property
    def evaluable(self) -> bool:
        return self.a_value is not None and self.b_value is not None

    @property
    def holds(self) -> bool | None:
        return None if not self.evaluable else self.a_value > self.b_value

    @property
    def clear(self) -> bool:
        """The difference exceeds two paired standard errors (in either direction)."""
        return self.diff is not None and self.se is not None and abs(self.diff) > 2 * self.se

    def text(self, label_a: str, label_b: str, name: str) -> str:
        if not self.evaluable:
            missing = [lbl for lbl, v in ((label_a, self.a_value), (label_b, self.b_value)) if v is None]
            return f"{name} {label_a} > {label_b}: not evaluable ({', '.join(missing)} not run)"
        verdict = "holds" if self.holds else "does not hold"
        text = f"{name} {label_a} > {label_b}: {self.a_value:.3f} vs {self.b_value:.3f}, {verdict}"
        if self.diff is not None and self.se is not None:
            noise = "beyond 2 SE" if self.clear else "within 2 SE: not distinguishable at this sample size"
            text += f" (paired {self.diff:+.3f} ± {self.se:.3f} over {self.n_paired} episodes, {noise})"
        return text


def paired(a: EvalResult, b: EvalResult, metric: str) -> tuple[float | None, float | None, int]:
    """Mean and standard error of a - b over the episodes both played (matched by episode_id)."""
    bs = {r["episode_id"]: float(r[metric]) for r in b.rows}
    d = [float(r[metric]) - bs[r["episode_id"]] for r in a.rows if r["episode_id"] in bs]
    if len(d) < 2:
        return None, None, len(d)
    mean = sum(d) / len(d)
    var = sum((x - mean) ** 2 for x in d) / (len(d) - 1)
    return mean, math.sqrt(var / len(d)), len(d)


def compare(a: EvalResult | None, b: EvalResult | None, metric: str, name_a: str, name_b: str) -> Comparison:
    c = Comparison(metric, name_a, name_b, a.value(metric) if a else None, b.value(metric) if b else None)
    if a is not None and b is not None:
        c.diff, c.se, c.n_paired = paired(a, b, metric)
    return c


@dataclass
class Verdict:
    """A claim with its overall answer ("yes", "no", "not evaluable") and the comparisons behind it."""

    claim: str
    answer: str
    lines: list[str]


def _answer(comparisons: list[Comparison]) -> str:
    if not comparisons or not all(c.evaluable for c in comparisons):
        return "not evaluable"
    return "yes" if all(c.holds for c in comparisons) else "no"


def _noise_line(comparisons: list[Comparison]) -> list[str]:
    """Under a "yes": how many of the differences it rests on are within two paired SE, so that a
    reader does not take a claim that holds on the means for one established beyond noise."""
    if _answer(comparisons) != "yes":
        return []
    unclear = [c for c in comparisons if not c.clear]
    if not unclear:
        return ["every difference is beyond 2 SE"]
    return [f"{len(unclear)} of {len(comparisons)} differences are within 2 SE: those hold on the means only"]


def beats_demonstrators(
    tree: OutTree, split: str, main: str = "muvla_full", label: str = "MUVLA (1+2+3)", collection: str = "traj"
) -> Verdict:
    """MUVLA (main) against every agent of its collection's mix, on SR and SPL."""
    demos = tree.demonstrators(collection)
    claim = f"{label} beats every demonstrator it learned from on SR and SPL ({split})"
    if not demos:
        return Verdict(
            claim, "not evaluable", [f"the demonstration mix is unknown (OUT/{collection}/collect.json missing)"]
        )
    lines, comps = [f"demonstrators (from OUT/{collection}/collect.json): {', '.join(demos)}"], []
    mine = tree.eval(split, main)
    for agent in demos:
        for metric, label in TARGET_METRICS:
            c = compare(mine, tree.eval(split, agent), metric, main, agent)
            comps.append(c)
            lines.append(c.text("MUVLA", agent, label))
    answer = _answer(comps)
    lines += _noise_line(comps)
    non_priv = [c for c in comps if c.b != "oracle"]
    if "oracle" in demos and non_priv:
        lines.append(
            f"against the non-privileged demonstrators only ({', '.join(d for d in demos if d != 'oracle')}): "
            f"{_answer(non_priv)}"
        )
    return Verdict(claim, answer, lines)


def stage_ordering(tree: OutTree, split: str) -> Verdict:
    """Table 2's ordering 1+2+3 > 1+2 and 2+3 > 2 > 3, on SR and SPL."""
    claim = f"stage ordering 1+2+3 > 1+2 and 2+3 > 2 > 3 on SR and SPL ({split})"
    lines, comps = [], []
    for better, worse in STAGE_ORDER:
        for metric, label in TARGET_METRICS:
            a, b = tree.eval(split, f"muvla_{better}"), tree.eval(split, f"muvla_{worse}")
            c = compare(a, b, metric, better, worse)
            comps.append(c)
            lines.append(c.text(STAGE_LABELS[better], STAGE_LABELS[worse], label))
    return Verdict(claim, _answer(comps), lines + _noise_line(comps))
