"""L3MVN's feed-forward paradigm: a per-goal linear head on frozen sentence embeddings, fit on
rooms of train-split houses, predicting whether the goal is in a room from the other objects seen.

Why: zero-shot cosine similarity knows that a sink goes with a toilet, but MiniLM also rates a
sofa as bed-like and barely links a fireplace with a sofa, so on these houses it ranks rooms only
moderately (docs/agents.md). L3MVN fine-tunes its language model on training-scene object/goal
pairs; here the model stays frozen and only a logistic head per goal is fit (384 + 1 weights), in a
few seconds, on train houses only (never val). The input is the same sentence the zero-shot prior
embeds ("a room with a sink and a towel"), built from random subsets of a room's objects because a
frontier shows only part of a room.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from lerobot_muvla.agents.language import LanguagePrior, room_sentence
from lerobot_muvla.constants import CATEGORIES, GOAL_CATEGORIES

# Train-split house indices the head is fit on (train houses are seeds 0..99999).
DEFAULT_FIT_HOUSES = (1000, 1200)


def train_room_sets(first: int, last: int) -> list[frozenset[str]]:
    """Categories of the objects in each room of train-split houses first..last-1 (privileged
    house data, used offline for fitting only, as L3MVN uses its training scenes)."""
    from lerobot_muvla.sim.episodes import SPLIT_STYLES, split_seed
    from lerobot_muvla.sim.houses import generate_house

    rooms: list[frozenset[str]] = []
    for i in range(first, last):
        house = generate_house(split_seed("train", i), SPLIT_STYLES["train"])
        b = house.boxes
        cx, cy = (b[:, 0] + b[:, 3]) / 2, (b[:, 1] + b[:, 4]) / 2
        objects = house.box_category >= 0
        for r in house.rooms:
            inside = objects & (cx >= r.x0) & (cx < r.x1) & (cy >= r.y0) & (cy < r.y1)
            rooms.append(frozenset(CATEGORIES[int(c)] for c in house.box_category[inside]))
    return rooms


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1.0, iters: int = 25) -> tuple[np.ndarray, float]:
    """L2-regularised logistic regression by Newton's method (the intercept is not penalised)."""
    n, d = x.shape
    xb = np.hstack([x.astype(np.float64), np.ones((n, 1))])
    w = np.zeros(d + 1)
    reg = np.full(d + 1, l2)
    reg[-1] = 0.0
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-(xb @ w)))
        grad = xb.T @ (p - y) + reg * w
        hess = (xb * (p * (1 - p))[:, None]).T @ xb + np.diag(reg + 1e-9)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-6:
            break
    return w[:-1].astype(np.float32), float(w[-1])


class FeedForwardPrior:
    """relevance(goal, objects) = head logit - the goal's base-rate logit (log-odds ratio, nats)."""

    def __init__(
        self,
        lm: LanguagePrior | None = None,
        rooms: list[frozenset[str]] | None = None,
        goals: Iterable[str] = GOAL_CATEGORIES,
        samples_per_room: int = 2,
        max_objects: int = 4,
        seed: int = 0,
    ):
        self.lm = lm or LanguagePrior()
        rooms = rooms if rooms is not None else train_room_sets(*DEFAULT_FIT_HOUSES)
        rng = np.random.default_rng(seed)
        self.heads: dict[str, tuple[np.ndarray, float, float]] = {}
        for goal in goals:
            sentences, labels = [], []
            for objects in rooms:
                others = sorted(objects - {goal}, key=CATEGORIES.index)
                for _ in range(samples_per_room if others else 0):
                    k = int(rng.integers(1, min(max_objects, len(others)) + 1))
                    subset = rng.choice(len(others), size=k, replace=False)
                    sentences.append(room_sentence([others[j] for j in subset]))
                    labels.append(goal in objects)
            y = np.asarray(labels, np.float64)
            if not 0 < y.mean() < 1:
                raise ValueError(
                    f"cannot fit the {goal!r} head: it is in {'every' if y.mean() else 'no'} room"
                )
            w, b = fit_logistic(self.lm.embed(sentences), y)
            self.heads[goal] = (w, b, float(np.log(y.mean() / (1 - y.mean()))))
        self._cache: dict[tuple[str, frozenset], float] = {}

    def relevance(self, goal: str, categories: Iterable[str]) -> float:
        cats = frozenset(c for c in categories if c != goal)
        if not cats:
            return 0.0
        key = (goal, cats)
        if key not in self._cache:
            w, b, base = self.heads[goal]
            self._cache[key] = float(self.lm.embed([room_sentence(cats)])[0] @ w + b - base)
        return self._cache[key]
