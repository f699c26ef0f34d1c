"""A trained LeRobot policy checkpoint as a muvla-eval Agent (``muvla-eval --checkpoint <ckpt>``).

The agent drives the policy exactly as ``lerobot-eval`` does (LeRobot's ``preprocess_observation``,
the checkpoint's saved pre/post-processors, ``select_action``), so the same checkpoint gets SR /
SPL / SoftSPL / DTG through the same metrics loop as the non-learned agents.
"""

from __future__ import annotations

import copy
import json
import zlib
from pathlib import Path

import numpy as np

CHECKPOINT_LAYOUT = "config.json, model.safetensors, policy_preprocessor.json, policy_postprocessor.json"
WHAT_TO_GIVE = (
    "give a lerobot-train --output_dir, one of its checkpoints/<step>/ folders or a pretrained_model/"
)
RECOPY = "copy the whole pretrained_model folder lerobot-train wrote again (or retrain)"


def resolve_checkpoint(path: str | Path) -> Path:
    """A lerobot-train output dir, a checkpoint step dir, or a pretrained_model dir -> the dir holding
    config.json + model.safetensors."""
    p = Path(path)
    candidates = (p, p / "pretrained_model", p / "checkpoints" / "last" / "pretrained_model")
    for candidate in candidates:
        if (candidate / "config.json").is_file() and (candidate / "model.safetensors").is_file():
            return candidate
    if not p.exists():
        raise FileNotFoundError(f"no policy checkpoint at {p}: no such file or folder; {WHAT_TO_GIVE}")
    for candidate in candidates:
        for have, lacks in (("config.json", "model.safetensors"), ("model.safetensors", "config.json")):
            if (candidate / have).is_file():
                raise FileNotFoundError(
                    f"no policy checkpoint at {p}: {candidate} has {have} but no {lacks}; {RECOPY}"
                )
    raise FileNotFoundError(
        f"no policy checkpoint at {p}: no config.json and model.safetensors in it, in "
        f"{p / 'pretrained_model'} or in {p / 'checkpoints' / 'last' / 'pretrained_model'}; {WHAT_TO_GIVE}"
    )


def check_checkpoint(path: str | Path, policy_type: str = "muvla") -> Path:
    """resolve_checkpoint, then what loading would otherwise fail on with a traceback, in a fraction
    of a second and before any episode runs: config.json not JSON or of another policy type, a
    missing processor file, a truncated or corrupt weights file. Errors name the file."""
    ckpt = resolve_checkpoint(path)
    config_path = ckpt / "config.json"
    try:
        config = json.loads(config_path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{config_path} is not valid JSON ({e}); {RECOPY}") from None
    found = config.get("type") if isinstance(config, dict) else None
    if not isinstance(found, str):
        raise ValueError(f'{config_path} names no policy type (no "type" key): not a LeRobot policy config')
    if found != policy_type:
        article = "an" if found[:1] in tuple("aeiou") else "a"
        raise ValueError(
            f"{config_path} is {article} {found.upper()} checkpoint (type {found!r}), not "
            f"{policy_type.upper()}; give a {policy_type.upper()} checkpoint"
        )
    for weights in sorted(ckpt.glob("*.safetensors")):
        check_safetensors(weights)
    for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
        if not (ckpt / name).is_file():
            raise FileNotFoundError(
                f"{ckpt} has no {name} (a checkpoint holds {CHECKPOINT_LAYOUT}); {RECOPY}"
            )
    return ckpt


def check_safetensors(path: Path) -> None:
    """A ValueError naming path when its header or size is not that of a whole safetensors file."""
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="numpy"):
            pass
    except (SafetensorError, OSError) as e:
        raise ValueError(f"{path} is truncated or corrupt ({e}); {RECOPY}") from None


def apply_overrides(config, overrides: dict[str, str]) -> None:
    """Set config fields from ``--policy.KEY=VALUE`` strings (as lerobot-eval does), typed like the
    field's current value; an unknown key or a value of the wrong type is an error naming it. The
    values are checked on a copy first, so a refused override leaves ``config`` as it was."""
    values = {}
    for key, text in overrides.items():
        if not hasattr(config, key):
            raise ValueError(f"--policy.{key}: {type(config).__name__} has no field {key!r}")
        current = getattr(config, key)
        try:
            if isinstance(current, bool):
                if text.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                value = text.lower() in ("true", "1")
            elif isinstance(current, (int, float)):
                value = type(current)(float(text) if isinstance(current, float) else int(text))
            elif current is None and text.lower() in ("none", "null"):
                value = None
            else:
                value = text
        except ValueError:
            raise ValueError(
                f"--policy.{key}={text!r}: expected a {type(current).__name__} like {current!r}"
            ) from None
        values[key] = value
    if values and hasattr(config, "__post_init__"):
        trial = copy.deepcopy(config)
        for key, value in values.items():
            setattr(trial, key, value)
        trial.__post_init__()  # the config's own checks on the new values
    for key, value in values.items():
        setattr(config, key, value)


def load_policy_config(path: Path, device: str = "cpu", overrides: dict[str, str] | None = None):
    """The checkpoint's config with ``device`` and the ``--policy.KEY=VALUE`` overrides applied; a
    config that does not decode or an override it refuses is a ValueError naming it."""
    import draccus
    from lerobot.configs import PreTrainedConfig

    import lerobot_muvla.lerobot_plugin  # noqa: F401  (registers muvla, its processor steps)

    try:
        config = PreTrainedConfig.from_pretrained(path)
    except draccus.utils.DraccusException as e:  # a field of another version, a mistyped value
        raise ValueError(f"{path / 'config.json'} does not decode as a MUVLA config: {e}") from None
    config.device = device
    apply_overrides(config, overrides or {})
    return config


def episode_seed(seed: int, episode_id: str) -> int:
    """The torch seed of one episode: a function of the agent seed and the episode id only."""
    return int(np.random.SeedSequence([seed, zlib.crc32(episode_id.encode())]).generate_state(1)[0])


class PolicyAgent:
    """Agent protocol (reset(sim), act(obs) -> action id) over a PreTrainedPolicy checkpoint.
    Each episode reseeds torch from (``seed``, episode id), as the agents seed their own streams, so a
    sampling policy (MUVLA's action_temperature > 0) plays an episode the same way whichever episodes
    ran before it in the process: a sharded evaluation gives the rows of one process."""

    def __init__(
        self,
        checkpoint: str | Path,
        device: str = "cpu",
        overrides: dict[str, str] | None = None,
        seed: int = 0,
    ):
        self.path = check_checkpoint(checkpoint)  # fail fast, before the slow imports
        import torch
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        config = load_policy_config(self.path, device, overrides)
        self.seed = seed
        torch.manual_seed(seed)
        self.policy = get_policy_class(config.type).from_pretrained(self.path, config=config)
        self.policy.eval()
        step_overrides = {"device_processor": {"device": device}}
        if any(key.startswith("map_") for key in overrides or {}) and hasattr(config, "map_settings"):
            # the online map step is rebuilt from the settings it was saved with, not from the
            # config: a --policy.map_* override reaches the map images only through it
            step_overrides["muvla/online_map"] = {"map_settings": config.map_settings()}
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config, pretrained_path=str(self.path), preprocessor_overrides=step_overrides
        )
        self.name = f"policy:{config.type}"
        self._task = ""

    def reset(self, sim) -> None:
        import torch

        from lerobot_muvla.constants import task_description

        torch.manual_seed(episode_seed(self.seed, sim.episode.episode_id))
        self.policy.reset()
        self.preprocessor.reset()
        self._task = task_description(sim.episode.goal)

    def act(self, observation: dict) -> int:
        import torch
        from lerobot.envs.utils import preprocess_observation

        batched = {
            k: {kk: np.asarray(vv)[None] for kk, vv in v.items()}
            if isinstance(v, dict)
            else np.asarray(v)[None]
            for k, v in observation.items()
        }
        obs = preprocess_observation(batched)
        obs["task"] = [self._task]
        obs = self.preprocessor(obs)
        with torch.inference_mode():
            action = self.postprocessor(self.policy.select_action(obs))
        return int(round(float(action.reshape(-1)[0])))
