"""Merge stage datasets built from separate collection shards with LeRobot's aggregate_datasets.

LeRobot copies data, per-episode metadata (our ``muvla/*`` columns included) and statistics; this
module checks the shards are compatible first (same stage, features and build settings), then
re-bases ``muvla/source_episode`` (an episode index, which aggregation renumbers) and writes the
merged meta/muvla.json (stop-augmentation counts summed, the share recomputed).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from lerobot_muvla.data.map_config import MapConfig
from lerobot_muvla.data.writer import BUILD_INFO, _atomic_json, _replace_dir, read_build_info

# Build settings that may differ between shards (everything else must match); merged_from is what an
# earlier merge (a DAgger round's aggregate, merged again by the next round) adds.
PER_SHARD_KEYS = ("command", "trajectories", "stop_augmentation", "truncated_texts", "collect", "merged_from")
# build_stages.py options that may differ too: how many STOP copies a shard adds (on-policy DAgger
# shards add none), which other stages the same call built, where it was written, and how the text
# id lengths were asked for (the lengths themselves are compared: text_lengths and the features).
PER_SHARD_BUILD_OPTIONS = (
    "stop_share", "max_stop_copies", "stages", "repo_prefix", "overwrite", "description_tokens", "cot_tokens",
)  # fmt: skip


def _shared(build: dict, key: str):
    """A build setting without its per-shard options."""
    value = build.get(key)
    if key == "map" and isinstance(value, dict):  # built before a MapConfig field existed: its default
        value = MapConfig.from_dict(value).to_dict()
    if key == "build" and isinstance(value, dict):
        value = {k: v for k, v in value.items() if k not in PER_SHARD_BUILD_OPTIONS}
        # No filter reads {} from a BuildConfig and {stage: None, ...} from build_stages.py's flags.
        value["sources"] = {k: v for k, v in (value.get("sources") or {}).items() if v is not None}
    return value


def _check_compatible(roots: list[Path]) -> tuple[list[dict], list[dict]]:
    infos = [json.loads((r / "meta" / "info.json").read_text()) for r in roots]
    builds = [read_build_info(r) for r in roots]
    for r, info, build in zip(roots[1:], infos[1:], builds[1:], strict=True):
        if info["features"] != infos[0]["features"]:
            diff = sorted(
                k
                for k in set(info["features"]) | set(infos[0]["features"])
                if info["features"].get(k) != infos[0]["features"].get(k)
            )
            raise ValueError(
                f"{r}: features differ from {roots[0]} at {diff} (build shards with the same "
                "--description-tokens / --cot-tokens)"
            )
        for k in set(build) | set(builds[0]):
            if k not in PER_SHARD_KEYS and _shared(build, k) != _shared(builds[0], k):
                raise ValueError(f"{r}: build setting {k!r} differs from {roots[0]}")
    return infos, builds


def merge_stage_datasets(
    roots: list[str | os.PathLike], out: str | os.PathLike, repo_id: str, overwrite: bool = False
) -> Path:
    """Aggregate the datasets at ``roots`` (in order) into ``out``."""
    import pandas as pd
    from lerobot.datasets.aggregate import aggregate_datasets

    roots = [Path(r) for r in roots]
    out = Path(out)
    if len(roots) < 2:
        raise ValueError("need at least two datasets to merge")
    for r in roots:
        if not (r / "meta" / "info.json").is_file():
            raise FileNotFoundError(f"{r}/meta/info.json not found: not a LeRobotDataset root")
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} exists; pass --overwrite to replace it")
    infos, builds = _check_compatible(roots)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        aggregate_datasets(
            repo_ids=[f"{repo_id}_part{i}" for i in range(len(roots))],
            aggr_repo_id=repo_id,
            roots=roots,
            aggr_root=tmp,
        )
        offsets, acc = [], 0
        for info in infos:
            offsets.append(acc)
            acc += info["total_episodes"]
        for path in sorted((tmp / "meta" / "episodes").rglob("*.parquet")):
            df = pd.read_parquet(path)
            if "muvla/source_episode" in df:
                shard = [max(j for j, o in enumerate(offsets) if o <= e) for e in df["episode_index"]]
                df["muvla/source_episode"] = [
                    s + offsets[j] if s >= 0 else s
                    for s, j in zip(df["muvla/source_episode"], shard, strict=True)
                ]
                t = path.with_name(f".{path.name}.tmp")
                df.to_parquet(t, index=False)
                os.replace(t, path)
        merged = dict(builds[0])
        merged["command"] = [b.get("command") for b in builds]
        merged["trajectories"] = [t for b in builds for t in b.get("trajectories", [])]
        merged["merged_from"] = [str(r.resolve()) for r in roots]
        merged["collect"] = [b.get("collect") for b in builds]
        if builds[0].get("truncated_texts") is not None:
            merged["truncated_texts"] = {
                k: sum(b["truncated_texts"].get(k, 0) for b in builds) for k in builds[0]["truncated_texts"]
            }
        if builds[0].get("stop_augmentation"):
            sas = [b["stop_augmentation"] for b in builds]
            sa = {
                k: sum(s[k] for s in sas)
                for k in (
                    "frames_before",
                    "stop_frames_before",
                    "correct_stops",
                    "frames_after",
                    "stop_frames_after",
                )
            }
            sa.update(
                copies=[s["copies"] for s in sas],
                clip_frames=sas[0]["clip_frames"],
                target_share=sas[0]["target_share"],
                reachable=all(s["reachable"] for s in sas),
            )
            # The share counts trained frames (history-only stop-clip frames have no action loss).
            sa["trained_frames_after"] = sum(s.get("trained_frames_after", s["frames_after"]) for s in sas)
            sa["history_only_frames"] = sa["frames_after"] - sa["trained_frames_after"]
            sa["share_before"] = round(sa["stop_frames_before"] / max(sa["frames_before"], 1), 4)
            sa["share_after"] = round(sa["stop_frames_after"] / max(sa["trained_frames_after"], 1), 4)
            merged["stop_augmentation"] = sa
        _atomic_json(tmp / BUILD_INFO, merged)
        out.parent.mkdir(parents=True, exist_ok=True)
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
