"""Grid checks that a generated house is navigable: every room reachable, every object approachable.

The generator runs these while it places furniture (so it can reject a placement that would cut a
room in two), and the tests run them on finished houses. They depend on numpy and numba only, so
the generator does not pull in scipy; labelling uses 4-connectivity like scipy.ndimage.label's
default structure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lerobot_muvla.constants import AGENT_RADIUS, CELL_SIZE, VIEW_POINT_RADIUS
from lerobot_muvla.sim.navigation import navigable_cells
from lerobot_muvla.sim.scene import House, disk_mask


def disk_offsets(radius_cells: float) -> np.ndarray:
    """(K, 2) integer (drow, dcol) offsets of scene.disk_mask's cells, row by row."""
    mask = disk_mask(radius_cells)
    return (np.argwhere(mask) - mask.shape[0] // 2).astype(np.int64)


@njit(cache=True)
def _dilate(mask: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    rows, cols = mask.shape
    out = np.zeros((rows, cols), np.bool_)
    for r in range(rows):
        for c in range(cols):
            if not mask[r, c]:
                continue
            for k in range(offsets.shape[0]):
                rr = r + offsets[k, 0]
                cc = c + offsets[k, 1]
                if 0 <= rr < rows and 0 <= cc < cols:
                    out[rr, cc] = True
    return out


def dilate_disk(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Binary dilation of a 2-D bool mask by a disk of the given radius in cells."""
    return _dilate(np.ascontiguousarray(mask, dtype=np.bool_), disk_offsets(radius_cells))


@njit(cache=True)
def label_components(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """4-connected components of a bool mask: (labels int32 with 0 = background, count)."""
    rows, cols = mask.shape
    labels = np.zeros((rows, cols), np.int32)
    stack = np.empty(rows * cols, np.int64)
    count = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if not mask[r0, c0] or labels[r0, c0] != 0:
                continue
            count += 1
            labels[r0, c0] = count
            top = 0
            stack[0] = r0 * cols + c0
            top = 1
            while top > 0:
                top -= 1
                r = stack[top] // cols
                c = stack[top] % cols
                for k in range(4):
                    rr = r + (1 if k == 0 else -1 if k == 1 else 0)
                    cc = c + (1 if k == 2 else -1 if k == 3 else 0)
                    if 0 <= rr < rows and 0 <= cc < cols and mask[rr, cc] and labels[rr, cc] == 0:
                        labels[rr, cc] = count
                        stack[top] = rr * cols + cc
                        top += 1
    return labels, count


def navigable_mask(house: House, agent_radius: float = AGENT_RADIUS, cell: float = CELL_SIZE) -> np.ndarray:
    """Floor cells where an agent of this radius can stand: navigation's rule (navigable_cells), the
    cells the episodes and the simulator use."""
    return navigable_cells(house, agent_radius, cell)[2]


@dataclass(frozen=True)
class NavigabilityReport:
    """What the navigation checks found on one house."""

    navigable_cells: int
    components: int
    largest_fraction: float  # share of navigable cells in the largest component
    unreachable_instances: tuple[int, ...]  # instance ids with no main-component cell within reach

    @property
    def ok(self) -> bool:
        return self.largest_fraction >= 0.99 and not self.unreachable_instances


def check_navigability(
    house: House,
    agent_radius: float = AGENT_RADIUS,
    reach: float = VIEW_POINT_RADIUS,
    cell: float = CELL_SIZE,
    same_room: bool = False,
) -> NavigabilityReport:
    """One connected navigable region (up to small slivers) and every object instance within reach of it.

    same_room counts only free floor in the room that holds the object's centre, so that a cell
    behind a wall (within reach as the crow flies) does not make an object approachable.
    """
    nav = navigable_mask(house, agent_radius, cell)
    rooms = room_index_grid(house, cell)
    labels, count = label_components(nav)
    if count == 0:
        return NavigabilityReport(
            0, 0, 0.0, tuple(int(i) for i in np.unique(house.box_instance[house.box_instance > 0]))
        )
    sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
    main = labels == (int(np.argmax(sizes)) + 1)
    unreachable = []
    reach_cells = reach / cell
    pad = int(math.ceil(reach_cells)) + 1
    for inst in np.unique(house.box_instance[house.box_instance > 0]):
        r0, r1, c0, c1 = _instance_window(house, int(inst), pad, cell, main.shape)
        cells = _instance_cells(house, int(inst), cell)[r0:r1, c0:c1]
        allowed = main[r0:r1, c0:c1]
        if same_room:
            cx, cy = instance_centre(house, int(inst))
            allowed = allowed & (rooms[r0:r1, c0:c1] == rooms[int(cy / cell), int(cx / cell)])
        if not (dilate_disk(cells, reach_cells) & allowed).any():
            unreachable.append(int(inst))
    return NavigabilityReport(
        int(nav.sum()), int(count), float(sizes.max() / sizes.sum()), tuple(unreachable)
    )


def instance_centre(house: House, instance: int) -> tuple[float, float]:
    """Centre (x, y) of an object instance's bounding box: what decides the room it stands in."""
    b = house.boxes[house.box_instance == instance]
    return 0.5 * (b[:, 0].min() + b[:, 3].max()), 0.5 * (b[:, 1].min() + b[:, 4].max())


def room_index_grid(house: House, cell: float = CELL_SIZE) -> np.ndarray:
    """Index of the room whose floor holds each cell centre, -1 outside every room."""
    rows, cols = house.grid_shape(cell)
    ys = (np.arange(rows) + 0.5) * cell
    xs = (np.arange(cols) + 0.5) * cell
    index = np.full((rows, cols), -1, np.int32)
    for i, r in enumerate(house.rooms):
        index[np.ix_((ys >= r.y0) & (ys < r.y1), (xs >= r.x0) & (xs < r.x1))] = i
    return index


def _instance_window(house: House, instance: int, pad: int, cell: float, shape: tuple[int, int]):
    """Grid window (r0, r1, c0, c1) around an instance's boxes, padded by pad cells."""
    b = house.boxes[house.box_instance == instance]
    r0 = max(int(np.floor(b[:, 1].min() / cell)) - pad, 0)
    r1 = min(int(np.ceil(b[:, 4].max() / cell)) + pad, shape[0])
    c0 = max(int(np.floor(b[:, 0].min() / cell)) - pad, 0)
    c1 = min(int(np.ceil(b[:, 3].max() / cell)) + pad, shape[1])
    return r0, r1, c0, c1


def _instance_cells(house: House, instance: int, cell: float) -> np.ndarray:
    """Cells overlapped by any box of one object instance, at any height."""
    rows, cols = house.grid_shape(cell)
    mask = np.zeros((rows, cols), bool)
    for x0, y0, _, x1, y1, _ in house.boxes[house.box_instance == instance]:
        r0, r1 = max(int(np.floor(y0 / cell)), 0), min(int(np.ceil(y1 / cell)), rows)
        c0, c1 = max(int(np.floor(x0 / cell)), 0), min(int(np.ceil(x1 / cell)), cols)
        mask[r0:r1, c0:c1] = True
    return mask
