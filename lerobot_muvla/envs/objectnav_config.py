"""LeRobot EnvConfig ``objectnav``: ``lerobot-eval --env.type=objectnav`` builds our vector envs."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_muvla.constants import MAX_EPISODE_STEPS, OBS_DEPTH, OBS_RGB, OBS_SEMANTIC
from lerobot_muvla.envs import GYM_ID, GYM_TASK
from lerobot_muvla.sim.episodes import check_eval_split


@EnvConfig.register_subclass("objectnav")
@dataclass
class ObjectNavEnvConfig(EnvConfig):
    """Embedded ObjectNav simulator (Habitat conventions).

    split: which pinned episode file under envs/ to play (objectnav_<split>.json.gz): "val" (the
        training distribution's held-out houses) or "val_open_plan" (zero-shot: another house style).
    episode_file: an explicit episode file instead of the split's pinned one.
    width, height: sensor resolution (RGB, depth and semantic), 64..640 each, at most 640x480.
    episode_length: step limit (Habitat: 500).
    render_size: height in pixels of the frames render() returns for eval videos.
    Episodes: reset(seed=s) plays episode s mod N, so eval's consecutive seeds walk the file in order.
    """

    task: str | None = GYM_TASK
    fps: int = 10
    split: str = "val"
    episode_file: str | None = None
    width: int = 128
    height: int = 128
    episode_length: int = MAX_EPISODE_STEPS
    render_size: int = 256
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "pixels/rgb": OBS_RGB,
            "depth": OBS_DEPTH,
            "semantic": OBS_SEMANTIC,
        }
    )

    def __post_init__(self):
        if self.episode_file is None:  # fail at config time, naming the valid splits
            check_eval_split(self.split)
        if not self.features:
            self.features = {
                ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(1,)),
                "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(3,)),
                "pixels/rgb": PolicyFeature(type=FeatureType.VISUAL, shape=(self.height, self.width, 3)),
                # Per-pixel maps that are not camera images for LeRobot's purposes (no channel axis).
                "depth": PolicyFeature(type=FeatureType.ENV, shape=(self.height, self.width)),
                "semantic": PolicyFeature(type=FeatureType.ENV, shape=(self.height, self.width)),
            }

    @property
    def package_name(self) -> str:
        # The module whose import registers the gym id (LeRobot imports it if the id is unknown).
        return "lerobot_muvla.envs"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {
            "split": self.split,
            "episode_file": self.episode_file,
            "width": self.width,
            "height": self.height,
            "max_episode_steps": self.episode_length,
            "render_size": self.render_size,
        }
