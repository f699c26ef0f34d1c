"""Frontiers on the semantic map, as the explorers' goals: explored free cells next to unexplored ones.

A frontier cell is explored, not an obstacle, traversable for the agent (so it can be driven to)
and 4-adjacent to an unexplored cell; cells are grouped into 8-connected clusters of a minimum size
(the rule and its reasons: mapping/frontiers.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_muvla.agents import planner
from lerobot_muvla.constants import CATEGORIES
from lerobot_muvla.mapping.frontiers import MIN_FRONTIER_CELLS, frontier_cells, frontier_clusters


@dataclass(frozen=True)
class Frontier:
    """One cluster; cells are (row, col) in the coordinates of the arrays it was extracted from."""

    cells: np.ndarray  # (n, 2) int64
    centroid: tuple[float, float]

    @property
    def size(self) -> int:
        return len(self.cells)


def frontier_mask(
    explored: np.ndarray, obstacle: np.ndarray, traversible: np.ndarray | None = None
) -> np.ndarray:
    """Bool mask of frontier cells (see the module docstring)."""
    explored = explored > 0
    free = explored & (obstacle == 0)
    if traversible is not None:
        free &= traversible
    return frontier_cells(free, ~explored)


def cluster_frontiers(mask: np.ndarray, min_cells: int = MIN_FRONTIER_CELLS) -> list[Frontier]:
    """8-connected clusters of a frontier mask with at least min_cells cells, largest first."""
    labels, big, centroids = frontier_clusters(mask, min_cells)
    n = len(big)
    keep = np.flatnonzero(big)
    if not len(keep):
        return []
    rows, cols = np.nonzero(labels)
    ids = labels[rows, cols]
    order = np.argsort(ids, kind="stable")
    rows, cols, ids = rows[order], cols[order], ids[order]
    starts = np.searchsorted(ids, np.arange(n + 1))
    out = []
    for i in keep:
        sl = slice(starts[i], starts[i + 1])
        cells = np.stack([rows[sl], cols[sl]], axis=1).astype(np.int64)
        out.append(Frontier(cells=cells, centroid=(float(centroids[i][1]), float(centroids[i][0]))))
    out.sort(key=lambda f: (-f.size, f.centroid))
    return out


def extract_frontiers(
    explored: np.ndarray,
    obstacle: np.ndarray,
    traversible: np.ndarray | None = None,
    min_cells: int = MIN_FRONTIER_CELLS,
) -> list[Frontier]:
    """Frontier clusters of a map window (explored / obstacle channels, optional traversable mask)."""
    return cluster_frontiers(frontier_mask(explored, obstacle, traversible), min_cells)


# ------------------------------------------------------------------ the objects near a frontier
_POOL = 4  # object distances on 20 cm cells: plenty for a 2 m radius, 16x cheaper


def category_distances(category_maps: np.ndarray, frontier_cells: list[np.ndarray]) -> np.ndarray:
    """(n_frontiers, C) distance in cells from each frontier to the nearest cell of each category
    (C, h, w maps), on 20 cm cells; inf where a category is not mapped."""
    c = category_maps.shape[0]
    # Only the mapped categories are pooled (one strided max pool each): the rest stay inf.
    present = np.flatnonzero(category_maps.reshape(c, -1).any(axis=1))
    dists = np.full((len(frontier_cells), c), np.inf)
    for k in present:
        pooled = planner.coarse_any(category_maps[k] > 0, _POOL)
        dt = cv2.distanceTransform((~pooled).view(np.uint8), cv2.DIST_L2, 3)
        for i, cells in enumerate(frontier_cells):
            dists[i, k] = float(dt[cells[:, 0] // _POOL, cells[:, 1] // _POOL].min()) * _POOL
    return dists


def near_sets(dists: np.ndarray, radius_cells: float, max_objects: int) -> list[tuple[str, ...]]:
    """Per row of category_distances, the categories within radius_cells, nearest first."""
    out = []
    for row in dists:
        near = [k for k in np.argsort(row, kind="stable") if row[k] <= radius_cells][:max_objects]
        out.append(tuple(CATEGORIES[k] for k in near))
    return out


def nearby_categories(
    category_maps: np.ndarray, frontier_cells: list[np.ndarray], radius_cells: float, max_objects: int
) -> list[tuple[str, ...]]:
    """Per frontier, the categories (C, h, w maps) with a cell within radius_cells of one of its
    cells, nearest first, at most max_objects."""
    return near_sets(category_distances(category_maps, frontier_cells), radius_cells, max_objects)
