"""Command: pretrain E_obs on simulator frames and ship its weights.

    python -m lerobot_muvla.model.pretrain_obs --frames 6000 --steps 1500 \
        --out lerobot_muvla/assets/obs_encoder/obs_encoder.safetensors

Frames are rendered at random navigable poses (uniform yaw) in TRAIN-split houses only; the report
(semantic accuracy overall and on object pixels, depth absolute error) is measured on frames from
VAL-split houses, which the encoder never saw. MUVLA freezes this encoder in every stage, so what it
learns here is all the visual understanding the policy gets from a frame.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lerobot_muvla.constants import MAX_DEPTH
from lerobot_muvla.model.obs_encoder import SHIPPED_OBS_ENCODER, save_obs_encoder
from lerobot_muvla.model.obs_pretrain import dense_targets, pretrain_obs_encoder
from lerobot_muvla.sim.episodes import split_seed


def render_frames(
    split: str, n_frames: int, frames_per_house: int, size: int = 128, seed: int = 0, first_house: int = 0
):
    """(rgb uint8 (N,H,W,3), semantic uint8 (N,H,W), depth float32 (N,H,W)) at random navigable poses."""
    from lerobot_muvla.sim.world import load_world

    rng = np.random.default_rng(seed)
    rgb = np.empty((n_frames, size, size, 3), np.uint8)
    sem = np.empty((n_frames, size, size), np.uint8)
    dep = np.empty((n_frames, size, size), np.float32)
    n_houses = -(-n_frames // frames_per_house)
    i = 0
    for h in tqdm(range(n_houses), desc=f"render {split} frames", unit="house"):
        world = load_world(split_seed(split, first_house + h))
        cells = np.argwhere(world.nav.navigable)
        renderer = world.renderer(size, size)
        cell = world.nav.cell
        for r, c in cells[rng.choice(len(cells), size=min(frames_per_house, n_frames - i), replace=True)]:
            x, y = (c + rng.random()) * cell, (r + rng.random()) * cell
            f_rgb, f_dep, f_sem = renderer.render(float(x), float(y), float(rng.uniform(-np.pi, np.pi)))
            rgb[i], dep[i], sem[i] = f_rgb, np.squeeze(f_dep), np.squeeze(f_sem)
            i += 1
    return rgb, sem, dep


@torch.no_grad()
def evaluate(encoder, decoder, rgb, sem, dep, batch_size: int = 256, max_depth: float = MAX_DEPTH) -> dict:
    """Semantic accuracy (all cells, object cells) and depth mean abs error in metres, at the decoder's
    32x32 output resolution (the targets the encoder was trained on)."""
    encoder.eval()
    decoder.eval()
    correct = total = obj_correct = obj_total = 0
    abs_err = 0.0
    for start in range(0, len(rgb), batch_size):
        idx = np.arange(start, min(start + batch_size, len(rgb)))
        s, d = dense_targets(sem, dep, idx, decoder.out_size, max_depth)
        x = torch.as_tensor(rgb[idx]).permute(0, 3, 1, 2).float() / 255.0
        logits, d_pred = decoder(encoder(x))
        pred = logits.argmax(1)
        correct += int((pred == s).sum())
        total += s.numel()
        obj = s > 0
        obj_correct += int((pred[obj] == s[obj]).sum())
        obj_total += int(obj.sum())
        abs_err += float((d_pred.clamp(0, 1) - d).abs().sum()) * max_depth
    return {
        "semantic_accuracy": correct / total,
        "semantic_accuracy_object_pixels": obj_correct / max(obj_total, 1),
        "object_pixel_fraction": obj_total / total,
        "depth_abs_error_m": abs_err / total,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=6000, help="train frames (TRAIN-split houses)")
    p.add_argument("--val-frames", type=int, default=1000, help="held-out frames (VAL-split houses)")
    p.add_argument("--frames-per-house", type=int, default=30)
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=SHIPPED_OBS_ENCODER)
    p.add_argument("--report", type=Path, default=None, help="JSON report (default: <out>.json)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    train = render_frames("train", args.frames, args.frames_per_house, seed=args.seed)
    val = render_frames("val", args.val_frames, args.frames_per_house, seed=args.seed + 1)
    t_render = time.perf_counter() - t0
    result = pretrain_obs_encoder(
        *train, steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed
    )
    t_train = time.perf_counter() - t0 - t_render
    report = {
        "train_frames": args.frames,
        "val_frames": args.val_frames,
        "steps": args.steps,
        "batch_size": args.batch_size,
        "loss_first": result.first_loss,
        "loss_last": result.last_loss,
        "render_s": round(t_render, 1),
        "train_s": round(t_train, 1),
        "train": evaluate(result.encoder, result.decoder, *(a[:1000] for a in train)),
        "val": evaluate(result.encoder, result.decoder, *val),
    }
    path = save_obs_encoder(result.encoder, args.out)
    report_path = args.report or path.with_suffix(".json")
    report_path.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
