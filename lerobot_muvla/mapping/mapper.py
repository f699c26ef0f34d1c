"""SemanticMapper: batched SemExp-style global semantic map built from depth, semantics and pose.

One map per environment, ``map[b]`` of shape (K, M, M) uint8 in {0, 1}, K = C + 2 (see grid.py for
channels and orientation). Each step projects the frame (projection.py), optionally fills the free
space along each column's ray, and fuses by element-wise max, so evidence is never erased. The
mapper also keeps each environment's pose history, a visited layer (the trajectory drawn cell by
cell) and a per-cell drawing label, so that egocentric map images cost one byte read per sample.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from lerobot_muvla.constants import (
    AGENT_HEIGHT,
    CAMERA_HEIGHT,
    CELL_SIZE,
    HFOV_DEG,
    MAX_DEPTH,
    MIN_DEPTH,
    NUM_CATEGORIES,
)
from lerobot_muvla.mapping.grid import DEFAULT_MAP_SIZE, NUM_CHANNELS, cell_to_pose, pose_to_cell
from lerobot_muvla.mapping.noise import SemanticNoise
from lerobot_muvla.mapping.projection import connect_surfaces, draw_segment, project_frame

OBSTACLE_Z_MIN = 0.25  # SemExp: points from 25 cm up to agent height + 1 cm are obstacles
DEPTH_EPS = 1e-3  # pixels within this of the clip limits carry no position
# connect_surfaces (projection.py): horizontal neighbours join within 4 % of depth or when coplanar,
# over at most 1 m; vertical neighbours join on a flat top (same height within 2 mm, at least 2 cm
# below the camera) over at most 0.5 m (same label) or 0.25 m (otherwise).
REL_DEPTH_STEP = 0.04
FLAT_Z_STEP = 0.002
MAX_SURFACE_GAP = 1.0
FLAT_MIN_DROP = 0.02
MAX_FLAT_GAP = 0.25
MAX_FLAT_SAME_GAP = 0.5


def focal_length(width: int, hfov_deg: float) -> float:
    """Pinhole focal length in pixels for a horizontal field of view."""
    return (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)


class SemanticMapper:
    """Batched semantic mapper; see the module docstring and docs/mapping.md."""

    def __init__(
        self,
        num_envs: int = 1,
        map_size: int = DEFAULT_MAP_SIZE,
        cell_size: float = CELL_SIZE,
        image_height: int = 128,
        image_width: int = 128,
        hfov_deg: float = HFOV_DEG,
        camera_height: float = CAMERA_HEIGHT,
        agent_height: float = AGENT_HEIGHT,
        min_depth: float = MIN_DEPTH,
        max_depth: float = MAX_DEPTH,
        obstacle_z_min: float = OBSTACLE_Z_MIN,
        obstacle_z_max: float | None = None,
        obstacle_threshold: int = 1,
        category_threshold: int = 1,
        fill_free_space: bool = True,
        connect_surfaces: bool = True,
        semantic_drop_prob: float = 0.0,
        semantic_flip_prob: float = 0.0,
        semantic_noise: str = "instance",
        seed: int = 0,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if map_size < 2:
            raise ValueError(f"map_size must be >= 2, got {map_size}")
        if image_height < 1 or image_width < 1:
            raise ValueError(f"image size must be positive, got {image_height}x{image_width}")
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must lie in (0, 180), got {hfov_deg}")
        if not 0.0 <= min_depth < max_depth:
            raise ValueError(f"need 0 <= min_depth < max_depth, got {min_depth}, {max_depth}")
        if obstacle_threshold < 1 or category_threshold < 1:
            raise ValueError("obstacle_threshold and category_threshold must be >= 1")
        self.num_envs = int(num_envs)
        self.map_size = int(map_size)
        self.cell_size = float(cell_size)
        self.image_height = int(image_height)
        self.image_width = int(image_width)
        self.hfov_deg = float(hfov_deg)
        self.focal = focal_length(self.image_width, self.hfov_deg)
        self.camera_height = float(camera_height)
        self.min_depth = float(min_depth)
        self.max_depth = float(max_depth)
        self.z_low = float(obstacle_z_min)
        self.z_high = float(agent_height + 0.01 if obstacle_z_max is None else obstacle_z_max)
        self.obstacle_threshold = int(obstacle_threshold)
        self.category_threshold = int(category_threshold)
        self.fill = bool(fill_free_space)
        self.connect = bool(connect_surfaces)
        self.noise = SemanticNoise(semantic_drop_prob, semantic_flip_prob, semantic_noise, seed)

        b, m = self.num_envs, self.map_size
        self.map = np.zeros((b, NUM_CHANNELS, m, m), np.uint8)
        self.visited = np.zeros((b, m, m), np.uint8)
        self.labels = np.zeros((b, m, m), np.uint8)  # drawing label per cell (projection.LABEL_*)
        needs_counts = self.obstacle_threshold > 1 or self.category_threshold > 1
        self._counts = np.zeros((NUM_CHANNELS, m, m) if needs_counts else (NUM_CHANNELS, 1, 1), np.uint16)
        self._touched = np.zeros(2 * self.image_height * self.image_width, np.int64)
        self._ray_len = np.zeros(self.image_width, np.float64)
        self._points = np.zeros((self.image_height, self.image_width, 3), np.float64)
        self._kind = np.zeros((self.image_height, self.image_width), np.uint8)
        half_fov = math.radians(self.hfov_deg) / 2.0
        reach = self.max_depth / math.cos(half_fov)  # farthest 2-D reach of a frame
        self._reach_cells = int(math.ceil(reach / self.cell_size)) + 1
        cols = np.arange(self.image_width) + 0.5 - self.image_width / 2.0
        self._col_inv_norm = 1.0 / np.sqrt(1.0 + (cols / self.focal) ** 2)
        # Fan vertices alternate pixel edges and pixel centres: (2W + 1,) left offset per metre forward.
        self._lat = -(np.arange(2 * self.image_width + 1) / 2.0 - self.image_width / 2.0) / self.focal
        self._poses: list[list[tuple[float, float, float]]] = [[] for _ in range(b)]
        self._bounds = np.zeros((b, 4), np.int64)  # r0, r1, c0, c1 (exclusive ends); empty when r1 <= r0

    # ------------------------------------------------------------------ state
    def reset(self, env_ids: int | list[int] | np.ndarray | None = None) -> None:
        """Empty the maps (all, or only ``env_ids``) and forget their trajectories."""
        for b in self._env_list(env_ids):
            self.map[b] = 0
            self.visited[b] = 0
            self.labels[b] = 0
            self._poses[b] = []
            self._bounds[b] = 0

    def trajectory(self, env_id: int = 0) -> np.ndarray:
        """(T, 3) float64 episode-frame poses (x, y, yaw) passed to update since the last reset."""
        return np.asarray(self._poses[self._check_env(env_id)], np.float64).reshape(-1, 3)

    @property
    def trajectories(self) -> list[np.ndarray]:
        return [self.trajectory(b) for b in range(self.num_envs)]

    def num_steps(self, env_id: int = 0) -> int:
        return len(self._poses[self._check_env(env_id)])

    def bounds(self, env_id: int = 0) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1), end-exclusive, a box containing every cell this episode could touch."""
        r0, r1, c0, c1 = (int(v) for v in self._bounds[self._check_env(env_id)])
        return r0, r1, c0, c1

    def pose_to_cell(self, x, y):
        """Episode-frame metres -> (row, col); see grid.py for the orientation."""
        return pose_to_cell(x, y, self.map_size, self.cell_size)

    def cell_to_pose(self, row, col):
        """Map cell -> episode-frame (x, y) of its centre."""
        return cell_to_pose(row, col, self.map_size, self.cell_size)

    def agent_cell(self, env_id: int = 0) -> tuple[int, int]:
        """Map cell of the latest pose (the centre cell before the first update)."""
        poses = self._poses[self._check_env(env_id)]
        if not poses:
            return self.map_size // 2, self.map_size // 2
        r, c = self.pose_to_cell(poses[-1][0], poses[-1][1])
        return int(r), int(c)

    # ----------------------------------------------------------------- update
    def update(
        self,
        depth: np.ndarray,
        semantic: np.ndarray | None,
        pose: np.ndarray,
        env_ids: int | list[int] | np.ndarray | None = None,
    ) -> np.ndarray:
        """Fuse one frame per environment; returns the (B, K, M, M) map (held in ``self.map``).

        depth (B, H, W) metres (or (H, W) for one environment), semantic (B, H, W) uint8 ids
        (category + 1, 0 = none; None maps geometry only), pose (B, 3) episode-frame (x, y, yaw).
        ``env_ids`` selects which environments the batch rows belong to (default: all, in order).
        """
        envs = self._env_list(env_ids)
        depth = self._check_depth(depth, len(envs))
        sem = self._check_semantic(semantic, depth.shape)
        pose = self._check_pose(pose, len(envs))
        for i, b in enumerate(envs):
            self._update_one(b, depth[i], sem[i] if sem is not None else None, pose[i])
        return self.map

    def _update_one(self, b: int, depth: np.ndarray, sem: np.ndarray | None, pose: np.ndarray) -> None:
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        if sem is None:
            sem = np.zeros(depth.shape, np.uint8)
        elif self.noise.active:
            sem = self.noise.apply(sem, b)
        grid, labels = self.map[b], self.labels[b]
        project_frame(
            depth,
            sem,
            x,
            y,
            yaw,
            grid,
            labels,
            self._counts,
            self._touched,
            self._ray_len,
            self.focal,
            self.camera_height,
            self.z_low,
            self.z_high,
            self.min_depth + DEPTH_EPS,
            self.max_depth - DEPTH_EPS,
            self.cell_size,
            self.obstacle_threshold,
            self.category_threshold,
            self._points,
            self._kind,
        )
        if self.connect:
            connect_surfaces(
                grid, labels, self._points, self._kind, depth, sem, self.cell_size,
                REL_DEPTH_STEP, FLAT_Z_STEP, MAX_SURFACE_GAP, MAX_FLAT_GAP, MAX_FLAT_SAME_GAP,
                self.camera_height, FLAT_MIN_DROP,
            )  # fmt: skip
        if self.fill:
            self._fill_view(grid, labels, x, y, yaw)
        poses = self._poses[b]
        if poses:
            draw_segment(self.visited[b], labels, poses[-1][0], poses[-1][1], x, y, self.cell_size)
        else:
            draw_segment(self.visited[b], labels, x, y, x, y, self.cell_size)
        poses.append((x, y, yaw))
        self._grow_bounds(b, x, y)

    def _fill_view(self, grid: np.ndarray, labels: np.ndarray, x: float, y: float, yaw: float) -> None:
        """Mark explored the cells between the camera and what each column saw.

        The view is a fan polygon from the camera through a vertex per column centre, at the forward
        distance (z-depth) of the column's free reach, and one per shared pixel edge, at the nearer of
        its two columns' reaches (so a slanted wall is not overshot); cv2 fills it.
        """
        far = self._ray_len * self._col_inv_norm  # z-depth per column
        w = self.image_width
        fwd = np.empty(2 * w + 1)
        fwd[1::2] = far  # column centres
        fwd[2:-1:2] = np.minimum(far[:-1], far[1:])  # shared pixel edges: the nearer column
        fwd[0], fwd[-1] = far[0], far[-1]
        left = fwd * self._lat
        c, s = math.cos(yaw), math.sin(yaw)
        inv = 1.0 / self.cell_size
        half = self.map_size // 2 - 0.5  # OpenCV pixel centres sit at integers
        poly = np.empty((2 * w + 2, 2), np.float64)
        poly[0] = (x * inv + half, y * inv + half)
        poly[1:, 0] = (x + fwd * c - left * s) * inv + half
        poly[1:, 1] = (y + fwd * s + left * c) * inv + half
        pts = np.round(poly * 16).astype(np.int32)
        lo = np.maximum(poly.min(0).astype(np.int64) - 1, 0)
        hi = np.minimum(poly.max(0).astype(np.int64) + 2, self.map_size)
        if np.any(hi <= lo):
            return
        cv2.fillPoly(grid[0], [pts], 1, lineType=cv2.LINE_8, shift=4)
        cv2.polylines(grid[0], [pts], True, 1, lineType=cv2.LINE_8, shift=4)
        g0 = grid[0, lo[1] : hi[1], lo[0] : hi[0]]
        lab = labels[lo[1] : hi[1], lo[0] : hi[0]]
        np.maximum(lab, g0, out=lab)

    def _grow_bounds(self, b: int, x: float, y: float) -> None:
        r, c = self.pose_to_cell(x, y)
        m, k = self.map_size, self._reach_cells
        box = np.array([max(r - k, 0), min(r + k + 1, m), max(c - k, 0), min(c + k + 1, m)], np.int64)
        cur = self._bounds[b]
        if cur[1] <= cur[0]:
            self._bounds[b] = box
        else:
            self._bounds[b] = [
                min(cur[0], box[0]),
                max(cur[1], box[1]),
                min(cur[2], box[2]),
                max(cur[3], box[3]),
            ]

    # ------------------------------------------------------------- validation
    def _check_env(self, env_id: int) -> int:
        b = int(env_id)
        if not 0 <= b < self.num_envs:
            raise ValueError(f"env id {env_id} out of range for num_envs={self.num_envs}")
        return b

    def _env_list(self, env_ids) -> list[int]:
        if env_ids is None:
            return list(range(self.num_envs))
        ids = [int(e) for e in np.atleast_1d(np.asarray(env_ids)).ravel()]
        for e in ids:
            self._check_env(e)
        if len(set(ids)) != len(ids):
            raise ValueError(f"env_ids contains duplicates: {ids}")
        return ids

    def _check_depth(self, depth, n: int) -> np.ndarray:
        depth = np.asarray(depth)
        hw = (self.image_height, self.image_width)
        if depth.ndim == 2:
            depth = depth[None]
        if depth.ndim != 3 or depth.shape[1:] != hw:
            raise ValueError(
                f"depth must have shape (H, W) or (B, H, W) with H, W = {hw} (the mapper's configured "
                f"image size), got {tuple(np.shape(depth))}"
            )
        if depth.shape[0] != n:
            raise ValueError(f"depth has batch size {depth.shape[0]} but {n} environments are being updated")
        if not np.issubdtype(depth.dtype, np.floating):
            raise ValueError(f"depth must be floating-point metres, got dtype {depth.dtype}")
        return np.ascontiguousarray(depth, dtype=np.float32)

    def _check_semantic(self, semantic, depth_shape) -> np.ndarray | None:
        if semantic is None:
            return None
        semantic = np.asarray(semantic)
        if semantic.ndim == 2:
            semantic = semantic[None]
        if semantic.shape != depth_shape:
            raise ValueError(
                f"semantic must have the same shape as depth {depth_shape[1:] if depth_shape[0] == 1 else depth_shape}, "
                f"got {tuple(np.shape(semantic))}"
            )
        if semantic.size and (semantic.min() < 0 or semantic.max() > NUM_CATEGORIES):
            raise ValueError(
                f"semantic ids must lie in 0..{NUM_CATEGORIES} (category + 1, 0 = none), "
                f"got range {semantic.min()}..{semantic.max()}"
            )
        return np.ascontiguousarray(semantic, dtype=np.uint8)

    def _check_pose(self, pose, n: int) -> np.ndarray:
        pose = np.asarray(pose, dtype=np.float64)
        if pose.ndim == 1:
            pose = pose[None]
        if pose.ndim != 2 or pose.shape[1] != 3:
            raise ValueError(
                f"pose must be (x, y, yaw) of length 3, or (B, 3), got shape {tuple(np.shape(pose))}"
            )
        if pose.shape[0] != n:
            raise ValueError(f"pose has batch size {pose.shape[0]} but {n} environments are being updated")
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be finite, got {pose.tolist()}")
        return pose
