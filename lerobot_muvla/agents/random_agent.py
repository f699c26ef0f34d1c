"""Habitat's random baseline: every step an action drawn uniformly from the action space.

Like habitat-lab's benchmark RandomAgent it samples all four actions, STOP included, so it ends
episodes early and almost never succeeds (the paper's Table 1 reports 0.0 SR on HM3D).
"""

from __future__ import annotations

import zlib

import numpy as np

from lerobot_muvla.constants import NUM_ACTIONS


class RandomAgent:
    name = "random"

    def __init__(self, seed: int = 0, include_stop: bool = True):
        self.seed = seed
        self.include_stop = include_stop
        self.rng = np.random.default_rng(seed)

    def reset(self, sim) -> None:
        # A stream per (seed, episode): an episode's actions do not depend on which ran before it.
        self.rng = np.random.default_rng([self.seed, zlib.crc32(sim.episode.episode_id.encode())])

    def act(self, observation: dict) -> int:
        low = 0 if self.include_stop else 1
        return int(self.rng.integers(low, NUM_ACTIONS))
