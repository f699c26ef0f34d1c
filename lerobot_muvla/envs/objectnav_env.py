"""Gymnasium ObjectNav env over the embedded simulator, with Habitat's actions and metrics.

Observation keys are the ones LeRobot's ``preprocess_observation`` maps: ``pixels`` (a dict, so
``pixels/rgb`` becomes ``observation.images.rgb``), ``agent_pos`` (``observation.state`` =
GPS+compass [x, y, yaw]), ``depth`` and ``semantic`` (``observation.depth`` /
``observation.semantic``). Episodes come from an episode file; ``reset(seed=s)`` plays episode
``s mod N`` (so lerobot-eval's consecutive seeds walk the file in order), a reset without a seed
plays the next one.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from lerobot_muvla.constants import (
    MAX_DEPTH,
    MAX_EPISODE_STEPS,
    NUM_ACTIONS,
    NUM_CATEGORIES,
    task_description,
)
from lerobot_muvla.sim.episodes import Episode, load_episodes, pinned_episode_file
from lerobot_muvla.sim.simulator import ObjectNavSimulator, SensorConfig

# Habitat's RL reward for ObjectNav: slack per step, geodesic progress, success bonus.
SLACK_REWARD = -0.01
SUCCESS_REWARD = 2.5


def action_to_id(action) -> int:
    """Habitat action id from what a policy hands over (int, or a float array of one element)."""
    arr = np.asarray(action, dtype=np.float64).reshape(-1)
    if arr.size != 1:
        raise ValueError(f"action must hold exactly one action id, got shape {np.shape(action)}")
    value = float(arr[0])
    if not math.isfinite(value):
        raise ValueError(f"action id is not finite: {value!r}")
    action_id = int(round(value))
    if not 0 <= action_id < NUM_ACTIONS:
        raise ValueError(f"action id {value!r} rounds to {action_id}, outside 0..{NUM_ACTIONS - 1}")
    return action_id


class ObjectNavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        split: str = "val",
        episode_file: str | None = None,
        episodes: list[Episode] | None = None,
        width: int = 128,
        height: int = 128,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        render_mode: str | None = "rgb_array",
        render_size: int = 256,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} not supported; use 'rgb_array' or None")
        if episodes is None:
            episodes = load_episodes(episode_file or pinned_episode_file(split))
        if not episodes:
            raise ValueError("ObjectNavEnv needs at least one episode")
        self.episodes = episodes
        self.split = split
        self.render_mode = render_mode
        self.render_size = render_size
        self._max_episode_steps = max_episode_steps
        self.sim = ObjectNavSimulator(SensorConfig(width=width, height=height), max_steps=max_episode_steps)
        self._cursor = -1
        self._topdown = None
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict({"rgb": gym.spaces.Box(0, 255, (height, width, 3), np.uint8)}),
                "depth": gym.spaces.Box(0.0, MAX_DEPTH, (height, width), np.float32),
                "semantic": gym.spaces.Box(0, NUM_CATEGORIES, (height, width), np.uint8),
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (3,), np.float32),
            }
        )
        self.action_space = gym.spaces.Discrete(NUM_ACTIONS)

    # -- gym API -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "episode_index" in options:
            index = int(options["episode_index"])
        elif "episode_id" in options:
            ids = [e.episode_id for e in self.episodes]
            if options["episode_id"] not in ids:
                raise ValueError(f"episode_id {options['episode_id']!r} is not in this env's episodes")
            index = ids.index(options["episode_id"])
        elif seed is not None:
            index = seed % len(self.episodes)
        else:
            index = (self._cursor + 1) % len(self.episodes)
        self._cursor = index
        self.sim.reset(self.episodes[index])
        self._topdown = None
        return self._observation(), self._info()

    def step(self, action):
        action_id = action_to_id(action)
        before = self.sim.distance_to_goal
        self.sim.step(action_id)
        info = self._info()
        terminated = self.sim.called_stop
        truncated = not terminated and self.sim.num_steps >= self._max_episode_steps
        reward = SLACK_REWARD + (before - self.sim.distance_to_goal) + SUCCESS_REWARD * info["is_success"]
        return self._observation(), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        from lerobot_muvla.envs.render_frame import compose_frame

        rgb, _, _ = self.sim.render()
        if self._topdown is None:
            from lerobot_muvla.envs.render_frame import episode_topdown

            self._topdown = episode_topdown(self.sim)
        return compose_frame(rgb, self._topdown, self.sim, self.render_size)

    # -- helpers read by lerobot-eval ---------------------------------------------------------
    def task_description(self) -> str:
        return task_description(self.sim.episode.goal)

    @property
    def task(self) -> str:
        return self.task_description()

    @property
    def episode(self) -> Episode:
        return self.sim.episode

    def _observation(self) -> dict:
        rgb, depth, semantic = self.sim.render()
        return {
            "pixels": {"rgb": rgb},
            "depth": depth,
            "semantic": semantic,
            "agent_pos": self.sim.gps_compass(),
        }

    def _info(self) -> dict:
        m = self.sim.metrics()
        return {
            "is_success": bool(m["success"]),
            "spl": m["spl"],
            "soft_spl": m["soft_spl"],
            "distance_to_goal": m["distance_to_goal"],
            "episode_id": self.sim.episode.episode_id,
            "num_steps": self.sim.num_steps,
            "collided": self.sim.collided,
        }
