"""Numba kernels that turn one depth + semantic frame into map cells (SemExp-style projection).

Kept free of Python objects so that one frame costs tens of microseconds: the mapper calls them once
per environment per step. Camera model: pinhole, square pixels, principal point at the image centre,
pixel (i, j) centred at (i + 0.5, j + 0.5); row 0 is the top, column 0 the left, so a column right of
centre looks to the agent's right (negative lateral y).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Codes of the per-cell label layer, in drawing priority order (a cell shows its highest code).
LABEL_UNEXPLORED = 0
LABEL_EXPLORED = 1
LABEL_TRAJECTORY = 2
LABEL_OBSTACLE = 3
LABEL_CATEGORY0 = 4  # category c has label LABEL_CATEGORY0 + c
PLANE_TOL = 2e-3  # relative second difference of inverse depth accepted as one plane


@njit(cache=True)
def _mark(grid, labels, k, row, col, code):
    grid[k, row, col] = 1
    if labels[row, col] < code:
        labels[row, col] = code


@njit(cache=True)
def _band_reach(d, up, camera_height, z_high):
    """How far (z-depth) a line of sight proves the space below z_high free: to its end, unless it
    climbs out above z_high first (seeing the wall over a wardrobe says nothing about behind it)."""
    if camera_height + up * d <= z_high:
        return d
    if up <= 0.0:
        return 0.0
    return max(z_high - camera_height, 0.0) / up


@njit(cache=True)
def project_frame(
    depth,
    semantic,
    x,
    y,
    yaw,
    grid,
    labels,
    counts,
    touched,
    ray_len,
    focal,
    camera_height,
    z_low,
    z_high,
    min_valid,
    max_valid,
    cell,
    obstacle_threshold,
    category_threshold,
    points,
    kind,
):
    """Project every valid pixel into ``grid`` (K, M, M) uint8 and record per-column ray lengths.

    A pixel is a point when min_valid < d < max_valid: at the clip limits its true position is
    unknown (MAX_DEPTH means "nothing within range"; MIN_DEPTH means "somewhere closer"). Points up
    to z_high mark their cell explored (higher ones, the ceiling and wall tops, do not); points in
    [z_low, z_high] mark obstacle, and their category when labelled. Obstacle and
    category cells need ``threshold`` points in this frame (``counts`` is an all-zero scratch array
    when a threshold exceeds 1, and is left all-zero again). ``ray_len[j]`` receives how far the
    column's vertical plane is seen free in 2-D: the farthest reach of its lines of sight below
    z_high (_band_reach), a line that saw nothing within range reaching the range limit. ``points`` (H, W, 3) receives each pixel's continuous grid
    coordinates (col, row; the cell is their integer part) and height z, and ``kind``
    (H, W) 0 = no point, 1 = point, 2 = point in the obstacle band, for connect_surfaces.
    """
    h, w = depth.shape
    m = grid.shape[1]
    half = m // 2
    cx = w * 0.5
    cy = h * 0.5
    c = math.cos(yaw)
    s = math.sin(yaw)
    inv_cell = 1.0 / cell
    n_touched = 0
    for j in range(w):
        lat = -((j + 0.5) - cx) / focal  # left offset per metre of forward depth
        far = 0.0
        for i in range(h):
            kind[i, j] = 0
            d = depth[i, j]
            if not (d > min_valid):  # also rejects NaN
                continue
            up = (cy - (i + 0.5)) / focal  # height gained per metre of depth
            if d >= max_valid:
                if d < np.inf:
                    reach = _band_reach(max_valid, up, camera_height, z_high)
                    if reach > far:
                        far = reach
                continue
            reach = _band_reach(d, up, camera_height, z_high)
            if reach > far:
                far = reach
            left = lat * d
            z = camera_height + up * d
            px = x + d * c - left * s
            py = y + d * s + left * c
            col = int(math.floor(px * inv_cell)) + half
            row = int(math.floor(py * inv_cell)) + half
            if row < 0 or row >= m or col < 0 or col >= m:
                continue
            points[i, j, 0] = px * inv_cell + half  # continuous grid coordinates (col, row)
            points[i, j, 1] = py * inv_cell + half
            points[i, j, 2] = z
            if z > z_high:
                continue  # the ceiling above a place says nothing about what stands there
            kind[i, j] = 1
            _mark(grid, labels, 0, row, col, 1)
            if z < z_low:
                continue
            kind[i, j] = 2
            if obstacle_threshold <= 1:
                _mark(grid, labels, 1, row, col, 3)
            else:
                n = counts[1, row, col] + 1
                counts[1, row, col] = n
                if n == 1:
                    touched[n_touched] = (1 * m + row) * m + col
                    n_touched += 1
                if n == obstacle_threshold:
                    _mark(grid, labels, 1, row, col, 3)
            lab = semantic[i, j]
            if lab > 0:
                k = 1 + lab
                if category_threshold <= 1:
                    _mark(grid, labels, k, row, col, 3 + lab)
                else:
                    n = counts[k, row, col] + 1
                    counts[k, row, col] = n
                    if n == 1:
                        touched[n_touched] = (k * m + row) * m + col
                        n_touched += 1
                    if n == category_threshold:
                        _mark(grid, labels, k, row, col, 3 + lab)
        ray_len[j] = far * math.sqrt(1.0 + lat * lat)
    mm = m * m
    for t in range(n_touched):
        idx = touched[t]
        k = idx // mm
        rem = idx - k * mm
        counts[k, rem // m, rem % m] = 0


@njit(cache=True)
def _mark_segment(grid, labels, fa_c, fa_r, fb_c, fb_r, k, code):
    """Mark obstacle (and channel k > 1) on the cells strictly between a segment's end cells.

    Ends are continuous grid coordinates inside the map, and their cells hold band points already.
    Neighbouring end cells need nothing, except a diagonal step, which marks the cell the segment
    crosses; longer segments are walked in quarter cells.
    """
    m = grid.shape[1]
    ca = int(fa_c)
    ra = int(fa_r)
    cb = int(fb_c)
    rb = int(fb_r)
    dc = cb - ca
    dr = rb - ra
    if abs(dc) <= 1 and abs(dr) <= 1:
        if dc == 0 or dr == 0:
            return
        # Diagonal: the segment passes through (ra, cb) or (rb, ca); find which by the crossing.
        edge_c = ca + (1 if dc > 0 else 0)  # column boundary between ca and cb
        t = (edge_c - fa_c) / (fb_c - fa_c)
        if int(fa_r + t * (fb_r - fa_r)) == ra:
            row, col = ra, cb
        else:
            row, col = rb, ca
        _mark(grid, labels, 1, row, col, 3)
        if k > 1:
            _mark(grid, labels, k, row, col, code)
        return
    n = int(4.0 * math.hypot(fb_c - fa_c, fb_r - fa_r)) + 1
    for t in range(1, n):
        f = t / n
        col = int(fa_c + f * (fb_c - fa_c))
        row = int(fa_r + f * (fb_r - fa_r))
        if 0 <= row < m and 0 <= col < m:
            _mark(grid, labels, 1, row, col, 3)
            if k > 1:
                _mark(grid, labels, k, row, col, code)


@njit(cache=True)
def _planar(depth, kind, i, j):
    """Whether pixels (i, j), (i, j+1), (i, j+2) lie on one plane: along a row, inverse depth of a
    plane is affine in the column, so its second difference vanishes (up to PLANE_TOL relative)."""
    w = depth.shape[1]
    if j < 0 or j + 2 >= w or kind[i, j] != 2 or kind[i, j + 1] != 2 or kind[i, j + 2] != 2:
        return False
    a = 1.0 / depth[i, j]
    b = 1.0 / depth[i, j + 1]
    c = 1.0 / depth[i, j + 2]
    return abs(a - 2.0 * b + c) < PLANE_TOL * b


@njit(cache=True)
def connect_surfaces(
    grid,
    labels,
    points,
    kind,
    depth,
    semantic,
    cell,
    rel_depth_step,
    flat_z_step,
    max_gap,
    max_flat_gap,
    max_flat_same_gap,
    camera_height,
    min_drop,
):
    """Join neighbouring band points that lie on one surface, so sparse samples become solid lines.

    At 128 px a wall seen at a grazing angle, or a table top seen from afar, is sampled every few
    cells; the cells in between are just as visible. Horizontal neighbours are joined when their
    depths differ by less than ``rel_depth_step`` x depth, or when they and a third neighbour lie on
    one plane (_planar: a wall at a grazing angle, whose depth steps are large); vertical
    neighbours when they are at the same height within ``flat_z_step`` (a horizontal top face), the
    lower pixel nearer, and at least ``min_drop`` below the camera: near the horizon every depth has
    about the camera's height, so flatness says nothing there. Horizontal joins span at most
    ``max_gap``; flat joins at most ``max_flat_same_gap`` between pixels of one label and
    ``max_flat_gap`` otherwise: two pieces of furniture of one height (or a bathtub's two rims) can
    line up across a gap hidden between two pixel rows. Same-label pairs also join their category.
    """
    h, w = depth.shape
    max_gap_cells = max_gap / cell
    max_flat_cells = max_flat_gap / cell
    max_same_cells = max_flat_same_gap / cell
    for i in range(h):
        for j in range(w):
            if kind[i, j] != 2:
                continue
            ac = points[i, j, 0]
            ar = points[i, j, 1]
            ic = int(ac)
            ir = int(ar)
            lab = semantic[i, j]
            if j + 1 < w and kind[i, j + 1] == 2:
                bc = points[i, j + 1, 0]
                br = points[i, j + 1, 1]
                dc = int(bc) - ic
                dr = int(br) - ir
                if not (-1 <= dc <= 1 and -1 <= dr <= 1 and (dc == 0 or dr == 0)):
                    d0 = depth[i, j]
                    d1 = depth[i, j + 1]
                    joined = abs(d1 - d0) < rel_depth_step * min(d0, d1)
                    if not joined:
                        joined = _planar(depth, kind, i, j - 1) or _planar(depth, kind, i, j)
                    if joined and math.hypot(bc - ac, br - ar) <= max_gap_cells:
                        same = lab > 0 and semantic[i, j + 1] == lab
                        _mark_segment(grid, labels, ac, ar, bc, br, 1 + lab if same else 0, 3 + lab)
            if i + 1 < h and kind[i + 1, j] == 2:
                bc = points[i + 1, j, 0]
                br = points[i + 1, j, 1]
                dc = int(bc) - ic
                dr = int(br) - ir
                if not (-1 <= dc <= 1 and -1 <= dr <= 1 and (dc == 0 or dr == 0)):
                    zi = points[i, j, 2]
                    if (
                        depth[i + 1, j] < depth[i, j]
                        and camera_height - zi >= min_drop
                        and abs(points[i + 1, j, 2] - zi) < flat_z_step
                    ):
                        same = lab > 0 and semantic[i + 1, j] == lab
                        if math.hypot(bc - ac, br - ar) <= (max_same_cells if same else max_flat_cells):
                            _mark_segment(grid, labels, ac, ar, bc, br, 1 + lab if same else 0, 3 + lab)


@njit(cache=True)
def fill_free_space(grid, labels, x, y, yaw, ray_len, focal, cell, n_rays):
    """Mark as explored the cells between the camera and what each column saw.

    Rays are spread evenly over the field of view (more rays than columns when the far end would
    otherwise leave gaps between cells); a ray between two columns goes as far as the nearer one.
    """
    w = ray_len.shape[0]
    m = grid.shape[1]
    half = m // 2
    cx = w * 0.5
    c = math.cos(yaw)
    s = math.sin(yaw)
    inv_cell = 1.0 / cell
    step = 0.5 * cell
    for r in range(n_rays):
        u = 0.5 + r * (w - 1.0) / max(n_rays - 1, 1)  # continuous column coordinate of pixel centres
        j0 = min(int(math.floor(u - 0.5)), w - 1)
        j1 = min(j0 + 1, w - 1)
        length = min(ray_len[j0], ray_len[j1])
        if length <= 0.0:
            continue
        lat = -(u - cx) / focal
        norm = math.sqrt(1.0 + lat * lat)
        dx = (c - lat * s) / norm
        dy = (s + lat * c) / norm
        n = int(length / step) + 1
        for k in range(n + 1):
            t = min(k * step, length)
            col = int(math.floor((x + t * dx) * inv_cell)) + half
            row = int(math.floor((y + t * dy) * inv_cell)) + half
            if row < 0 or row >= m or col < 0 or col >= m:
                break
            _mark(grid, labels, 0, row, col, 1)


@njit(cache=True)
def draw_segment(visited, labels, x0, y0, x1, y1, cell):
    """Rasterise the agent's move from (x0, y0) to (x1, y1) into the visited layer."""
    m = visited.shape[0]
    half = m // 2
    length = math.hypot(x1 - x0, y1 - y0)
    n = int(length / (0.5 * cell)) + 1
    for k in range(n + 1):
        t = k / n
        col = int(math.floor((x0 + t * (x1 - x0)) / cell)) + half
        row = int(math.floor((y0 + t * (y1 - y0)) / cell)) + half
        if 0 <= row < m and 0 <= col < m:
            visited[row, col] = 1
            if labels[row, col] < 2:
                labels[row, col] = 2


@njit(cache=True)
def label_layer(grid, visited):
    """Per-cell drawing label (see LABEL_*) of a whole map, for maps not built by SemanticMapper."""
    k_all, m, _ = grid.shape
    out = np.zeros((m, m), np.uint8)
    for row in range(m):
        for col in range(m):
            code = 0
            if grid[0, row, col] > 0:
                code = 1
            if visited[row, col] > 0:
                code = 2
            if grid[1, row, col] > 0:
                code = 3
            for k in range(2, k_all):
                if grid[k, row, col] > 0:
                    code = k + 2
            out[row, col] = code
    return out
