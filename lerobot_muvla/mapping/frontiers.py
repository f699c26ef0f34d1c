"""Frontiers: free cells 4-adjacent to unknown ones, grouped into 8-connected clusters.

The one home of the rule that both the explorers (agents/frontier.py, which add the agent's
traversability and turn clusters into goals) and the map image's horizon ring (egomap.py, which
draws where unexplored space opens beyond the crop) apply. Clusters smaller than a minimum size
are dropped because they are mostly gaps in the free-space fill (shadows behind furniture legs,
between rays) rather than openings into new space.
"""

from __future__ import annotations

import cv2
import numpy as np

# 0.5 m of frontier on 5 cm cells: a doorway seen from the side shows at least this much.
MIN_FRONTIER_CELLS = 10

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)


def frontier_cells(free: np.ndarray, unknown: np.ndarray, outside_unknown: bool = False) -> np.ndarray:
    """Bool mask of the free cells 4-adjacent to an unknown cell. ``outside_unknown`` says whether
    the space beyond the array's edge counts as unknown (a crop of a larger map) or not (the whole
    map, whose edge is not an opening)."""
    border = 1 if outside_unknown else 0
    near = cv2.dilate(unknown.astype(np.uint8), _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=border)
    return free.astype(bool) & (near > 0)


def frontier_clusters(mask: np.ndarray, min_cells: int = MIN_FRONTIER_CELLS):
    """8-connected clusters of a frontier mask: (labels, keep, centroids) as OpenCV gives them, where
    ``keep[i]`` says that cluster i has at least min_cells cells (``keep[0]``, the background, is
    False) and centroids are (col, row)."""
    _, labels, stats, centroids = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_cells
    keep[0] = False
    return labels, keep, centroids
