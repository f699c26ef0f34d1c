"""MUVLA network parts as plain torch / transformers modules (no LeRobot dependency).

The LeRobot policy (configuration_muvla / modeling_muvla) wraps MUVLANetwork; see docs/model.md.
"""

from lerobot_muvla.model.losses import bc_loss, expectile_loss, reward_weights, rtg_from_rewards
from lerobot_muvla.model.network import (
    PARTS,
    TRAINABLE_PARTS,
    EncodedFrames,
    EncodedMap,
    MUVLANetwork,
    MUVLANetworkConfig,
)
from lerobot_muvla.model.obs_encoder import build_obs_encoder, load_obs_encoder, save_obs_encoder
from lerobot_muvla.model.obs_pretrain import pretrain_obs_encoder
from lerobot_muvla.model.tokenizer import build_tokenizer, decode_text, load_tokenizer

__all__ = [
    "EncodedFrames",
    "EncodedMap",
    "MUVLANetwork",
    "MUVLANetworkConfig",
    "PARTS",
    "TRAINABLE_PARTS",
    "bc_loss",
    "build_obs_encoder",
    "build_tokenizer",
    "decode_text",
    "expectile_loss",
    "load_obs_encoder",
    "load_tokenizer",
    "pretrain_obs_encoder",
    "reward_weights",
    "rtg_from_rewards",
    "save_obs_encoder",
]
