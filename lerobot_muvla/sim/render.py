"""RGB, depth and semantic images of a house from the agent's camera: a numba column ray caster.

The camera only yaws (pitch and roll are 0, as on Habitat's ObjectNav agent), so every image column
is one vertical plane through the camera. Per column, one 2-D ray walks a uniform grid of box
footprints front to back; each box the ray crosses gives, by a 2-D slab test, the interval of
horizontal distances where the column plane is inside the box, and for every pixel row the first
point inside the box is analytic (its near side face, its top or its bottom). A per-column z-buffer
keeps the nearest hit; the floor and ceiling planes are analytic. The walk stops at the first
floor-to-ceiling box (a wall), so cost grows with what is visible, not with the house.

The ray direction is scaled so that its component along the optical axis is 1: the ray parameter
is then Habitat's z-depth, with no per-pixel division.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from lerobot_muvla.constants import CAMERA_HEIGHT, CELL_SIZE, HFOV_DEG, MAX_DEPTH, MIN_DEPTH
from lerobot_muvla.sim.scene import STRUCTURE, House

MIN_SIZE = (64, 64)
MAX_SIZE = (640, 480)  # width, height; either orientation is accepted
BIN_SIZE = 0.5  # metres per cell of the box lookup grid

# Box data columns (one float64 row per box).
_X0, _Y0, _Z0, _X1, _Y1, _Z1, _R, _G, _B, _SEM, _FULL = range(11)
# Face codes of a hit, and the brightness each face gets (light from above, a little from +x+y).
_FACE_XNEG, _FACE_XPOS, _FACE_YNEG, _FACE_YPOS, _FACE_TOP, _FACE_BOTTOM = range(6)
FACE_SHADE = np.array([0.70, 0.86, 0.62, 0.80, 1.0, 0.55], np.float64)
_HIT_FLOOR, _HIT_CEILING, _HIT_NOTHING = -1, -2, -3
DISTANCE_FALLOFF = 0.05  # brightness * (1 - falloff * depth), depth capped at FALLOFF_RANGE: a hint of depth
FALLOFF_RANGE = 8.0
COLUMN_BLOCK = 16  # columns cast before a block is shaded row by row
FLOOR_TILE = 0.5  # metres; a faint checker on the floor so that motion shows on it


class Renderer:
    """Renders RGB-D-semantic frames of one house at a fixed image size and sensor settings."""

    def __init__(
        self,
        house: House,
        width: int = 128,
        height: int = 128,
        hfov_deg: float = HFOV_DEG,
        camera_height: float = CAMERA_HEIGHT,
        min_depth: float = MIN_DEPTH,
        max_depth: float = MAX_DEPTH,
    ):
        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise ValueError(f"Renderer {name} must be an int, got {value!r}")
        lo, hi = min(MIN_SIZE), max(MAX_SIZE)
        if not (lo <= width <= hi and lo <= height <= hi) or width * height > MAX_SIZE[0] * MAX_SIZE[1]:
            raise ValueError(
                f"Renderer size {width}x{height} is out of range: each side in [{lo}, {hi}] and at most "
                f"{MAX_SIZE[0]}x{MAX_SIZE[1]} pixels"
            )
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"Renderer hfov_deg must lie in (0, 180), got {hfov_deg}")
        if not 0.0 < camera_height < house.wall_height:
            raise ValueError(
                f"Renderer camera_height {camera_height} must lie in (0, wall_height={house.wall_height})"
            )
        if not 0.0 <= min_depth < max_depth:
            raise ValueError(
                f"Renderer depth range must satisfy 0 <= min_depth < max_depth, got {min_depth}, {max_depth}"
            )
        self.house = house
        self.width, self.height = int(width), int(height)
        self.hfov_deg = float(hfov_deg)
        self.camera_height = float(camera_height)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.fx = (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)
        self._boxes = _box_table(house)
        # colour of each face of each box, shading included: the per-pixel work is one multiply
        self._face_rgb = self._boxes[:, None, _R : _B + 1] * FACE_SHADE[None, :, None]
        self._box_sem = self._boxes[:, _SEM].astype(np.uint8)
        self._bins = _BoxBins(self._boxes, house, BIN_SIZE)
        self._rooms, self._floor_rgb = _floor_lookup(house)
        self._stamp = np.zeros(len(self._boxes), np.int32)
        self._params_i = np.array(
            [
                self.width,
                self.height,
                self._bins.nx,
                self._bins.ny,
                self._rooms.shape[0],
                self._rooms.shape[1],
            ],
            np.int64,
        )
        self._params_f = np.zeros(14, np.float64)
        self._params_f[:] = (
            0.0, 0.0, 0.0,  # x, y, yaw (per frame)
            self.camera_height, house.wall_height, self.fx, self.min_depth, self.max_depth,
            self._bins.x0, self._bins.y0, self._bins.size, CELL_SIZE, DISTANCE_FALLOFF, FLOOR_TILE,
        )  # fmt: skip
        self._ceiling = np.asarray(house.ceiling_color, np.float64)

    def render(self, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb uint8 (H, W, 3), depth float32 (H, W) metres, semantic uint8 (H, W)) at a pose."""
        rgb = np.empty((self.height, self.width, 3), np.uint8)
        depth = np.empty((self.height, self.width), np.float32)
        semantic = np.empty((self.height, self.width), np.uint8)
        p = self._params_f
        p[0], p[1], p[2] = x, y, yaw
        _render_frame(
            p, self._params_i, self._boxes, self._face_rgb, self._box_sem, self._bins.start, self._bins.items,
            self._rooms, self._floor_rgb, self._ceiling, self._stamp, rgb, depth, semantic,
        )  # fmt: skip
        return rgb, depth, semantic


def _box_table(house: House) -> np.ndarray:
    """Per box: geometry, colour, semantic id and whether it spans floor to ceiling (stops the walk)."""
    n = len(house.boxes)
    table = np.zeros((n, 11), np.float64)
    table[:, :6] = house.boxes
    table[:, 6:9] = house.box_color
    cat = house.box_category.astype(np.int64)
    table[:, _SEM] = np.where(cat == STRUCTURE, 0, cat + 1)
    # float32 boxes may stop a hair under a float64 wall height; such a box still hides everything behind it
    table[:, _FULL] = (house.boxes[:, 2] <= 0.0) & (house.boxes[:, 5] >= house.wall_height - 1e-4)
    return table


class _BoxBins:
    """Box indices per cell of a uniform 2-D grid over the boxes' footprints (CSR layout)."""

    def __init__(self, boxes: np.ndarray, house: House, size: float):
        xs = np.concatenate([boxes[:, [_X0, _X1]].ravel(), [0.0, house.width]])
        ys = np.concatenate([boxes[:, [_Y0, _Y1]].ravel(), [0.0, house.depth]])
        self.size = size
        self.x0, self.y0 = float(xs.min()) - size, float(ys.min()) - size
        self.nx = int(math.ceil((xs.max() + size - self.x0) / size))
        self.ny = int(math.ceil((ys.max() + size - self.y0) / size))
        per_cell: list[list[int]] = [[] for _ in range(self.nx * self.ny)]
        for i, b in enumerate(boxes):
            c0, c1 = self._span(b[_X0], b[_X1], self.x0, self.nx)
            r0, r1 = self._span(b[_Y0], b[_Y1], self.y0, self.ny)
            for r in range(r0, r1 + 1):
                for c in range(c0, c1 + 1):
                    per_cell[r * self.nx + c].append(i)
        counts = np.array([len(c) for c in per_cell], np.int64)
        self.start = np.zeros(len(per_cell) + 1, np.int32)
        self.start[1:] = np.cumsum(counts)
        self.items = np.array([i for c in per_cell for i in c], np.int32)

    def _span(self, lo: float, hi: float, origin: float, n: int) -> tuple[int, int]:
        a = int(math.floor((lo - origin) / self.size))
        b = int(math.floor((hi - origin) / self.size))
        return max(a, 0), min(b, n - 1)


def _floor_lookup(house: House) -> tuple[np.ndarray, np.ndarray]:
    """Room index per 5 cm cell (the last colour row is the fallback) and the per-room floor colours."""
    rows, cols = house.grid_shape(CELL_SIZE)
    index = np.full((rows, cols), len(house.rooms), np.int16)
    ys = (np.arange(rows) + 0.5) * CELL_SIZE
    xs = (np.arange(cols) + 0.5) * CELL_SIZE
    for i, r in enumerate(house.rooms):
        index[np.ix_((ys >= r.y0) & (ys < r.y1), (xs >= r.x0) & (xs < r.x1))] = i
    per_room = getattr(house, "room_floor_color", None)
    if per_room is None:
        per_room = np.tile(np.asarray(house.floor_color)[None], (len(house.rooms), 1))
    colors = np.concatenate(
        [np.asarray(per_room, np.float64), np.asarray(house.floor_color, np.float64)[None]]
    )
    return index, colors


@njit(cache=True)
def _render_frame(
    pf,
    pi,
    boxes,
    face_rgb,
    box_sem,
    bin_start,
    bin_items,
    rooms,
    floor_rgb,
    ceiling,
    stamp,
    rgb,
    depth,
    semantic,
):
    """Cast every column, a block of COLUMN_BLOCK columns at a time, then shade the block row by row.

    Casting works down a column; writing the row-major images row by row keeps the stores contiguous.
    """
    cam_h, wall_h, fx = pf[3], pf[4], pf[5]
    width, height = pi[0], pi[1]
    yaw = pf[2]
    cy, sy = math.cos(yaw), math.sin(yaw)
    kv = np.empty(height, np.float64)  # downward slope of each pixel row's ray
    inv_kv = np.empty(height, np.float64)
    row_s = np.empty(height, np.float64)  # floor and ceiling distances: the same in every column
    row_id = np.empty(height, np.int64)
    for v in range(height):
        k = (v + 0.5 - height / 2.0) / fx
        kv[v] = k
        inv_kv[v] = 1.0 / k if k != 0.0 else 0.0
        if k > 0.0:
            row_s[v], row_id[v] = cam_h / k, _HIT_FLOOR
        elif k < 0.0:
            row_s[v], row_id[v] = (cam_h - wall_h) / k, _HIT_CEILING
        else:
            row_s[v], row_id[v] = np.inf, _HIT_NOTHING
    best_s = np.empty((COLUMN_BLOCK, height), np.float64)
    best_id = np.empty((COLUMN_BLOCK, height), np.int64)
    best_face = np.empty((COLUMN_BLOCK, height), np.int64)
    ray = np.empty((COLUMN_BLOCK, 2), np.float64)
    for i in range(stamp.shape[0]):
        stamp[i] = 0
    for u0 in range(0, width, COLUMN_BLOCK):
        n = min(COLUMN_BLOCK, width - u0)
        for j in range(n):
            u = u0 + j
            xc = (u + 0.5 - width / 2.0) / fx
            # forward (cos, sin) plus xc times right (sin, -cos): unit component along the optical axis
            ray[j, 0] = cy + xc * sy
            ray[j, 1] = sy - xc * cy
            best_s[j, :] = row_s
            best_id[j, :] = row_id
            best_face[j, :] = 0
            _cast_column(pf, pi, boxes, bin_start, bin_items, stamp, u + 1, ray[j, 0], ray[j, 1], kv, inv_kv,
                         best_s[j], best_id[j], best_face[j])  # fmt: skip
        _shade_block(pf, pi, face_rgb, box_sem, rooms, floor_rgb, ceiling, u0, n, ray, best_s, best_id, best_face,
                     rgb, depth, semantic)  # fmt: skip


@njit(cache=True)
def _cast_column(
    pf, pi, boxes, bin_start, bin_items, stamp, token, dx, dy, kv, inv_kv, best_s, best_id, best_face
):
    """Walk the column's 2-D ray through the bin grid front to back, z-testing each new box, until a wall."""
    cam_x, cam_y, cam_h, fx = pf[0], pf[1], pf[3], pf[5]
    gx0, gy0, gsize = pf[8], pf[9], pf[10]
    height, nx, ny = pi[1], pi[2], pi[3]
    inf = np.inf
    half_h = height / 2.0 - 0.5
    # slab tests multiply by these (a division per box side would dominate the cost)
    inv_dx = 1.0 / dx if dx != 0.0 else 0.0
    inv_dy = 1.0 / dy if dy != 0.0 else 0.0
    # clip the ray to the grid
    s_lo, s_hi = 0.0, inf
    for axis in range(2):
        o = cam_x if axis == 0 else cam_y
        d = dx if axis == 0 else dy
        lo = gx0 if axis == 0 else gy0
        hi = lo + (nx if axis == 0 else ny) * gsize
        if d == 0.0:
            if o < lo or o > hi:
                return
        else:
            t0 = (lo - o) / d
            t1 = (hi - o) / d
            if t0 > t1:
                t0, t1 = t1, t0
            s_lo = max(s_lo, t0)
            s_hi = min(s_hi, t1)
    if s_lo >= s_hi:
        return
    # Amanatides & Woo grid walk
    ix = min(max(int(math.floor((cam_x + s_lo * dx - gx0) / gsize)), 0), nx - 1)
    iy = min(max(int(math.floor((cam_y + s_lo * dy - gy0) / gsize)), 0), ny - 1)
    step_x = 1 if dx > 0.0 else -1
    step_y = 1 if dy > 0.0 else -1
    next_x, delta_x, next_y, delta_y = inf, inf, inf, inf
    if dx != 0.0:
        next_x = (gx0 + (ix + (1 if dx > 0.0 else 0)) * gsize - cam_x) / dx
        delta_x = gsize / abs(dx)
    if dy != 0.0:
        next_y = (gy0 + (iy + (1 if dy > 0.0 else 0)) * gsize - cam_y) / dy
        delta_y = gsize / abs(dy)
    s_wall = inf
    s_cell = s_lo
    while s_cell <= s_wall:
        c = iy * nx + ix
        for j in range(bin_start[c], bin_start[c + 1]):
            b = bin_items[j]
            if stamp[b] == token:
                continue
            stamp[b] = token
            s_wall = _cast_box(boxes, b, cam_x, cam_y, cam_h, dx, dy, inv_dx, inv_dy, kv, inv_kv, half_h, fx, height,
                               s_wall, best_s, best_id, best_face)  # fmt: skip
        if next_x < next_y:
            s_cell = next_x
            next_x += delta_x
            ix += step_x
            if ix < 0 or ix >= nx:
                return
        else:
            s_cell = next_y
            next_y += delta_y
            iy += step_y
            if iy < 0 or iy >= ny:
                return


@njit(cache=True)
def _shade_block(pf, pi, face_rgb, box_sem, rooms, floor_rgb, ceiling, u0, n, ray, best_s, best_id, best_face,
                 rgb, depth, semantic):  # fmt: skip
    """Colour, depth and semantic id of the block's pixels, written row by row."""
    cam_x, cam_y, min_d, max_d = pf[0], pf[1], pf[6], pf[7]
    cell, falloff, tile = pf[11], pf[12], pf[13]
    height, room_rows, room_cols = pi[1], pi[4], pi[5]
    fallback_room = floor_rgb.shape[0] - 1
    for v in range(height):
        for j in range(n):
            u = u0 + j
            s = best_s[j, v]
            hit = best_id[j, v]
            light = 1.0 - falloff * (s if s < FALLOFF_RANGE else FALLOFF_RANGE)
            if hit >= 0:
                face = best_face[j, v]
                r = face_rgb[hit, face, 0] * light
                g = face_rgb[hit, face, 1] * light
                bl = face_rgb[hit, face, 2] * light
                semantic[v, u] = box_sem[hit]
            elif hit == _HIT_FLOOR:
                fx_w = cam_x + s * ray[j, 0]
                fy_w = cam_y + s * ray[j, 1]
                room = fallback_room
                if 0.0 <= fy_w < room_rows * cell and 0.0 <= fx_w < room_cols * cell:
                    room = rooms[int(fy_w / cell), int(fx_w / cell)]
                # shifted positive so that truncation is floor
                checker = (int(fx_w / tile + 4096.0) + int(fy_w / tile + 4096.0)) & 1
                light *= 0.94 + 0.06 * checker
                r = floor_rgb[room, 0] * light
                g = floor_rgb[room, 1] * light
                bl = floor_rgb[room, 2] * light
                semantic[v, u] = 0
            elif hit == _HIT_CEILING:
                light *= 0.97
                r, g, bl = ceiling[0] * light, ceiling[1] * light, ceiling[2] * light
                semantic[v, u] = 0
            else:
                r, g, bl = 0.0, 0.0, 0.0
                semantic[v, u] = 0
            rgb[v, u, 0] = np.uint8(min(r + 0.5, 255.0))
            rgb[v, u, 1] = np.uint8(min(g + 0.5, 255.0))
            rgb[v, u, 2] = np.uint8(min(bl + 0.5, 255.0))
            depth[v, u] = np.float32(min(max(s, min_d), max_d))


@njit(cache=True, inline="always")
def _cast_box(
    boxes, b, cam_x, cam_y, cam_h, dx, dy, inv_dx, inv_dy, kv, inv_kv, half_h, fx, height, s_wall, best_s, best_id,
    best_face,
):  # fmt: skip
    """Z-test one box against a column; returns the (possibly nearer) distance of the first wall hit."""
    x0, y0, z0 = boxes[b, _X0], boxes[b, _Y0], boxes[b, _Z0]
    x1, y1, z1 = boxes[b, _X1], boxes[b, _Y1], boxes[b, _Z1]
    # 2-D slab test: [s_in, s_out] is where the column's ray is over the box footprint
    if dx != 0.0:
        ta = (x0 - cam_x) * inv_dx
        tb = (x1 - cam_x) * inv_dx
        if ta <= tb:
            s_in, s_out, face = ta, tb, _FACE_XNEG
        else:
            s_in, s_out, face = tb, ta, _FACE_XPOS
    elif x0 <= cam_x <= x1:
        s_in, s_out, face = -np.inf, np.inf, _FACE_XNEG
    else:
        return s_wall
    if dy != 0.0:
        ta = (y0 - cam_y) * inv_dy
        tb = (y1 - cam_y) * inv_dy
        if ta <= tb:
            ty_in, ty_out, fy = ta, tb, _FACE_YNEG
        else:
            ty_in, ty_out, fy = tb, ta, _FACE_YPOS
        if ty_in > s_in:
            s_in, face = ty_in, fy
        s_out = min(s_out, ty_out)
    elif not (y0 <= cam_y <= y1):
        return s_wall
    if s_in >= s_out or s_out <= 0.0:
        return s_wall
    a = max(s_in, 0.0)
    if a >= s_wall:
        return s_wall
    # rows whose first point in the box exists lie between these slopes (k = (h - z) / s)
    if cam_h > z1:
        k_lo = (cam_h - z1) / s_out
    else:
        k_lo = (cam_h - z1) / a if a > 0.0 else -np.inf
    if cam_h > z0:
        k_hi = (cam_h - z0) / a if a > 0.0 else np.inf
    else:
        k_hi = (cam_h - z0) / s_out
    v_lo = 0 if k_lo == -np.inf else max(int(math.ceil(k_lo * fx + half_h)) - 1, 0)
    v_hi = height - 1 if k_hi == np.inf else min(int(math.floor(k_hi * fx + half_h)) + 1, height - 1)
    # rows that certainly see the near side face (one row of margin against rounding) take a tight loop
    side_lo, side_hi = v_hi + 1, v_hi
    if a > 0.0:
        side_lo = max(int(math.ceil((cam_h - z1) / a * fx + half_h)) + 1, v_lo)
        side_hi = min(int(math.floor((cam_h - z0) / a * fx + half_h)) - 1, v_hi)
    for v in range(side_lo, side_hi + 1):
        if a < best_s[v]:
            best_s[v] = a
            best_id[v] = b
            best_face[v] = face
    if side_lo > side_hi:
        side_lo = side_hi = v_hi + 1
    _rows_general(v_lo, side_lo, b, a, s_out, z0, z1, face, cam_h, kv, inv_kv, best_s, best_id, best_face)
    _rows_general(
        side_hi + 1, v_hi + 1, b, a, s_out, z0, z1, face, cam_h, kv, inv_kv, best_s, best_id, best_face
    )
    if boxes[b, _FULL] > 0.0 and s_in >= 0.0 and s_in < s_wall:
        return s_in
    return s_wall


@njit(cache=True, inline="always")
def _rows_general(v_start, v_stop, b, a, s_out, z0, z1, face, cam_h, kv, inv_kv, best_s, best_id, best_face):
    """Rows [v_start, v_stop) of one box: near side face, top face or bottom face, or a miss."""
    for v in range(v_start, v_stop):
        k = kv[v]
        z_a = cam_h - a * k
        if z_a > z1:  # above the top at the near side: the ray may come down onto the top face
            if k <= 0.0:
                continue
            s_hit = (cam_h - z1) * inv_kv[v]
            hit_face = _FACE_TOP
        elif z_a < z0:  # below the bottom: the ray may rise onto the bottom face
            if k >= 0.0:
                continue
            s_hit = (cam_h - z0) * inv_kv[v]
            hit_face = _FACE_BOTTOM
        else:
            s_hit = a
            hit_face = face
        if s_hit > s_out:
            continue
        if s_hit < best_s[v]:
            best_s[v] = s_hit
            best_id[v] = b
            best_face[v] = hit_face


def benchmark_render(house: House, width: int, height: int, n_frames: int) -> float:
    """Frames per second of Renderer(house, width, height).render over n_frames poses on free floor.

    Poses are random (fixed seed) cell centres away from obstacles, at random yaws; the first frame
    (numba compilation or cache load) is not timed.
    """
    from lerobot_muvla.sim.house_checks import navigable_mask

    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    renderer = Renderer(house, width=width, height=height)
    free = np.argwhere(navigable_mask(house))
    if len(free) == 0:
        raise ValueError(f"house {house.seed} has no navigable cell to render from")
    rng = np.random.default_rng(0)
    picks = free[rng.integers(len(free), size=n_frames)]
    poses = [((c + 0.5) * CELL_SIZE, (r + 0.5) * CELL_SIZE, rng.uniform(-math.pi, math.pi)) for r, c in picks]
    renderer.render(*poses[0])
    start = time.perf_counter()
    for pose in poses:
        renderer.render(*pose)
    return n_frames / (time.perf_counter() - start)
