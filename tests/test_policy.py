"""MUVLAPolicy (stage 2; stages 1 and 3 in test_policy_stages.py) and its processors: shapes, the BC loss, freezing, save/load, clear errors,
overfitting, and the online map emptied at a new episode. Tiny configs on 64x64 images."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from lerobot.configs import FeatureType, PolicyFeature

import lerobot_muvla.lerobot_plugin  # noqa: F401  (registers muvla with LeRobot)
from lerobot_muvla.configuration_muvla import MAP_KEY, RGB_KEY, STATE_KEY, MUVLAConfig
from lerobot_muvla.model.tokenizer import load_tokenizer
from lerobot_muvla.modeling_muvla import MUVLAPolicy
from tests.model_helpers import TINY_FIELDS

TINY = dict(TINY_FIELDS, device="cpu")


def tiny_config(with_map: bool = True, **overrides) -> MUVLAConfig:
    inputs = {
        RGB_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64)),
        STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(3,)),
    }
    if with_map:
        inputs[MAP_KEY] = PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64))
    outputs = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(1,))}
    return MUVLAConfig(**{**TINY, **overrides}, input_features=inputs, output_features=outputs)


def tiny_policy(seed: int = 0, **overrides) -> MUVLAPolicy:
    torch.manual_seed(seed)
    return MUVLAPolicy(tiny_config(**overrides))


GOALS = ["Find a chair.", "Find a tv monitor.", "Find a bed.", "Find a sofa."]


def train_batch(b: int = 4, seed: int = 0) -> dict:
    """A stage-2 batch as the pre-processor hands it over (history, chunks, pads, token ids)."""
    g = torch.Generator().manual_seed(seed)
    tok = load_tokenizer()
    ins = tok([GOALS[i % 4] for i in range(b)], padding="max_length", max_length=16, return_tensors="pt")
    desc = tok(
        ["ahead: a chair 2 m away ; left: unexplored"] * b,
        padding="max_length",
        max_length=24,
        return_tensors="pt",
    ).input_ids
    rgb_pad = torch.zeros(b, 4, dtype=torch.bool)
    rgb_pad[0, :3] = True  # an episode start
    act_pad = torch.zeros(b, 4, dtype=torch.bool)
    act_pad[-1, 1:] = True  # an episode end: [stop, pad, pad, pad]
    actions = torch.randint(0, 4, (b, 4), generator=g).float()
    actions[-1, 0] = 0
    return {
        RGB_KEY: torch.rand(b, 4, 3, 64, 64, generator=g),
        f"{RGB_KEY}_is_pad": rgb_pad,
        MAP_KEY: torch.rand(b, 4, 3, 64, 64, generator=g),
        "observation.language.tokens": ins.input_ids,
        "observation.language.attention_mask": ins.attention_mask.bool(),
        "observation.text.description_ids": desc[:, None].expand(b, 4, -1).clone(),
        "action": actions,
        "action_is_pad": act_pad,
    }


def inference_obs(batch: dict, t: int) -> dict:
    """The current frame only, as lerobot-eval passes it after the pre-processor."""
    return {
        RGB_KEY: batch[RGB_KEY][:, t],
        MAP_KEY: batch[MAP_KEY][:, t],
        "observation.language.tokens": batch["observation.language.tokens"],
        "observation.language.attention_mask": batch["observation.language.attention_mask"],
    }


def test_shapes_and_action_queue():
    policy = tiny_policy()
    batch = train_batch(4)
    loss, info = policy.forward(batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    assert {"loss_bc", "action_accuracy", "loss_text", "text_token_accuracy"} <= set(info)
    assert all(isinstance(v, float) for v in info.values())
    assert 0.0 <= info["action_accuracy"] <= 1.0
    chunk = policy.predict_action_chunk(batch)
    assert chunk.shape == (4, 4, 1) and chunk.dtype == torch.float32
    assert set(chunk.unique().tolist()) <= {0.0, 1.0, 2.0, 3.0}

    policy.reset()
    calls = []
    generate = policy.model.generate_actions
    policy.model.generate_actions = lambda **kw: calls.append(kw) or generate(**kw)
    actions = [policy.select_action(inference_obs(batch, t % 4)) for t in range(6)]
    assert all(a.shape == (4, 1) and a.dtype == torch.float32 for a in actions)
    assert len(calls) == 2  # a new chunk every n_action_steps = 4 calls
    # The policy's own history: first decision has no past frames, the second has all three.
    assert calls[0]["history_pad"].all() and not calls[1]["history_pad"].any()
    # History arrives as E_obs tokens, each frame encoded once: t-1 of the 2nd decision is frame 3.
    expected = policy.model.encode_frames(batch[RGB_KEY][:, 3])
    torch.testing.assert_close(calls[1]["rgb_history"].tokens[:, -1], expected)
    policy.reset()
    assert len(policy._frames) == 0 and len(policy._action_queue) == 0


def test_cached_frame_tokens_decide_exactly_as_raw_frames():
    """select_action's per-frame E_obs tokens give the same chunk as encoding the images again."""
    policy = tiny_policy()
    batch = train_batch(4, seed=3)
    policy.reset()
    cached = []
    generate = policy.model.generate_actions
    policy.model.generate_actions = lambda **kw: cached.append(generate(**kw)) or cached[-1]
    for t in range(4):
        policy._action_queue.clear()
        policy.select_action(inference_obs(batch, t))
    policy.model.generate_actions = generate
    # The same decision at t = 3 from images: three real history frames, none padded.
    inputs = policy._model_inputs(batch)
    assert not inputs["history_pad"][1:].any()
    raw = generate(**{**inputs, "history_pad": torch.zeros_like(inputs["history_pad"])})
    torch.testing.assert_close(cached[-1], raw)
    tokens = policy._inference_inputs(inference_obs(batch, 3))
    pooled = policy.model.encode_observations(tokens["rgb_history"], tokens["history_pad"], tokens["rgb"])
    direct = policy.model.encode_observations(
        inputs["rgb_history"], torch.zeros_like(inputs["history_pad"]), inputs["rgb"]
    )
    torch.testing.assert_close(pooled, direct)


def test_bc_loss_matches_hand_computed_cross_entropy():
    policy = tiny_policy(text_loss_weight=0.0)
    batch = train_batch(3, seed=1)
    loss, info = policy.forward(batch)
    assert "loss_text" not in info
    out = policy.model.forward_actions(
        **policy._model_inputs(batch), actions=batch["action"].long(), action_pad=batch["action_is_pad"]
    )
    logp = F.log_softmax(out["logits"].double(), dim=-1)
    per_sample = []
    for i in range(3):
        valid = [k for k in range(4) if not batch["action_is_pad"][i, k]]
        nll = [-logp[i, k, int(batch["action"][i, k])] for k in valid]
        per_sample.append(sum(nll) / len(nll))
    expected = sum(per_sample) / 3
    assert abs(loss.item() - expected.item()) < 1e-5
    assert abs(info["loss_bc"] - expected.item()) < 1e-5
    # Text weight on: the total grows by exactly w * L_text.
    policy.config.text_loss_weight = 0.5
    loss2, info2 = policy.forward(batch)
    assert abs(loss2.item() - (expected.item() + 0.5 * info2["loss_text"])) < 1e-4


def test_frozen_parts_get_no_gradient_and_do_not_change():
    policy = tiny_policy()
    policy.train()
    frozen = {
        n: p.detach().clone()
        for n, p in policy.named_parameters()
        if n.startswith(("model.obs_encoder.", "model.map_encoder."))
    }
    buffers = {n: b.clone() for n, b in policy.named_buffers() if n.startswith("model.obs_encoder.")}
    trained = {n: p.detach().clone() for n, p in policy.named_parameters() if n.startswith("model.qformer.")}
    assert frozen and trained and buffers
    names = {n for n, p in policy.named_parameters() if p.requires_grad}
    assert not any(n.startswith(("model.obs_encoder.", "model.map_encoder.")) for n in names)
    assert any(n.startswith("model.llm.") for n in names) and any(
        n.startswith("model.action_head.") for n in names
    )
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    for step in range(3):
        loss, _ = policy.forward(train_batch(4, seed=step))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    params = dict(policy.named_parameters())
    for n, before in frozen.items():
        assert params[n].grad is None, n
        assert torch.equal(params[n], before), n
    bufs = dict(policy.named_buffers())
    for n, before in buffers.items():  # BatchNorm running stats: frozen parts stay in eval mode
        assert torch.equal(bufs[n], before), n
    assert any(not torch.equal(params[n], before) for n, before in trained.items())


def _weights_digest(policy) -> str:
    """A hash of every parameter and buffer, bit for bit: what a save/load must keep exactly."""
    import hashlib

    digest = hashlib.sha256()
    for name, tensor in sorted(policy.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def test_save_load_fresh_process_gives_identical_actions(tmp_path):
    """Weights come back bit-identical in a new process and act the same. The logits are compared
    with a float32 tolerance: a child process may pick other matmul kernels (thread count, CPU
    dispatch), which moves the last bits (seen: 3.7e-8) without changing what is computed."""
    policy = tiny_policy(seed=3)
    policy.eval()
    batch = train_batch(2, seed=2)
    torch.save(batch, tmp_path / "batch.pt")
    _, logits = policy.model.generate_actions(**policy._model_inputs(batch), return_logits=True)
    policy.reset()
    actions = [policy.select_action(inference_obs(batch, t)).tolist() for t in range(4)]
    policy.save_pretrained(tmp_path / "ckpt")
    torch.save(logits, tmp_path / "logits.pt")
    code = f"""
import json, torch
torch.set_num_threads({torch.get_num_threads()})
import lerobot_muvla.lerobot_plugin
from lerobot_muvla.modeling_muvla import MUVLAPolicy
from tests.test_policy import _weights_digest, inference_obs
policy = MUVLAPolicy.from_pretrained({str(tmp_path / "ckpt")!r})
batch = torch.load({str(tmp_path / "batch.pt")!r})
_, logits = policy.model.generate_actions(**policy._model_inputs(batch), return_logits=True)
ref = torch.load({str(tmp_path / "logits.pt")!r})
policy.reset()
actions = [policy.select_action(inference_obs(batch, t)).tolist() for t in range(4)]
print(json.dumps({{"max_diff": (logits - ref).abs().max().item(), "actions": actions,
                  "digest": _weights_digest(policy)}}))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["digest"] == _weights_digest(policy)
    assert result["max_diff"] <= 1e-5 * max(1.0, logits.abs().max().item())
    assert result["actions"] == actions


def test_other_policy_checkpoint_fails_clearly(tmp_path):
    from lerobot.policies.act.configuration_act import ACTConfig

    ACTConfig()._save_pretrained(tmp_path)
    with pytest.raises(TypeError, match=r"MUVLAConfig.*'act'"):
        MUVLAPolicy.from_pretrained(tmp_path)


def test_dataset_without_map_fails_clearly():
    with pytest.raises(ValueError, match=r"observation\.images\.map"):
        MUVLAPolicy(tiny_config(with_map=False))
    # The "map input off" ablation does not need it.
    policy = MUVLAPolicy(tiny_config(with_map=False, use_map=False))
    assert "map_encoder" not in policy.model.parameter_counts()
    with pytest.raises(ValueError, match="unknown"):
        tiny_config(stage="stage2")


def test_checkpoint_missing_weights_fails_clearly(tmp_path):
    tiny_policy().save_pretrained(tmp_path / "small")
    cfg = tiny_config(llm_layers=3)
    with pytest.raises(RuntimeError, match="missing"):
        MUVLAPolicy.from_pretrained(tmp_path / "small", config=cfg)


def test_overfits_a_handful_of_samples():
    policy = tiny_policy(seed=0, text_loss_weight=0.0, optimizer_lr=2e-3)
    policy.train()
    batch = train_batch(8, seed=5)
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=2e-3)
    first = None
    for _ in range(60):
        loss, info = policy.forward(batch)
        first = first if first is not None else info["loss_bc"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    _, info = policy.forward(batch)
    assert info["action_accuracy"] == 1.0, info
    assert info["loss_bc"] < 0.1 * first
    policy.eval()
    chunk = policy.predict_action_chunk(batch)[..., 0]
    valid = ~batch["action_is_pad"]
    assert torch.equal(chunk[valid], batch["action"][valid])


def test_online_map_is_empty_at_a_new_episode():
    from lerobot.envs.utils import preprocess_observation

    from lerobot_muvla.data.mapstream import MapConfig, MapStream
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.processor_muvla import make_muvla_pre_post_processors
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    cfg = tiny_config()
    policy = MUVLAPolicy(cfg)
    pre, _ = make_muvla_pre_post_processors(cfg)
    env = ObjectNavEnv(episodes=load_episodes(pinned_episode_file("val"))[:3])

    def step_obs(obs):
        batched = {
            k: ({kk: vv[None] for kk, vv in v.items()} if isinstance(v, dict) else v[None])
            for k, v in obs.items()
        }
        o = preprocess_observation(batched)
        o["task"] = [env.task_description()]
        return o

    def fresh_map(obs):
        stream = MapStream(MapConfig.from_dict(cfg.map_settings()))
        return stream.update(obs["depth"][None], obs["semantic"][None], obs["agent_pos"][None])[0]

    policy.reset()
    obs, _ = env.reset(seed=0)
    first = pre(step_obs(obs))[MAP_KEY]
    assert first.shape == (1, 3, 64, 64)
    for action in [2, 2, 2, 1, 1, 3, 3, 3, 3]:
        obs, *_ = env.step(action)
        last = pre(step_obs(obs))[MAP_KEY]
    assert (last != first).float().mean() > 0.02  # the map grew during the episode

    # Without a reset the next episode's first frame is drawn onto the old map (the control)...
    obs, _ = env.reset(seed=1)
    expected = torch.from_numpy(fresh_map(obs)).permute(2, 0, 1).float() / 255.0
    stale = pre(step_obs(obs))[MAP_KEY][0]
    assert not torch.equal(stale, expected)
    # ...with policy.reset() (what lerobot-eval calls at each rollout) it starts from an empty map.
    policy.reset()
    obs, _ = env.reset(seed=1)
    new = pre(step_obs(obs))[MAP_KEY][0]
    assert torch.equal(new, expected)
    step = next(s for s in pre.steps if type(s).__name__ == "MUVLAOnlineMapStep")
    assert step.frames_since_reset == [1]
    assert np.isclose(float(obs["agent_pos"].sum()), 0.0)


def test_online_map_keeps_one_map_per_env():
    """Two envs in one batch: each row's map is that env's own (as two separate MapStreams draw it)."""
    from lerobot.envs.utils import preprocess_observation

    from lerobot_muvla.data.mapstream import MapConfig, MapStream
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.processor_muvla import make_muvla_pre_post_processors
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    cfg = tiny_config()
    MUVLAPolicy(cfg).reset()
    pre, _ = make_muvla_pre_post_processors(cfg)
    episodes = load_episodes(pinned_episode_file("val"))
    envs = [ObjectNavEnv(episodes=episodes[:1]), ObjectNavEnv(episodes=episodes[10:11])]
    streams = [MapStream(MapConfig.from_dict(cfg.map_settings())) for _ in envs]
    obs = [env.reset(seed=0)[0] for env in envs]
    for t, action in enumerate([1, 2, 1, 3, 1]):
        batch = preprocess_observation(
            {
                "pixels": {"rgb": np.stack([o["pixels"]["rgb"] for o in obs])},
                **{k: np.stack([o[k] for o in obs]) for k in ("depth", "semantic", "agent_pos")},
            }
        )
        maps = pre({**batch, "task": [e.task_description() for e in envs]})[MAP_KEY]
        assert maps.shape == (2, 3, 64, 64)
        for i, (o, s) in enumerate(zip(obs, streams, strict=True)):
            ref = s.update(o["depth"][None], o["semantic"][None], o["agent_pos"][None])[0]
            assert torch.equal(maps[i], torch.from_numpy(ref).permute(2, 0, 1).float() / 255.0), (t, i)
        obs = [env.step(action)[0] for env in envs]
    assert not torch.equal(maps[0], maps[1])


def test_config_round_trip_keeps_map_settings(tmp_path):
    from lerobot.configs import PreTrainedConfig

    cfg = tiny_config()
    cfg.set_map_settings({"map_size": 480, "crop_m": 6.0})
    cfg._save_pretrained(tmp_path)
    loaded = PreTrainedConfig.from_pretrained(tmp_path)
    assert isinstance(loaded, MUVLAConfig)
    assert loaded.map_settings() == cfg.map_settings() and loaded.map_size == 480
    assert loaded.observation_delta_indices == [-3, -2, -1, 0] and loaded.action_delta_indices == [0, 1, 2, 3]
    assert loaded.reward_delta_indices is None
    assert tiny_config(stage="reward_amplification", rtg_horizon=5).reward_delta_indices == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="unknown map settings"):
        cfg.set_map_settings({"map_sz": 3})
    with pytest.raises(KeyError, match="cot_ids"):  # a stage-2 batch cannot train stage 1
        tiny_policy(stage="map_understanding").forward(train_batch(2))


def test_muvla_eval_checkpoint_errors_name_the_path(tmp_path, capsys):
    from lerobot_muvla.eval.cli import main

    assert main(["--checkpoint", str(tmp_path / "nope"), "--episodes", "1", "--json"]) == 2
    assert "no policy checkpoint at" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--checkpoint", str(tmp_path), "--agent", "random"])  # one or the other


def test_policy_overrides_like_lerobot_eval(capsys):
    from lerobot_muvla.eval.cli import main, split_policy_overrides
    from lerobot_muvla.eval.policy_agent import apply_overrides

    rest, over = split_policy_overrides(
        ["--split", "val", "--policy.action_temperature=0.7", "--policy.use_map", "false"]
    )
    assert rest == ["--split", "val"] and over == {"action_temperature": "0.7", "use_map": "false"}
    cfg = tiny_config()
    apply_overrides(cfg, {"action_temperature": "0.7", "n_action_steps": "2", "use_map": "false"})
    assert (cfg.action_temperature, cfg.n_action_steps, cfg.use_map) == (0.7, 2, False)
    with pytest.raises(ValueError, match="no field 'temprature'"):
        apply_overrides(cfg, {"temprature": "1"})
    with pytest.raises(ValueError, match=r"--policy.n_action_steps='two': expected a int"):
        apply_overrides(cfg, {"n_action_steps": "two"})
    with pytest.raises(ValueError, match="action_temperature must be a finite number >= 0"):
        apply_overrides(cfg, {"action_temperature": "-1"})
    assert cfg.action_temperature == 0.7  # a refused override changes nothing
    apply_overrides(cfg, {"stop_threshold": "0.8"})
    assert cfg.stop_threshold == 0.8
    with pytest.raises(ValueError, match=r"stop_threshold must lie in \[0, 1\].*got 1.5"):
        apply_overrides(cfg, {"stop_threshold": "1.5"})
    with pytest.raises(SystemExit):
        main(["--agent", "fbe", "--policy.action_temperature=1"])  # overrides need a checkpoint
    assert "needs --checkpoint" in capsys.readouterr().err


def test_sampling_policy_still_stops_greedily_and_moves_vary():
    policy = tiny_policy(seed=0, action_temperature=1.0)
    policy.eval()
    batch = train_batch(2)
    obs = inference_obs(batch, 3)
    torch.manual_seed(0)
    chunks = torch.cat([policy.predict_action_chunk(obs).squeeze(-1) for _ in range(20)])
    greedy = tiny_policy(seed=0).predict_action_chunk(obs).squeeze(-1)
    assert len(set(map(tuple, chunks.tolist()))) > 1  # the same frame, different chunks
    first_stop = greedy[:, 0] == 0
    assert torch.equal(chunks.view(20, 2, 4)[:, :, 0][:, first_stop], torch.zeros(20, int(first_stop.sum())))


def test_history_only_frames_get_no_action_loss():
    """A stop clip's leading frames (augment.history_only) train nothing: the loss equals the loss
    with their whole chunk padded, and changing their actions changes nothing."""
    from lerobot_muvla.configuration_muvla import HISTORY_ONLY_KEY

    policy = tiny_policy(seed=0, text_loss_weight=0.0)
    batch = train_batch(4)
    flags = torch.tensor([[False], [True], [False], [False]])
    padded = dict(batch, action_is_pad=batch["action_is_pad"] | flags)
    marked = dict(batch, **{HISTORY_ONLY_KEY: flags})
    other = dict(marked, action=batch["action"].clone())
    other["action"][1] = (other["action"][1] + 1) % 4
    losses = [policy.forward(b)[0] for b in (padded, marked, other)]
    assert torch.allclose(losses[0], losses[1]) and torch.allclose(losses[1], losses[2])
    assert not torch.allclose(losses[1], policy.forward(batch)[0])


def test_policy_inherits_the_network_settings_and_agrees_with_the_map_config():
    """The network's sizes are defined once (NetworkSettings) and inherited by the policy config: no
    field is redefined in MUVLAConfig's body, every one reaches the network, and a flag set on the
    policy is the network's. The map settings are the policy's map_* fields, one name rule."""
    import dataclasses

    from lerobot_muvla.configuration_muvla import _map_fields
    from lerobot_muvla.data.mapstream import MapConfig
    from lerobot_muvla.model.network import MUVLANetworkConfig
    from lerobot_muvla.model.settings import NetworkSettings

    shared = {f.name for f in dataclasses.fields(NetworkSettings)}
    assert len(shared) >= 30
    assert not shared & set(MUVLAConfig.__annotations__), "MUVLAConfig redefines a NetworkSettings field"
    network = MUVLANetworkConfig(**MUVLAConfig().network_kwargs())
    assert dataclasses.asdict(network) == dataclasses.asdict(MUVLANetworkConfig())
    changed = MUVLAConfig(map_layers=2, llm_hidden_size=128, stage="reward_amplification").network_kwargs()
    assert (changed["map_layers"], changed["llm_hidden_size"], changed["with_reward_head"]) == (2, 128, True)
    policy, map_config = MUVLAConfig(), MapConfig()
    fields = _map_fields()
    assert set(fields) == {f.name for f in dataclasses.fields(MapConfig)}
    assert policy.map_settings() == dataclasses.asdict(map_config)
    moved = MUVLAConfig()
    moved.set_map_settings(
        {**dataclasses.asdict(map_config), "crop_m": 12.0, "mark_goal": True, "crop_max_m": 24.0}
    )
    assert moved.map_crop_m == 12.0 and moved.map_mark_goal is True and moved.map_crop_max_m == 24.0
    assert MapConfig.from_dict(moved.map_settings()).crop_max_m == 24.0  # what the online map step builds
