"""The map pipeline shared by dataset building and inference: GPS+compass, depth and semantics in,
the egocentric map image (and, for datasets, MapFacts, D_t and the CoT) out.

Offline the collector feeds it exactly what the env gives a policy (observation.depth,
observation.semantic, observation.state); online the policy's processor should build the same
``MapStream(MapConfig(...))`` so the map images it sees at inference are produced by the same code
with the same settings as the ones it was trained on. The config used for a dataset is stored in
its meta/info.json under "muvla" -> "map" (MapConfig.from_dict reads it back).
"""

from __future__ import annotations

import numpy as np

from lerobot_muvla.data.map_config import MapConfig
from lerobot_muvla.mapping import EgoMapRenderer, SemanticMapper, generate_cot, map_description
from lerobot_muvla.mapping.facts import MapFacts, TrajectorySummary, facts_json, mapper_facts, view_radius_m

# What decides the map a SemanticMapper builds from a frame sequence (mapping/mapper.py).
_MAPPER_SETTINGS = (
    "num_envs", "map_size", "cell_size", "image_height", "image_width", "hfov_deg", "focal",
    "camera_height", "min_depth", "max_depth", "z_low", "z_high", "obstacle_threshold",
    "category_threshold", "fill", "connect",
)  # fmt: skip


def mapper_settings(mapper: SemanticMapper) -> tuple | None:
    """The settings that decide a mapper's map, or None when it adds semantic noise (its random
    stream makes two mappers differ even with equal settings)."""
    if mapper.noise.active:
        return None
    return tuple(getattr(mapper, k) for k in _MAPPER_SETTINGS)


class MapStream:
    """One semantic map per environment, updated frame by frame."""

    def __init__(self, config: MapConfig | None = None, num_envs: int = 1):
        self.config = c = config or MapConfig()
        self.mapper = SemanticMapper(
            num_envs,
            map_size=c.map_size,
            image_height=c.sensor_height,
            image_width=c.sensor_width,
            hfov_deg=c.hfov_deg,
            camera_height=c.camera_height,
            min_depth=c.min_depth,
            max_depth=c.max_depth,
        )
        self.renderer = EgoMapRenderer(
            crop_m=c.crop_m, size=c.image_size, crop_max_m=c.crop_max_m, horizon_px=c.horizon_px
        )
        self.summaries = [TrajectorySummary() for _ in range(num_envs)]
        self._caches: list[dict] = [{} for _ in range(num_envs)]  # find_objects' per-map component cache
        self.goals: list[str | None] = [None] * num_envs  # drawn only with config.mark_goal
        self._source: SemanticMapper | None = None  # a followed mapper (update_from), until reset
        self._settings = mapper_settings(self.mapper)

    def reset(self, env_ids=None) -> None:
        ids = self.mapper._env_list(env_ids)
        self.mapper.reset(ids)
        for b in ids:
            self.summaries[b].reset()
            self._caches[b].clear()
            self.goals[b] = None
            self.renderer.last_crop_m.pop(b, None)
        self._source = None

    def set_goal(self, env_id: int, goal: str) -> None:
        """The goal category of env ``env_id``'s episode (marked in its images with mark_goal)."""
        self.renderer.palette_for(goal)  # checks the name
        self.goals[env_id] = goal

    def _goals(self, ids) -> list[str | None] | None:
        if not self.config.mark_goal:
            return None
        missing = [b for b in ids if self.goals[b] is None]
        if missing:
            raise RuntimeError(
                f"MapStream: mark_goal is set but env(s) {missing} have no goal: call set_goal(env_id, category) "
                "after reset()"
            )
        return [self.goals[b] for b in ids]

    def update(self, depth, semantic, pose, env_ids=None) -> np.ndarray:
        """Fuse one frame per env; returns their (B, S, S, 3) uint8 egocentric map images."""
        if self._source is not None:
            raise RuntimeError("MapStream.update after update_from in one episode: call reset() first")
        ids = self.mapper._env_list(env_ids)
        pose = np.asarray(pose, np.float64).reshape(len(ids), 3)
        self.mapper.update(depth, semantic, pose, ids)
        for i, b in enumerate(ids):
            self.summaries[b].add(pose[i])
        return self.renderer(self.mapper, ids, self._goals(ids))

    def can_follow(self, mapper) -> bool:
        """Whether ``mapper`` builds exactly the map this one-env stream would build itself."""
        return (
            isinstance(mapper, SemanticMapper)
            and self.mapper.num_envs == 1
            and self._settings is not None
            and mapper_settings(mapper) == self._settings
        )

    def update_from(self, mapper: SemanticMapper, pose) -> np.ndarray:
        """update() for a one-env stream whose frames a same-settings ``mapper`` (can_follow) has
        already fused since the last reset, this frame included (a map-building agent's own map):
        reads that map instead of fusing every frame twice. Returns the (1, S, S, 3) map image."""
        if self._source is None:
            if not self.can_follow(mapper):
                raise ValueError("MapStream.update_from: the mapper's settings differ from this stream's")
            if self.summaries[0].count:
                raise RuntimeError("MapStream.update_from after update in one episode: call reset() first")
        elif mapper is not self._source:
            raise RuntimeError("MapStream.update_from: another mapper than earlier this episode")
        pose = tuple(np.asarray(pose, np.float64).reshape(3).tolist())
        summary, poses = self.summaries[0], mapper._poses[0]
        if len(poses) != summary.count + 1 or poses[-1] != pose:
            raise RuntimeError(
                f"MapStream.update_from: the mapper holds {len(poses)} frames, the last at "
                f"{poses[-1] if poses else None}; expected {summary.count + 1}, the last at {pose}"
            )
        self._source = mapper
        summary.add(pose)
        return self.renderer(mapper, [0], self._goals([0]))

    def view_radius(self, env_id: int = 0) -> float:
        """Metres around the agent that env ``env_id``'s latest map image shows whole: the objects
        the texts state (the enlarging crop's side changes over an episode)."""
        return view_radius_m(self.renderer.last_crop_m.get(env_id, self.config.crop_m))

    def facts(self, env_id: int = 0, goal: str | None = None) -> MapFacts:
        """Structured facts of one env's map at its latest pose (what I_t and the CoT state):
        objects only within view_radius, so that the texts say what the map image shows."""
        mapper = self._source if self._source is not None else self.mapper
        return mapper_facts(
            mapper, env_id, goal, self.view_radius(env_id), self.summaries[env_id], self._caches[env_id]
        )

    @staticmethod
    def facts_json(facts: MapFacts) -> str:
        """The facts as the compact JSON stored per frame (json.dumps(asdict(facts)), faster)."""
        return facts_json(facts)

    @staticmethod
    def texts(facts: MapFacts, actions) -> tuple[str, str]:
        """(D_t, CoT): D_t = {I_t, a_0..a_t} and the template CoT written from the same facts."""
        description = map_description(facts, actions)
        return description, generate_cot(facts, description)
