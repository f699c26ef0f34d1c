"""Loss functions against hand computations (paper's L_BC, L_RTG, RTG and reward weights)."""

import math

import pytest
import torch

from lerobot_muvla.model.losses import (
    EXP_WEIGHT_MAX_RTG,
    bc_loss,
    expectile_loss,
    reward_weights,
    rtg_from_rewards,
)


def _ce(row: list[float], target: int) -> float:
    return -(row[target] - math.log(sum(math.exp(v) for v in row)))


def test_bc_loss_is_the_mean_cross_entropy_over_valid_steps():
    logits = torch.tensor(
        [
            [[2.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 3.0, 0.0], [1.0, 1.0, 1.0, 1.0]],
            [[0.5, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, 4.0], [9.0, -9.0, 9.0, 9.0], [0.0, 0.0, 0.0, 0.0]],
        ]
    )
    targets = torch.tensor([[0, 2, 2, 3], [1, 3, 0, 0]])
    pad = torch.tensor([[False, False, False, False], [False, False, True, True]])
    rows = logits.tolist()
    expected0 = sum(_ce(rows[0][k], targets[0, k].item()) for k in range(4)) / 4
    expected1 = (_ce(rows[1][0], 1) + _ce(rows[1][1], 3)) / 2  # steps 2, 3 are padding
    per_sample = bc_loss(logits, targets, pad, reduction="none")
    assert per_sample.tolist() == pytest.approx([expected0, expected1], rel=1e-6)
    assert bc_loss(logits, targets, pad).item() == pytest.approx((expected0 + expected1) / 2, rel=1e-6)


def test_bc_loss_ignores_padded_targets_and_fully_padded_samples():
    logits = torch.randn(3, 4, 4)
    targets = torch.tensor([[1, 2, 3, 0], [0, 0, 0, 0], [2, 2, -100, 99]])  # junk ids at padded steps
    pad = torch.tensor([[False] * 4, [True] * 4, [False, False, True, True]])
    per_sample = bc_loss(logits, targets, pad, reduction="none")
    assert per_sample[1].item() == 0.0
    assert bc_loss(logits, targets, pad).item() == pytest.approx((per_sample[0] + per_sample[2]).item() / 2)
    with pytest.raises(ValueError, match="reduction"):
        bc_loss(logits, targets, pad, reduction="sum")


@pytest.mark.parametrize("tau", [0.3, 0.7, 0.9])
def test_expectile_loss_weights_over_and_under_estimates(tau):
    pred = torch.tensor([1.0, -2.0, 0.5, 3.0])
    target = torch.tensor([0.0, 1.0, 0.5, 1.0])
    # delta = pred - target = [1, -3, 0, 2]: over-estimates weigh tau, under-estimates 1 - tau.
    expected = [tau * 1.0, (1 - tau) * 9.0, 0.0, tau * 4.0]
    assert expectile_loss(pred, target, tau, reduction="none").tolist() == pytest.approx(expected)
    assert expectile_loss(pred, target, tau).item() == pytest.approx(sum(expected) / 4)
    with pytest.raises(ValueError, match="tau"):
        expectile_loss(pred, target, 1.0)


def test_rtg_discounts_the_window_and_drops_padded_steps():
    rewards = torch.tensor([[1.0, 2.0, 3.0, 4.0], [1.0, -1.0, 5.0, 7.0]])
    pad = torch.tensor([[False] * 4, [False, False, True, True]])
    g = 0.9
    rtg = rtg_from_rewards(rewards, g, pad)
    assert rtg.tolist() == pytest.approx([1 + 2 * g + 3 * g**2 + 4 * g**3, 1 - g])
    # horizon K is the window width; gamma 1 is the plain sum, gamma 0 the instant reward.
    assert rtg_from_rewards(rewards[:, :2], 1.0).tolist() == pytest.approx([3.0, 0.0])
    assert rtg_from_rewards(rewards, 0.0).tolist() == pytest.approx([1.0, 1.0])


def test_reward_weights_softplus_exp_none():
    rtg = torch.tensor([-2.0, 0.0, 1.5, 1000.0])
    assert reward_weights(rtg, "softplus").tolist() == pytest.approx(
        [math.log1p(math.exp(-2.0)), math.log(2.0), math.log1p(math.exp(1.5)), 1000.0]
    )
    exp = reward_weights(rtg, "exp")
    assert exp[:3].tolist() == pytest.approx([math.exp(-2.0), 1.0, math.exp(1.5)])
    assert exp[3].item() == pytest.approx(math.exp(EXP_WEIGHT_MAX_RTG)) and torch.isfinite(exp).all()
    assert reward_weights(rtg, "none").tolist() == [1.0, 1.0, 1.0, 1.0]
    assert not reward_weights(rtg.requires_grad_(), "softplus").requires_grad
    with pytest.raises(ValueError, match="unknown reward weight"):
        reward_weights(rtg, "linear")
