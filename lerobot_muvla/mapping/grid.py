"""Map layout shared by every mapping module: channels, cell size, and pose <-> cell conversion.

Orientation (one convention everywhere, the same as scene.py's world grids): the map is indexed
``map[k, row, col]``; ``col`` grows with episode +x (forward of the start pose) and ``row`` grows
with episode +y (left of the start pose). Cell ``(row, col)`` covers
``x in [(col - M//2) * s, (col - M//2 + 1) * s)`` and ``y in [(row - M//2) * s, (row - M//2 + 1) * s)``,
so the episode origin (the start pose) lies in cell ``(M//2, M//2)``. Shown as an image with row 0
at the top, +x points right and +y points down (use ``origin="lower"`` to see +y up).
"""

from __future__ import annotations

import numpy as np

from lerobot_muvla.constants import CATEGORIES, CELL_SIZE, NUM_CATEGORIES

CH_EXPLORED = (
    0  # cells seen (any projected point, or free space along a ray); navigable = explored & ~obstacle
)
CH_OBSTACLE = 1  # cells holding a point in the obstacle height band
CH_CATEGORY0 = 2  # channel of category index c is CH_CATEGORY0 + c
NUM_CHANNELS = NUM_CATEGORIES + 2
CHANNEL_NAMES: tuple[str, ...] = ("explored", "obstacle", *CATEGORIES)

DEFAULT_MAP_SIZE = 480  # 24 m at 5 cm


def pose_to_cell(
    x: np.ndarray | float,
    y: np.ndarray | float,
    map_size: int = DEFAULT_MAP_SIZE,
    cell_size: float = CELL_SIZE,
) -> tuple[np.ndarray, np.ndarray]:
    """Episode-frame metres to the (row, col) of the containing map cell (may lie outside the map)."""
    half = map_size // 2
    row = np.floor(np.asarray(y, np.float64) / cell_size).astype(np.int64) + half
    col = np.floor(np.asarray(x, np.float64) / cell_size).astype(np.int64) + half
    return row, col


def cell_to_pose(
    row: np.ndarray | int,
    col: np.ndarray | int,
    map_size: int = DEFAULT_MAP_SIZE,
    cell_size: float = CELL_SIZE,
) -> tuple[np.ndarray, np.ndarray]:
    """Centre of a map cell in episode-frame metres (x, y)."""
    half = map_size // 2
    x = (np.asarray(col, np.float64) - half + 0.5) * cell_size
    y = (np.asarray(row, np.float64) - half + 0.5) * cell_size
    return x, y


def world_to_episode(
    xw: np.ndarray | float,
    yw: np.ndarray | float,
    yaw_w: np.ndarray | float,
    start: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World pose -> episode frame of a start pose (x0, y0, yaw0): p_ep = R(-yaw0) (p - p0), yaw - yaw0."""
    x0, y0, yaw0 = start
    dx, dy = np.asarray(xw, np.float64) - x0, np.asarray(yw, np.float64) - y0
    c, s = np.cos(yaw0), np.sin(yaw0)
    yaw = np.asarray(yaw_w, np.float64) - yaw0
    return c * dx + s * dy, -s * dx + c * dy, np.arctan2(np.sin(yaw), np.cos(yaw))


def episode_to_world(
    x: np.ndarray | float, y: np.ndarray | float, yaw: np.ndarray | float, start: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of world_to_episode."""
    x0, y0, yaw0 = start
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    c, s = np.cos(yaw0), np.sin(yaw0)
    yaw_w = np.asarray(yaw, np.float64) + yaw0
    return x0 + c * x - s * y, y0 + s * x + c * y, np.arctan2(np.sin(yaw_w), np.cos(yaw_w))
