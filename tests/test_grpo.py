"""GRPO in place of stage 3 (paper Table 4, --policy.stage3_objective=grpo): the chunk reward, the
group advantages and the clipped objective with its KL term against hand computations; sampled
chunks follow the policy's own distribution; training moves the policy towards rewarded chunks."""

from __future__ import annotations

import math

import pytest
import torch

from lerobot_muvla.configuration_muvla import MUVLAConfig
from lerobot_muvla.model.losses import chunk_match_rewards, group_advantages, grpo_loss
from tests.test_policy import tiny_policy, train_batch


def test_chunk_reward_is_a_quarter_per_matching_action_and_padding_earns_nothing():
    targets = torch.tensor([[1, 1, 2, 0], [3, 3, 3, 3]])
    sampled = torch.tensor([[1, 2, 2, 0], [3, 3, 1, 3]])
    pad = torch.tensor([[False, False, False, True], [False] * 4])
    assert chunk_match_rewards(sampled, targets).tolist() == [0.75, 0.75]
    assert chunk_match_rewards(sampled, targets, pad).tolist() == [0.5, 0.75]
    assert chunk_match_rewards(targets, targets).tolist() == [1.0, 1.0]


def test_group_advantages_by_hand():
    rewards = torch.tensor([1.0, 0.5, 0.5, 0.0, 0.25, 0.25, 0.25, 0.25])
    adv = group_advantages(rewards, 4)
    std = math.sqrt(((0.5**2) * 2) / 3)  # group 1: mean 0.5, deviations 0.5, 0, 0, -0.5 (unbiased)
    torch.testing.assert_close(adv[:4], torch.tensor([0.5, 0.0, 0.0, -0.5]) / (std + 1e-6))
    assert adv[4:].tolist() == [0.0] * 4  # all equal: nothing to prefer
    with pytest.raises(ValueError, match="groups of 3"):
        group_advantages(rewards, 3)


def test_grpo_loss_by_hand():
    logp = torch.tensor([[-1.0, -0.5], [-2.0, -1.0]], requires_grad=True)
    old = torch.tensor([[-1.2, -0.5], [-1.0, -1.0]])
    ref = torch.tensor([[-1.0, -0.7], [-2.0, -1.5]])
    adv = torch.tensor([1.0, -1.0])
    pad = torch.tensor([[False, False], [False, True]])
    loss, info = grpo_loss(logp, old, ref, adv, pad, clip=0.2, kl_weight=0.1)
    # chunk 0: ratios e^0.2 = 1.221 (clipped to 1.2, A > 0 takes the min: 1.2) and 1 -> 1.2, 1.0;
    # KL: x = ref - logp = 0, -0.2 -> 0, e^-0.2 + 0.2 - 1. Chunk 1, step 0 only: ratio e^-1 = 0.368,
    # A = -1: min(-0.368, -0.8) = -0.8; KL 0.
    kl01 = math.exp(-0.2) + 0.2 - 1
    chunk0 = ((1.2 - 0.0) + (1.0 - 0.1 * kl01)) / 2
    chunk1 = -0.8
    assert float(loss.detach()) == pytest.approx(-(chunk0 + chunk1) / 2, rel=1e-6)
    assert info["kl"] == pytest.approx(kl01 / 3, rel=1e-5)
    assert info["clipped_share"] == pytest.approx(2 / 3)
    loss.backward()
    # Clipped terms carry no gradient; the unclipped one d/dlogp [r A - beta KL] at r = 1, x = -0.2.
    assert logp.grad[0, 0] == 0 and logp.grad[1, 0] == 0 and logp.grad[1, 1] == 0
    expected = -(1.0 - 0.1 * (1 - math.exp(-0.2))) / 2 / 2
    assert float(logp.grad[0, 1]) == pytest.approx(expected, rel=1e-5)


@pytest.mark.slow
def test_sampled_chunks_follow_the_policy_and_their_log_probs_are_its_own():
    policy = tiny_policy(stage="reward_amplification", stage3_objective="grpo", text_loss_weight=0.0)
    policy.eval()
    inputs = policy._model_inputs(train_batch(2))
    torch.manual_seed(0)
    actions, logp = policy.model.sample_chunks(inputs, temperature=1.0)
    assert actions.shape == (2, 4) and bool((logp <= 0).all())
    torch.testing.assert_close(logp, policy.model.chunk_log_probs(inputs, actions))
    # The first step's draws over many samples match the policy's first-step distribution.
    many = {k: v[torch.zeros(300, dtype=torch.long)] for k, v in inputs.items()}
    draws, _ = policy.model.sample_chunks(many, temperature=1.0)
    first = torch.log_softmax(
        policy.model.forward_actions(**inputs, actions=actions)["logits"][0, 0], -1
    ).exp()
    freq = torch.bincount(draws[:, 0], minlength=4).float() / 300
    assert (freq - first).abs().max() < 0.1  # 4 standard errors of 300 draws


@pytest.mark.slow
def test_grpo_training_moves_the_policy_towards_the_rewarded_chunks():
    """What GRPO optimises is the expected chunk reward: measured on 256 fresh draws per sample."""
    torch.manual_seed(0)
    policy = tiny_policy(
        stage="reward_amplification", stage3_objective="grpo", text_loss_weight=0.0, grpo_group_size=16
    )
    assert policy.model.reward_head is None  # GRPO has no use for F_reward
    batch = train_batch(2)
    inputs = policy._model_inputs(batch)
    targets, pad = policy._action_targets(batch)

    def expected_reward() -> float:
        many = torch.arange(2).repeat_interleave(256)
        draws, _ = policy.model.sample_chunks({k: v if v is None else v[many] for k, v in inputs.items()})
        return float(chunk_match_rewards(draws, targets[many], None if pad is None else pad[many]).mean())

    before = expected_reward()
    optimizer = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=3e-3)
    for _ in range(12):
        loss, info = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert expected_reward() > before + 0.05
    assert info["kl"] > 0  # the trained policy has moved away from the frozen stage-2 copy
    reference = policy._grpo_reference_network()
    assert not any(p.requires_grad for p in reference.parameters())
    assert not any(k.startswith("_grpo") for k in policy.state_dict())  # not saved in checkpoints


def test_unknown_objective_and_bad_group_are_named():
    with pytest.raises(ValueError, match="stage3_objective='ppo'"):
        MUVLAConfig(stage3_objective="ppo")
    with pytest.raises(ValueError, match="grpo_group_size=1"):
        MUVLAConfig(grpo_group_size=1)
