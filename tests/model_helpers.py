"""Shared builders for the model tests: a tiny network config and random batches."""

from __future__ import annotations

from contextlib import contextmanager

import torch

from lerobot_muvla.model.network import MUVLANetwork, MUVLANetworkConfig
from lerobot_muvla.model.tokenizer import load_tokenizer

# lerobot-train flags of a small network at the datasets' image size (the shipped pretrained E_obs
# as is): what the end-to-end tests train through LeRobot's CLIs.
SMALL_TRAIN_FLAGS = [
    "--policy.map_layers=1",
    "--policy.qformer_layers=1",
    "--policy.fusion_layers=1",
    "--policy.llm_hidden_size=64",
    "--policy.llm_layers=1",
    "--policy.llm_heads=2",
    "--policy.llm_intermediate_size=128",
]

# A few-hundred-thousand-parameter network on 64x64 images: fast enough to train in a test.
# Shared by the network tests and the policy tests (MUVLAConfig takes the same field names).
TINY_FIELDS = dict(
    obs_encoder_weights=None,
    image_size=64,
    map_image_size=64,
    map_dim=32,
    map_layers=1,
    map_heads=2,
    qformer_queries=4,
    qformer_layers=1,
    qformer_heads=2,
    fusion_layers=1,
    fusion_heads=2,
    llm_hidden_size=64,
    llm_layers=2,
    llm_heads=2,
    llm_intermediate_size=128,
)


def tiny_config(**overrides) -> MUVLANetworkConfig:
    """The TINY_FIELDS network config, with overrides."""
    fields = dict(TINY_FIELDS)
    fields.update(overrides)
    return MUVLANetworkConfig(**fields)


def tiny_network(seed: int = 0, **overrides) -> MUVLANetwork:
    torch.manual_seed(seed)
    return MUVLANetwork(tiny_config(**overrides))


def instructions(texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
    enc = load_tokenizer()(texts, padding=True, return_tensors="pt")
    return enc.input_ids, enc.attention_mask.bool()


def random_batch(cfg: MUVLANetworkConfig, batch: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """forward_actions inputs: instructions of different lengths (so packing matters), some padding."""
    g = torch.Generator().manual_seed(seed)
    s, m, h = cfg.image_size, cfg.map_image_size, cfg.n_history
    goals = ["Find a chair.", "Find a tv monitor.", "Find a bed.", "Find a chest of drawers."]
    ids, mask = instructions([goals[i % len(goals)] for i in range(batch)])
    history_pad = torch.zeros(batch, h, dtype=torch.bool)
    history_pad[0, :] = True  # episode start: no history at all
    if batch > 1:
        history_pad[1, :2] = True  # second step: only t-1
    return dict(
        rgb_history=torch.rand(batch, h, 3, s, s, generator=g),
        history_pad=history_pad,
        rgb=torch.rand(batch, 3, s, s, generator=g),
        map_image=torch.rand(batch, 3, m, m, generator=g),
        instruction_ids=ids,
        instruction_mask=mask,
    )


@contextmanager
def torch_threads(n: int):
    """Run with n intra-op threads, then restore: on a shared 2-core machine, 2 threads of tiny ops
    wait on each other far more than they compute."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)
