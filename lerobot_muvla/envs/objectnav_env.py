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
from lerobot_muvla.sim.simulator import ACTION_CHOICES, ACTION_IDS, ObjectNavSimulator, SensorConfig

# Habitat's RL reward for ObjectNav: slack per step, geodesic progress, success bonus.
SLACK_REWARD = -0.01
SUCCESS_REWARD = 2.5
_ACTION_ID_SET = frozenset(ACTION_IDS)  # 2.0 in it is True; NaN, 2.5, 7 and "2" are not


def action_to_id(action) -> int:
    """Habitat action id from what a policy hands over: an int, an integral numpy scalar, or a
    numeric array of one element holding an integral id (LeRobot sends float32 arrays of shape
    (1,)). A string, a bool, None, 2.5 or NaN is an error naming it, never a guess."""
    if type(action) is int:  # the common cases first: env.step is the hot loop
        value = action
    elif type(action) is np.ndarray and action.size == 1 and action.dtype.kind in "iuf":
        value = action.item()
    elif isinstance(action, np.integer):  # what numpy-drawing agents return
        value = int(action)
    else:
        value = _scalar_action(action)
    if value in _ACTION_ID_SET:
        return int(value)
    raise ValueError(_bad_action(action, _why_not_an_id(value)))


def _scalar_action(action) -> int | float:
    """The number held by anything else a caller may pass (np.int64, 2.0, a one-element tensor)."""
    if action is None:
        raise ValueError(_bad_action(action, "None is not an action id"))
    if isinstance(action, str | bytes | bool | np.bool_):
        raise ValueError(_bad_action(action, f"a {type(action).__name__} is not an action id"))
    try:
        arr = np.asarray(action)
    except Exception:  # noqa: BLE001 - whatever it is, it is not an action id
        arr = np.asarray(None)
    if arr.dtype.kind not in "iuf":
        raise ValueError(_bad_action(action, f"{type(action).__name__} of dtype {arr.dtype} is not numeric"))
    if arr.size != 1:
        raise ValueError(_bad_action(action, f"it holds {arr.size} values (shape {arr.shape}), not one"))
    return arr.item()


def _why_not_an_id(value: int | float) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "not a finite number"
    if isinstance(value, float) and not value.is_integer():
        return f"{value!r} is not a whole number"
    return f"{value!r} is outside 0..{NUM_ACTIONS - 1}"


def _bad_action(action, why: str) -> str:
    shown = repr(action)
    shown = shown if len(shown) <= 80 else shown[:77] + "..."
    return f"invalid action {shown}: {why}; valid action ids: {ACTION_CHOICES}"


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


def play_episode(env: ObjectNavEnv, agent, episode_index: int) -> dict:
    """Play one episode with an agent (reset(sim), act(obs)) to its end, STOP or the step limit, and
    return the simulator's result row: the one loop every evaluation and figure plays episodes by."""
    obs, info = env.reset(options={"episode_index": episode_index})
    agent.reset(env.sim)
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
    row = env.sim.episode_row()
    row["agent"] = getattr(agent, "name", type(agent).__name__)
    return row
