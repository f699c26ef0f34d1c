"""Speed of the default network on this machine, printed as one JSON line (a benchmark, not a test).

    python -m lerobot_muvla.model.timing [--batch-size 32] [--threads N]

infer_ms: one decision (batch 1: encoders, Q-Former, fusion, LLM, greedy chunk of 4 actions),
median. The untrained network repeats one action; guessed right (the policy guesses the action it
took last) that chunk decodes in 1 LLM call (the common case for navigation chunks);
infer_ms_wrong_guess in 2; infer_ms_worst_case forces one LLM call per action (4). train_samples_per_s:
stage-2 steps (forward_actions, backward, AdamW), without and with the auxiliary D_t text loss.
Random weights: speed does not depend on them.
Also reported: process CPU time (steadier on a shared machine; with --threads 1 it is the
single-core cost) and the 1-minute load average, so a number taken under load can be recognised.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import torch

from lerobot_muvla.model.network import MUVLANetwork, MUVLANetworkConfig
from lerobot_muvla.model.obs_encoder import SHIPPED_OBS_ENCODER
from lerobot_muvla.model.tokenizer import load_tokenizer

INSTRUCTION = "Find a chair."
# A D_t as the mapping package writes it (164 tokens), for the auxiliary text loss.
DESCRIPTION = (
    "Objects: a chair ahead-right about 1 m; a tv monitor behind-right about 1 m. Space: ahead free for "
    "about 2 m, then an obstacle; ahead-left free for about 2 m, then unexplored; left free for about 2 "
    "m, then unexplored; behind-left free for about 3 m, then unexplored; behind free for about 3 m, then"
    " unexplored; behind-right free for about 2 m, then unexplored; right free for about 2 m, then "
    "unexplored; ahead-right free for about 2 m, then an obstacle. Unexplored: some ahead-left, left, "
    "behind-left, behind, behind-right, right. Trajectory: 3 steps, travelled about 0 m; recently moved "
    "forward a little, turned slightly left. The start is about 1 m behind-left. Actions: move forward "
    "(2), turn left (1), move forward (1)."
)


def _inputs(batch: int, cfg: MUVLANetworkConfig, tokenizer):
    s, m = cfg.image_size, cfg.map_image_size
    ids = tokenizer([INSTRUCTION] * batch, return_tensors="pt")
    return dict(
        rgb_history=torch.rand(batch, cfg.n_history, 3, s, s),
        history_pad=torch.zeros(batch, cfg.n_history, dtype=torch.bool),
        rgb=torch.rand(batch, 3, s, s),
        map_image=torch.rand(batch, 3, m, m),
        instruction_ids=ids.input_ids,
        instruction_mask=ids.attention_mask,
    )


def _median_s(fn, n: int, warmup: int) -> tuple[float, float]:
    """Median wall and process-CPU seconds per call. On a shared machine the CPU time (1 thread) is
    the steadier number: other processes stretch the wall time, not the work done."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(n):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def measure(batch_size: int = 32, infer_iters: int = 100, train_iters: int = 12) -> dict:
    cfg = MUVLANetworkConfig(obs_encoder_weights="default" if SHIPPED_OBS_ENCODER.is_file() else None)
    torch.manual_seed(0)
    net = MUVLANetwork(cfg)
    tokenizer = load_tokenizer()
    net.eval()
    one = _inputs(1, cfg, tokenizer)
    repeated = net.generate_actions(**one)[:, -1]
    infer_s = _median_s(lambda: net.generate_actions(**one, guess=repeated), infer_iters, 10)
    wrong_s = _median_s(lambda: net.generate_actions(**one, guess=(repeated + 1) % 4), infer_iters, 10)
    # Worst case: a chunk whose every action differs from the one before costs one LLM call per step.
    worst_s = _median_s(lambda: net.generate_actions(**one, speculate=False), infer_iters, 10)

    net.set_stage("behavior_cloning")
    net.train()
    opt = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=1e-4)
    batch = _inputs(batch_size, cfg, tokenizer)
    actions = torch.randint(0, cfg.n_actions, (batch_size, cfg.chunk_size))
    text = tokenizer([DESCRIPTION] * batch_size, return_tensors="pt")

    def step(with_text: bool):
        loss = net.forward_actions(**batch, actions=actions)["loss"]
        if with_text:
            loss = (
                loss
                + net.forward_text(
                    batch["map_image"],
                    None,
                    None,
                    text.input_ids,
                    text.attention_mask,
                    batch["rgb_history"],
                    batch["history_pad"],
                    batch["rgb"],
                )["loss"]
            )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    train_s = _median_s(lambda: step(False), train_iters, 3)
    train_text_s = _median_s(lambda: step(True), max(4, train_iters // 2), 2)
    return {
        "device": "cpu",
        "threads": torch.get_num_threads(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "obs_encoder_weights": cfg.obs_encoder_weights,
        "parameters": net.parameter_counts(),
        "infer_ms": round(infer_s[0] * 1000, 2),
        "infer_cpu_ms": round(infer_s[1] * 1000, 2),
        "infer_ms_wrong_guess": round(wrong_s[0] * 1000, 2),
        "infer_ms_worst_case": round(worst_s[0] * 1000, 2),
        "batch_size": batch_size,
        "train_samples_per_s": round(batch_size / train_s[0], 1),
        "train_samples_per_cpu_s": round(batch_size / train_s[1], 1),
        "train_samples_per_s_with_text": round(batch_size / train_text_s[0], 1),
        "text_tokens": int(text.input_ids.shape[1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(json.dumps(measure(args.batch_size)))


if __name__ == "__main__":
    main()
