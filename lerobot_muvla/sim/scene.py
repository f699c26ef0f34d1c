"""The scene contract between the house generator, the renderer, navigation and the mapper.

A house is a set of axis-aligned boxes (walls and furniture) on a flat floor. World frame: metres,
x to the east, y to the north, z up, floor at z = 0; yaw is counter-clockwise from +x. Everything
downstream (renderer, navigation grid, ground-truth top-down maps) reads only these arrays, so a
different generator, or a converter from another dataset, only has to fill them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_muvla.constants import CELL_SIZE, NUM_CATEGORIES

# box_category value for structure (walls, door frames): obstacles that are no object category.
STRUCTURE = -1


@dataclass(frozen=True)
class Room:
    """A rectangular room; its floor is the navigable interior (before furniture)."""

    kind: str  # bedroom, bathroom, kitchen, living_room, dining_room, corridor, office, ...
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)


@dataclass
class House:
    """A generated house: rooms plus boxes, all in world metres."""

    seed: int
    style: str
    width: float  # extent along x; the house lies in [0, width] x [0, depth]
    depth: float
    wall_height: float
    rooms: list[Room]
    boxes: np.ndarray  # (N, 6) float32: x0, y0, z0, x1, y1, z1 with x0 < x1, y0 < y1, z0 < z1
    box_category: np.ndarray  # (N,) int16: category index 0..C-1, or STRUCTURE (-1)
    box_instance: np.ndarray  # (N,) int32: object instance id (>= 1), 0 for structure
    box_color: np.ndarray  # (N, 3) uint8 RGB
    floor_color: np.ndarray = field(default_factory=lambda: np.array([180, 170, 150], np.uint8))
    ceiling_color: np.ndarray = field(default_factory=lambda: np.array([235, 235, 230], np.uint8))

    def __post_init__(self) -> None:
        n = len(self.boxes)
        for name, arr, shape in (
            ("boxes", self.boxes, (n, 6)),
            ("box_category", self.box_category, (n,)),
            ("box_instance", self.box_instance, (n,)),
            ("box_color", self.box_color, (n, 3)),
        ):
            if arr.shape != shape:
                raise ValueError(f"House.{name} has shape {arr.shape}, expected {shape}")
        if n and not (np.all(self.boxes[:, 3:] > self.boxes[:, :3])):
            raise ValueError("House.boxes must satisfy x0 < x1, y0 < y1, z0 < z1 for every box")
        if n and (self.box_category.min() < STRUCTURE or self.box_category.max() >= NUM_CATEGORIES):
            raise ValueError(f"House.box_category must lie in [{STRUCTURE}, {NUM_CATEGORIES - 1}]")

    @property
    def area(self) -> float:
        return float(sum(r.area for r in self.rooms))

    def grid_shape(self, cell: float = CELL_SIZE) -> tuple[int, int]:
        """(rows, cols) of a grid covering the house: row i is y in [i*cell, (i+1)*cell)."""
        return int(np.ceil(self.depth / cell)), int(np.ceil(self.width / cell))

    def instances(self, category: int) -> np.ndarray:
        """Indices of the boxes that belong to a category (one object may span several boxes)."""
        return np.flatnonzero(self.box_category == category)


def world_to_cell(x: float, y: float, cell: float = CELL_SIZE) -> tuple[int, int]:
    """World metres to the (row, col) of the grid cell that contains the point."""
    return int(np.floor(y / cell)), int(np.floor(x / cell))


def cell_to_world(row: int, col: int, cell: float = CELL_SIZE) -> tuple[float, float]:
    """Centre of a grid cell in world metres (x, y)."""
    return (col + 0.5) * cell, (row + 0.5) * cell


def disk_mask(radius_cells: float) -> np.ndarray:
    """(2R+1, 2R+1) bool, R = ceil(radius): the cells whose centre lies within radius_cells of the
    centre cell. The one disk of the project: agent footprints, dilations, approach radii."""
    r = max(int(np.ceil(radius_cells)), 0)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (xx**2 + yy**2) <= radius_cells**2 + 1e-9


def interior_mask(house: House, cell: float = CELL_SIZE) -> np.ndarray:
    """Cells whose centre lies on some room's floor."""
    rows, cols = house.grid_shape(cell)
    ys = (np.arange(rows) + 0.5) * cell
    xs = (np.arange(cols) + 0.5) * cell
    mask = np.zeros((rows, cols), bool)
    for r in house.rooms:
        mask[np.ix_((ys >= r.y0) & (ys < r.y1), (xs >= r.x0) & (xs < r.x1))] = True
    return mask


def footprint_mask(
    house: House, z_low: float, z_high: float, cell: float = CELL_SIZE, categories: np.ndarray | None = None
) -> np.ndarray:
    """Cells that overlap a box having some part in the height band (z_low, z_high).

    Overlap (not centre-inside) so that thin objects such as towels still own a cell, and so that a
    point on a box's surface, binned with floor(coord / cell), falls in a covered cell.

    categories, when given, restricts to boxes whose box_category is in it.
    """
    rows, cols = house.grid_shape(cell)
    mask = np.zeros((rows, cols), bool)
    for i in range(len(house.boxes)):
        x0, y0, z0, x1, y1, z1 = house.boxes[i]
        if z1 <= z_low or z0 >= z_high:
            continue
        if categories is not None and house.box_category[i] not in categories:
            continue
        r0, r1 = max(int(np.floor(y0 / cell)), 0), min(int(np.ceil(y1 / cell)), rows)
        c0, c1 = max(int(np.floor(x0 / cell)), 0), min(int(np.ceil(x1 / cell)), cols)
        if r1 > r0 and c1 > c0:
            mask[r0:r1, c0:c1] = True
    return mask


def category_map(house: House, z_low: float, z_high: float, cell: float = CELL_SIZE) -> np.ndarray:
    """(C, rows, cols) bool: per category, the cells its boxes cover within the height band."""
    rows, cols = house.grid_shape(cell)
    out = np.zeros((NUM_CATEGORIES, rows, cols), bool)
    for c in range(NUM_CATEGORIES):
        if np.any(house.box_category == c):
            out[c] = footprint_mask(house, z_low, z_high, cell, categories=np.array([c]))
    return out
