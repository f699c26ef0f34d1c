"""Losses of the three training stages (paper §Data Collection and Training Recipe).

Conventions: pad masks are True where a step is padding (LeRobot's ``*_is_pad``); padded steps never
contribute to a loss or a return.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

# exp weighting: exp(RTG) with RTG clipped to this value (weights <= e^10 ~ 2.2e4), so a large
# normalised return cannot overflow float32; the ablation's instability is kept, not its inf/NaN.
EXP_WEIGHT_MAX_RTG = 10.0
WEIGHT_KINDS = ("softplus", "exp", "none")


def bc_loss(
    logits: torch.Tensor, targets: torch.Tensor, pad_mask: torch.Tensor | None = None, reduction: str = "mean"
) -> torch.Tensor:
    """L_BC: cross-entropy of the chunk, averaged over each sample's valid steps (1/|A| sum_t).

    logits (B, K, A), targets (B, K) ids, pad_mask (B, K). ``reduction="none"`` gives (B,) per-sample
    losses (reward weighting needs them); a sample with no valid step has loss 0 and is left out of
    the ``"mean"`` (the mean over samples that have at least one valid step).
    """
    valid = torch.ones_like(targets, dtype=torch.bool) if pad_mask is None else ~pad_mask.bool()
    safe_targets = torch.where(valid, targets, torch.zeros_like(targets))
    ce = F.cross_entropy(logits.flatten(0, 1), safe_targets.flatten(), reduction="none").view_as(targets)
    n_valid = valid.sum(dim=1)
    per_sample = (ce * valid).sum(dim=1) / n_valid.clamp(min=1)
    if reduction == "none":
        return per_sample
    if reduction == "mean":
        has_steps = n_valid > 0
        return (per_sample * has_steps).sum() / has_steps.sum().clamp(min=1)
    raise ValueError(f"reduction must be 'none' or 'mean', got {reduction!r}")


def expectile_loss(
    pred: torch.Tensor, target: torch.Tensor, tau: float, reduction: str = "mean"
) -> torch.Tensor:
    """L_RTG = |tau - 1(delta < 0)| * delta^2 with delta = pred - target, as the paper writes it.

    With this sign convention an over-estimate (delta > 0) weighs tau and an under-estimate 1 - tau.
    """
    if not 0.0 < tau < 1.0:
        raise ValueError(f"expectile tau must lie in (0, 1), got {tau}")
    delta = pred - target
    loss = torch.abs(tau - (delta < 0).to(delta.dtype)) * delta.square()
    if reduction == "none":
        return loss
    if reduction == "mean":
        return loss.mean()
    raise ValueError(f"reduction must be 'none' or 'mean', got {reduction!r}")


def rtg_from_rewards(
    rewards: torch.Tensor, gamma: float, pad_mask: torch.Tensor | None = None
) -> torch.Tensor:
    """RTG_t = sum_{k<K} gamma^k R_{t+k} over the (B, K) window; padded steps (episode end) add 0."""
    k = rewards.shape[-1]
    discounts = gamma ** torch.arange(k, dtype=rewards.dtype, device=rewards.device)
    if pad_mask is not None:
        rewards = rewards.masked_fill(pad_mask.bool(), 0.0)
    return (rewards * discounts).sum(dim=-1)


def reward_weights(rtg: torch.Tensor, kind: str = "softplus") -> torch.Tensor:
    """Per-sample weight of L_BC in stage 3: softplus(RTG) (paper), exp(RTG) (ablation), or 1 (none).

    Detached: the weight is a property of the data, not something to optimise.
    """
    rtg = rtg.detach()
    if kind == "softplus":
        return F.softplus(rtg)
    if kind == "exp":
        return torch.exp(rtg.clamp(max=EXP_WEIGHT_MAX_RTG))
    if kind == "none":
        return torch.ones_like(rtg)
    raise ValueError(f"unknown reward weight kind {kind!r}; expected one of {WEIGHT_KINDS}")


# ------------------------------------------------------------------ GRPO (Table 4's last row)
def chunk_match_rewards(
    sampled: torch.Tensor,
    targets: torch.Tensor,
    pad_mask: torch.Tensor | None = None,
    per_action: float = 0.25,
) -> torch.Tensor:
    """The paper's offline GRPO reward: per_action for every action of a sampled chunk (N, K) equal
    to the dataset's action at that step (1.0 for a whole 4-action chunk); padded steps earn none."""
    match = sampled == targets
    if pad_mask is not None:
        match = match & ~pad_mask.bool()
    return per_action * match.sum(dim=1).to(torch.float32)


def group_advantages(rewards: torch.Tensor, group_size: int, eps: float = 1e-6) -> torch.Tensor:
    """GRPO's advantages: each reward minus its group's mean, over the group's standard deviation.
    rewards (N,) hold groups of ``group_size`` consecutive chunks (one group per training sample);
    a group whose chunks all earned the same reward has advantage 0 throughout."""
    if group_size < 2 or rewards.numel() % group_size:
        raise ValueError(f"{rewards.numel()} rewards do not split into groups of {group_size} (>= 2)")
    groups = rewards.view(-1, group_size)
    centred = groups - groups.mean(dim=1, keepdim=True)
    return (centred / (groups.std(dim=1, keepdim=True) + eps)).view(-1)


def grpo_loss(
    logp: torch.Tensor,
    old_logp: torch.Tensor,
    ref_logp: torch.Tensor,
    advantages: torch.Tensor,
    pad_mask: torch.Tensor | None = None,
    clip: float = 0.2,
    kl_weight: float = 0.04,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The GRPO objective (DeepSeekMath), negated to be minimised. Per action t of chunk i:
    min(r A_i, clip(r, 1 - clip, 1 + clip) A_i) - kl_weight * KL_t, with r = exp(logp - old_logp)
    and KL_t = exp(ref - logp) - (ref - logp) - 1 (the unbiased estimator of KL(policy || ref));
    averaged over each chunk's valid actions, then over the chunks that have one.
    logp (N, K) carries the gradient; old_logp (the sampling policy) and ref_logp (the frozen
    stage-2 policy) do not."""
    valid = torch.ones_like(logp, dtype=torch.bool) if pad_mask is None else ~pad_mask.bool()
    ratio = torch.exp(logp - old_logp.detach())
    adv = advantages.detach()[:, None]
    surrogate = torch.minimum(ratio * adv, ratio.clamp(1.0 - clip, 1.0 + clip) * adv)
    log_ref_ratio = ref_logp.detach() - logp
    kl = torch.exp(log_ref_ratio) - log_ref_ratio - 1.0
    per_action = (surrogate - kl_weight * kl) * valid
    n_valid = valid.sum(dim=1)
    per_chunk = per_action.sum(dim=1) / n_valid.clamp(min=1)
    has_steps = n_valid > 0
    loss = -(per_chunk * has_steps).sum() / has_steps.sum().clamp(min=1)
    n = valid.sum().clamp(min=1)
    info = {
        "kl": float(((kl * valid).sum() / n).detach()),
        "clipped_share": float(((((ratio - 1.0).abs() > clip) & valid).sum() / n).detach()),
    }
    return loss, info
