"""``muvla-bench policy``: the MUVLA policy's speed with the default config (a benchmark, not a test).

infer_ms: one decision at batch 1 on real simulator frames, everything lerobot-eval runs per step
that decides: the pre-processor (online semantic map + egocentric map image, instruction ids) and
``select_action`` with an empty queue (encoders, Q-Former, fusion, LLM, greedy chunk). Median.
step_ms: the mean per env step with the action queue (a decision every n_action_steps steps, the
map every step). train_samples_per_s: stage-2 ``policy.forward`` (BC + auxiliary D_t text loss on
``text_loss_fraction`` of the batch) + backward + AdamW, batch 32, synthetic tensors of the
datasets' shapes (data loading excluded), with the frozen-encoder caches warm (the batch carries
dataset indices seen before, as every epoch after the first does); train_samples_per_s_uncached
without them (the first epoch, or feature_cache_mb=0). Load average and threads are reported with the numbers:
the development machine is shared. llm_calls_per_decision: how often the chunk decoder ran the LLM
(1 when the chunk repeats the action taken last, see MUVLANetwork.generate_actions).
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

from lerobot_muvla.constants import OBS_MAP, OBS_RGB
from lerobot_muvla.data.features import DESCRIPTION_IDS

DESCRIPTION_TOKENS = 164  # a typical D_t (docs/model.md)


def _env_frames(n: int) -> tuple[list[dict], str]:
    from lerobot.envs.utils import preprocess_observation

    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    env = ObjectNavEnv(episodes=load_episodes(pinned_episode_file("val"))[:1])
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(n):
        batched = {
            k: ({kk: vv[None] for kk, vv in v.items()} if isinstance(v, dict) else v[None])
            for k, v in obs.items()
        }
        frames.append(preprocess_observation(batched))
        obs, *_ = env.step(int(rng.choice([1, 1, 2, 3])))
    return frames, env.task_description()


def _train_batch(cfg, b: int):
    import torch

    from lerobot_muvla.model.tokenizer import load_tokenizer

    tok = load_tokenizer()
    s, m = cfg.image_size, cfg.map_image_size
    ins = tok(
        ["Find a chair."] * b,
        padding="max_length",
        max_length=cfg.instruction_max_length,
        return_tensors="pt",
    )
    return {
        OBS_RGB: torch.rand(b, 4, 3, s, s),
        f"{OBS_RGB}_is_pad": torch.zeros(b, 4, dtype=torch.bool),
        OBS_MAP: torch.rand(b, 4, 3, m, m),
        "observation.language.tokens": ins.input_ids,
        "observation.language.attention_mask": ins.attention_mask.bool(),
        DESCRIPTION_IDS: torch.randint(5, 600, (b, 4, DESCRIPTION_TOKENS)),
        "action": torch.randint(0, 4, (b, 4)).float(),
        "action_is_pad": torch.zeros(b, 4, dtype=torch.bool),
    }


def _default_policy():
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_muvla.configuration_muvla import MAP_KEY, RGB_KEY, STATE_KEY, MUVLAConfig
    from lerobot_muvla.modeling_muvla import MUVLAPolicy

    cfg = MUVLAConfig(
        device="cpu",
        input_features={
            RGB_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 128, 128)),
            MAP_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 128, 128)),
            STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(3,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(1,))},
    )
    return MUVLAPolicy(cfg)


def run_policy_benchmark(seconds: float = 3.0, batch_size: int = 32, checkpoint: str | None = None) -> dict:
    """With ``checkpoint`` (a pretrained_model folder) the trained policy's decisions are timed
    instead of the untrained default's (its chunks, hence LLM calls per decision, are real ones);
    training speed is then not measured."""
    import torch

    import lerobot_muvla.lerobot_plugin  # noqa: F401
    from lerobot_muvla.modeling_muvla import MUVLAPolicy
    from lerobot_muvla.processor_muvla import make_muvla_pre_post_processors

    torch.manual_seed(0)
    policy = _default_policy() if checkpoint is None else MUVLAPolicy.from_pretrained(checkpoint)
    cfg = policy.config
    pre, post = make_muvla_pre_post_processors(cfg)
    frames, task = _env_frames(40)

    def decide(obs):
        policy._action_queue.clear()
        with torch.inference_mode():
            return post(policy.select_action(pre({**obs, "task": [task]})))

    policy.eval()
    policy.reset()
    for obs in frames[:5]:
        decide(obs)
    llm_calls: list = []
    hook = policy.model.llm.base_model.register_forward_pre_hook(lambda *_a, **_k: llm_calls.append(1))
    wall = []
    deadline = time.perf_counter() + seconds
    i = 0
    while time.perf_counter() < deadline or len(wall) < 20:
        t = time.perf_counter()
        decide(frames[i % len(frames)])
        wall.append(time.perf_counter() - t)
        i += 1
    hook.remove()
    infer_ms = statistics.median(wall) * 1000
    timing = {
        "infer_ms": round(infer_ms, 2),
        "llm_calls_per_decision": round(len(llm_calls) / len(wall), 2),
        "checkpoint": checkpoint,
    }

    policy.reset()
    t = time.perf_counter()
    for obs in frames:
        with torch.inference_mode():
            post(policy.select_action(pre({**obs, "task": [task]})))
    step_ms = (time.perf_counter() - t) / len(frames) * 1000
    timing["step_ms"] = round(step_ms, 2)
    counts = policy.model.parameter_counts()
    timing.update(
        n_action_steps=cfg.n_action_steps,
        n_params=sum(counts.values()),
        params=counts,
        threads=torch.get_num_threads(),
        load_average_1min=round(os.getloadavg()[0], 2),
    )
    if checkpoint is not None:
        return timing

    policy.train()
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
    batch = _train_batch(cfg, batch_size)

    def train_step():
        loss, _ = policy.forward(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    def timed(n_min: int) -> float:
        for _ in range(2):
            train_step()
        times = []
        deadline = time.perf_counter() + seconds
        while time.perf_counter() < deadline or len(times) < n_min:
            t = time.perf_counter()
            train_step()
            times.append(time.perf_counter() - t)
        return batch_size / statistics.median(times)

    uncached = timed(4)
    batch["index"] = torch.arange(1000, 1000 + batch_size)  # frames the caches keep after step 1
    cached = timed(4)
    return {
        **timing,
        "train_samples_per_s": round(cached, 1),
        "train_samples_per_s_uncached": round(uncached, 1),
        "train_batch_size": batch_size,
        "text_loss_fraction": cfg.text_loss_fraction,
        "n_trainable_params": sum(p.numel() for p in policy.get_optim_params()),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
