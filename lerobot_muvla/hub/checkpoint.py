"""Push a MUVLA checkpoint that is already on disk (a lerobot-train output folder, a step folder
or its pretrained_model/) with the same files lerobot-train pushes and our model card, in one
commit. For checkpoints trained with --policy.push_to_hub=false, or whose push failed."""

from __future__ import annotations

import json
import os
from pathlib import Path

from lerobot_muvla.hub.upload import PushResult, check_repo_id, folder_files, push_files

PUSHED_SUFFIXES = (".safetensors", ".json", ".yaml")  # what LeRobot's push_model_to_hub uploads (+ card)


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """The pretrained_model folder (config.json + model.safetensors) at or under ``path``."""
    p = Path(path)
    for c in (p, p / "pretrained_model", p / "checkpoints" / "last" / "pretrained_model"):
        if (c / "config.json").is_file() and (c / "model.safetensors").is_file():
            return c
    raise FileNotFoundError(
        f"{p}: no checkpoint (config.json + model.safetensors) in it, in pretrained_model/ or in "
        "checkpoints/last/pretrained_model/"
    )


def _local_dataset_meta(cfg):
    """The training dataset's metadata when it is on this machine (never downloaded for a card)."""
    root = getattr(getattr(cfg, "dataset", None), "root", None)
    if root is None or not Path(root, "meta", "info.json").is_file():
        return None
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    return LeRobotDatasetMetadata(cfg.dataset.repo_id, root=root)


def checkpoint_card(ckpt: Path, repo_id: str, evaluation: dict | None = None, measure: bool = True):
    """The model card of the checkpoint at ``ckpt``, as it will be seen at ``repo_id``."""
    from lerobot.configs.train import TrainPipelineConfig

    from lerobot_muvla import register_with_lerobot
    from lerobot_muvla.hub.metrics import measure_policy
    from lerobot_muvla.hub.model_card import muvla_model_card
    from lerobot_muvla.modeling_muvla import MUVLAPolicy

    register_with_lerobot()  # train_config.json names --policy.type=muvla and --env.type=objectnav
    policy = MUVLAPolicy.from_pretrained(str(ckpt))
    policy.config.repo_id = repo_id
    cfg = TrainPipelineConfig.from_pretrained(str(ckpt)) if (ckpt / "train_config.json").is_file() else None
    meta = _local_dataset_meta(cfg)
    if not measure:
        metrics = {"error": "--no-metrics was given"}
    elif meta is None:
        metrics = {"error": "the training dataset is not on this machine"}
    else:
        metrics = measure_policy(policy, cfg, ckpt, meta)
    dataset_repo_id = cfg.dataset.repo_id if cfg is not None else "unknown"
    return muvla_model_card(
        policy, dataset_repo_id, policy.config.license, policy.config.tags, cfg, meta, metrics, evaluation
    )


def push_checkpoint(
    path: str | os.PathLike,
    repo_id: str | None,
    *,
    private: bool = False,
    endpoint: str | None = None,
    evaluation: dict | None = None,
    measure: bool = True,
) -> PushResult:
    """Push the checkpoint at ``path`` to model repo ``repo_id`` (one commit: weights, configs,
    processors, card). ``evaluation`` (e.g. a muvla-eval summary) goes on the card as given."""
    ckpt = resolve_checkpoint(path)
    repo_id = check_repo_id(repo_id, f"checkpoint {ckpt}")
    config = json.loads((ckpt / "config.json").read_text())
    if config.get("type") != "muvla":
        raise ValueError(f"{ckpt / 'config.json'}: policy type {config.get('type')!r}, expected 'muvla'")
    card = checkpoint_card(ckpt, repo_id, evaluation, measure)
    files: dict[str, Path | bytes] = {
        p: f for p, f in folder_files(ckpt).items() if p.endswith(PUSHED_SUFFIXES) and "/" not in p
    }
    files["README.md"] = str(card).encode()
    step = ckpt.parent.name if ckpt.name == "pretrained_model" else "?"
    result, _ = push_files(
        files,
        repo_id=repo_id,
        repo_type="model",
        message=f"Upload MUVLA {config.get('stage')} checkpoint (step {step})",
        local=ckpt,
        private=private,
        endpoint=endpoint,
    )
    return result
