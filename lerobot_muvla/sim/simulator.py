"""The ObjectNav episode state machine: Habitat's actions, collisions, sensors and metrics.

Gym-free on purpose: the gym env, the agents' evaluation loop and the data collector all drive
this one class, so the rules (no sliding, 500 steps, success only on STOP) live in one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_muvla.constants import (
    ACTION_LETTERS,
    ACTION_MOVE_FORWARD,
    ACTION_NAMES,
    ACTION_STOP,
    ACTION_TURN_LEFT,
    ACTION_TURN_RIGHT,
    CAMERA_HEIGHT,
    FORWARD_STEP,
    HFOV_DEG,
    MAX_DEPTH,
    MAX_EPISODE_STEPS,
    MIN_DEPTH,
    SUCCESS_DISTANCE,
    TURN_ANGLE_DEG,
)
from lerobot_muvla.sim import metrics
from lerobot_muvla.sim.episodes import Episode
from lerobot_muvla.sim.world import World, load_world

ACTION_IDS = (ACTION_STOP, ACTION_MOVE_FORWARD, ACTION_TURN_LEFT, ACTION_TURN_RIGHT)
# "0 (stop), 1 (move_forward), ...": what an error about a bad action lists as the valid choices.
ACTION_CHOICES = ", ".join(f"{i} ({ACTION_NAMES[i]})" for i in ACTION_IDS)


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class SensorConfig:
    width: int = 128
    height: int = 128
    hfov_deg: float = HFOV_DEG
    camera_height: float = CAMERA_HEIGHT
    min_depth: float = MIN_DEPTH
    max_depth: float = MAX_DEPTH

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 64 <= v <= 640:
                raise ValueError(f"sensor {name}={v!r} must be an int in [64, 640]")
        if self.width * self.height > 640 * 480:
            raise ValueError(f"sensor size {self.width}x{self.height} exceeds 640x480 pixels")
        if not 0 < self.min_depth < self.max_depth:
            raise ValueError(f"need 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}")


class ObjectNavSimulator:
    """One agent in one episode at a time."""

    def __init__(
        self,
        sensors: SensorConfig | None = None,
        max_steps: int = MAX_EPISODE_STEPS,
        success_distance: float = SUCCESS_DISTANCE,
        forward_step: float = FORWARD_STEP,
        turn_angle_deg: float = TURN_ANGLE_DEG,
    ):
        self.sensors = sensors or SensorConfig()
        self.max_steps = max_steps
        self.success_distance = success_distance
        self.forward_step = forward_step
        self.turn_angle = math.radians(turn_angle_deg)
        self.episode: Episode | None = None
        self.world: World | None = None

    # -- episode -----------------------------------------------------------------------------
    def reset(self, episode: Episode, world: World | None = None) -> None:
        """Start an episode; world overrides the house its seed would generate (tests, other datasets)."""
        self.episode = episode
        self.world = world if world is not None else load_world(episode.house_seed, episode.style)
        self._renderer = None
        self.x, self.y, self.yaw = episode.start_x, episode.start_y, wrap_angle(episode.start_yaw)
        self.path_length = 0.0
        self.called_stop = False
        self.collided = False
        self.trajectory: list[tuple[float, float, float]] = [(self.x, self.y, self.yaw)]
        self.actions: list[int] = []
        self.start_distance = self.world.nav.geodesic_distance(self.x, self.y, episode.goal)
        if not math.isfinite(self.start_distance):
            raise ValueError(
                f"episode {episode.episode_id}: start ({self.x}, {self.y}) cannot reach goal {episode.goal!r} "
                f"in house {episode.house_seed}"
            )
        self.distance_to_goal = self.start_distance

    @property
    def num_steps(self) -> int:
        return len(self.actions)

    @property
    def done(self) -> bool:
        return self.called_stop or self.num_steps >= self.max_steps

    def step(self, action: int) -> None:
        """Apply one Habitat action; a blocked forward move leaves the pose (no sliding)."""
        if self.episode is None:
            raise RuntimeError("call reset(episode) before step()")
        if self.done:
            raise RuntimeError("episode is over (STOP called or step limit reached); call reset()")
        # A bool equals 0 or 1, so `in` alone would take True for move_forward.
        if action not in ACTION_IDS or isinstance(action, bool | np.bool_):
            raise ValueError(
                f"action {action!r} ({type(action).__name__}) is not a Habitat ObjectNav action id; "
                f"valid ids: {ACTION_CHOICES}"
            )
        self.actions.append(int(action))
        self.collided = False
        if action == ACTION_STOP:
            self.called_stop = True
        elif action == ACTION_MOVE_FORWARD:
            nx = self.x + self.forward_step * math.cos(self.yaw)
            ny = self.y + self.forward_step * math.sin(self.yaw)
            if self.world.nav.segment_is_free(self.x, self.y, nx, ny):
                self.path_length += math.hypot(nx - self.x, ny - self.y)
                self.x, self.y = nx, ny
                self.distance_to_goal = self.world.nav.geodesic_distance(self.x, self.y, self.episode.goal)
            else:
                self.collided = True
        else:
            sign = 1.0 if action == ACTION_TURN_LEFT else -1.0
            self.yaw = wrap_angle(self.yaw + sign * self.turn_angle)
        self.trajectory.append((self.x, self.y, self.yaw))

    # -- sensors -----------------------------------------------------------------------------
    @property
    def renderer(self):
        if self._renderer is None:
            s = self.sensors
            self._renderer = self.world.renderer(
                s.width,
                s.height,
                hfov_deg=s.hfov_deg,
                camera_height=s.camera_height,
                min_depth=s.min_depth,
                max_depth=s.max_depth,
            )
        return self._renderer

    def render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB uint8 (H, W, 3), depth float32 (H, W) metres, semantic uint8 (H, W) at the current pose."""
        return self.renderer.render(self.x, self.y, self.yaw)

    def gps_compass(self) -> np.ndarray:
        """[x, y, yaw] in the episode frame: start at the origin facing +x (Habitat's GPS+compass)."""
        e = self.episode
        dx, dy = self.x - e.start_x, self.y - e.start_y
        c, s = math.cos(-e.start_yaw), math.sin(-e.start_yaw)
        return np.array([c * dx - s * dy, s * dx + c * dy, wrap_angle(self.yaw - e.start_yaw)], np.float32)

    # -- metrics -----------------------------------------------------------------------------
    def metrics(self) -> dict[str, float]:
        success = metrics.is_success(self.called_stop, self.distance_to_goal, self.success_distance)
        return {
            "success": float(success),
            "spl": metrics.spl(success, self.start_distance, self.path_length),
            "soft_spl": metrics.soft_spl(self.distance_to_goal, self.start_distance, self.path_length),
            "distance_to_goal": float(self.distance_to_goal),
        }

    def episode_row(self) -> dict:
        """A per-episode result row (JSONL) with the metrics, what identifies the episode, and the
        actions taken, one letter each (ACTION_LETTERS: S stop, F forward, L left, R right), so that
        how an agent moves can be read from an evaluation afterwards (report/actions.py)."""
        e = self.episode
        return {
            "episode_id": e.episode_id,
            "house_seed": e.house_seed,
            "goal": e.goal,
            "geodesic_distance": self.start_distance,
            "num_steps": self.num_steps,
            "path_length": self.path_length,
            "called_stop": self.called_stop,
            **self.metrics(),
            "actions": "".join(ACTION_LETTERS[a] for a in self.actions),
        }


__all__ = ["ObjectNavSimulator", "SensorConfig", "wrap_angle", "ACTION_NAMES", "ACTION_CHOICES", "ACTION_IDS"]
