"""Frames for eval videos: the agent's RGB view beside a top-down map of the episode.

The top-down background (floor, obstacles, goal objects and their view points) is drawn once per
episode from the navigation grid; each frame only adds the path and the agent arrow.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from lerobot_muvla.constants import AGENT_HEIGHT, CATEGORY_INDEX
from lerobot_muvla.sim.scene import footprint_mask

FLOOR = (236, 236, 230)
OUTSIDE = (255, 255, 255)
OBSTACLE = (90, 90, 90)
GOAL = (220, 40, 40)
VIEW_POINTS = (250, 190, 190)
PATH = (30, 110, 220)
AGENT = (20, 160, 60)


def episode_topdown(sim) -> np.ndarray:
    """RGB uint8 top-down image of the house, one pixel per 5 cm cell, north up."""
    nav = sim.world.nav
    img = np.empty(nav.shape + (3,), np.uint8)
    img[:] = OUTSIDE
    img[nav.interior] = FLOOR
    img[nav.occupied & nav.interior] = OBSTACLE
    img[nav.view_points(sim.episode.goal)] = VIEW_POINTS
    goal = footprint_mask(
        sim.world.house, 0.0, AGENT_HEIGHT, nav.cell, categories=[CATEGORY_INDEX[sim.episode.goal]]
    )
    img[goal] = GOAL
    return img[::-1].copy()  # row 0 = north


def compose_frame(rgb: np.ndarray, topdown: np.ndarray, sim, size: int = 256) -> np.ndarray:
    """[RGB view | top-down map with path and agent], both `size` x `size` pixels.

    The map is letterboxed into a square so that every frame of every house has the same shape:
    lerobot-eval stacks the frames of all sub-envs, whose episodes may be in different houses.
    """
    view = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_NEAREST)
    rows, cols = topdown.shape[:2]
    scale = size / max(rows, cols)
    h, w = max(1, int(round(rows * scale))), max(1, int(round(cols * scale)))
    top = np.full((size, size, 3), OUTSIDE, np.uint8)
    oy, ox = (size - h) // 2, (size - w) // 2
    top[oy : oy + h, ox : ox + w] = cv2.resize(topdown, (w, h), interpolation=cv2.INTER_NEAREST)
    cell = sim.world.nav.cell

    def px(x: float, y: float) -> tuple[int, int]:
        return int(ox + x / cell * scale), int(oy + (rows - y / cell) * scale)

    pts = np.array([px(x, y) for x, y, _ in sim.trajectory], np.int32)
    if len(pts) > 1:
        cv2.polylines(top, [pts], False, PATH, 1, cv2.LINE_AA)
    ax, ay = px(sim.x, sim.y)
    length = max(6, size // 24)
    tip = (int(ax + length * math.cos(sim.yaw)), int(ay - length * math.sin(sim.yaw)))
    cv2.arrowedLine(top, (ax, ay), tip, AGENT, 2, cv2.LINE_AA, tipLength=0.5)
    # Even sizes for video encoders.
    size2 = size // 2 * 2
    return np.ascontiguousarray(np.concatenate([view, top], axis=1)[:size2, : 2 * size2])
