"""Top-down pictures of houses: rooms by kind, walls, objects by category, a goal and a path.

Meant for people (docs, episode videos, debugging generators), so it favours legibility over
fidelity: one fixed colour per category (unlike the renderer's per-instance colours), a legend, and
north up.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from lerobot_muvla.constants import CATEGORIES, CATEGORY_INDEX
from lerobot_muvla.sim.scene import STRUCTURE, House

CATEGORY_COLORS: dict[str, tuple[int, int, int]] = {
    "chair": (230, 25, 75),
    "sofa": (60, 180, 75),
    "plant": (0, 130, 40),
    "bed": (0, 92, 230),
    "toilet": (145, 30, 180),
    "tv_monitor": (240, 130, 0),
    "bathtub": (70, 200, 220),
    "shower": (0, 128, 128),
    "fireplace": (170, 60, 20),
    "appliances": (128, 128, 0),
    "towel": (250, 190, 212),
    "sink": (100, 140, 255),
    "chest_of_drawers": (150, 100, 50),
    "table": (210, 180, 40),
    "stairs": (128, 0, 64),
}
ROOM_COLORS: dict[str, tuple[int, int, int]] = {
    "living_room": (255, 243, 214),
    "kitchen": (224, 245, 222),
    "dining_room": (255, 230, 214),
    "bedroom": (222, 232, 255),
    "bathroom": (214, 244, 246),
    "office": (238, 226, 246),
    "corridor": (236, 236, 236),
    "laundry": (232, 244, 238),
    "closet": (244, 238, 228),
}
WALL_COLOR = (40, 40, 44)
DOOR_COLOR = (205, 170, 120)
FIXTURE_COLOR = (160, 160, 160)  # uncategorised furniture (counters, wardrobes, shelves)
GOAL_OUTLINE = (255, 0, 200)
MARGIN_PX = 10
PATH_COLOR = (20, 20, 20)
START_COLOR = (0, 170, 0)
END_COLOR = (220, 0, 0)


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizes
        return ImageFont.load_default()


def draw_topdown(
    house: House,
    path: Sequence[tuple[float, float]] | np.ndarray | None = None,
    goal_category: str | None = None,
    pixels_per_m: float = 20,
) -> np.ndarray:
    """An RGB uint8 top-down picture of the house with a legend on the right; north is up."""
    if pixels_per_m <= 0:
        raise ValueError(f"pixels_per_m must be positive, got {pixels_per_m}")
    if goal_category is not None and goal_category not in CATEGORY_INDEX:
        raise ValueError(f"unknown goal_category {goal_category!r}; expected one of {CATEGORIES}")
    ppm = float(pixels_per_m)
    margin = MARGIN_PX
    font = _font(11)
    legend_w = 150
    map_w, map_h = math.ceil(house.width * ppm), math.ceil(house.depth * ppm)
    height = max(map_h + 2 * margin, 16 * (len(CATEGORIES) + len(ROOM_COLORS) + 6))
    img = Image.new("RGB", (map_w + 2 * margin + legend_w, height), (255, 255, 255))
    draw = ImageDraw.Draw(img)

    def px(x: float, y: float) -> tuple[float, float]:
        return margin + x * ppm, margin + (house.depth - y) * ppm

    def rect(x0, y0, x1, y1, fill=None, outline=None, width=1):
        (a, b), (c, d) = px(x0, y1), px(x1, y0)
        draw.rectangle([a, b, max(c - 1, a), max(d - 1, b)], fill=fill, outline=outline, width=width)

    for room in house.rooms:
        rect(room.x0, room.y0, room.x1, room.y1, fill=ROOM_COLORS.get(room.kind, (245, 245, 245)))
    is_wall = (house.box_category == STRUCTURE) & (house.boxes[:, 2] <= 1e-6)
    is_wall &= house.boxes[:, 5] >= house.wall_height - 1e-3
    for i in np.argsort(house.boxes[:, 5], kind="stable"):
        if is_wall[i] or (house.box_category[i] == STRUCTURE and house.boxes[i, 2] > 1.9):
            continue  # walls go on top; lintels and wall cabinets would hide the doorways and counters
        cat = int(house.box_category[i])
        color = FIXTURE_COLOR if cat == STRUCTURE else CATEGORY_COLORS[CATEGORIES[cat]]
        rect(*house.boxes[i, [0, 1, 3, 4]], fill=color)
    for i in np.flatnonzero(is_wall):
        rect(*house.boxes[i, [0, 1, 3, 4]], fill=WALL_COLOR)
    for door in getattr(house, "doors", ()):  # thresholds make the openings easy to spot
        half = 0.06
        if door.axis == "x":
            rect(door.coord - half, door.lo, door.coord + half, door.hi, fill=DOOR_COLOR)
        else:
            rect(door.lo, door.coord - half, door.hi, door.coord + half, fill=DOOR_COLOR)
    if goal_category is not None:
        goal = house.box_category == CATEGORY_INDEX[goal_category]
        for inst in np.unique(house.box_instance[goal]):
            b = house.boxes[house.box_instance == inst]
            pad = 0.12
            rect(b[:, 0].min() - pad, b[:, 1].min() - pad, b[:, 3].max() + pad, b[:, 4].max() + pad,
                 outline=GOAL_OUTLINE, width=3)  # fmt: skip
    if path is not None and len(path) > 0:
        pts = [px(float(x), float(y)) for x, y in np.asarray(path, float)[:, :2]]
        if len(pts) > 1:
            draw.line(pts, fill=PATH_COLOR, width=2)
        r = max(3.0, 0.15 * ppm)
        for (x, y), color in ((pts[0], START_COLOR), (pts[-1], END_COLOR)):
            draw.ellipse([x - r, y - r, x + r, y + r], fill=color, outline=(0, 0, 0))
    _legend(draw, font, map_w + 2 * margin, margin, house, goal_category, path is not None)
    return np.asarray(img, dtype=np.uint8).copy()


def _legend(draw, font, x0: int, y0: int, house: House, goal_category, has_path: bool) -> None:
    """Swatches for the categories present (others greyed), room kinds present, and the markers."""
    y = y0
    draw.text((x0, y), f"house {house.seed} ({house.style})", fill=(0, 0, 0), font=font)
    y += 16
    present = set(int(c) for c in np.unique(house.box_category) if c != STRUCTURE)
    for i, name in enumerate(CATEGORIES):
        text_color = (0, 0, 0) if i in present else (170, 170, 170)
        draw.rectangle([x0, y + 2, x0 + 10, y + 12], fill=CATEGORY_COLORS[name])
        if name == goal_category:
            draw.rectangle([x0 - 2, y, x0 + 12, y + 14], outline=GOAL_OUTLINE, width=2)
        draw.text(
            (x0 + 16, y), name + (" (goal)" if name == goal_category else ""), fill=text_color, font=font
        )
        y += 15
    y += 6
    for kind in sorted({r.kind for r in house.rooms}):
        draw.rectangle(
            [x0, y + 2, x0 + 10, y + 12], fill=ROOM_COLORS.get(kind, (245, 245, 245)), outline=(150, 150, 150)
        )
        draw.text((x0 + 16, y), kind, fill=(0, 0, 0), font=font)
        y += 15
    y += 6
    draw.rectangle([x0, y + 2, x0 + 10, y + 12], fill=FIXTURE_COLOR)
    draw.text((x0 + 16, y), "other furniture", fill=(0, 0, 0), font=font)
    if has_path:
        for label, color in (("start", START_COLOR), ("end", END_COLOR)):
            y += 15
            draw.ellipse([x0, y + 2, x0 + 10, y + 12], fill=color, outline=(0, 0, 0))
            draw.text((x0 + 16, y), label, fill=(0, 0, 0), font=font)


def save_topdown_png(path_png: str | os.PathLike, house: House, **kwargs) -> str:
    """Draw with draw_topdown(house, **kwargs) and write a PNG atomically (temp file, then rename)."""
    image = draw_topdown(house, **kwargs)
    path_png = os.fspath(path_png)
    os.makedirs(os.path.dirname(os.path.abspath(path_png)), exist_ok=True)
    tmp = f"{path_png}.{os.getpid()}.tmp"  # plain open() so the file gets the usual umask permissions
    try:
        with open(tmp, "wb") as f:
            Image.fromarray(image).save(f, format="PNG")
        os.replace(tmp, path_png)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path_png
