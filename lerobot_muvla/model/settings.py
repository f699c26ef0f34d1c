"""The network's sizes and switches, defined once.

``MUVLANetworkConfig`` (network.py) extends them with what only the network decides, and the LeRobot
policy config ``MUVLAConfig`` inherits them as its ``--policy.KEY`` flags, so a size has one name,
one default and one comment. Plain dataclass, no torch: the policy config's import stays light.
Defaults: the small CPU model of docs/model.md.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_OBS_ENCODER = "muvla_cnn"
MAP_ENCODERS = ("vit", "conv")


@dataclass
class NetworkSettings:
    """What the network is built from, shared by the network config and the policy config."""

    # ---- inputs. Frames and map images are float (B, 3, H, W) in [0, 1]; RGB frames are resized to
    # image_size if the dataset / env differs; the datasets store 128 x 128 map images.
    image_size: int = 128
    map_image_size: int = 128
    n_history: int = 3  # previous frames t-3, t-2, t-1 (oldest first) for the Q-Former (paper: three)
    chunk_size: int = 4  # actions predicted per decision (paper: the next four)

    # ---- E_obs: pretrained and frozen in every stage. "muvla_cnn" (ours, weights shipped in
    # lerobot_muvla/assets/obs_encoder/) or "torchvision:<resnet>" (the torch.hub cache's ImageNet
    # weights only); weights "default", a .safetensors file, or None (random init: unit tests only).
    obs_encoder: str = DEFAULT_OBS_ENCODER
    obs_encoder_weights: str | None = "default"
    # Average-pool the token grid (8x8 -> 4x4): the current frame's, to keep the LLM input short, and
    # the history frames', to keep the Q-Former's memory small (3 x 16 tokens).
    current_obs_pool: int = 2
    history_obs_pool: int = 2

    # ---- E_map. use_map=False is the "map input off" ablation: no map encoder, fusion without
    # cross-attention. map_encoder: "vit" (patch tokens of a small ViT: map_layers, map_heads) or
    # "conv" (the same 8x8 token grid from a small CNN, see model/map_encoder.py).
    use_map: bool = True
    map_encoder: str = "vit"
    map_patch_size: int = 16
    map_dim: int = 128  # also the fusion width and the projector's input
    map_layers: int = 3
    map_heads: int = 4

    # ---- G_H (Q-Former over the history) and F (observation-queries / map-keys fusion)
    qformer_queries: int = 8
    qformer_layers: int = 2
    qformer_heads: int = 4
    fusion_layers: int = 2
    fusion_heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.0

    # ---- LLM: a HF causal LM built from these sizes unless llm_name_or_path names a local
    # pretrained model (directory or hub id already in the cache; nothing is downloaded).
    llm_name_or_path: str | None = None
    llm_type: str = "llama"  # llama / qwen2 / qwen3 / mistral when built from sizes
    llm_hidden_size: int = 256
    llm_layers: int = 4
    llm_heads: int = 4
    llm_kv_heads: int | None = None
    llm_intermediate_size: int = 512
    llm_max_position_embeddings: int = 1024
    llm_attn_implementation: str = "sdpa"
    tokenizer_name_or_path: str | None = None  # None = the shipped word-level tokenizer
    vocab_size: int | None = None  # None = tokenizer size rounded up to a multiple of 64 (room to grow)

    # ---- heads and what trains
    reward_head_hidden: int = 128  # F_reward's hidden width (stage 3)
    # Stage 1 on fused map+observation tokens (trains G_H and F too) instead of map tokens alone.
    map_understanding_with_obs: bool = False
    # E_map trains in stages 2 and 3 too. The paper freezes it after stage 1; at a small stage 1 (or
    # none) a frozen E_map is a fixed random projection of the map, and the action loss cannot shape
    # it (see docs/policy.md).
    train_map_encoder: bool = False
