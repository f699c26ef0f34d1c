"""Regenerate the pictures of docs/houses_and_renderer.md (top-down houses and render strips, for
the "default" style and the held-out "open_plan" style).

    .venv/bin/python docs/make_houses_and_renderer_images.py

The path on the top-down pictures is a plain breadth-first shortest path on the navigation grid
from a free cell to the nearest cell within 1 m of the goal, only to show the drawing.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from lerobot_muvla.constants import CATEGORIES, CATEGORY_INDEX, CELL_SIZE, MAX_DEPTH
from lerobot_muvla.sim.house_checks import dilate_disk, navigable_mask, room_index_grid
from lerobot_muvla.sim.houses import generate_house
from lerobot_muvla.sim.render import Renderer
from lerobot_muvla.sim.scene import House, footprint_mask
from lerobot_muvla.sim.topdown import CATEGORY_COLORS, save_topdown_png

IMAGES = Path(__file__).resolve().parent / "images"


def bfs_path(house: House, goal: str) -> list[tuple[float, float]]:
    """Cell-centre path from the navigable cell farthest (in steps) from the goal to within 1 m of it, same room."""
    nav = navigable_mask(house)
    goal_cells = footprint_mask(house, 0.0, house.wall_height, categories=np.array([CATEGORY_INDEX[goal]]))
    rooms = room_index_grid(house)
    goal_rooms = np.unique(rooms[goal_cells & (rooms >= 0)])
    targets = nav & dilate_disk(goal_cells, 1.0 / CELL_SIZE) & np.isin(rooms, goal_rooms)  # not through walls
    dist = np.full(nav.shape, -1, np.int64)
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    queue = deque(map(tuple, np.argwhere(targets)))
    for cell in queue:
        dist[cell] = 0
    while queue:
        r, c = queue.popleft()
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < nav.shape[0] and 0 <= nc < nav.shape[1] and nav[nr, nc] and dist[nr, nc] < 0:
                dist[nr, nc] = dist[r, c] + 1
                parent[(nr, nc)] = (r, c)
                queue.append((nr, nc))
    cell = tuple(np.unravel_index(np.argmax(dist), dist.shape))
    path = [cell]
    while cell in parent:
        cell = parent[cell]
        path.append(cell)
    return [((c + 0.5) * CELL_SIZE, (r + 0.5) * CELL_SIZE) for r, c in path[::3] + [path[-1]]]


def render_pose(house: House, target: str) -> tuple[float, float, float]:
    """A free spot about 2.5-4 m from an instance of target, looking at it."""
    nav = np.argwhere(navigable_mask(house))
    inst = house.boxes[house.box_category == CATEGORY_INDEX[target]]
    cx, cy = inst[:, [0, 3]].mean(), inst[:, [1, 4]].mean()
    pts = (nav[:, ::-1] + 0.5) * CELL_SIZE
    d = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
    x, y = pts[np.argmin(np.abs(d - 3.2))]
    return float(x), float(y), math.atan2(cy - y, cx - x)


def colorize_semantic(semantic: np.ndarray) -> np.ndarray:
    palette = np.zeros((len(CATEGORIES) + 1, 3), np.uint8)
    palette[0] = (30, 30, 30)
    for i, name in enumerate(CATEGORIES):
        palette[i + 1] = CATEGORY_COLORS[name]
    return palette[semantic]


def render_strip(path: Path, views: list[tuple[House, tuple[float, float, float]]], size=(320, 240)) -> None:
    """Rows of RGB | depth (white = near, black = 5 m) | semantic (top-down palette)."""
    rows = []
    for house, pose in views:
        rgb, depth, semantic = Renderer(house, *size).render(*pose)
        gray = (255 * (1.0 - depth / MAX_DEPTH)).astype(np.uint8)
        rows.append(
            np.concatenate([rgb, np.repeat(gray[..., None], 3, 2), colorize_semantic(semantic)], axis=1)
        )
    strip = Image.fromarray(np.concatenate(rows, axis=0))
    draw = ImageDraw.Draw(strip)
    for i, label in enumerate(("RGB", "depth", "semantic")):
        draw.text((i * size[0] + 6, 4), label, fill=(255, 255, 0))
    strip.save(path)


def main() -> None:
    IMAGES.mkdir(parents=True, exist_ok=True)
    for seed, goal in ((7, "bed"), (23, "chair"), (42, "toilet")):
        house = generate_house(seed)
        save_topdown_png(
            IMAGES / f"house_seed{seed}.png",
            house,
            goal_category=goal,
            path=bfs_path(house, goal),
            pixels_per_m=30,
        )
    views = []
    for seed, target in ((7, "sofa"), (23, "table"), (42, "bed")):
        house = generate_house(seed)
        views.append((house, render_pose(house, target)))
    render_strip(IMAGES / "render_example.png", views)
    # the zero-shot style: houses of its own split (val_open_plan seeds start at 200 000)
    for seed, goal in ((200_002, "sofa"), (200_007, "toilet"), (200_023, "bed")):
        house = generate_house(seed, "open_plan")
        save_topdown_png(
            IMAGES / f"house_open_plan_seed{seed}.png",
            house,
            goal_category=goal,
            path=bfs_path(house, goal),
            pixels_per_m=30,
        )
    views = []
    for seed, target in ((200_002, "sofa"), (200_007, "bed"), (200_023, "chair")):
        house = generate_house(seed, "open_plan")
        views.append((house, render_pose(house, target)))
    render_strip(IMAGES / "render_open_plan.png", views)
    print(f"wrote {sorted(p.name for p in IMAGES.glob('*.png'))} to {IMAGES}")


if __name__ == "__main__":
    main()
