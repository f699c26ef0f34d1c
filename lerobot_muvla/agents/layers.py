"""The agents' own map layers, beside the shared semantic map: goal cells at every height and
close-range obstacles.

Goal layer: the semantic map (mapping/mapper.py, SemExp's rule) keeps category points only in the obstacle
band 25 cm .. agent height + 1 cm, so an object entirely above it (a wall-mounted TV, 1.0-1.9 m)
never reaches the map, although ObjectNav counts it as a goal (view points are measured to its
footprint at any height). Agents therefore keep this extra layer for their own goal category only:
the same pinhole projection as the mapper, every height kept.

Close-obstacle layer: depth clipped at its minimum (0.5 m) carries no position, so the mapper drops
it, yet a pixel below the horizon clipped that way is certain evidence of something in the body's
height band within 0.5 m (the floor only shows from ~1.1 m on). Furniture faces passed at close
range are often seen only like this; marking the pixel's ray at the clip depth puts the obstacle
at or behind the true surface, inside the object, so planning stays away from it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def project_label(depth, semantic, label, x, y, yaw, grid, focal, min_valid, max_valid, cell) -> int:
    """Mark grid cells (M, M) under pixels whose semantic id is label; returns how many pixels.

    Pixel (i, j) is centred at (i + 0.5, j + 0.5); a column right of centre looks to the agent's
    right. Depth at the clip limits carries no position and is skipped.
    """
    h, w = depth.shape
    m = grid.shape[0]
    half = m // 2
    cx = w * 0.5
    c = math.cos(yaw)
    s = math.sin(yaw)
    n = 0
    for i in range(h):
        for j in range(w):
            if semantic[i, j] != label:
                continue
            d = depth[i, j]
            if not (d > min_valid and d < max_valid):
                continue
            left = -((j + 0.5) - cx) / focal * d
            px = x + d * c - left * s
            py = y + d * s + left * c
            col = int(math.floor(px / cell)) + half
            row = int(math.floor(py / cell)) + half
            if 0 <= row < m and 0 <= col < m:
                grid[row, col] = 1
                n += 1
    return n


@njit(cache=True)
def nearest_marked(grid, r: float, c: float, radius: int) -> float:
    """Distance in cells from continuous (r, c) to the nearest marked cell centre within radius."""
    m = grid.shape[0]
    ir, ic = int(math.floor(r)), int(math.floor(c))
    best = np.inf
    for rr in range(max(ir - radius, 0), min(ir + radius + 1, m)):
        for cc in range(max(ic - radius, 0), min(ic + radius + 1, m)):
            if grid[rr, cc]:
                d = math.hypot(rr + 0.5 - r, cc + 0.5 - c)
                if d < best:
                    best = d
    return best


@njit(cache=True)
def mark_close_obstacles(depth, x, y, yaw, grid, focal, clip_depth, mark_depth, cell, stride, value=1) -> int:
    """Set grid cells at mark_depth along lower-half pixels whose depth is <= clip_depth to value
    (1, or a time stamp); returns how many cells changed.

    Every stride-th row and column is enough: neighbouring rays land in the same 5 cm cells.
    """
    h, w = depth.shape
    m = grid.shape[0]
    half = m // 2
    cx = w * 0.5
    cy = h * 0.5
    c = math.cos(yaw)
    s = math.sin(yaw)
    n = 0
    for i in range(int(cy), h, stride):
        for j in range(0, w, stride):
            if not (depth[i, j] <= clip_depth):
                continue
            left = -((j + 0.5) - cx) / focal * mark_depth
            col = int(math.floor((x + mark_depth * c - left * s) / cell)) + half
            row = int(math.floor((y + mark_depth * s + left * c) / cell)) + half
            if 0 <= row < m and 0 <= col < m and grid[row, col] != value:
                grid[row, col] = value
                n += 1
    return n


@njit(cache=True)
def project_tall_structure(
    depth, semantic, x, y, yaw, grid, focal, camera_height, z_min, lo, hi, cell, stride
) -> None:
    """Mark cells under structure points (semantic 0) higher than z_min: walls, lintels, wardrobes.

    ObjectNav counts a view point only if no such structure stands between it and the object
    (sim/navigation.py), and furniture lower than the camera never blocks the view, so the
    obstacle channel (which holds both) cannot tell. Upper image rows only (z > camera height);
    the ceiling, the highest structure in view, is left out (it would cover every cell).
    """
    h, w = depth.shape
    m = grid.shape[0]
    half = m // 2
    cx = w * 0.5
    cy = h * 0.5
    c = math.cos(yaw)
    s = math.sin(yaw)
    top = -1.0
    for i in range(0, int(cy), stride):
        up = (cy - (i + 0.5)) / focal
        for j in range(0, w, stride):
            d = depth[i, j]
            if semantic[i, j] == 0 and d > lo and d < hi:
                top = max(top, camera_height + up * d)
    for i in range(0, int(cy), stride):
        up = (cy - (i + 0.5)) / focal
        for j in range(0, w, stride):
            if semantic[i, j] != 0:
                continue
            d = depth[i, j]
            z = camera_height + up * d
            if not (d > lo and d < hi) or z <= z_min or z >= top - 0.05:
                continue
            left = -((j + 0.5) - cx) / focal * d
            col = int(math.floor((x + d * c - left * s) / cell)) + half
            row = int(math.floor((y + d * s + left * c) / cell)) + half
            if 0 <= row < m and 0 <= col < m:
                grid[row, col] = 1


@njit(cache=True)
def sight_is_clear(blockers, r0: int, c0: int, r1: int, c1: int) -> bool:
    """No blocker cell on the straight line from a cell's centre to within 1.5 cells of a target
    cell (the simulator's test; the end is spared because objects stand against walls, whose
    cells the callers grow by one)."""
    n = max(abs(r1 - r0), abs(c1 - c0)) * 2 + 1
    length = math.hypot(r1 - r0, c1 - c0)
    for i in range(n + 1):
        t = i / n
        if (1.0 - t) * length < 1.5 and i > 0:
            break
        r = int(math.floor(r0 + 0.5 + (r1 - r0) * t))
        c = int(math.floor(c0 + 0.5 + (c1 - c0) * t))
        if blockers[r, c]:
            return False
    return True


@njit(cache=True)
def nearest_visible(goal, blockers, r: float, c: float, radius: int) -> float:
    """Distance in cells from continuous (r, c) to the nearest marked goal cell within radius, or
    inf when that nearest cell is hidden behind a blocker (ObjectNav's view-point rule)."""
    m = goal.shape[0]
    ir, ic = int(math.floor(r)), int(math.floor(c))
    best = np.inf
    br, bc = -1, -1
    for rr in range(max(ir - radius, 0), min(ir + radius + 1, m)):
        for cc in range(max(ic - radius, 0), min(ic + radius + 1, m)):
            if goal[rr, cc]:
                d = math.hypot(rr + 0.5 - r, cc + 0.5 - c)
                if d < best:
                    best, br, bc = d, rr, cc
    if br < 0 or not sight_is_clear(blockers, ir, ic, br, bc):
        return np.inf
    return best


@njit(cache=True)
def filter_visible(candidates, nearest_r, nearest_c, blockers) -> np.ndarray:
    """candidates (bool) whose nearest goal cell (EDT indices) is in sight."""
    h, w = candidates.shape
    out = np.zeros((h, w), np.bool_)
    for r in range(h):
        for c in range(w):
            if candidates[r, c]:
                out[r, c] = sight_is_clear(blockers, r, c, nearest_r[r, c], nearest_c[r, c])
    return out
