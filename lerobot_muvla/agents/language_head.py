"""L3MVN's feed-forward paradigm: a per-goal linear head on frozen sentence embeddings, fit on
rooms of train-split houses, predicting whether the goal is in a room from the other objects seen.

Why: zero-shot cosine similarity knows that a sink goes with a toilet, but MiniLM also rates a
sofa as bed-like and barely links a fireplace with a sofa, so on these houses it ranks rooms only
moderately (docs/agents.md). L3MVN fine-tunes its language model on training-scene object/goal
pairs; here the model stays frozen and only a logistic head per goal is fit (384 + 1 weights), in a
few seconds, on train houses only (never val). The input is the same sentence the zero-shot prior
embeds ("a room with a sink and a towel"), built from random subsets of a room's objects because a
frontier shows only part of a room.

FrontierHeadPrior is the same head fit on a different question, "is a goal view point within 3 m
of this frontier?", at the frontiers FBE meets in train houses: it learns that objects of a room
already looked into, without the goal mapped, speak against that room (docs/agents.md).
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


# Train-split houses whose FBE frontiers the frontier head is fit on (2 episodes per house).
DEFAULT_FRONTIER_FIT_HOUSES = (1000, 1100)
FRONTIER_NEAR_M = 3.0  # a frontier is "near the goal" when a goal view point is this close (geodesic)


def frontier_samples(
    first: int, last: int, episodes_per_house: int = 2, seed: int = 0, radius_m: float = 1.0,
    max_objects: int = 4,
) -> dict[str, tuple[list[tuple[str, ...]], list[float]]]:  # fmt: skip
    """Per goal: (objects near a frontier, geodesic m from the frontier to the goal's nearest view
    point), for every frontier FBE considers at its replans on train episodes of houses first..last-1.

    Why: the room head answers "is the goal in this room?", but at a frontier the objects are often
    of a room already looked into, where a bed (say) would already be mapped if it were there;
    labels taken at real frontier decisions carry that. The distances are privileged (the house's
    navigation grid), used offline for fitting only. Replans where the goal category is already
    mapped are skipped for that goal (the agent then approaches the object, no frontier is chosen).
    """
    import math

    from lerobot_muvla.agents.fbe import FBEAgent
    from lerobot_muvla.agents.frontier import category_distances, near_sets
    from lerobot_muvla.constants import CATEGORY_INDEX, CELL_SIZE
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.mapping.grid import CH_CATEGORY0
    from lerobot_muvla.sim.episodes import generate_split_episodes

    out: dict[str, tuple[list, list]] = {g: ([], []) for g in GOAL_CATEGORIES}
    radius = radius_m / CELL_SIZE

    class Recorder(FBEAgent):
        def reset(self, sim) -> None:
            super().reset(sim)
            self._sim = sim

        def frontier_utility(self, frontiers, distances_m, window):
            w0, w1, v0, v1 = window
            cats = self.mapper.map[0, CH_CATEGORY0:, w0:w1, v0:v1]
            mapped = cats.reshape(len(cats), -1).any(1)
            dists = category_distances(cats, [f.cells for f in frontiers])
            ep, nav, half = self._sim.episode, self._sim.world.nav, self.config.map_size // 2
            cos, sin = math.cos(ep.start_yaw), math.sin(ep.start_yaw)
            for i, f in enumerate(frontiers):
                # map cell -> episode frame (GPS) -> world -> navigation-grid cell
                gy = (f.cells[:, 0] + w0 + 0.5 - half) * CELL_SIZE
                gx = (f.cells[:, 1] + v0 + 0.5 - half) * CELL_SIZE
                wx, wy = ep.start_x + cos * gx - sin * gy, ep.start_y + sin * gx + cos * gy
                rows = np.clip(np.floor(wy / nav.cell).astype(int), 0, nav.shape[0] - 1)
                cols = np.clip(np.floor(wx / nav.cell).astype(int), 0, nav.shape[1] - 1)
                for goal in GOAL_CATEGORIES:
                    k = CATEGORY_INDEX[goal]
                    if mapped[k]:
                        continue
                    geo = nav.distance_field(goal)[rows, cols]
                    geo = geo[np.isfinite(geo)]
                    if len(geo) == 0:
                        continue
                    row = dists[i].copy()
                    row[k] = np.inf
                    out[goal][0].append(near_sets(row[None], radius, max_objects)[0])
                    out[goal][1].append(float(geo.min()))
            return -distances_m

    episodes = generate_split_episodes("train", last - first, episodes_per_house, seed, first_house=first)
    env = ObjectNavEnv(episodes=episodes, width=128, height=128, render_mode=None)
    agent = Recorder(seed=seed)
    for i in range(len(episodes)):
        obs, _ = env.reset(options={"episode_index": i})
        agent.reset(env.sim)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(agent.act(obs))
            done = terminated or truncated
    return out


class FrontierHeadPrior(FeedForwardPrior):
    """relevance(goal, objects) = head logit of "a goal view point within near_m of this frontier"
    minus the logit of a frontier with no object near it (nats; 0 = an empty frontier, as scored).
    Only the fitting differs from FeedForwardPrior: heads hold the same (w, b, offset), so its
    relevance() is reused."""

    def __init__(
        self,
        lm: LanguagePrior | None = None,
        samples: dict[str, tuple[list[tuple[str, ...]], list[float]]] | None = None,
        near_m: float = FRONTIER_NEAR_M,
    ):
        self.lm = lm or LanguagePrior()
        samples = samples if samples is not None else frontier_samples(*DEFAULT_FRONTIER_FIT_HOUSES)
        self.heads: dict[str, tuple[np.ndarray, float, float]] = {}
        for goal, (sets, geo) in samples.items():
            y = (np.asarray(geo, np.float64) <= near_m).astype(np.float64)
            if not 0 < y.mean() < 1:
                raise ValueError(f"cannot fit the {goal!r} frontier head: {len(y)} samples, all one label")
            w, b = fit_logistic(self.lm.embed([room_sentence(s) for s in sets]), y)
            empty = float(self.lm.embed([room_sentence(())])[0] @ w + b)
            self.heads[goal] = (w, b, empty)
        self._cache: dict[tuple[str, frozenset], float] = {}

