"""Local planner for map-based agents: fast marching on the agent-radius-dilated obstacle map, path
extraction, and the Habitat action that follows the path.

As in SemExp's planner, unexplored cells count as traversable (optimistic planning: a wrong guess
is corrected by the next map update and a replan) and the agent's own footprint is always cleared,
so that a wall mapped right beside it never walls it in. Unlike SemExp, the field is computed once
from the agent per replan (not from the goal every step) and the path is read off it by steepest
descent; between replans the agent follows that path, which keeps planning to a few ms per replan.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
import skfmm
from numba import njit

from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_TURN_LEFT, ACTION_TURN_RIGHT
from lerobot_muvla.sim.scene import disk_mask


def disk(radius_cells: float) -> np.ndarray:
    """uint8 disk kernel (cv2 structuring element) of a radius in cells (read-only, shared: the
    explorers ask for the same few radii on every replan)."""
    return _disk(float(radius_cells))


@lru_cache(maxsize=64)
def _disk(radius_cells: float) -> np.ndarray:
    k = disk_mask(radius_cells).astype(np.uint8)
    k.flags.writeable = False
    return k


def coarse_all(mask: np.ndarray, s: int) -> np.ndarray:
    """(ceil(h / s), ceil(w / s)) bool: every fine cell of the s x s block is set (cells beyond the
    border count as unset). The same as a reshape + all(axis=(1, 3)), without its slow reduction."""
    return _block_reduce(mask, s, np.logical_and)


def coarse_any(mask: np.ndarray, s: int) -> np.ndarray:
    """(ceil(h / s), ceil(w / s)) bool: some fine cell of the s x s block is set (a max pool)."""
    return _block_reduce(mask, s, np.logical_or)


def _block_reduce(mask: np.ndarray, s: int, op) -> np.ndarray:
    """op over each s x s block of a bool mask, padded with False: s^2 strided element-wise ops,
    several times faster than numpy's reduction over the reshaped axes."""
    mask = np.asarray(mask, bool)
    h, w = mask.shape
    hh, ww = -(-h // s), -(-w // s)
    if h != hh * s or w != ww * s:
        padded = np.zeros((hh * s, ww * s), bool)
        padded[:h, :w] = mask
        mask = padded
    out = mask[0::s, 0::s].copy()
    for i in range(s):
        for j in range(s):
            if i or j:
                op(out, mask[i::s, j::s], out=out)
    return out


def traversible_map(
    obstacle: np.ndarray, radius_cells: float, clear_at: tuple[int, int] | None = None
) -> np.ndarray:
    """Cells the agent's centre may plan through: not within radius_cells of an obstacle cell.

    clear_at (row, col) clears a disk of the same radius there: the agent stands where it stands.
    """
    obstacle = np.ascontiguousarray(obstacle, np.uint8)
    blocked = cv2.dilate(obstacle, disk(radius_cells)) if radius_cells > 0 else obstacle
    trav = blocked == 0
    if clear_at is not None:
        r, c = clear_at
        k = disk(radius_cells)
        h = k.shape[0] // 2
        r0, r1 = max(r - h, 0), min(r + h + 1, trav.shape[0])
        c0, c1 = max(c - h, 0), min(c + h + 1, trav.shape[1])
        if r0 < r1 and c0 < c1:
            sub = k[r0 - (r - h) : r1 - (r - h), c0 - (c - h) : c1 - (c - h)].astype(bool)
            trav[r0:r1, c0:c1] |= sub
    return trav


def distance_from(traversible: np.ndarray, source: tuple[int, int], cell: float = 1.0) -> np.ndarray:
    """Fast-marching distance (in units of cell) from a source cell through traversible cells.

    Unreachable and blocked cells are inf; the source reads 0. The array is padded by one blocked
    cell so the front never touches the border (skfmm treats the border as open otherwise).
    """
    r, c = source
    h, w = traversible.shape
    out = np.full((h, w), np.inf)
    if not (0 <= r < h and 0 <= c < w) or not traversible[r, c]:
        return out
    phi = np.ones((h + 2, w + 2))
    phi[r + 1, c + 1] = -1.0
    mask = np.ones((h + 2, w + 2), bool)
    mask[1:-1, 1:-1] = ~traversible
    try:
        d = skfmm.distance(np.ma.MaskedArray(phi, mask), dx=cell, order=1)
    except ValueError:  # no zero contour: the source is sealed in by blocked cells
        out[r, c] = 0.0
        return out
    d = np.ma.filled(d, np.inf)[1:-1, 1:-1]
    # skfmm measures to the zero contour, half a cell from the source centre.
    out = np.where(np.isfinite(d), d + 0.5 * cell, np.inf)
    out[r, c] = 0.0
    return out


@njit(cache=True)
def descend(field: np.ndarray, r: int, c: int, max_len: int) -> np.ndarray:
    """Steepest-descent path on a distance field from (r, c) to its source: (n, 2) int64 cells.

    Each step moves to the 8-neighbour of least value; it ends at a zero (the source), at a local
    minimum (a field artefact) or after max_len cells. Diagonal steps compare value + its extra
    length so that the path does not zig-zag.
    """
    h, w = field.shape
    path = np.empty((max_len + 1, 2), np.int64)
    path[0, 0] = r
    path[0, 1] = c
    n = 1
    while n <= max_len and field[r, c] > 0.0:
        best = field[r, c]
        br, bc = -1, -1
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr, cc = r + dr, c + dc
                if rr < 0 or rr >= h or cc < 0 or cc >= w:
                    continue
                v = field[rr, cc]
                if v < best:
                    best = v
                    br, bc = rr, cc
        if br < 0:
            break
        r, c = br, bc
        path[n, 0] = r
        path[n, 1] = c
        n += 1
    return path[:n]


@njit(cache=True)
def line_is_free(traversible: np.ndarray, r0: float, c0: float, r1: float, c1: float) -> bool:
    """Every cell a straight segment (continuous cell coordinates) crosses is traversible."""
    h, w = traversible.shape
    n = int(math.ceil(2.0 * max(abs(r1 - r0), abs(c1 - c0)))) + 1
    for i in range(n + 1):
        t = i / n
        r = int(math.floor(r0 + (r1 - r0) * t))
        c = int(math.floor(c0 + (c1 - c0) * t))
        if r < 0 or r >= h or c < 0 or c >= w or not traversible[r, c]:
            return False
    return True


@njit(cache=True)
def lookahead_index(
    path: np.ndarray, start: int, traversible: np.ndarray, r: float, c: float, max_cells: float
) -> int:
    """The farthest index from start of a continuous-coordinate path to which the agent (at r, c)
    has a free straight line, within max_cells of it; start itself when none is farther."""
    best = start
    for i in range(start, path.shape[0]):
        dr = path[i, 0] - r
        dc = path[i, 1] - c
        if dr * dr + dc * dc > max_cells * max_cells:
            break
        if line_is_free(traversible, r, c, path[i, 0], path[i, 1]):
            best = i
    return best


class AgentField:
    """Fast-marching distances from the agent over a window, on cells `scale` times coarser.

    A coarse cell is traversable only when all its fine cells are (conservative), and the agent's
    coarse cell always is. Distances are in fine-cell units; paths come back as continuous fine
    coordinates (cell (r, c) spans [r, r + 1) x [c, c + 1)). scale 2 (10 cm) makes fast marching
    4x cheaper, and 10 cm is still fine next to a 25 cm step.
    """

    def __init__(self, traversible: np.ndarray, agent: tuple[int, int], scale: int = 2):
        self.scale = s = int(scale)
        coarse = coarse_all(traversible, s)
        ar, ac = agent[0] // s, agent[1] // s
        coarse[ar, ac] = True
        self.coarse = coarse
        self.field = distance_from(coarse, (ar, ac), cell=float(s))

    def at(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Distance (fine cells) to fine cells; inf where unreachable."""
        return self.field[np.asarray(rows) // self.scale, np.asarray(cols) // self.scale]

    @property
    def reachable_area(self) -> int:
        """Reachable fine cells (approximately: coarse cells x scale^2)."""
        return int(np.isfinite(self.field).sum()) * self.scale**2

    def path_to(self, row: int, col: int) -> np.ndarray:
        """(n, 2) float path in continuous fine coordinates, from the agent to the cell."""
        h, w = self.field.shape
        cells = descend(self.field, row // self.scale, col // self.scale, 4 * (h + w))[::-1]
        return (cells + 0.5) * self.scale


def steer(dr: float, dc: float, yaw: float, tolerance: float) -> int:
    """Forward when the target bearing is within tolerance (rad) of the heading, else turn to it.

    Rows grow with +y and columns with +x (grid.py), so the bearing is atan2(dr, dc).
    """
    err = math.atan2(dr, dc) - yaw
    err = math.atan2(math.sin(err), math.cos(err))
    if abs(err) <= tolerance:
        return ACTION_MOVE_FORWARD
    return ACTION_TURN_LEFT if err > 0 else ACTION_TURN_RIGHT
