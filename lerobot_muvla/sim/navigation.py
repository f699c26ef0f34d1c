"""Navigation on the 5 cm grid: navigable cells, collisions, view points and geodesic distances.

Geodesic distances come from fast marching (scikit-fmm) on the agent-radius-dilated occupancy grid,
as Habitat's navmesh distances would: one distance field per (house, goal category), computed once
and cached, after which every distance query is a bilinear lookup.
"""

from __future__ import annotations

import math

import numpy as np
import skfmm
from numba import njit
from scipy import ndimage

from lerobot_muvla.constants import (
    AGENT_HEIGHT,
    AGENT_RADIUS,
    CAMERA_HEIGHT,
    CATEGORY_INDEX,
    CELL_SIZE,
    VIEW_POINT_RADIUS,
)
from lerobot_muvla.sim.scene import STRUCTURE, House, footprint_mask, interior_mask

UNREACHABLE = math.inf


def navigable_cells(
    house: House, agent_radius: float = AGENT_RADIUS, cell: float = CELL_SIZE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(interior, occupied, navigable) bool grids of a house: the one navigability rule, used by
    NavGrid (episodes, geodesics, the simulator's moves) and by the house checks.

    Anything the agent's body (floor to its height) could touch occupies its cells. A cell is
    navigable when the agent's centre can stand there without touching an obstacle: the free space
    shrunk by the radius (distance from the cell centre to the nearest occupied cell edge at least
    the radius)."""
    interior = interior_mask(house, cell)
    occupied = footprint_mask(house, 0.0, AGENT_HEIGHT, cell) | ~interior
    free_dist = ndimage.distance_transform_edt(~occupied) * cell - cell / 2
    return interior, occupied, (free_dist >= agent_radius) & interior


class NavGrid:
    """Navigable cells of a house for an agent of a given radius, and distance fields on them."""

    def __init__(self, house: House, agent_radius: float = AGENT_RADIUS, cell: float = CELL_SIZE):
        self.house = house
        self.cell = cell
        self.agent_radius = agent_radius
        self.interior, self.occupied, self.navigable = navigable_cells(house, agent_radius, cell)
        self._fields: dict[int, np.ndarray] = {}
        self._view_points: dict[int, np.ndarray] = {}
        self._object_cells: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._blockers: np.ndarray | None = None
        self._eye_walls: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.navigable.shape

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        return int(math.floor(y / self.cell)), int(math.floor(x / self.cell))

    def is_navigable(self, x: float, y: float) -> bool:
        r, c = self.cell_of(x, y)
        rows, cols = self.shape
        return 0 <= r < rows and 0 <= c < cols and bool(self.navigable[r, c])

    def segment_is_free(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Whether the agent can move its centre from (x0, y0) to (x1, y1) without collision."""
        return segment_free(self.navigable, x0, y0, x1, y1, self.cell)

    def view_points(self, category: str | int) -> np.ndarray:
        """Bool grid: navigable cells within VIEW_POINT_RADIUS of an instance of the category, from
        which that instance is in line of sight (Habitat keeps only view points that see the object;
        without this, cells behind a wall would count and a success would not need the goal's room)."""
        cat = CATEGORY_INDEX[category] if isinstance(category, str) else int(category)
        if cat not in self._view_points:
            goal_cells = footprint_mask(
                self.house, 0.0, self.house.wall_height, self.cell, categories=np.array([cat])
            )
            if not goal_cells.any():
                self._view_points[cat] = np.zeros(self.shape, bool)
            else:
                dist, (near_r, near_c) = ndimage.distance_transform_edt(~goal_cells, return_indices=True)
                near = self.navigable & (dist * self.cell <= VIEW_POINT_RADIUS)
                self._view_points[cat] = _in_line_of_sight(near, near_r, near_c, self.view_blockers)
        return self._view_points[cat]

    def sees_category(self, x: float, y: float, category: str | int) -> bool:
        """Whether any cell of any instance of the category is in line of sight from (x, y), at any
        distance and in any direction (the agent may turn). Only structure at eye level (walls,
        wardrobes) blocks the ray: unlike view_blockers, doorways (lintels above the camera) and
        furniture are see-through, so the answer errs towards "visible". Cost: one ray per object
        cell, stopping at the first visible one (about a millisecond)."""
        cat = CATEGORY_INDEX[category] if isinstance(category, str) else int(category)
        if cat not in self._object_cells:
            cells = footprint_mask(
                self.house, 0.0, self.house.wall_height, self.cell, categories=np.array([cat])
            )
            self._object_cells[cat] = tuple(a.astype(np.int64) for a in np.nonzero(cells))
        if self._eye_walls is None:  # a subset of view_blockers: structure reaching above the camera
            band = (CAMERA_HEIGHT, CAMERA_HEIGHT + 0.05)
            self._eye_walls = footprint_mask(self.house, *band, self.cell, categories=np.array([STRUCTURE]))
        rows, cols = self._object_cells[cat]
        r, c = self.cell_of(x, y)
        return bool(_sees_any(r, c, rows, cols, self._eye_walls))

    @property
    def view_blockers(self) -> np.ndarray:
        """Cells of structure (walls, wardrobes) that rise above the camera and so block the view."""
        if self._blockers is None:
            self._blockers = footprint_mask(
                self.house, CAMERA_HEIGHT, self.house.wall_height, self.cell, categories=np.array([STRUCTURE])
            )
        return self._blockers

    def distance_field(self, category: str | int) -> np.ndarray:
        """Geodesic distance (m) from every cell to the category's nearest view point; inf if none.

        Fast marching runs on navigable cells only (the rest is masked), so distances go around walls
        and furniture. Cells not connected to a view point get inf.
        """
        cat = CATEGORY_INDEX[category] if isinstance(category, str) else int(category)
        if cat not in self._fields:
            self._fields[cat] = geodesic_field(self.navigable, self.view_points(cat), self.cell)
        return self._fields[cat]

    def geodesic_distance(self, x: float, y: float, category: str | int) -> float:
        """Geodesic distance (m) from a world point to the category's view points (inf if unreachable)."""
        field = self.distance_field(category)
        r, c = self.cell_of(x, y)
        rows, cols = self.shape
        if not (0 <= r < rows and 0 <= c < cols) or not np.isfinite(field[r, c]):
            return UNREACHABLE
        # The field is sampled at cell centres (5 cm): a point takes its cell's value, so standing in
        # a view-point cell reads 0, like standing on a Habitat view point.
        return float(field[r, c])


@njit(cache=True)
def _in_line_of_sight(candidates, target_r, target_c, blockers) -> np.ndarray:
    """candidates that see their target cell: no blocker cell on the straight line between them."""
    rows, cols = candidates.shape
    out = np.zeros((rows, cols), np.bool_)
    for r in range(rows):
        for c in range(cols):
            if not candidates[r, c]:
                continue
            out[r, c] = _ray_clear(r, c, target_r[r, c], target_c[r, c], blockers)
    return out


@njit(cache=True)
def _ray_clear(r, c, tr, tc, blockers) -> bool:
    """No blocker cell on the straight line from cell (r, c) to cell (tr, tc), sampled at half a cell."""
    n = max(abs(tr - r), abs(tc - c)) * 2 + 1
    for i in range(n + 1):
        t = i / n
        if blockers[int(math.floor(r + 0.5 + (tr - r) * t)), int(math.floor(c + 0.5 + (tc - c) * t))]:
            return False
    return True


@njit(cache=True)
def _sees_any(r, c, target_rows, target_cols, blockers) -> bool:
    """Whether cell (r, c) sees any of the target cells, by _in_line_of_sight's ray rule."""
    for k in range(len(target_rows)):
        if _ray_clear(r, c, target_rows[k], target_cols[k], blockers):
            return True
    return False


@njit(cache=True)
def segment_free(navigable: np.ndarray, x0: float, y0: float, x1: float, y1: float, cell: float) -> bool:
    """Every point of the segment lies in a navigable cell (sampled at a quarter cell, so no
    obstacle cell can fall between two samples)."""
    rows, cols = navigable.shape
    n = max(2, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / (cell / 4.0))) + 1)
    for i in range(n):
        t = i / (n - 1)
        r = int(math.floor((y0 + (y1 - y0) * t) / cell))
        c = int(math.floor((x0 + (x1 - x0) * t) / cell))
        if r < 0 or r >= rows or c < 0 or c >= cols or not navigable[r, c]:
            return False
    return True


def geodesic_field(navigable: np.ndarray, targets: np.ndarray, cell: float) -> np.ndarray:
    """Fast-marching distance (m) from every navigable cell to the nearest target cell; inf elsewhere."""
    targets = targets & navigable
    out = np.full(navigable.shape, np.inf, dtype=np.float64)
    if not targets.any():
        return out
    # Label the navigable components that contain a target: fast marching across a masked domain
    # leaves other components masked too, but restricting first keeps it cheap and exact.
    labels, _ = ndimage.label(navigable)
    keep = np.isin(labels, np.unique(labels[targets]))
    phi = np.where(targets, -1.0, 1.0)
    # Pad so that the zero level set never touches the array border.
    phi = np.pad(phi, 1, constant_values=1.0)
    mask = np.pad(~keep, 1, constant_values=True)
    d = skfmm.distance(np.ma.MaskedArray(phi, mask), dx=cell)
    d = np.ma.filled(d, np.inf)[1:-1, 1:-1]
    # skfmm measures to the zero contour, half a cell outside the target cells: target cells are 0.
    d = np.where(targets, 0.0, d + cell / 2)
    out[keep] = d[keep]
    return out
