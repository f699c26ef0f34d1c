"""MUVLA's pre/post-processors: instruction tokenisation and the online semantic map.

Pre-processing: rename -> add batch dim -> ``muvla/online_map`` -> ``muvla/instruction_tokenizer`` ->
device -> normalise. Post-processing: unnormalise -> cpu.

- ``muvla/instruction_tokenizer`` turns the ``task`` strings ("Find a chair.") into ids of the
  shipped tokenizer (``observation.language.tokens`` / ``.attention_mask``), in training and at
  inference alike. Text *targets* (D_t, CoT) are already ids in the stage datasets.
- ``muvla/online_map`` is what makes the policy runnable in ``lerobot-eval``: the env gives depth,
  semantics and GPS+compass, not a map. It feeds them to the same ``MapStream(MapConfig(...))`` the
  datasets were built with (settings from the training dataset's meta/muvla.json, carried by the
  config) and adds ``observation.images.map``. In training the map is already in the batch and the
  step does nothing.

When a new episode starts the map must be empty. ``lerobot-eval`` (``rollout``) calls
``policy.reset()`` and then resets every sub-env together. A sub-env that finishes early is
auto-reset by gymnasium (SAME_STEP) and keeps stepping until the slowest one ends, but the rollout
ignores everything after its first ``done`` (LeRobot's ``FreezeAfterEpisodeEnd`` only wraps its
lazy async envs, not ``EnvConfig.create_envs``'s); the next counted episode of every sub-env starts
at the next rollout, after ``policy.reset()``. The processor is not the policy, so
``MUVLAPolicy.reset()`` calls ``signal_new_episode()``: every live map step sees the new episode
counter on its next frame and empties its maps. ``pipeline.reset()`` (``step.reset()``) empties
them directly as well.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from lerobot.configs import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStep,
    ProcessorStepRegistry,
)
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.processor.pipeline import EnvTransition, TransitionKey
from lerobot.utils.constants import OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS

from lerobot_muvla.configuration_muvla import DEPTH_KEY, MAP_KEY, SEMANTIC_KEY, STATE_KEY, MUVLAConfig
from lerobot_muvla.constants import goal_from_task

# Bumped by MUVLAPolicy.reset() (lerobot-eval calls it at every rollout start): map steps compare it
# with the value they saw last and empty their maps when it changed.
_EPISODE_COUNTER = itertools.count(1)
_episode = 0


def signal_new_episode() -> int:
    """Tell every online map step in this process that the next frame starts a new episode."""
    global _episode
    _episode = next(_EPISODE_COUNTER)
    return _episode


@dataclass
@ProcessorStepRegistry.register(name="muvla/instruction_tokenizer")
class MUVLAInstructionTokenizerStep(ProcessorStep):
    """``task`` (str or list[str]) -> observation.language.tokens (B, L) long + attention_mask (B, L) bool,
    right-padded to ``max_length`` with the shipped word-level tokenizer (offline, no hub)."""

    max_length: int = 16
    tokenizer_name_or_path: str | None = None
    _tokenizer: Any = field(default=None, init=False, repr=False)

    def _tok(self):
        if self._tokenizer is None:
            from lerobot_muvla.model.tokenizer import load_tokenizer

            self._tokenizer = load_tokenizer(self.tokenizer_name_or_path)
        return self._tokenizer

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        transition = transition.copy()
        comp = transition.get(TransitionKey.COMPLEMENTARY_DATA) or {}
        obs = transition.get(TransitionKey.OBSERVATION)
        task = comp.get("task")
        if task is None or obs is None:
            return transition
        tasks = [task] if isinstance(task, str) else list(task)
        enc = self._tok()(
            tasks,
            padding="max_length",
            truncation=True,
            max_length=self.max_length,
            return_tensors="pt",
        )
        obs = dict(obs)
        obs[OBS_LANGUAGE_TOKENS] = enc["input_ids"].long()
        obs[OBS_LANGUAGE_ATTENTION_MASK] = enc["attention_mask"].bool()
        transition[TransitionKey.OBSERVATION] = obs
        return transition

    def get_config(self) -> dict[str, Any]:
        return {"max_length": self.max_length, "tokenizer_name_or_path": self.tokenizer_name_or_path}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = features.setdefault(PipelineFeatureType.OBSERVATION, {})
        obs[OBS_LANGUAGE_TOKENS] = PolicyFeature(type=FeatureType.LANGUAGE, shape=(self.max_length,))
        obs[OBS_LANGUAGE_ATTENTION_MASK] = PolicyFeature(type=FeatureType.LANGUAGE, shape=(self.max_length,))
        return features


@dataclass
@ProcessorStepRegistry.register(name="muvla/online_map")
class MUVLAOnlineMapStep(ObservationProcessorStep):
    """observation.depth / .semantic / .state -> observation.images.map (B, 3, S, S) float in [0, 1],
    one semantic map per env (batch row), emptied at each new episode (see the module docstring)."""

    map_settings: dict = field(default_factory=dict)
    _stream: Any = field(default=None, init=False, repr=False)
    _seen_episode: int = field(default=-1, init=False, repr=False)
    frames_since_reset: list = field(default_factory=list, init=False, repr=False)

    def reset(self) -> None:
        self._stream = None
        self.frames_since_reset = []

    def _ensure_stream(self, n_envs: int):
        from lerobot_muvla.data.mapstream import MapConfig, MapStream

        if self._seen_episode != _episode:
            self._seen_episode = _episode
            self.reset()
        if self._stream is None or self._stream.mapper.num_envs != n_envs:
            self._stream = MapStream(MapConfig.from_dict(self.map_settings), num_envs=n_envs)
            self.frames_since_reset = [0] * n_envs
        return self._stream

    def observation(self, observation):
        if MAP_KEY in observation or DEPTH_KEY not in observation:
            return observation  # training (map from the dataset) or an env without depth
        for key in (SEMANTIC_KEY, STATE_KEY):
            if key not in observation:
                raise KeyError(
                    f"muvla/online_map: {DEPTH_KEY!r} is present but {key!r} is missing; "
                    f"the map needs depth, semantics and GPS+compass (got {sorted(observation)})"
                )
        depth = _numpy(observation[DEPTH_KEY], np.float32)
        if depth.ndim == 4:  # (B, H, W, 1) or (B, 1, H, W)
            depth = depth.squeeze(-1) if depth.shape[-1] == 1 else depth.squeeze(1)
        semantic = np.rint(_numpy(observation[SEMANTIC_KEY], np.float32)).astype(np.uint8)
        semantic = semantic.reshape(depth.shape)
        pose = _numpy(observation[STATE_KEY], np.float64).reshape(depth.shape[0], 3)
        stream = self._ensure_stream(depth.shape[0])
        if stream.config.mark_goal:
            for env_id, goal in enumerate(self._goals(depth.shape[0])):
                stream.set_goal(env_id, goal)
        images = stream.update(depth, semantic, pose)  # (B, S, S, 3) uint8
        self.frames_since_reset = [n + 1 for n in self.frames_since_reset]
        ref = observation[DEPTH_KEY]
        device = ref.device if isinstance(ref, torch.Tensor) else "cpu"
        observation = dict(observation)
        observation[MAP_KEY] = torch.from_numpy(images).to(device).permute(0, 3, 1, 2).float() / 255.0
        return observation

    def _goals(self, n_envs: int) -> list[str]:
        """Each env's goal category, read from the transition's ``task`` ("Find a chair.")."""
        comp = self.transition.get(TransitionKey.COMPLEMENTARY_DATA) or {}
        task = comp.get("task")
        if task is None:
            raise KeyError(
                "muvla/online_map: the map settings mark the goal (mark_goal) but the transition "
                "carries no 'task' instruction to read it from"
            )
        tasks = [task] * n_envs if isinstance(task, str) else list(task)
        if len(tasks) != n_envs:
            raise ValueError(f"muvla/online_map: {len(tasks)} task strings for {n_envs} environments")
        return [goal_from_task(t) for t in tasks]

    def get_config(self) -> dict[str, Any]:
        return {"map_settings": dict(self.map_settings)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        size = int(self.map_settings.get("image_size", 128))
        obs = features.setdefault(PipelineFeatureType.OBSERVATION, {})
        obs.setdefault(MAP_KEY, PolicyFeature(type=FeatureType.VISUAL, shape=(3, size, size)))
        return features


def _numpy(x, dtype) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)


def make_muvla_pre_post_processors(
    config: MUVLAConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    **kwargs,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """The MUVLA pipelines (see the module docstring for the step order and why)."""
    s = make_default_policy_processor_steps(config, dataset_stats)
    return make_policy_processor_pipelines(
        input_steps=[
            s.rename_observations,
            s.add_batch_dim,
            MUVLAOnlineMapStep(map_settings=config.map_settings()),
            MUVLAInstructionTokenizerStep(
                max_length=config.instruction_max_length,
                tokenizer_name_or_path=config.tokenizer_name_or_path,
            ),
            s.to_device,
            s.normalize,
        ],
        output_steps=[s.unnormalize, s.to_cpu],
    )
