"""Frontier-based exploration (Yamauchi 1997), the classic baseline of ObjectNav papers.

Goes to the nearest frontier by geodesic distance on the map. Nearest rather than largest: a
large frontier is usually a big open area at the edge of the depth range, several rooms away
once the first room is seen, while the nearest one finishes the current room before leaving it;
nearest-first wastes fewer steps walking back and forth (it also measured better here, see
docs/agents.md). The goal object, once mapped, is handled by the shared explorer.
"""

from __future__ import annotations

import numpy as np

from lerobot_muvla.agents.explorer import ExplorerAgent


class FBEAgent(ExplorerAgent):
    name = "fbe"

    def frontier_utility(self, frontiers, distances_m: np.ndarray, window) -> np.ndarray:
        return -distances_m
