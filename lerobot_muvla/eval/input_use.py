"""Which inputs does a trained MUVLA policy act on? Teacher-forced action accuracy on dataset
samples with each input taken away in turn.

On frames of a stage-2 (or stage-3) dataset, the checkpoint's action logits are computed with the
real inputs and with one input replaced: the RGB frames (history included) or the map image blanked
(zeros) or shuffled (every sample gets another sample's), or the instruction shuffled (another
sample's goal). A policy trained on maps with the goal marked (``map_mark_goal``) is also scored
with the mark taken off (``goal_unmarked``: the goal's cells back in their category colour), which
tells whether it acts on the marked goal. One trained with the horizon ring (``map_horizon_px``) is
scored with the ring blanked (``ring_blank``: black, what the ring shows when nothing lies beyond
the crop) and with another sample's ring (``ring_shuffled``), the crop inside left as it is. An
input the policy relies on costs accuracy when it is taken away; one it ignores costs nothing
(``first_action_changed``: the share of samples whose greedy first action changes at all). An
ObjectNav policy that ignores the map has no memory beyond its three history frames, and one that
ignores the instruction searches for every goal alike.

    python -m lerobot_muvla.eval.input_use --checkpoint CKPT --dataset DATA/stage2 --samples 400 --json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from lerobot_muvla.constants import ACTION_STOP
from lerobot_muvla.data.features import FPS

CONDITIONS = (
    "real", "rgb_blank", "rgb_shuffled", "map_blank", "map_shuffled", "instruction_shuffled", "goal_unmarked",
    "ring_blank", "ring_shuffled",
)  # fmt: skip
MAP_CONDITIONS = ("map_blank", "map_shuffled", "goal_unmarked", "ring_blank", "ring_shuffled")
RING_CONDITIONS = ("ring_blank", "ring_shuffled")


def ring_mask(size: int, width_px: int):
    """(size, size) bool tensor of the horizon ring's pixels in a size-pixel map image (the ring's
    geometry is egomap.ring_layout's)."""
    import torch

    from lerobot_muvla.mapping.egomap import ring_layout

    mask = torch.zeros(size, size, dtype=torch.bool)
    (rows, cols), _ = ring_layout(size, width_px)
    mask[torch.from_numpy(rows), torch.from_numpy(cols)] = True
    return mask


def replace_ring(maps, source, mask):
    """maps (..., 3, S, S) with the ring pixels (mask) taken from source (a tensor of the same
    shape, or a number for every ring pixel); the crop inside is left as it is."""
    import torch

    source = torch.as_tensor(source, dtype=maps.dtype).expand_as(maps)
    return torch.where(mask, source, maps)


def unmark_goal(maps, tasks):
    """Map images (..., 3, S, S) in [0, 1] with each sample's GOAL_COLOR pixels drawn in its goal
    category's own colour: the image an unmarked map would have been."""
    import torch

    from lerobot_muvla.constants import goal_from_task
    from lerobot_muvla.mapping.palette import CATEGORY_COLORS, GOAL_COLOR

    out = maps.clone()
    mark = torch.tensor(GOAL_COLOR, dtype=maps.dtype).view(3, 1, 1) / 255
    for i, task in enumerate(tasks):
        colour = torch.tensor(CATEGORY_COLORS[goal_from_task(task)], dtype=maps.dtype).view(3, 1, 1) / 255
        hit = (maps[i] - mark).abs().amax(dim=-3, keepdim=True) < 0.5 / 255
        out[i] = torch.where(hit, colour.expand_as(maps[i]), maps[i])
    return out


def derangement(n: int, seed: int) -> np.ndarray:
    """A permutation of range(n) that moves every element (a rotation by a random non-zero offset)."""
    if n < 2:
        raise ValueError(f"need at least 2 samples to shuffle inputs between them, got {n}")
    rng = np.random.default_rng(seed)
    return np.roll(np.arange(n), 1 + int(rng.integers(n - 1)))


def action_scores(logits, targets, pad) -> dict[str, float]:
    """Accuracy over the chunk's valid steps, of the first action, mean CE, and STOP precision /
    recall of the first action (the decision that ends an episode)."""
    import torch
    import torch.nn.functional as F

    valid = torch.ones_like(targets, dtype=torch.bool) if pad is None else ~pad.bool()
    pred = logits.argmax(-1)
    ce = F.cross_entropy(logits.flatten(0, 1), targets.clamp(min=0).flatten(), reduction="none")
    first_ok = valid[:, 0]
    p0, t0 = pred[:, 0][first_ok], targets[:, 0][first_ok]
    stop_pred, stop_true = p0 == ACTION_STOP, t0 == ACTION_STOP
    hit = int((stop_pred & stop_true).sum())
    return {
        "action_accuracy": round(float(((pred == targets) & valid).sum() / valid.sum().clamp(min=1)), 4),
        "first_action_accuracy": round(float((p0 == t0).float().mean()) if len(t0) else 0.0, 4),
        "bc_loss": round(float((ce * valid.flatten()).sum() / valid.sum().clamp(min=1)), 4),
        "stop_precision": round(hit / max(int(stop_pred.sum()), 1), 4),
        "stop_recall": round(hit / max(int(stop_true.sum()), 1), 4),
    }


def _sample_indices(dataset, n: int, seed: int) -> list[int]:
    """n frames (history-only stop-clip frames excluded: they carry no action target), sorted."""
    from lerobot_muvla.configuration_muvla import HISTORY_ONLY_KEY

    candidates = np.arange(len(dataset))
    if HISTORY_ONLY_KEY in dataset.features:
        flags = np.asarray(dataset.hf_dataset[HISTORY_ONLY_KEY]).reshape(-1).astype(bool)
        candidates = candidates[~flags]
    rng = np.random.default_rng(seed)
    return sorted(rng.choice(candidates, size=min(n, len(candidates)), replace=False).tolist())


def evaluate(policy, preprocessor, dataset, n_samples: int = 400, seed: int = 0, batch_size: int = 32,
             progress: bool = True) -> dict:  # fmt: skip
    """Scores per condition and their difference from ``real`` (see the module docstring)."""
    import torch
    from tqdm import tqdm

    from lerobot_muvla.configuration_muvla import MAP_KEY, RGB_KEY

    indices = _sample_indices(dataset, n_samples, seed)
    perm = torch.from_numpy(derangement(len(indices), seed + 1))
    items = [dataset[i] for i in tqdm(indices, desc="samples", disable=not progress, file=sys.stderr)]
    marked = getattr(policy.config, "map_mark_goal", False)
    ring_px = getattr(policy.config, "map_horizon_px", 0)
    conditions = [
        c
        for c in CONDITIONS
        if (policy.config.use_map or c not in MAP_CONDITIONS)
        and (marked or c != "goal_unmarked")
        and (ring_px or c not in RING_CONDITIONS)
    ]
    ring, extra = None, {}
    if "ring_blank" in conditions:
        size = items[0][MAP_KEY].shape[-1]
        ring = ring_mask(size, max(1, round(ring_px * size / policy.config.map_image_size)))
        # a ring condition that changes nothing means little on frames whose ring is dark anyway
        current = [it[MAP_KEY][-1] if it[MAP_KEY].dim() == 4 else it[MAP_KEY] for it in items]
        lit = [bool((m[..., ring] > 0).any()) for m in current]
        extra["ring_lit_share"] = round(sum(lit) / len(lit), 4)
    outputs: dict[str, list] = {c: [] for c in conditions}
    targets, pads = [], []
    for start in tqdm(range(0, len(items), batch_size), desc="score", disable=not progress, file=sys.stderr):
        sl = slice(start, start + batch_size)
        chunk = items[sl]
        other = [items[int(j)] for j in perm[sl]]
        raw = torch.utils.data.default_collate(chunk)
        for cond in conditions:
            batch = dict(raw)
            if cond == "rgb_blank":
                batch[RGB_KEY] = torch.zeros_like(raw[RGB_KEY])
            elif cond == "rgb_shuffled":
                batch[RGB_KEY] = torch.stack([it[RGB_KEY] for it in other])
            elif cond == "map_blank":
                batch[MAP_KEY] = torch.zeros_like(raw[MAP_KEY])
            elif cond == "map_shuffled":
                batch[MAP_KEY] = torch.stack([it[MAP_KEY] for it in other])
            elif cond == "instruction_shuffled":
                batch["task"] = [it["task"] for it in other]
            elif cond == "goal_unmarked":
                batch[MAP_KEY] = unmark_goal(raw[MAP_KEY], raw["task"])
            elif cond == "ring_blank":
                batch[MAP_KEY] = replace_ring(raw[MAP_KEY], 0.0, ring)
            elif cond == "ring_shuffled":
                batch[MAP_KEY] = replace_ring(raw[MAP_KEY], torch.stack([it[MAP_KEY] for it in other]), ring)
            logits, actions, pad = policy.action_logits(preprocessor(batch))
            outputs[cond].append(logits)
            if cond == "real":
                targets.append(actions)
                pads.append(pad)
    target = torch.cat(targets)
    pad = None if pads[0] is None else torch.cat(pads)
    all_logits = {c: torch.cat(v) for c, v in outputs.items()}
    scores = {c: action_scores(v, target, pad) for c, v in all_logits.items()}
    real = scores["real"]
    drops = {
        c: round(real["action_accuracy"] - s["action_accuracy"], 4) for c, s in scores.items() if c != "real"
    }
    # more sensitive than the accuracy drop: how often the greedy first action differs at all
    first = all_logits["real"][:, 0].argmax(-1)
    changed = {
        c: round(float((v[:, 0].argmax(-1) != first).float().mean()), 4)
        for c, v in all_logits.items()
        if c != "real"
    }
    return {
        "n_samples": len(indices),
        "conditions": scores,
        "accuracy_drop": drops,
        "first_action_changed": changed,
        **extra,
    }


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m lerobot_muvla.eval.input_use", description=__doc__.splitlines()[0]
    )
    p.add_argument("--checkpoint", required=True, help="a MUVLA checkpoint (pretrained_model folder)")
    p.add_argument("--dataset", required=True, help="a stage-2 or stage-3 dataset root")
    p.add_argument("--samples", type=int, default=400)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write the JSON result to this file too")
    p.add_argument("--json", action="store_true", help="print only the JSON result")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from lerobot_muvla.atomic_write import write_text_atomic
    from lerobot_muvla.eval.run import missing_input

    if missing_input("input_use", args.checkpoint, args.dataset):
        return 2
    if args.samples < 2:
        print(f"input_use: --samples must be >= 2, got {args.samples}", file=sys.stderr)
        return 2
    from lerobot.configs import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.policies.factory import make_pre_post_processors

    import lerobot_muvla.lerobot_plugin  # noqa: F401
    from lerobot_muvla.modeling_muvla import MUVLAPolicy

    config = PreTrainedConfig.from_pretrained(args.checkpoint)
    if config.type != "muvla":
        print(f"input_use: {args.checkpoint} is a {config.type!r} checkpoint, not muvla", file=sys.stderr)
        return 2
    config.device = "cpu"
    policy = MUVLAPolicy.from_pretrained(args.checkpoint, config=config)
    preprocessor, _ = make_pre_post_processors(config, pretrained_path=str(args.checkpoint))
    meta = LeRobotDatasetMetadata(f"local/{Path(args.dataset).name}", root=args.dataset)
    if "action" not in meta.features:
        print(f"input_use: {args.dataset} has no action column", file=sys.stderr)
        return 2
    deltas = {
        key: [i / FPS for i in config.observation_delta_indices]
        for key in meta.features
        if key.startswith("observation.") and key in config.input_features
    }
    deltas["action"] = [i / FPS for i in config.action_delta_indices]
    dataset = LeRobotDataset(
        f"local/{Path(args.dataset).name}", root=args.dataset, delta_timestamps=deltas, video_backend="pyav"
    )
    result = evaluate(policy, preprocessor, dataset, args.samples, args.seed, progress=not args.json)
    result["checkpoint"], result["dataset"] = str(args.checkpoint), str(args.dataset)
    if args.out:
        write_text_atomic(args.out, json.dumps(result, indent=2) + "\n")
    if not args.json:
        for cond, s in result["conditions"].items():
            print(f"{cond:21s} " + "  ".join(f"{k} {v}" for k, v in s.items()))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
