"""Stages 1 and 3 of MUVLAPolicy: the losses against hand computations, RTG windows, each stage's
freezing rules over optimizer steps, stage 2 -> 3 continuity, and clear errors. Tiny configs."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from lerobot_muvla.configuration_muvla import COT_IDS_KEY, DESCRIPTION_IDS_KEY, RGB_KEY, MUVLAConfig
from lerobot_muvla.model.losses import expectile_loss
from lerobot_muvla.model.network import PARTS
from lerobot_muvla.model.tokenizer import load_tokenizer
from lerobot_muvla.modeling_muvla import MUVLAPolicy
from tests.test_policy import tiny_policy, train_batch

TRAINED_BY_STAGE = {
    "map_understanding": {"map_encoder", "projector", "llm"},
    "behavior_cloning": {"qformer", "fusion", "projector", "llm", "action_head"},
    "reward_amplification": {"qformer", "fusion", "projector", "llm", "action_head", "reward_head"},
}


def stage_batch(b: int = 4, seed: int = 0) -> dict:
    """A batch with every stage's keys: CoT ids and a reward window on top of stage 2's."""
    batch = train_batch(b, seed)
    cot = load_tokenizer()(
        ["[template] Trajectory: I have taken 2 steps. Conclusion: no chair is seen yet."] * b,
        padding="max_length",
        max_length=24,
        return_tensors="pt",
    ).input_ids
    batch[COT_IDS_KEY] = cot[:, None].expand(b, 4, -1).clone()
    g = torch.Generator().manual_seed(seed + 1)
    batch["next.reward"] = torch.randn(b, 4, generator=g)
    pad = torch.zeros(b, 4, dtype=torch.bool)
    pad[-1, 1:] = True  # the episode ends after one step
    batch["next.reward_is_pad"] = pad
    return batch


def snapshot(policy: MUVLAPolicy) -> dict[str, dict[str, torch.Tensor]]:
    out = {}
    for part in PARTS:
        module = getattr(policy.model, part)
        if module is not None:
            out[part] = {k: v.detach().clone() for k, v in module.state_dict().items()}
    return out


def changed_parts(before: dict, after: dict) -> set[str]:
    return {
        part for part in before if any(not torch.equal(before[part][k], after[part][k]) for k in before[part])
    }


# ----------------------------------------------------------------------------- stage 1
def test_stage1_loss_is_the_mean_of_description_and_cot_text_losses():
    policy = tiny_policy(stage="map_understanding")
    batch = stage_batch()
    loss, info = policy.forward(batch)
    ids, mask = policy._instruction(batch)
    map_image = policy._map_image(batch)
    desc = policy.model.forward_text(
        map_image, ids, mask, *policy._text_target(batch, DESCRIPTION_IDS_KEY, "")
    )
    cot = policy.model.forward_text(
        map_image, *policy._cot_prompt(ids, mask), *policy._text_target(batch, COT_IDS_KEY, "")
    )
    torch.testing.assert_close(loss, (desc["loss"] + cot["loss"]) / 2)
    assert info["loss_description"] == pytest.approx(float(desc["loss"].detach()))
    assert info["loss_cot"] == pytest.approx(float(cot["loss"].detach()))
    # The CoT prompt is the instruction followed by <sep>: a different conditioning than D_t's.
    prompt, prompt_mask = policy._cot_prompt(ids, mask)
    assert (prompt[:, -1] == policy.model.sep_token_id).all() and prompt_mask[:, -1].all()


def test_stage1_switches_and_missing_text_columns():
    batch = stage_batch()
    only_desc = tiny_policy(stage="map_understanding", use_cot=False)
    _, info = only_desc.forward(batch)
    assert "loss_description" in info and "loss_cot" not in info
    del batch[COT_IDS_KEY]
    with pytest.raises(KeyError, match=r"observation\.text\.cot_ids.*use_cot=false"):
        tiny_policy(stage="map_understanding").forward(batch)
    with pytest.raises(ValueError, match="needs a text target"):
        tiny_policy(stage="map_understanding", use_cot=False, use_description=False)
    with pytest.raises(ValueError, match="needs the map"):
        tiny_policy(stage="map_understanding", use_map=False)


# ----------------------------------------------------------------------------- stage 3
def test_rtg_from_the_reward_window_with_gamma_horizon_and_end_padding():
    policy = tiny_policy(stage="reward_amplification", rtg_gamma=0.5)
    rewards = torch.tensor([[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0], [-1.0, 8.0, 8.0, 8.0]])
    pad = torch.tensor([[False] * 4, [False, False, True, True], [False, True, True, True]])
    rtg = policy.returns_to_go({"next.reward": rewards, "next.reward_is_pad": pad})
    torch.testing.assert_close(rtg, torch.tensor([1 + 1 + 0.75 + 0.5, 1 + 1.0, -1.0]))
    instant = tiny_policy(stage="reward_amplification", reward_type="instant")
    torch.testing.assert_close(instant.returns_to_go({"next.reward": rewards}), rewards[:, 0])
    with pytest.raises(ValueError, match=r"expected \(B, 4\)"):
        policy.returns_to_go({"next.reward": rewards[:, :2]})
    with pytest.raises(ValueError, match="non-finite"):
        policy.returns_to_go({"next.reward": torch.full((1, 4), float("nan"))})
    with pytest.raises(KeyError, match="next.reward"):
        policy.forward(train_batch())


@pytest.mark.parametrize("weighting", ["softplus", "none", "exp"])
def test_stage3_loss_matches_a_hand_computation(weighting):
    policy = tiny_policy(stage="reward_amplification", reward_weighting=weighting, text_loss_weight=0.0)
    batch = stage_batch()
    loss, info = policy.forward(batch)
    inputs = policy._model_inputs(batch)
    actions = batch["action"].long()
    out = policy.model.forward_actions(**inputs, actions=actions, action_pad=batch["action_is_pad"])
    # By hand: per-sample CE over each sample's valid steps, RTG over the unpadded window.
    ce = F.cross_entropy(out["logits"].flatten(0, 1), actions.flatten(), reduction="none").view(4, 4)
    valid = ~batch["action_is_pad"]
    per_sample = (ce * valid).sum(1) / valid.sum(1)
    gammas = torch.tensor([1.0, 0.9, 0.81, 0.729])
    rtg = (batch["next.reward"] * ~batch["next.reward_is_pad"] * gammas).sum(1)
    weight = {"softplus": torch.log1p(torch.exp(rtg)), "none": torch.ones(4), "exp": torch.exp(rtg)}[
        weighting
    ]
    delta = out["rtg"] - rtg
    expectile = (torch.where(delta < 0, 1 - 0.3, 0.3) * delta**2).mean()
    expected = (weight * per_sample).mean() + 0.5 * expectile
    torch.testing.assert_close(loss, expected)
    torch.testing.assert_close(expectile, expectile_loss(out["rtg"], rtg, 0.3))
    assert info["loss_rtg"] == pytest.approx(float(expectile), rel=1e-5)


def test_stage3_without_reward_head_is_weighted_bc_only():
    policy = tiny_policy(stage="reward_amplification", use_reward_head=False, text_loss_weight=0.0)
    assert policy.model.reward_head is None
    loss, info = policy.forward(stage_batch())
    assert "loss_rtg" not in info
    assert float(loss) == pytest.approx(info["loss_weighted_bc"], rel=1e-5)


# ----------------------------------------------------------------------------- freezing
@pytest.mark.parametrize("stage", list(TRAINED_BY_STAGE))
def test_each_stage_trains_exactly_its_parts(stage):
    policy = tiny_policy(stage=stage)
    policy.train()
    batch = stage_batch()
    before = snapshot(policy)
    optim = torch.optim.AdamW(policy.get_optim_params(), lr=1e-2)
    for _ in range(2):
        loss, _ = policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        for part in PARTS:
            module = getattr(policy.model, part)
            if module is not None and part not in TRAINED_BY_STAGE[stage]:
                assert all(p.grad is None for p in module.parameters()), f"{part} got a gradient in {stage}"
        optim.step()
    assert changed_parts(before, snapshot(policy)) == TRAINED_BY_STAGE[stage]
    assert (policy.model.reward_head is not None) == (stage == "reward_amplification")


def test_stage2_checkpoint_loaded_for_stage3_reproduces_its_actions(tmp_path):
    stage2 = tiny_policy(stage="behavior_cloning")
    stage2.save_pretrained(tmp_path)
    batch = stage_batch()
    config = MUVLAConfig.from_pretrained(tmp_path)
    config.stage = "reward_amplification"
    stage3 = MUVLAPolicy.from_pretrained(tmp_path, config=config)
    assert stage3.model.reward_head is not None
    torch.testing.assert_close(stage3.predict_action_chunk(batch), stage2.predict_action_chunk(batch))
    for part in PARTS[:-1]:
        a, b = getattr(stage2.model, part).state_dict(), getattr(stage3.model, part).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a), part


def test_stage3_reward_type_must_match_the_dataset(tmp_path):
    import json
    from types import SimpleNamespace

    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "muvla.json").write_text(json.dumps({"reward": {"next.reward": "progress4"}}))
    meta = SimpleNamespace(root=tmp_path)
    from tests.test_policy import tiny_config

    with pytest.raises(ValueError, match=r"reward_type='instant'.*holds 'progress4'.*--reward instant"):
        MUVLAPolicy(tiny_config(stage="reward_amplification", reward_type="instant"), dataset_meta=meta)
    MUVLAPolicy(tiny_config(stage="reward_amplification"), dataset_meta=meta)


# ----------------------------------------------------------------------------- frozen-feature caches
@pytest.mark.parametrize("stage", ["behavior_cloning", "reward_amplification", "map_understanding"])
def test_feature_caches_give_the_same_loss_and_gradients(stage):
    """Cached E_obs / E_map outputs (keyed by the dataset index) change nothing but the speed."""
    batch = stage_batch()
    index = torch.tensor([10, 11, 12, 40])  # sample 0 is an episode start (padded history)
    # A dataset frame has one image, whichever sample and slot it appears in (frames 10..12 recur).
    bank = torch.rand(64, 3, 64, 64, generator=torch.Generator().manual_seed(5))
    frames = index[:, None] - 3 + torch.arange(4)
    frames[0, :3] = 10  # LeRobot repeats the first frame in the padded slots
    batch[RGB_KEY] = bank[frames]
    batch["index"] = index
    plain = tiny_policy(stage=stage, feature_cache_mb=0)
    cached = tiny_policy(stage=stage)
    plain.train(), cached.train()
    for _ in range(2):  # the second pass reads everything from the caches
        losses = []
        for policy in (plain, cached):
            policy.zero_grad()
            loss, _ = policy.forward(batch)
            loss.backward()
            losses.append(loss)
        torch.testing.assert_close(losses[0], losses[1])
        for (name, a), b in zip(plain.named_parameters(), cached.parameters(), strict=True):
            if a.grad is not None:
                torch.testing.assert_close(a.grad, b.grad, msg=name)
    if stage == "map_understanding":  # map-only text: E_obs does not run, E_map trains (never cached)
        assert cached._feature_caches is None
        return
    assert len(cached._feature_caches["map"]) == 4 and cached._feature_caches["map"].hits == 4
    obs = cached._feature_caches["obs"]
    # 13 unpadded slots hold 9 distinct frames: 10 | 8 9 10 11 | 9 10 11 12 | 37 38 39 40
    assert len(obs) == 9 and obs.misses == 9 and obs.hits == 13 - 9 + 13


def test_feature_cache_evicts_least_recently_used():
    from lerobot_muvla.model.feature_cache import FrozenFeatureCache

    cache = FrozenFeatureCache(max_bytes=3 * 16)  # three float32 vectors of 4
    calls = []

    def encode(pos):
        calls.append(list(pos))
        return torch.ones(len(pos), 4)

    cache.lookup([1, 2, 3], encode)
    cache.lookup([1], encode)  # 1 becomes the most recent
    cache.lookup([4], encode)  # evicts 2
    cache.lookup([1, 2], encode)
    assert calls == [[0, 1, 2], [0], [1]] and cache.bytes <= 48 and len(cache) == 3


def test_feature_cache_serves_hits_that_new_entries_evict():
    from lerobot_muvla.model.feature_cache import FrozenFeatureCache

    cache = FrozenFeatureCache(max_bytes=16)  # room for one vector of 4 float32
    cache.lookup([1], lambda pos: torch.full((len(pos), 4), 1.0))
    out = cache.lookup([1, 2], lambda pos: torch.full((len(pos), 4), 2.0))
    assert out[:, 0].tolist() == [1.0, 2.0] and len(cache) == 1
