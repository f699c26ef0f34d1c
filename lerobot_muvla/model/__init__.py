"""MUVLA network parts as plain torch / transformers modules (no LeRobot dependency).

The LeRobot policy (configuration_muvla / modeling_muvla) wraps MUVLANetwork; see docs/model.md.
The names below are imported on first use, so that ``lerobot_muvla.model.settings`` (what the
policy config inherits) can be imported without torch and transformers.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "bc_loss": "losses",
    "expectile_loss": "losses",
    "reward_weights": "losses",
    "rtg_from_rewards": "losses",
    "PARTS": "network",
    "TRAINABLE_PARTS": "network",
    "EncodedFrames": "network",
    "EncodedMap": "network",
    "MUVLANetwork": "network",
    "MUVLANetworkConfig": "network",
    "NetworkSettings": "settings",
    "build_obs_encoder": "obs_encoder",
    "load_obs_encoder": "obs_encoder",
    "save_obs_encoder": "obs_encoder",
    "pretrain_obs_encoder": "obs_pretrain",
    "build_tokenizer": "tokenizer",
    "decode_text": "tokenizer",
    "load_tokenizer": "tokenizer",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
