"""The dataset card (README.md in the dataset root): sources, sizes, what each feature means and
the command that built it, on LeRobot's own card template (so the hub shows it like any LeRobot
dataset)."""

from __future__ import annotations

import os
from pathlib import Path

from lerobot_muvla.data import features as F

FEATURE_DOCS = {
    F.RGB: "RGB camera frame, uint8 H x W x 3 (history t-3..t through observation_delta_indices).",
    F.MAP: "egocentric semantic map image: heading up, agent arrow at the centre (lerobot_muvla.data.mapstream.MapStream).",
    F.STATE: "GPS+compass [x, y, yaw] relative to the episode start (Habitat convention), float32.",
    F.ACTION: "Habitat action id as float32 (1,): 0 stop, 1 move_forward, 2 turn_left, 3 turn_right.",
    F.DONE: "True on the last frame of an episode.",
    F.DESCRIPTION_IDS: "D_t = {I_t, a_0..a_t} as token ids of the shipped tokenizer, right-padded with pad_id "
    "(no statistics: the normaliser passes it through).",
    F.COT_IDS: "template chain of thought (trajectory, scene, conclusion) as token ids, right-padded.",
    F.DESCRIPTION_TEXT: "D_t as text (human-readable copy; top-level strings are not forwarded to the policy).",
    F.COT_TEXT: "template CoT as text, starting with [template].",
    F.FACTS_TEXT: "the MapFacts (objects, free space, trajectory) the texts were generated from, as JSON.",
    F.REWARD: "R_t = ((d_t - d_{t+4}) - mu_ep) / sigma_ep (or the variant named in meta/muvla.json).",
    F.DISTANCE: "privileged geodesic distance d_t to the goal's view points in metres: a label, never an input.",
    F.REWARD_COLUMNS["progress4"]: "paper reward (4-step geodesic progress, z-scored per episode).",
    F.REWARD_COLUMNS["instant"]: "ablation: 1-step progress d_t - d_{t+1}, z-scored per episode.",
    F.REWARD_COLUMNS["turning"]: "ablation: 4-step progress minus 0.25 m per turn in a_t..a_{t+3}, z-scored.",
    F.RTG: "reference RTG_t = sum_{k<K} gamma^k next.reward_{t+k} (K, gamma in meta/muvla.json).",
}


def card_markdown(summary: dict, build: dict, violations: list) -> str:
    lines = [
        f"MUVLA {summary['stage']} dataset for ObjectNav in lerobot_muvla's embedded simulator "
        "(LeRobotDataset v3.0, images stored as images).",
        "",
        f"- **Episodes:** {summary['episodes']} ({summary['augmented_episodes']} stop-augmentation clips)",
        f"- **Frames:** {summary['frames']}, at {build.get('fps', F.FPS)} fps",
        f"- **STOP share:** {summary['stop_share']:.3f} of the frames with an action loss "
        f"({summary.get('history_only_frames', 0)} `augment.history_only` frames are only history)",
        f"- **Validation:** {'OK' if not violations else f'{len(violations)} violation(s), see check.py'}",
        f"- **Built with:** `{build.get('command', 'unknown')}`",
    ]
    collects = build.get("collect") or []
    for collect in collects if isinstance(collects, list) else [collects]:
        lines.append(
            f"- **Collection:** train houses from {collect.get('first_house')} "
            f"({collect.get('episodes_per_house')} episodes per house), seed {collect.get('seed')}, "
            f"max {collect.get('max_steps')} steps, mix `{collect.get('mix')}`"
        )
    lines += [
        "",
        "### Source agents (real episodes)",
        "",
        "| source | episodes | frames | success | SPL |",
        "|---|---|---|---|---|",
    ]
    for name, s in summary["per_source"].items():
        lines.append(f"| {name} | {s['episodes']} | {s['frames']} | {s['success']:.3f} | {s['spl']:.3f} |")
    lines += [
        "",
        "Action histogram: " + ", ".join(f"{k} {v}" for k, v in summary["action_histogram"].items()),
    ]
    if build.get("stop_augmentation"):
        sa = build["stop_augmentation"]
        lines += [
            "",
            f"Stop augmentation: each correct STOP copied {sa['copies']} time(s) as a "
            f"{sa['clip_frames']}-frame clip; STOP share {sa['share_before']:.3f} -> {sa['share_after']:.3f} "
            f"(target {sa['target_share']:.3f}).",
        ]
    lines += ["", "### Features", "", "| key | dtype | shape | meaning |", "|---|---|---|---|"]
    for key, spec in summary["features"].items():
        doc = FEATURE_DOCS.get(
            key,
            "LeRobot bookkeeping."
            if key in ("timestamp", "frame_index", "episode_index", "index", "task_index")
            else "",
        )
        lines.append(f"| `{key}` | {spec['dtype']} | {tuple(spec['shape'])} | {doc} |")
    lines += [
        "",
        '`task` is the instruction ("Find a chair."). Per-episode metadata are the `muvla/*` columns of '
        "meta/episodes (source, agent, success, spl, house_seed, goal, ...); build settings in meta/muvla.json.",
        "",
        "```python",
        "from lerobot.datasets.lerobot_dataset import LeRobotDataset",
        "h = [-0.3, -0.2, -0.1, 0.0]; a = [0.0, 0.1, 0.2, 0.3]",
        "dt = {k: h for k in ('observation.images.rgb', 'observation.images.map', 'observation.state')}",
        "ds = LeRobotDataset('<repo_id>', root='<this folder>', delta_timestamps={**dt, 'action': a})",
        "```",
    ]
    return "\n".join(lines)


def lerobot_card(tags: list[str], **kwargs):
    """LeRobot 0.6.1's ``create_lerobot_dataset_card`` (no dataset_info), without importing
    ``lerobot.datasets`` (~7 s: torch and transformers come with it): its template file and the
    same huggingface_hub calls."""
    import importlib.util

    from huggingface_hub import DatasetCard, DatasetCardData

    spec = importlib.util.find_spec("lerobot")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("lerobot is not installed")
    template = Path(next(iter(spec.submodule_search_locations))) / "datasets" / "card_template.md"
    card_data = DatasetCardData(
        license=kwargs.get("license"),
        tags=["LeRobot", *tags],
        task_categories=["robotics"],
        configs=[{"config_name": "default", "data_files": "data/*/*.parquet"}],
    )
    return DatasetCard.from_template(card_data=card_data, template_str=template.read_text(), **kwargs)


def write_card(root: str | os.PathLike, summary: dict, build: dict, violations: list) -> Path:
    root = Path(root)
    card = lerobot_card(
        tags=["muvla", "objectnav", "navigation", "simulation"],
        dataset_description=card_markdown(summary, build, violations),
        license="apache-2.0",
        paper="MUVLA: Learning to Explore Object Navigation via Map Understanding",
    )
    path = root / "README.md"
    tmp = root / f".README.md.{os.getpid()}.tmp"
    tmp.write_text(str(card))
    os.replace(tmp, path)
    return path
