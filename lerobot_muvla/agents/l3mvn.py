"""L3MVN-style exploration (Yu et al. 2023): frontiers scored by how related the objects seen near
them are to the goal, by a language model, traded off against the distance to drive there.

utility(f) = -geodesic_m(f) + semantic_weight_m * clip(relevance(goal, objects near f), +-relevance_clip)

The objects near a frontier are the mapped categories within object_radius_m of any of its cells,
at most the max_objects nearest, written as "a room with a sink and a towel". relevance comes from
all-MiniLM-L6-v2 in one of L3MVN's two paradigms:
- "feed_forward" (default): a per-goal logistic head on the frozen sentence embedding, fit on rooms
  of train houses (language_head.py); relevance in nats of log-odds ratio.
- "zero_shot": cosine similarity with the goal phrase, contrasted and z-scored (language.py);
  relevance in standard deviations.
- "frontier_head": the same kind of head, fit on frontiers met by FBE in train houses, predicting
  "a goal view point lies within 3 m of this frontier" (language_head.FrontierHeadPrior).
A frontier with no object near it scores 0 (neutral); positive relevance attracts, negative repels,
semantic_weight_m metres per unit. The current frontier's stickiness (explorer.py) keeps a choice
once made, so that newly seen objects redirect the agent only when they clearly outscore it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_muvla.agents.explorer import ExplorerAgent, ExplorerConfig
from lerobot_muvla.agents.frontier import nearby_categories
from lerobot_muvla.agents.language import LanguagePrior
from lerobot_muvla.constants import CELL_SIZE
from lerobot_muvla.mapping.grid import CH_CATEGORY0

PARADIGMS = ("feed_forward", "zero_shot", "frontier_head")
_SHARED: dict[str, object] = {}


@dataclass
class L3MVNConfig(ExplorerConfig):
    paradigm: str = "feed_forward"
    object_radius_m: float = 1.0
    semantic_weight_m: float = 3.0
    relevance_clip: float = 2.5
    max_objects: int = 4


def shared_prior(paradigm: str = "feed_forward"):
    """One prior per paradigm and process (language model, embedding cache, fitted heads)."""
    if paradigm not in PARADIGMS:
        raise ValueError(f"unknown L3MVN paradigm {paradigm!r}; expected one of {PARADIGMS}")
    if "zero_shot" not in _SHARED:
        _SHARED["zero_shot"] = LanguagePrior()
    if paradigm == "feed_forward" and paradigm not in _SHARED:
        from lerobot_muvla.agents.language_head import FeedForwardPrior

        _SHARED[paradigm] = FeedForwardPrior(lm=_SHARED["zero_shot"])
    if paradigm == "frontier_head" and paradigm not in _SHARED:
        from lerobot_muvla.agents.language_head import FrontierHeadPrior

        _SHARED[paradigm] = FrontierHeadPrior(lm=_SHARED["zero_shot"])
    return _SHARED[paradigm]


class L3MVNAgent(ExplorerAgent):
    name = "l3mvn"

    def __init__(self, seed: int = 0, config: L3MVNConfig | None = None, prior=None, **kw):
        super().__init__(seed=seed, config=config or L3MVNConfig(), **kw)
        self._prior = prior

    @property
    def prior(self):
        """The relevance scorer; built on first use (fitting the head takes a few seconds)."""
        if self._prior is None:
            self._prior = shared_prior(self.config.paradigm)
        return self._prior

    @prior.setter
    def prior(self, value) -> None:
        self._prior = value

    def frontier_utility(self, frontiers, distances_m: np.ndarray, window) -> np.ndarray:
        cfg = self.config
        w0, w1, v0, v1 = window
        cats = self.mapper.map[0, CH_CATEGORY0:, w0:w1, v0:v1].copy()
        cats[self.goal_index] = 0  # the goal itself is handled by the object phase
        sets = nearby_categories(
            cats, [f.cells for f in frontiers], cfg.object_radius_m / CELL_SIZE, cfg.max_objects
        )
        rel = np.array([self.prior.relevance(self.goal, s) for s in sets])
        self.last_scores = list(zip(sets, rel.round(2).tolist(), distances_m.round(2).tolist(), strict=True))
        return -distances_m + cfg.semantic_weight_m * np.clip(rel, -cfg.relevance_clip, cfg.relevance_clip)


class L3MVNZeroShotAgent(L3MVNAgent):
    """The zero-shot paradigm (cosine similarity only, nothing fit), for comparison."""

    name = "l3mvn_zs"

    def __init__(self, seed: int = 0, config: L3MVNConfig | None = None, prior=None, **kw):
        super().__init__(seed=seed, config=config or L3MVNConfig(paradigm="zero_shot"), prior=prior, **kw)


class L3MVNFrontierHeadAgent(L3MVNAgent):
    """The frontier-head paradigm: the prior fitted on goal distances at real frontiers of train
    houses (docs/agents.md); about 2 minutes of fitting once per process."""

    name = "l3mvn_fh"

    def __init__(self, seed: int = 0, config: L3MVNConfig | None = None, prior=None, **kw):
        super().__init__(seed=seed, config=config or L3MVNConfig(paradigm="frontier_head"), prior=prior, **kw)
