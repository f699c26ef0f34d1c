"""How well a relevance scorer predicts "the goal is in this room" from the room's other objects.

    python -m lerobot_muvla.agents.prior_eval        # the AUC table of docs/agents.md

ROC AUC per goal over the rooms of train houses 0..149 (the full room, and a random 1-3 object
partial view, as a frontier shows); the fitted scorers are fit on train houses 1000..1199. A
reference row fits a logistic regression on the true object indicators instead of sentences.
"""

from __future__ import annotations

import numpy as np

from lerobot_muvla.constants import CATEGORIES, GOAL_CATEGORIES


def roc_auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Probability that a random positive outscores a random negative (ties count half)."""
    labels, scores = np.asarray(labels, bool), np.asarray(scores, np.float64)
    order = np.argsort(scores, kind="stable")
    ranks = np.empty(len(scores))
    sorted_scores = scores[order]
    i = 0
    while i < len(scores):  # average ranks over ties
        j = i
        while j + 1 < len(scores) and sorted_scores[j + 1] == sorted_scores[i]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2 + 1
        i = j + 1
    n_pos, n_neg = labels.sum(), (~labels).sum()
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def room_auc(score, rooms, goal: str, partial: bool, rng: np.random.Generator) -> float:
    sets, labels = [], []
    for room in rooms:
        others = sorted(room - {goal}, key=CATEGORIES.index)
        if not others:
            continue
        if partial:
            k = int(rng.integers(1, min(3, len(others)) + 1))
            others = [others[i] for i in rng.choice(len(others), size=k, replace=False)]
        sets.append(others)
        labels.append(goal in room)
    return roc_auc(np.array(labels), np.array([score(goal, s) for s in sets]))


def main() -> int:
    from lerobot_muvla.agents.language import LanguagePrior
    from lerobot_muvla.agents.language_head import (
        DEFAULT_FIT_HOUSES,
        FeedForwardPrior,
        fit_logistic,
        train_room_sets,
    )

    rooms, fit_rooms = train_room_sets(0, 150), train_room_sets(*DEFAULT_FIT_HOUSES)
    lm = LanguagePrior()
    head = FeedForwardPrior(lm=lm, rooms=fit_rooms)
    plain: dict[str, tuple[float, float]] = {}

    def cosine_z(goal, objects):
        if goal not in plain:
            v = np.array([lm.similarity(goal, [c]) for c in CATEGORIES if c != goal])
            plain[goal] = (float(v.mean()), float(v.std()))
        return (lm.similarity(goal, objects) - plain[goal][0]) / plain[goal][1]

    indicator_heads = {}
    for goal in GOAL_CATEGORIES:
        rows = [(np.array([c in r for c in CATEGORIES], float), goal in r) for r in fit_rooms if r - {goal}]
        x = np.stack([a for a, _ in rows])
        x[:, CATEGORIES.index(goal)] = 0.0
        indicator_heads[goal] = fit_logistic(x, np.array([b for _, b in rows], float))

    def indicators(goal, objects):
        w, b = indicator_heads[goal]
        return float(np.array([c in objects for c in CATEGORIES], float) @ w + b)

    scorers = [
        ("zero-shot cosine, z per goal", cosine_z),
        ("zero-shot contrast + z (`l3mvn_zs`)", lm.relevance),
        ("feed-forward head (`l3mvn`)", head.relevance),
        ("logistic regression on the true object indicators", indicators),
    ]
    print("| scorer | " + " | ".join(GOAL_CATEGORIES) + " | mean (full room) | mean (1–3 objects seen) |")
    print("|---|" + "---|" * (len(GOAL_CATEGORIES) + 2))
    rng = np.random.default_rng(0)
    for name, score in scorers:
        full = [room_auc(score, rooms, g, False, rng) for g in GOAL_CATEGORIES]
        part = [room_auc(score, rooms, g, True, rng) for g in GOAL_CATEGORIES]
        cells = " | ".join(f"{a:.2f}" for a in full)
        print(f"| {name} | {cells} | {np.mean(full):.3f} | {np.mean(part):.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
