"""Pretraining of E_obs on simulator frames: predict per-pixel semantics and depth from RGB.

The decoder exists only for this: after pretraining the encoder weights are saved alone and frozen
in every MUVLA stage. Dense semantic + depth targets make the 8x8 grid carry "what is where and how
far", which is what the policy needs from a frame and what the simulator labels for free.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm.auto import tqdm

from lerobot_muvla.constants import MAX_DEPTH, NUM_CATEGORIES
from lerobot_muvla.model.obs_encoder import ConvObsEncoder, ObservationEncoder

# Rendered semantic ids: 0 = no object, c + 1 = category c.
NUM_SEMANTIC_CLASSES = NUM_CATEGORIES + 1
logger = logging.getLogger(__name__)


class ObsPretrainDecoder(nn.Module):
    """Upsamples the token grid 4x and predicts semantic logits and normalised depth per cell."""

    def __init__(
        self,
        feature_dim: int,
        grid_size: int,
        n_classes: int = NUM_SEMANTIC_CLASSES,
        widths: tuple[int, ...] = (64, 32),
    ):
        super().__init__()
        self.grid_size = grid_size
        self.n_classes = n_classes
        layers: list[nn.Module] = []
        c_in = feature_dim
        for c_out in widths:
            layers += [
                nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
                nn.Conv2d(c_in, c_out, 3, 1, 1, bias=False),
                nn.BatchNorm2d(c_out),
                nn.ReLU(),
            ]
            c_in = c_out
        self.body = nn.Sequential(*layers)
        self.head = nn.Conv2d(c_in, n_classes + 1, 1)
        self.out_size = grid_size * 2 ** len(widths)

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, n, d = tokens.shape
        x = tokens.transpose(1, 2).reshape(b, d, self.grid_size, self.grid_size)
        out = self.head(self.body(x))
        return out[:, : self.n_classes], out[:, self.n_classes]


def _rgb_batch(frames, idx: np.ndarray) -> torch.Tensor:
    """uint8 (N, H, W, 3) or float (N, 3, H, W) in [0, 1] -> float (b, 3, H, W) in [0, 1]."""
    x = torch.as_tensor(frames[idx])
    if x.dtype == torch.uint8:
        return x.permute(0, 3, 1, 2).float() / 255.0
    if x.ndim != 4 or x.shape[1] != 3:
        raise ValueError(
            f"frames_rgb: expected uint8 (N, H, W, 3) or float (N, 3, H, W), got {tuple(x.shape)}"
        )
    return x.float()


def dense_targets(semantic, depth, idx: np.ndarray, out_size: int, max_depth: float):
    """Full-resolution labels -> the decoder's resolution (semantic: cell centre; depth: cell mean / max)."""
    sem = dep = None
    if semantic is not None:
        s = torch.as_tensor(semantic[idx]).long()
        s = s[..., 0] if s.ndim == 4 else s
        step = s.shape[-1] // out_size
        sem = s[:, step // 2 :: step, step // 2 :: step]
        if sem.min() < 0 or sem.max() >= NUM_SEMANTIC_CLASSES:
            raise ValueError(f"semantic: ids must lie in [0, {NUM_SEMANTIC_CLASSES - 1}]")
    if depth is not None:
        d = torch.as_tensor(depth[idx]).float()
        d = d[..., 0] if d.ndim == 4 else d  # (b, H, W, 1) -> (b, H, W)
        dep = F.adaptive_avg_pool2d(d.clamp(0.0, max_depth)[:, None] / max_depth, out_size)[:, 0]
    return sem, dep


def balanced_class_weights(semantic, n_classes: int = NUM_SEMANTIC_CLASSES) -> torch.Tensor:
    """Inverse-square-root pixel frequency, mean 1 over the classes present. Background fills ~90 % of
    a frame; unweighted, the encoder learns "nothing here" long before it learns the objects."""
    counts = np.bincount(np.asarray(semantic).ravel(), minlength=n_classes)[:n_classes].astype(np.float64)
    weights = np.where(counts > 0, 1.0 / np.sqrt(np.maximum(counts, 1.0)), 0.0)
    weights /= weights[counts > 0].mean()
    return torch.tensor(weights, dtype=torch.float32)


def pretrain_loss(
    encoder: ObservationEncoder,
    decoder: ObsPretrainDecoder,
    rgb,
    sem,
    dep,
    depth_weight: float,
    class_weights: torch.Tensor | None = None,
):
    """Cross-entropy on semantics plus weighted L1 on normalised depth; returns (loss, parts)."""
    sem_logits, dep_pred = decoder(encoder(rgb))
    parts: dict[str, torch.Tensor] = {}
    if sem is not None:
        parts["semantic"] = F.cross_entropy(sem_logits, sem, weight=class_weights)
    if dep is not None:
        parts["depth"] = F.l1_loss(dep_pred, dep)
    loss = parts.get("semantic", 0.0) + depth_weight * parts.get("depth", 0.0)
    return loss, parts


@dataclass
class PretrainResult:
    encoder: ObservationEncoder
    decoder: ObsPretrainDecoder
    losses: list[float] = field(default_factory=list)

    @property
    def first_loss(self) -> float:
        return float(np.mean(self.losses[: max(1, len(self.losses) // 10)]))

    @property
    def last_loss(self) -> float:
        return float(np.mean(self.losses[-max(1, len(self.losses) // 10) :]))


def pretrain_obs_encoder(
    frames_rgb,
    semantic=None,
    depth=None,
    *,
    encoder: ObservationEncoder | None = None,
    steps: int = 2000,
    batch_size: int = 64,
    lr: float = 2e-3,
    weight_decay: float = 1e-4,
    depth_weight: float = 1.0,
    balance_classes: bool = True,
    max_depth: float = MAX_DEPTH,
    seed: int = 0,
    device: str | torch.device = "cpu",
    progress: bool = True,
) -> PretrainResult:
    """Train ``encoder`` (a fresh ConvObsEncoder by default) with the dense auxiliary decoder.

    frames_rgb: uint8 (N, H, W, 3) or float (N, 3, H, W) in [0, 1]; semantic: int (N, H, W) ids
    0..15; depth: float (N, H, W) metres. At least one of semantic/depth is needed. Arrays stay in
    memory as given (uint8 frames are converted per batch). ``balance_classes`` weights the
    cross-entropy by inverse-sqrt class frequency (see balanced_class_weights). Deterministic given
    ``seed``.
    """
    if semantic is None and depth is None:
        raise ValueError("pretrain_obs_encoder needs semantic and/or depth targets")
    n = len(frames_rgb)
    for name, arr in (("semantic", semantic), ("depth", depth)):
        if arr is not None and len(arr) != n:
            raise ValueError(f"{name}: {len(arr)} frames, frames_rgb has {n}")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    if encoder is None:
        encoder = ConvObsEncoder(image_size=_rgb_batch(frames_rgb, np.arange(1)).shape[-1])
    decoder = ObsPretrainDecoder(encoder.feature_dim, encoder.grid_size)
    encoder, decoder = encoder.to(device), decoder.to(device)
    class_weights = balanced_class_weights(semantic) if semantic is not None and balance_classes else None
    class_weights = None if class_weights is None else class_weights.to(device)
    params = list(encoder.parameters()) + list(decoder.parameters())
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.5 * (1 + math.cos(math.pi * min(s, steps) / steps))
    )
    encoder.train()
    decoder.train()
    result = PretrainResult(encoder, decoder)
    bar = tqdm(range(steps), desc="pretrain obs encoder", disable=not progress)
    for _ in bar:
        idx = np.sort(rng.choice(n, size=min(batch_size, n), replace=False))
        sem, dep = dense_targets(semantic, depth, idx, decoder.out_size, max_depth)
        sem = None if sem is None else sem.to(device)
        dep = None if dep is None else dep.to(device)
        rgb = _rgb_batch(frames_rgb, idx).to(device)
        loss, parts = pretrain_loss(encoder, decoder, rgb, sem, dep, depth_weight, class_weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        result.losses.append(loss.item())
        bar.set_postfix({k: f"{v.item():.3f}" for k, v in parts.items()})
    encoder.eval()
    decoder.eval()
    logger.info(
        "obs encoder pretraining: %d steps, loss %.4f -> %.4f", steps, result.first_loss, result.last_loss
    )
    if progress:
        print(
            f"obs encoder pretraining: {steps} steps, loss {result.first_loss:.4f} -> {result.last_loss:.4f}"
        )
    return result
