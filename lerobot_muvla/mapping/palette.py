"""The fixed colours of egocentric map images, and the legend that documents them.

Fixed, so that a map encoder sees the same colour for the same meaning in every episode. Category
colours are spread over hue and lightness and differ from the structural colours (unexplored,
explored, obstacle, trajectory, agent) so that no two entries are confused in a 128 px image.
"""

from __future__ import annotations

import numpy as np

from lerobot_muvla.constants import CATEGORIES

# Order = projection.LABEL_* codes: unexplored, explored, trajectory, obstacle, then the categories.
STRUCTURE_COLORS: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("unexplored", (255, 255, 255)),
    ("explored", (210, 210, 210)),
    ("trajectory", (60, 110, 255)),
    ("obstacle", (80, 80, 80)),
)
CATEGORY_COLORS: dict[str, tuple[int, int, int]] = {
    "chair": (230, 140, 0),
    "sofa": (120, 200, 255),
    "plant": (0, 170, 60),
    "bed": (240, 220, 40),
    "toilet": (0, 80, 160),
    "tv_monitor": (170, 60, 0),
    "bathtub": (255, 130, 200),
    "shower": (150, 100, 220),
    "fireplace": (130, 30, 60),
    "appliances": (0, 200, 200),
    "towel": (170, 190, 60),
    "sink": (100, 40, 140),
    "chest_of_drawers": (160, 120, 80),
    "table": (250, 170, 140),
    "stairs": (20, 20, 20),
}
AGENT_COLOR: tuple[int, int, int] = (230, 0, 0)
# The goal category's colour in map images rendered with the goal marked (MapConfig.mark_goal): one
# colour for every goal, so that "what I am looking for" looks the same in every episode.
GOAL_COLOR: tuple[int, int, int] = (255, 0, 255)

PALETTE_NAMES: tuple[str, ...] = tuple(n for n, _ in STRUCTURE_COLORS) + CATEGORIES
# (4 + C, 3) uint8, indexed by drawing label.
PALETTE = np.array([c for _, c in STRUCTURE_COLORS] + [CATEGORY_COLORS[c] for c in CATEGORIES], np.uint8)


def legend_image(swatch: int = 18, width: int = 260) -> np.ndarray:
    """An RGB legend (one row per palette entry plus the agent arrow), for docs and dataset cards."""
    import cv2

    names = [*PALETTE_NAMES, "agent (arrow, heading up)"]
    colors = [tuple(int(v) for v in c) for c in PALETTE] + [AGENT_COLOR]
    pad = 4
    img = np.full((len(names) * (swatch + pad) + pad, width, 3), 255, np.uint8)
    for i, (name, color) in enumerate(zip(names, colors, strict=True)):
        y0 = pad + i * (swatch + pad)
        if name.startswith("agent"):
            pts = np.array(
                [[pad + swatch // 2, y0], [pad, y0 + swatch - 1], [pad + swatch - 1, y0 + swatch - 1]]
            )
            cv2.fillPoly(img, [pts.astype(np.int32)], color)
        else:
            img[y0 : y0 + swatch, pad : pad + swatch] = color
            cv2.rectangle(img, (pad, y0), (pad + swatch - 1, y0 + swatch - 1), (0, 0, 0), 1)
        cv2.putText(
            img,
            name,
            (2 * pad + swatch, y0 + swatch - 5),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    return img
