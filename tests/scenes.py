"""Hand-made houses with known geometry, so navigation and metrics tests do not depend on the
procedural generator."""

from __future__ import annotations

import numpy as np

from lerobot_muvla.constants import CATEGORY_INDEX
from lerobot_muvla.sim.scene import STRUCTURE, House, Room

WALL_H = 2.5


def _house(rooms, boxes, cats, width, depth, seed=-1) -> House:
    boxes = np.array(boxes, np.float32).reshape(-1, 6)
    cats = np.array(cats, np.int16)
    inst = np.where(cats == STRUCTURE, 0, np.arange(1, len(cats) + 1)).astype(np.int32)
    colors = np.full((len(cats), 3), 128, np.uint8)
    return House(seed, "test", width, depth, WALL_H, rooms, boxes, cats, inst, colors)


def open_room(width: float = 8.0, depth: float = 6.0, chair_at: tuple[float, float] = (7.0, 3.0)) -> House:
    """One empty room with a 0.4 m chair; walls 0.1 m thick on the border."""
    t = 0.1
    walls = [
        (0, 0, 0, width, t, WALL_H),
        (0, depth - t, 0, width, depth, WALL_H),
        (0, 0, 0, t, depth, WALL_H),
        (width - t, 0, 0, width, depth, WALL_H),
    ]
    cx, cy = chair_at
    chair = (cx - 0.2, cy - 0.2, 0, cx + 0.2, cy + 0.2, 0.9)
    cats = [STRUCTURE] * 4 + [CATEGORY_INDEX["chair"]]
    return _house([Room("living_room", t, t, width - t, depth - t)], walls + [chair], cats, width, depth)


def wall_room(width: float = 8.0, depth: float = 6.0, chair_at: tuple[float, float] = (6.0, 1.0)) -> House:
    """The open room split by a wall at x = 4 with a 1 m gap at the top (y in [4.9, 5.9])."""
    h = open_room(width, depth, chair_at=chair_at)
    wall = np.array([[3.95, 0.0, 0.0, 4.05, 4.9, WALL_H]], np.float32)
    return House(
        h.seed,
        h.style,
        width,
        depth,
        WALL_H,
        h.rooms,
        np.concatenate([h.boxes, wall]),
        np.append(h.box_category, STRUCTURE).astype(np.int16),
        np.append(h.box_instance, 0).astype(np.int32),
        np.concatenate([h.box_color, [[90, 90, 90]]]).astype(np.uint8),
    )
