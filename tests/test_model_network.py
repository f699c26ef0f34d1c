"""MUVLANetwork end to end: the action/text sequences, masking, stages, overfitting, LLM loading."""

import pytest
import torch
import torch.nn.functional as F
from transformers import AutoModelForCausalLM, LlamaConfig

from lerobot_muvla.model.network import PARTS, MUVLANetwork, MUVLANetworkConfig
from lerobot_muvla.model.tokenizer import decode_text, load_tokenizer
from tests.model_helpers import instructions, random_batch, tiny_config, tiny_network, torch_threads


@pytest.fixture(autouse=True)
def _one_thread():
    with torch_threads(1):
        yield


def _actions(batch: int, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    actions = torch.randint(0, 4, (batch, 4), generator=g)
    pad = torch.zeros(batch, 4, dtype=torch.bool)
    pad[-1, 2:] = True  # an episode end
    return actions, pad


def test_default_network_shapes_and_parameter_prefixes():
    torch.manual_seed(0)
    net = MUVLANetwork(MUVLANetworkConfig(obs_encoder_weights=None, with_reward_head=True))
    batch = random_batch(net.cfg, 2)
    actions, pad = _actions(2)
    out = net.forward_actions(**batch, actions=actions, action_pad=pad)
    assert out["logits"].shape == (2, 4, 4) and out["loss_per_sample"].shape == (2,)
    assert out["pooled"].shape == (2, 256) and out["rtg"].shape == (2,)
    assert net.multimodal_tokens(batch["map_image"]).shape == (2, 64, 256)  # stage-1 route: map patches
    fused = net.multimodal_tokens(
        batch["map_image"], batch["rgb_history"], batch["history_pad"], batch["rgb"]
    )
    assert fused.shape == (2, 8 + 16, 256)  # 8 Q-Former queries + the pooled 4x4 current grid
    prefixes = {name.split(".")[0] for name, _ in net.named_parameters()}
    assert prefixes == set(PARTS)


def test_teacher_forced_loss_matches_a_hand_computed_cross_entropy():
    net = tiny_network().eval()
    batch = random_batch(net.cfg, 3)
    actions, pad = _actions(3)
    out = net.forward_actions(**batch, actions=actions, action_pad=pad)
    logp = F.log_softmax(out["logits"], dim=-1)
    for b in range(3):
        valid = [k for k in range(4) if not pad[b, k]]
        expected = -sum(logp[b, k, actions[b, k]] for k in valid) / len(valid)
        assert out["loss_per_sample"][b].item() == pytest.approx(expected.item(), rel=1e-5)
    assert out["loss"].item() == pytest.approx(out["loss_per_sample"].mean().item(), rel=1e-6)
    hits = (out["logits"].argmax(-1) == actions)[~pad].float().mean()
    assert out["accuracy"].item() == pytest.approx(hits.item())


def test_action_positions_see_only_earlier_actions():
    net = tiny_network().eval()
    batch = random_batch(net.cfg, 2)
    actions, _ = _actions(2)
    base = net.forward_actions(**batch, actions=actions)["logits"]
    last_changed = actions.clone()
    last_changed[:, 3] = (last_changed[:, 3] + 1) % 4
    assert torch.allclose(net.forward_actions(**batch, actions=last_changed)["logits"], base, atol=1e-6)
    first_changed = actions.clone()
    first_changed[:, 0] = (first_changed[:, 0] + 1) % 4
    logits = net.forward_actions(**batch, actions=first_changed)["logits"]
    assert torch.allclose(logits[:, 0], base[:, 0], atol=1e-6)
    assert not torch.allclose(logits[:, 1:], base[:, 1:], atol=1e-4)


def test_greedy_decoding_with_cache_agrees_with_teacher_forcing_and_batching():
    net = tiny_network().eval()
    batch = random_batch(net.cfg, 4)  # four instruction lengths: packing + left padding at work
    actions, logits = net.generate_actions(**batch, return_logits=True)
    assert actions.shape == (4, 4) and actions.dtype == torch.long
    forced = net.forward_actions(**batch, actions=actions)["logits"]
    assert torch.allclose(logits, forced, atol=1e-5)
    for b in range(4):
        one = {k: v[b : b + 1] for k, v in batch.items()}
        length = int(one["instruction_mask"].sum())
        one["instruction_ids"], one["instruction_mask"] = one["instruction_ids"][:, :length], None
        single_actions, single_logits = net.generate_actions(**one, return_logits=True)
        assert torch.equal(single_actions[0], actions[b])
        assert torch.allclose(single_logits[0], logits[b], atol=1e-5)


def _count_llm_calls(net) -> list:
    calls: list = []
    net.llm.base_model.register_forward_pre_hook(lambda *_args, **_kw: calls.append(1))
    return calls


def test_a_repeated_action_chunk_decodes_in_two_llm_calls():
    net = tiny_network().eval()
    with torch.no_grad():
        net.action_head.out.bias.copy_(torch.tensor([0.0, 0.0, 30.0, 0.0]))  # always turn_left
    calls = _count_llm_calls(net)
    assert net.generate_actions(**random_batch(net.cfg, 3)).tolist() == [[2, 2, 2, 2]] * 3
    assert len(calls) == 2


def test_a_chunk_repeating_the_guess_decodes_in_one_llm_call():
    net = tiny_network().eval()
    batch = random_batch(net.cfg, 3)
    calls = _count_llm_calls(net)
    with torch.no_grad():
        net.action_head.out.bias.copy_(torch.tensor([0.0, 30.0, 0.0, 0.0]))  # always move_forward
    assert net.generate_actions(**batch).tolist() == [[1, 1, 1, 1]] * 3  # the default guess
    assert len(calls) == 1
    with torch.no_grad():
        net.action_head.out.bias.copy_(torch.tensor([0.0, 0.0, 30.0, 0.0]))  # always turn_left
    calls.clear()
    assert net.generate_actions(**batch, guess=torch.full((3,), 2)).tolist() == [[2, 2, 2, 2]] * 3
    assert len(calls) == 1
    with pytest.raises(ValueError, match="guess"):
        net.generate_actions(**batch, guess=torch.full((2,), 2))


def test_padded_history_frames_do_not_matter():
    net = tiny_network().eval()
    batch = random_batch(net.cfg, 2)  # sample 0: no history; sample 1: only t-1
    actions, _ = _actions(2)
    base = net.forward_actions(**batch, actions=actions)
    changed = dict(batch, rgb_history=batch["rgb_history"].clone())
    changed["rgb_history"][batch["history_pad"]] = torch.rand_like(
        changed["rgb_history"][batch["history_pad"]]
    )
    out = net.forward_actions(**changed, actions=actions)
    assert torch.isfinite(out["logits"]).all()
    assert torch.allclose(out["logits"], base["logits"], atol=1e-5)
    # A real (unpadded) frame does matter.
    changed["rgb_history"][1, 2] = torch.rand_like(changed["rgb_history"][1, 2])
    assert not torch.allclose(
        net.forward_actions(**changed, actions=actions)["logits"][1], base["logits"][1], atol=1e-4
    )


def test_map_input_off_ignores_the_map():
    net = tiny_network(use_map=False).eval()
    assert net.map_encoder is None
    names = [name for name, _ in net.named_parameters()]
    assert not any(n.startswith("map_encoder") or (n.startswith("fusion") and "cross" in n) for n in names)
    batch = random_batch(net.cfg, 2)
    actions, _ = _actions(2)
    base = net.forward_actions(**batch, actions=actions)["logits"]
    other = net.forward_actions(**dict(batch, map_image=torch.rand_like(batch["map_image"])), actions=actions)
    assert torch.equal(other["logits"], base)
    assert torch.equal(net.forward_actions(**dict(batch, map_image=None), actions=actions)["logits"], base)
    with pytest.raises(ValueError, match="use_map is False"):
        net.set_stage("map_understanding")
    # With the map on, the map does matter.
    with_map = tiny_network().eval()
    logits = with_map.forward_actions(**batch, actions=actions)["logits"]
    changed = with_map.forward_actions(
        **dict(batch, map_image=torch.rand_like(batch["map_image"])), actions=actions
    )
    assert not torch.allclose(changed["logits"], logits, atol=1e-4)


@pytest.mark.parametrize("stage", ["map_understanding", "behavior_cloning", "reward_amplification"])
def test_frozen_parts_get_no_gradient_and_do_not_change(stage):
    net = tiny_network(with_reward_head=True)
    net.set_stage(stage)
    net.train()
    trainable = set(net.trainable_parts(stage))
    frozen = set(PARTS) - trainable
    assert "obs_encoder" in frozen and ("map_encoder" in frozen) == (stage != "map_understanding")
    before = {k: v.clone() for k, v in net.state_dict().items()}
    opt = torch.optim.AdamW(net.parameters(), lr=1e-2)  # all parameters: requires_grad must do the freezing
    batch = random_batch(net.cfg, 2)
    actions, pad = _actions(2)
    tokenizer = load_tokenizer()
    target = tokenizer(
        ["Objects: a chair ahead about 1 m.", "Objects: none seen."], padding=True, return_tensors="pt"
    )
    for _ in range(2):
        if stage == "map_understanding":
            loss = net.forward_text(batch["map_image"], None, None, target.input_ids, target.attention_mask)[
                "loss"
            ]
        else:
            out = net.forward_actions(**batch, actions=actions, action_pad=pad)
            loss = out["loss"] + out["rtg"].square().mean()
        opt.zero_grad()
        loss.backward()
        for name in frozen:
            part = getattr(net, name)
            assert all(p.grad is None and not p.requires_grad for p in part.parameters()), name
            assert not part.training, name
        opt.step()
    after = net.state_dict()
    for key, value in before.items():
        part = key.split(".")[0]
        if part in frozen:
            assert torch.equal(after[key], value), key
    for part in trainable:
        changed = [not torch.equal(after[k], v) for k, v in before.items() if k.startswith(part + ".")]
        assert any(changed), f"{part} did not train in {stage}"


def test_overfits_eight_samples_to_full_accuracy():
    net = tiny_network(seed=0)
    net.set_stage("behavior_cloning")
    net.train()
    batch = random_batch(net.cfg, 8, seed=3)
    actions = torch.randint(0, 4, (8, 4), generator=torch.Generator().manual_seed(4))
    opt = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=3e-3)
    for _ in range(300):
        out = net.forward_actions(**batch, actions=actions)
        if out["accuracy"].item() == 1.0 and out["loss"].item() < 0.05:
            break
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
    assert out["accuracy"].item() == 1.0, out["loss"].item()
    net.eval()
    calls = _count_llm_calls(net)
    generated, logits = net.generate_actions(**batch, return_logits=True)
    assert torch.equal(generated, actions)  # varied chunks: the rejected-guess path of the decoder
    assert 2 < len(calls) <= 4
    assert torch.allclose(logits, net.forward_actions(**batch, actions=generated)["logits"], atol=1e-5)


def test_text_loss_is_next_token_cross_entropy_on_the_target_only():
    net = tiny_network().eval()
    tokenizer = load_tokenizer()
    maps = torch.rand(2, 3, 64, 64)
    prompt_ids, prompt_mask = instructions(["Describe the map.", "Describe the map around me ."])
    target = tokenizer(
        ["Objects: a bed left about 2 m.", "Objects: none seen."], padding=True, return_tensors="pt"
    )
    out = net.forward_text(maps, prompt_ids, prompt_mask, target.input_ids, target.attention_mask)
    # By hand, one sample at a time without any padding: [bos, map tokens, prompt, target, eos].
    total, count = 0.0, 0
    for b in range(2):
        p = prompt_ids[b][prompt_mask[b]]
        t = target.input_ids[b][target.attention_mask[b].bool()]
        ids = torch.cat([torch.tensor([net.bos_token_id]), p, t, torch.tensor([net.eos_token_id])])
        mm = net.multimodal_tokens(maps[b : b + 1])
        embeds = net.llm.get_input_embeddings()(ids[None])
        seq = torch.cat([embeds[:, :1], mm, embeds[:, 1:]], dim=1)
        logits = net.llm(inputs_embeds=seq).logits[0]
        start = 1 + mm.shape[1] + len(p)  # first target position
        lp = F.log_softmax(logits[start - 1 : -1], dim=-1)
        nll = -lp.gather(1, ids[1 + len(p) :, None]).sum()
        total += nll.item()
        count += len(t) + 1
        assert out["loss_per_sample"][b].item() == pytest.approx(nll.item() / (len(t) + 1), rel=1e-4)
    assert out["loss"].item() == pytest.approx(total / count, rel=1e-4)
    assert out["n_tokens"].item() == count


def test_text_overfit_then_generate_reproduces_the_description():
    net = tiny_network(seed=0)
    net.set_stage("map_understanding")
    net.train()
    tokenizer = load_tokenizer()
    texts = [
        "Objects: a chair ahead about 1 m.",
        "Objects: 2 beds behind-left about 3 m; a sink right about 1 m.",
    ]
    target = tokenizer(texts, padding=True, return_tensors="pt")
    prompt_ids, prompt_mask = instructions(["Find a chair.", "Find a chest of drawers."])  # two lengths
    maps = torch.rand(2, 3, 64, 64, generator=torch.Generator().manual_seed(0))
    opt = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=3e-3)
    for _ in range(200):
        out = net.forward_text(maps, prompt_ids, prompt_mask, target.input_ids, target.attention_mask)
        if out["token_accuracy"].item() == 1.0 and out["loss"].item() < 0.05:
            break
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
    net.eval()
    generated = net.generate_text(maps, prompt_ids, prompt_mask, max_new_tokens=40)
    assert [decode_text(tokenizer, row) for row in generated] == texts
    assert (generated == net.eos_token_id).sum(dim=1).tolist() == [1, 1]
    alone = net.generate_text(maps[:1], prompt_ids[:1, :4], None, max_new_tokens=40)  # no padding at all
    assert decode_text(tokenizer, alone[0]) == texts[0]


def test_reward_head_reads_the_pooled_start_position():
    net = tiny_network(with_reward_head=False).eval()
    batch = random_batch(net.cfg, 3)
    with pytest.raises(RuntimeError, match="no reward head"):
        net.predict_rtg(**batch)
    net.enable_reward_head()
    actions, _ = _actions(3)
    out = net.forward_actions(**batch, actions=actions)
    assert torch.allclose(net.predict_rtg(**batch), out["rtg"], atol=1e-5)


def test_llm_loads_from_a_saved_local_path(tmp_path):
    torch.manual_seed(0)
    config = LlamaConfig(
        vocab_size=700,
        hidden_size=48,
        num_hidden_layers=1,
        num_attention_heads=2,
        num_key_value_heads=1,
        intermediate_size=96,
        max_position_embeddings=256,
    )
    saved = AutoModelForCausalLM.from_config(config)
    saved.save_pretrained(tmp_path / "tiny-llm")
    net = tiny_network(llm_name_or_path=str(tmp_path / "tiny-llm")).eval()
    assert net.llm.config.hidden_size == 48 and net.projector[-1].out_features == 48
    for key, value in saved.state_dict().items():
        assert torch.equal(net.llm.state_dict()[key], value), key
    batch = random_batch(net.cfg, 2)
    assert net.generate_actions(**batch).shape == (2, 4)
    with pytest.raises(FileNotFoundError, match="config.json"):
        tiny_network(llm_name_or_path=str(tmp_path))
    small = LlamaConfig(
        vocab_size=100, hidden_size=16, num_hidden_layers=1, num_attention_heads=1, intermediate_size=32
    )
    AutoModelForCausalLM.from_config(small).save_pretrained(tmp_path / "small-vocab")
    with pytest.raises(ValueError, match="fewer than the tokenizer"):
        tiny_network(llm_name_or_path=str(tmp_path / "small-vocab"))


def test_bad_inputs_name_the_argument():
    net = tiny_network().eval()
    batch = random_batch(net.cfg, 2)
    actions, _ = _actions(2)
    with pytest.raises(TypeError, match="rgb: expected float"):
        net.forward_actions(**dict(batch, rgb=(batch["rgb"] * 255).to(torch.uint8)), actions=actions)
    with pytest.raises(ValueError, match="map_image: expected shape"):
        net.forward_actions(**dict(batch, map_image=torch.rand(2, 3, 32, 32)), actions=actions)
    with pytest.raises(ValueError, match="actions: ids must lie"):
        net.forward_actions(**batch, actions=torch.full((2, 4), 7))
    with pytest.raises(ValueError, match="history_pad"):
        net.forward_actions(**dict(batch, history_pad=torch.zeros(2, 4, dtype=torch.bool)), actions=actions)
    with pytest.raises(ValueError, match="unknown stage"):
        net.set_stage("stage_4")
    assert tiny_config().n_history == 3


def test_checkpoint_round_trip_the_way_lerobot_saves_it(tmp_path):
    from safetensors import safe_open
    from safetensors.torch import load_model, save_model

    source = tiny_network(seed=0, with_reward_head=True)
    path = str(tmp_path / "model.safetensors")
    save_model(source, path)  # what PreTrainedPolicy._save_pretrained calls (tied LLM embeddings included)
    with safe_open(path, "pt") as f:
        assert {key.split(".")[0] for key in f.keys()} == set(PARTS)
    target = tiny_network(seed=1, with_reward_head=True)
    assert load_model(target, path, strict=True) == (set(), [])
    for (key, a), b in zip(source.state_dict().items(), target.state_dict().values(), strict=True):
        assert torch.equal(a, b), key
    # A stage-2 checkpoint (no reward head) loads into a stage-3 network except for the new head.
    stage2 = tiny_network(seed=0)
    save_model(stage2, path)
    missing, _ = load_model(tiny_network(seed=2, with_reward_head=True), path, strict=False)
    assert missing and all(key.startswith("reward_head.") for key in missing)


def test_text_on_fused_tokens_and_unpooled_grids():
    net = tiny_network(current_obs_pool=1, history_obs_pool=1, map_understanding_with_obs=True)
    assert set(net.trainable_parts("map_understanding")) == {
        "map_encoder",
        "projector",
        "llm",
        "qformer",
        "fusion",
    }
    batch = random_batch(net.cfg, 2)
    fused = net.multimodal_tokens(
        batch["map_image"], batch["rgb_history"], batch["history_pad"], batch["rgb"]
    )
    assert fused.shape == (2, 4 + 16, 64)  # 4 queries + the full 4x4 grid of a 64 px frame
    target_ids, target_mask = instructions(["Objects: none seen.", "Space: ahead free for about 2 m."])
    out = net.forward_text(
        batch["map_image"],
        None,
        None,
        target_ids,
        target_mask,
        batch["rgb_history"],
        batch["history_pad"],
        batch["rgb"],
    )
    assert out["n_tokens"].item() == int(target_mask.sum()) + 2 and torch.isfinite(out["loss"])
    out["loss"].backward()
    assert net.qformer.queries.grad is not None and net.obs_encoder.net[0].weight.grad is None


def test_plain_and_speculative_greedy_decoding_agree():
    net = tiny_network(seed=0)
    net.set_stage("behavior_cloning")
    batch = random_batch(net.cfg, 4, seed=5)
    actions = torch.tensor([[0, 1, 2, 3], [1, 1, 1, 2], [3, 3, 3, 3], [2, 1, 1, 1]])
    opt = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=3e-3)
    for _ in range(300):
        out = net.forward_actions(**batch, actions=actions)
        if out["accuracy"].item() == 1.0 and out["loss"].item() < 0.05:
            break
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
    net.eval()
    plain, plain_logits = net.generate_actions(**batch, return_logits=True, speculate=False)
    assert torch.equal(plain, actions)
    for guess in (None, *(torch.full((4,), a) for a in range(4)), torch.tensor([0, 1, 3, 2])):
        fast, fast_logits = net.generate_actions(**batch, return_logits=True, guess=guess)
        assert torch.equal(fast, actions)
        assert torch.allclose(fast_logits, plain_logits, atol=1e-5)


def test_choose_actions_greedy_and_sampled():
    from lerobot_muvla.model.network import choose_actions

    logits = torch.tensor([[3.0, 1.0, 0.0, -1.0], [0.5, 1.0, 1.0, 0.0]])
    assert choose_actions(logits).tolist() == [0, 1]
    torch.manual_seed(0)
    draws = choose_actions(logits[None].expand(20000, 2, 4), temperature=1.0)
    assert (draws[:, 0] == 0).all()  # STOP is the argmax: kept
    assert not (draws[:, 1] == 0).any()  # STOP is not: never drawn
    freq = torch.bincount(draws[:, 1], minlength=4)[1:].float() / len(draws)
    assert torch.allclose(freq, logits[1, 1:].softmax(-1), atol=0.015)
    hot = torch.bincount(choose_actions(logits[1].expand(20000, 4), temperature=0.25), minlength=4)
    assert hot[3] < 0.5 * torch.bincount(draws[:, 1], minlength=4)[3]  # lower temperature: sharper


@pytest.mark.slow  # 3 600 sampled chunks (~35 s); the greedy agreement test stays in the default run
def test_sampled_speculative_decoding_draws_from_the_sequential_distribution():
    net = tiny_network(seed=1)
    with torch.no_grad():  # make the chunk's distribution peaked and dependent on earlier actions
        net.action_head.out.weight.mul_(10.0)
        net.action_head.embed.weight.mul_(5.0)
    net.eval()
    one = random_batch(net.cfg, 2, seed=3)
    n = 3000
    batch = {k: v[1:2].expand(n, *v.shape[1:]) for k, v in one.items()}
    chunks = {}
    for speculate in (True, False):
        torch.manual_seed(7)
        chunks[speculate] = net.generate_actions(**batch, temperature=1.0, speculate=speculate)
    joint = {
        s: torch.bincount(c[:, 0] * 64 + c[:, 1] * 16 + c[:, 2] * 4 + c[:, 3], minlength=256).float() / n
        for s, c in chunks.items()
    }
    assert (joint[False] > 0.02).sum() >= 3  # a spread-out distribution, not one chunk
    assert (joint[True] - joint[False]).abs().max() < 0.04

    # One sample at a time, so that the prefix call's guessed inputs are kept whenever the draws
    # match them (in a batch every sample must match): a_0 = 3 is drawn ~80 % of the time, and then
    # a_1 is read at the guessed position of the prefix call.
    m = 600
    torch.manual_seed(8)
    single = {k: v[:1] for k, v in batch.items()}
    draws = torch.cat(
        [net.generate_actions(**single, temperature=1.0, guess=torch.tensor([3])) for _ in range(m)]
    )
    first_call = torch.bincount(
        draws[:, 0] * 64 + draws[:, 1] * 16 + draws[:, 2] * 4 + draws[:, 3], minlength=256
    ).float() / m
    assert (draws[:, 0] == 3).float().mean() > 0.6
    assert (first_call - joint[False]).abs().max() < 0.06


def test_stop_threshold_keeps_only_sure_stops():
    from lerobot_muvla.model.network import choose_actions

    # STOP (id 0) is the argmax in both rows: p(STOP) ~0.49 in the first, ~0.93 in the second
    logits = torch.tensor([[1.0, 0.6, -1.0, -3.0], [3.0, 0.0, -1.0, -2.0]])
    assert choose_actions(logits).tolist() == [0, 0]
    assert choose_actions(logits, stop_threshold=0.4).tolist() == [0, 0]
    assert choose_actions(logits, stop_threshold=0.6).tolist() == [1, 0]  # unsure: the best move
    torch.manual_seed(0)
    drawn = choose_actions(logits[None].expand(5000, 2, 4), temperature=1.0, stop_threshold=0.6)
    assert (drawn[:, 1] == 0).all() and not (drawn[:, 0] == 0).any()
    assert set(drawn[:, 0].unique().tolist()) == {1, 2, 3}  # an unsure STOP's row draws a move


def test_stop_threshold_of_one_never_stops_unless_certain_and_zero_is_plain_argmax():
    from lerobot_muvla.model.network import choose_actions

    torch.manual_seed(1)
    logits = torch.randn(64, 4, 4)
    assert torch.equal(choose_actions(logits, stop_threshold=0.0), logits.argmax(-1))
    assert not (choose_actions(logits, stop_threshold=1.0) == 0).any()
