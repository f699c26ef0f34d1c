"""Metrics for a checkpoint's card, measured when it is pushed: the policy's own loss and logged
values (``forward``'s dict: loss_bc, action_accuracy, ...) on a fixed sample of frames, in eval
mode, through the checkpoint's saved pre-processor — held-out episodes when training held some
out (``--dataset.eval_split``), else training frames, and the card says which.

lerobot-train hands the policy no metrics at push time, so they are measured here rather than
copied from a log; the sample is small (``max_frames``) so a push stays quick.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path


def _dataset(cfg, dataset_meta):
    """(dataset, split label) as lerobot-train built them, read from the local copy when there is one."""
    from lerobot.datasets.factory import make_train_eval_datasets

    cfg = copy.copy(cfg)
    root = getattr(dataset_meta, "root", None)
    if root is not None and Path(root, "meta", "info.json").is_file():
        cfg.dataset = dataclasses.replace(cfg.dataset, root=str(root))
    train, held_out = make_train_eval_datasets(cfg)
    if held_out is not None:
        return held_out, f"held-out episodes (dataset.eval_split={cfg.dataset.eval_split})"
    return train, "training episodes (not held out)"


def measure_policy(
    policy, cfg, processor_path, dataset_meta=None, max_frames: int = 64, batch_size: int = 16
):
    """{"split", "frames", "loss", <forward's logged values>} averaged over up to ``max_frames``
    evenly spaced frames, or {"error": reason} when they cannot be measured (never raises: a card
    without metrics must not stop a push)."""
    try:
        return _measure(policy, cfg, processor_path, dataset_meta, max_frames, batch_size)
    except Exception as e:  # noqa: BLE001 - best effort, the reason goes on the card
        return {"error": f"{type(e).__name__}: {e}"}


def _measure(policy, cfg, processor_path, dataset_meta, max_frames, batch_size):
    import numpy as np
    import torch
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.utils.collate import lerobot_collate_fn

    if cfg is None:
        return {"error": "no training config (train_config.json) to rebuild the dataset from"}
    if processor_path is None or not Path(processor_path, "policy_preprocessor.json").is_file():
        return {"error": f"no policy_preprocessor.json in {processor_path}"}
    dataset, split = _dataset(cfg, dataset_meta)
    n = min(max_frames, len(dataset))
    indices = sorted({int(i) for i in np.linspace(0, len(dataset) - 1, n).round()})
    loader = torch.utils.data.DataLoader(
        torch.utils.data.Subset(dataset, indices),
        batch_size=batch_size,
        shuffle=False,
        num_workers=0,
        collate_fn=lerobot_collate_fn if dataset.meta.has_language_columns else None,
    )
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=str(processor_path))
    sums: dict[str, float] = {}
    seen = 0
    was_training = policy.training
    policy.eval()
    try:
        with torch.no_grad():
            for batch in loader:
                b = len(batch["index"])
                for key in dataset.meta.camera_keys:
                    if key in batch and batch[key].dtype == torch.uint8:
                        batch[key] = batch[key].float() / 255.0
                batch = preprocessor(batch)
                loss, info = policy.forward(batch)
                for key, value in {"loss": float(loss), **(info or {})}.items():
                    if isinstance(value, int | float):
                        sums[key] = sums.get(key, 0.0) + float(value) * b
                seen += b
    finally:
        policy.train(was_training)
    return {"split": split, "frames": seen, **{k: v / max(seen, 1) for k, v in sums.items()}}
