"""The model card (README.md) of a pushed MUVLA checkpoint: which stage it is and what trained,
the data it learned from (with the stage dataset's provenance from meta/muvla.json and the source
agents of meta/episodes), training settings, measured metrics, and how to run it by repo id.

Built without LeRobot's ``generate_model_card``: that one calls ``ModelCard.validate()``, which
posts to huggingface.co whatever HF_ENDPOINT says; the hub we push to validates the YAML itself
when the card is committed.
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_muvla.constants import STAGE_NUMBERS

STAGE_TEXT = {
    "map_understanding": "stage 1, map understanding: map description D_t and chain of thought from the map",
    "behavior_cloning": "stage 2, behaviour cloning: the next 4 actions (cross-entropy), D_t as auxiliary text",
    "reward_amplification": "stage 3, reward amplification: RTG-weighted behaviour cloning + RTG regression",
}


def parts_status(policy) -> tuple[list[str], list[str]]:
    """(trained, frozen) network parts, read from requires_grad (``model.<part>.*`` parameter names)."""
    trained: dict[str, bool] = {}
    for name, p in policy.named_parameters():
        parts = name.split(".")
        part = parts[1] if parts[0] == "model" and len(parts) > 2 else parts[0]
        trained[part] = trained.get(part, False) or p.requires_grad
    return sorted(k for k, v in trained.items() if v), sorted(k for k, v in trained.items() if not v)


def dataset_provenance(root: str | Path | None) -> dict:
    """What build_stages recorded (stage, command, collection) and the per-source episode table of
    meta/episodes, from a local dataset root; {} when there is none."""
    if root is None or not Path(root, "meta", "info.json").is_file():
        return {}
    import pandas as pd

    root = Path(root)
    out: dict = {}
    build = root / "meta" / "muvla.json"
    if build.is_file():
        info = json.loads(build.read_text())
        out = {k: info.get(k) for k in ("stage", "command", "collect", "reward", "stop_augmentation")}
    files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    if files:
        eps = pd.concat([pd.read_parquet(f) for f in files])
        if "muvla/source" in eps:
            real = eps[~eps["muvla/augmented"].astype(bool)] if "muvla/augmented" in eps else eps
            out["sources"] = {
                str(name): {
                    "episodes": int(len(g)),
                    "frames": int(g["length"].sum()),
                    "success": float(g["muvla/success"].astype(float).mean()),
                }
                for name, g in real.groupby("muvla/source")
            }
    return out


def _fmt(v) -> str:
    return f"{v:.4f}" if isinstance(v, float) else str(v)


def _data_lines(dataset_repo_id: str, dataset_meta, prov: dict) -> list[str]:
    lines = ["## Data", "", f"- **Dataset:** `{dataset_repo_id}`"]
    if dataset_meta is not None:
        tasks = [str(t) for t in dataset_meta.tasks.index] if dataset_meta.tasks is not None else []
        lines.append(
            f"- **Size:** {dataset_meta.total_episodes} episodes, {dataset_meta.total_frames} frames at "
            f"{dataset_meta.fps} fps, {len(tasks)} tasks ({', '.join(tasks[:6])}{' ...' if len(tasks) > 6 else ''})"
        )
    if prov.get("stage"):
        lines.append(f"- **Stage dataset:** {prov['stage']}, built with `{prov.get('command') or 'unknown'}`")
    collects = prov.get("collect") or []
    for c in collects if isinstance(collects, list) else [collects]:
        lines.append(
            f"- **Demonstrations:** mix `{c.get('mix')}`, seed {c.get('seed')}, train houses from "
            f"{c.get('first_house')}, max {c.get('max_steps')} steps"
        )
    if prov.get("sources"):
        lines += ["", "| source agent | episodes | frames | success |", "|---|---|---|---|"]
        for name, s in prov["sources"].items():
            lines.append(f"| {name} | {s['episodes']} | {s['frames']} | {s['success']:.3f} |")
    return lines + [""]


def _metric_lines(metrics: dict | None, evaluation: dict | None) -> list[str]:
    lines = ["## Metrics", ""]
    if metrics and "error" not in metrics:
        lines += [
            f"Measured at push time on {metrics['frames']} frames of {metrics['split']}, eval mode, "
            "through the saved pre-processor:",
            "",
            "| metric | value |",
            "|---|---|",
        ]
        lines += [f"| {k} | {_fmt(v)} |" for k, v in metrics.items() if k not in ("split", "frames")]
    else:
        reason = (metrics or {}).get("error", "not requested")
        lines.append(f"Not measured at push time: {reason}.")
    if evaluation:
        lines += ["", "Evaluation (ObjectNav, as given to the push):", "", "| metric | value |", "|---|---|"]
        lines += [f"| {k} | {_fmt(v)} |" for k, v in evaluation.items() if isinstance(v, int | float | str)]
    return lines + [""]


def _training_lines(cfg) -> list[str]:
    if cfg is None:
        return []
    from lerobot import __version__

    opt = getattr(cfg, "optimizer", None)
    return [
        "## Training",
        "",
        f"- **Steps:** {cfg.steps}, batch size {cfg.batch_size}, seed {cfg.seed}",
        f"- **Optimizer:** {getattr(opt, 'type', None)}, lr {getattr(opt, 'lr', None)}",
        f"- **LeRobot:** {__version__}",
        "",
    ]


def _feature_lines(config) -> list[str]:
    lines = ["## Inputs and outputs", "", "| feature | type | shape |", "|---|---|---|"]
    for name, f in {**(config.input_features or {}), **(config.output_features or {})}.items():
        lines.append(f"| `{name}` | {getattr(f.type, 'value', f.type)} | {tuple(f.shape)} |")
    return lines + [""]


def muvla_model_card(
    policy,
    dataset_repo_id: str,
    license: str | None = None,
    tags: list[str] | None = None,
    cfg=None,
    dataset_meta=None,
    metrics: dict | None = None,
    evaluation: dict | None = None,
):
    """A huggingface_hub ModelCard for ``policy`` (a MUVLAPolicy), not validated online."""
    from huggingface_hub import ModelCard, ModelCardData

    config = policy.config
    stage = getattr(config, "stage", None)
    repo_id = getattr(config, "repo_id", None) or "<repo_id>"
    data = ModelCardData(
        license=license or "apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted(set(tags or []) | {"robotics", "lerobot", "muvla", "objectnav"}),
        model_name="muvla",
        datasets=dataset_repo_id,
    )
    trained, frozen = parts_status(policy)
    n_params = sum(p.numel() for p in policy.parameters())
    n_train = sum(p.numel() for p in policy.parameters() if p.requires_grad)
    lines = [
        f"# MUVLA, stage {STAGE_NUMBERS.get(stage, '?')} ({stage}), for ObjectNav",
        "",
        'MUVLA ("Learning to Explore Object Navigation via Map Understanding") is a map-understanding '
        "vision-language-action policy: it reads the RGB history, an egocentric semantic map and the "
        'instruction ("Find a chair.") and predicts Habitat actions (0 stop, 1 forward, 2 left, 3 right). '
        "Trained with [LeRobot](https://github.com/huggingface/lerobot) and the `lerobot_policy_muvla` plugin.",
        "",
        "## Stage",
        "",
        f"- **Stage:** {STAGE_TEXT.get(stage, stage)}",
        f"- **Trained parts:** {', '.join(trained) or 'none'}",
        f"- **Frozen parts:** {', '.join(frozen) or 'none'}",
        f"- **Parameters:** {n_params:,} ({n_train:,} trainable in this stage)",
        f"- **Map input:** {'on' if getattr(config, 'use_map', True) else 'off (ablation)'}",
        "",
        *_data_lines(dataset_repo_id, dataset_meta, dataset_provenance(getattr(dataset_meta, "root", None))),
        *_training_lines(cfg),
        *_metric_lines(metrics, evaluation),
        *_feature_lines(config),
        "## Use",
        "",
        "```bash",
        "pip install lerobot_policy_muvla   # the plugin registers itself with every lerobot-* command",
        f"lerobot-eval --policy.path={repo_id} --env.type=objectnav --eval.n_episodes=50 --eval.batch_size=1",
        f"lerobot-train --policy.path={repo_id} --policy.stage=<next stage> --dataset.repo_id=<stage dataset>",
        "```",
    ]
    return ModelCard(f"---\n{data.to_yaml()}\n---\n\n" + "\n".join(lines) + "\n")


def training_push_card(policy, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
    """MUVLAPolicy.generate_model_card (what ``lerobot-train --policy.push_to_hub=true`` puts on the
    hub): the card with metrics measured on the checkpoint lerobot-train has just saved."""
    from lerobot_muvla.hub.metrics import measure_policy

    output_dir = getattr(cfg, "output_dir", None)
    processor_path = Path(output_dir, "checkpoints", "last", "pretrained_model") if output_dir else None
    metrics = measure_policy(policy, cfg, processor_path, dataset_meta)
    return muvla_model_card(policy, dataset_repo_id, license, tags, cfg, dataset_meta, metrics)
