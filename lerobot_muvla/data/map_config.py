"""MapConfig: the settings of the map pipeline (data/mapstream.py), in a module of its own so that
the policy config can read its defaults without importing the mapper."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from lerobot_muvla.constants import CAMERA_HEIGHT, HFOV_DEG, MAX_DEPTH, MIN_DEPTH


@dataclass(frozen=True)
class MapConfig:
    """Settings of the map pipeline. map_size 960 cells (48 m): a start may lie ~24 m from the far
    end of a house, and a 480 map (24 m) would stop mapping half-way (the explorers use 960 too).
    mark_goal: the episode's goal category is drawn in GOAL_COLOR (mapping/palette.py), so the map
    image itself says which mapped object is the one searched for. horizon_px > 0: the image's
    outermost pixels show, by bearing, the frontiers and the goal beyond the crop (the horizon ring,
    mapping/egomap.py)."""

    map_size: int = 960
    image_size: int = 128
    crop_m: float = 8.0
    crop_max_m: float = 0.0
    sensor_width: int = 128
    sensor_height: int = 128
    hfov_deg: float = HFOV_DEG
    camera_height: float = CAMERA_HEIGHT
    min_depth: float = MIN_DEPTH
    max_depth: float = MAX_DEPTH
    mark_goal: bool = False
    horizon_px: int = 0

    def __post_init__(self):
        if not self.crop_m > 0:
            raise ValueError(f"MapConfig crop_m={self.crop_m} must be > 0 (the map image's side in metres)")
        if self.crop_max_m and self.crop_max_m < self.crop_m:
            raise ValueError(
                f"MapConfig crop_max_m={self.crop_max_m} must be 0 (a fixed crop) or >= crop_m={self.crop_m}"
            )
        if not 0 <= self.horizon_px < self.image_size // 4:
            raise ValueError(
                f"MapConfig horizon_px={self.horizon_px} must be in [0, {self.image_size // 4}) "
                f"(image_size={self.image_size})"
            )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> MapConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown MapConfig keys {sorted(unknown)}; known: {sorted(known)}")
        return cls(**d)
