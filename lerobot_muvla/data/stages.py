"""Build the three stage datasets from collected trajectories (one or several collection folders).

stage1 map understanding: map image (+ RGB, state, action for a uniform policy interface) with the
        D_t and CoT token ids as targets (switches --no-cot / --no-description for the ablations).
stage2 behaviour cloning: RGB (history through delta indices), map, state, task, action, D_t ids
        as auxiliary text, with stop augmentation (augment.py) to a target share of STOP frames.
stage3 reward: stage 2's features (no augmentation: rewards are per real episode) plus next.reward
        (the chosen R_t), distance_to_goal (d_t, privileged), the three reward variants and RTG.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lerobot_muvla.data import features as F
from lerobot_muvla.data.augment import StopAugmentation, history_only_frames, plan_stop_augmentation
from lerobot_muvla.data.collect import CONFIG_FILE, IDENTITY_FIELDS
from lerobot_muvla.data.rewards import HORIZON, REWARD_TYPES, episode_rewards, rtg
from lerobot_muvla.data.text import pad_ids, rounded_length, shipped_tokenizer, token_lists
from lerobot_muvla.data.trajectory import (
    Trajectory,
    list_trajectories,
    load_meta,
    load_texts,
    load_trajectory,
)
from lerobot_muvla.data.writer import WRITERS, EpisodeFrames, write_dataset


@dataclass
class BuildConfig:
    trajectories: list[str]
    out: str
    stages: tuple[str, ...] = F.STAGES
    repo_prefix: str = "local/muvla"
    with_cot: bool = True
    with_description: bool = True
    stop_share: float = 0.10
    stop_clip_frames: int = 7  # chunk_size + n_history: see data/augment.py
    max_stop_copies: int = 50
    reward: str = "progress4"
    rtg_horizon: int = HORIZON
    rtg_gamma: float = 0.9
    description_tokens: int | None = None  # None: longest text, rounded up to 32
    cot_tokens: int | None = None
    sources: dict[str, list[str] | None] = field(default_factory=dict)  # stage -> allowed sources
    overwrite: bool = False
    progress: bool = True
    command: str = ""
    workers: int = 1  # stages built in parallel processes (at most 3)
    writer: str = "fast"  # "lerobot": LeRobot's add_frame/save_episode, the reference (same dataset)
    image_workers: int = 0  # processes encoding each stage's images (fast writer; 0: the stage's own)

    def __post_init__(self) -> None:
        bad = [s for s in self.stages if s not in F.STAGES]
        if bad or not self.stages:
            raise ValueError(f"unknown stages {bad or self.stages}; expected a subset of {F.STAGES}")
        if self.reward not in REWARD_TYPES:
            raise ValueError(f"--reward {self.reward!r}: expected one of {REWARD_TYPES}")
        if not self.trajectories:
            raise ValueError("need at least one --trajectories folder")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        if self.image_workers < 0:
            raise ValueError(f"--image-workers must be >= 0, got {self.image_workers}")
        if self.writer not in WRITERS:
            raise ValueError(f"--writer {self.writer!r}: expected one of {WRITERS}")
        if not (self.with_cot or self.with_description) and "stage1" in self.stages:
            raise ValueError("--no-cot and --no-description together leave stage1 without a target")


# ------------------------------------------------------------------------------ inputs
@dataclass
class TrajectoryIndex:
    """All episode files of the input folders, their metadata, and the collection identity."""

    files: dict[int, Path]
    metas: dict[int, dict]
    collect: dict


def index_trajectories(folders: list[str]) -> TrajectoryIndex:
    files: dict[int, Path] = {}
    identity: dict | None = None
    for folder in folders:
        cfg_path = Path(folder) / CONFIG_FILE
        if not cfg_path.is_file():
            raise FileNotFoundError(f"{cfg_path} not found: {folder} is not a collect.py output folder")
        ident = json.loads(cfg_path.read_text())
        if identity is None:
            identity = ident
        for k in IDENTITY_FIELDS:
            if json.dumps(ident.get(k), sort_keys=True) != json.dumps(identity.get(k), sort_keys=True):
                raise ValueError(
                    f"{cfg_path}: {k} differs from the first folder's ({ident.get(k)!r} vs {identity.get(k)!r})"
                )
        for i, p in list_trajectories(folder).items():
            if i in files:
                raise ValueError(f"episode index {i} appears in both {files[i]} and {p}")
            files[i] = p
    if not files:
        raise FileNotFoundError(
            f"no episode files under {', '.join(str(Path(f) / 'episodes') for f in folders)}"
        )
    files = dict(sorted(files.items()))
    return TrajectoryIndex(files, {i: load_meta(p) for i, p in files.items()}, identity)


def _selected(index: TrajectoryIndex, allowed: list[str] | None) -> list[int]:
    if not allowed:
        return list(index.files)
    return [i for i, m in index.metas.items() if m["source"] in allowed or m["agent"] in allowed]


# ------------------------------------------------------------------------------ rows
def episode_row(meta: dict, augmented: bool = False, source_episode: int = -1) -> dict:
    e = meta["episode"]
    return {
        "source": meta["source"],
        "agent": meta["agent"],
        "success": bool(meta["success"]),
        "spl": float(meta["spl"]),
        "soft_spl": float(meta["soft_spl"]),
        "house_seed": int(meta["house_seed"]),
        "goal": meta["goal"],
        "episode_id": e["episode_id"],
        "trajectory_index": int(meta["index"]),
        "start_distance": float(meta["start_distance"]),
        "final_distance": float(meta["final_distance"]),
        "num_steps": int(meta["num_steps"]),
        "called_stop": bool(meta["called_stop"]),
        "truncated": bool(meta["truncated"]),
        "augmented": bool(augmented),
        "source_episode": int(source_episode),
    }


class Texts:
    """Token ids of a trajectory's texts at the build's fixed lengths (counts truncations)."""

    def __init__(self, tokenizer, lengths: dict[str, int]):
        self.tokenizer, self.lengths = tokenizer, lengths
        self.truncated = dict.fromkeys(lengths, 0)

    def ids(self, key: str, texts: list[str]) -> np.ndarray:
        arr, n = pad_ids(token_lists(self.tokenizer, texts), self.lengths[key], self.tokenizer.pad_token_id)
        self.truncated[key] += n
        return arr


def base_columns(traj: Trajectory, texts: Texts) -> dict:
    t = len(traj)
    done = np.zeros(t, bool)
    done[-1] = True
    return {
        F.RGB: traj.rgb,
        F.MAP: traj.map,
        F.STATE: traj.state.astype(np.float32),
        F.ACTION: traj.action.astype(np.float32).reshape(t, 1),
        F.DONE: done,
        F.DESCRIPTION_IDS: texts.ids("description", traj.description),
        F.DESCRIPTION_TEXT: traj.description,
    }


def stage1_columns(traj: Trajectory, texts: Texts, cfg: BuildConfig) -> dict:
    cols = base_columns(traj, texts)
    if not cfg.with_description:
        del cols[F.DESCRIPTION_IDS], cols[F.DESCRIPTION_TEXT]
    if cfg.with_cot:
        cols[F.COT_IDS] = texts.ids("cot", traj.cot)
        cols[F.COT_TEXT] = traj.cot
    cols[F.FACTS_TEXT] = traj.facts
    return cols


def stage3_columns(traj: Trajectory, texts: Texts, cfg: BuildConfig) -> dict:
    cols = base_columns(traj, texts)
    rewards = episode_rewards(traj.distance, traj.action)
    cols[F.REWARD] = rewards[cfg.reward]
    cols[F.DISTANCE] = traj.distance[:-1].astype(np.float32)
    for kind, col in F.REWARD_COLUMNS.items():
        cols[col] = rewards[kind]
    cols[F.RTG] = rtg(rewards[cfg.reward], cfg.rtg_horizon, cfg.rtg_gamma)
    return cols


def with_history_only(cols: dict, leading: int) -> dict:
    """cols plus augment.history_only: True on the first ``leading`` frames (see data/augment.py)."""
    flags = np.zeros(len(cols[F.ACTION]), bool)
    flags[:leading] = True
    return {**cols, F.HISTORY_ONLY: flags}


# ------------------------------------------------------------------------------ build
def text_lengths(index: TrajectoryIndex, ids: list[int], cfg: BuildConfig, tokenizer) -> dict[str, int]:
    fixed = {"description": cfg.description_tokens, "cot": cfg.cot_tokens}
    if all(v is not None for v in fixed.values()):
        return {k: int(v) for k, v in fixed.items()}
    longest = {"description": 1, "cot": 1}
    for i in ids:
        texts = load_texts(index.files[i])
        for key in longest:
            lists = token_lists(tokenizer, texts[key])
            longest[key] = max(longest[key], max(len(x) for x in lists))
    return {k: int(fixed[k]) if fixed[k] is not None else rounded_length(longest[k]) for k in longest}


def build_stages(cfg: BuildConfig) -> dict:
    """Write OUT/stage1..3 (those in cfg.stages), up to cfg.workers stages at once; returns a report
    per stage. Every stage is checked for existing output before any is written."""
    tokenizer = shipped_tokenizer()
    index = index_trajectories(cfg.trajectories)
    for stage in cfg.stages:
        if (Path(cfg.out) / stage).exists() and not cfg.overwrite:
            raise FileExistsError(f"{Path(cfg.out) / stage} exists; pass --overwrite to replace it")
        if not _selected(index, cfg.sources.get(stage)):
            raise ValueError(f"{stage}: no episode matches sources {cfg.sources.get(stage)}")
        driven = [i for i in _selected(index, cfg.sources.get(stage)) if index.metas[i].get("driver")]
        if stage == "stage3" and driven:
            raise ValueError(
                f"stage3: episode {driven[0]} (and {len(driven) - 1} more) was driven by a policy (DAgger): its "
                "labels are the demonstrator's, its rewards the driver's; build stage2 from it (--stages stage2)"
            )
    all_ids = sorted({i for s in cfg.stages for i in _selected(index, cfg.sources.get(s))})
    lengths = text_lengths(index, all_ids, cfg, tokenizer)
    workers = max(1, min(cfg.workers, len(cfg.stages)))
    if workers == 1:
        return {stage: build_stage(cfg, stage, index, lengths, tokenizer) for stage in cfg.stages}
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {stage: pool.submit(build_stage, cfg, stage, index, lengths) for stage in cfg.stages}
        return {stage: f.result() for stage, f in futures.items()}


def build_stage(cfg: BuildConfig, stage: str, index: TrajectoryIndex, lengths: dict, tokenizer=None) -> dict:
    """Write OUT/<stage>; returns its report (root, episodes, stop augmentation, truncated texts)."""
    tokenizer = tokenizer or shipped_tokenizer()
    ids = _selected(index, cfg.sources.get(stage))
    image_size = int(index.collect["map"]["image_size"])
    rgb_size = int(index.collect["map"]["sensor_width"])
    texts = Texts(tokenizer, lengths)
    feats = F.stage_features(
        stage,
        image_size,
        rgb_size,
        lengths["description"],
        lengths["cot"],
        cfg.with_description,
        cfg.with_cot,
    )
    for key in F.TEXT_ID_KEYS:
        if key in feats:
            feats[key]["info"] = {"tokenizer": "lerobot_muvla shipped", "pad_id": int(tokenizer.pad_token_id)}
    stop: StopAugmentation | None = None
    if stage == "stage2":
        metas = [index.metas[i] for i in ids]
        stop = plan_stop_augmentation(
            [m["num_steps"] for m in metas],
            [m["called_stop"] for m in metas],
            [m["success"] for m in metas],
            cfg.stop_share,
            cfg.stop_clip_frames,
            cfg.max_stop_copies,
        )
    episodes = _stage_episodes(stage, index, ids, texts, cfg, stop)
    n_eps = len(ids) + (stop.copies * stop.correct_stops if stop else 0)
    info = build_info(stage, cfg, index, lengths, tokenizer, stop)
    root = write_dataset(
        Path(cfg.out) / stage,
        f"{cfg.repo_prefix}_{stage}",
        feats,
        episodes,
        info,
        overwrite=cfg.overwrite,
        progress=f"build {stage}" if cfg.progress else None,
        total=n_eps,
        writer=cfg.writer,
        image_workers=cfg.image_workers,
    )
    _update_build_info(root, {"truncated_texts": dict(texts.truncated)})
    return {
        "root": str(root),
        "episodes": n_eps,
        "stop_augmentation": stop.to_dict() if stop else None,
        "truncated_texts": dict(texts.truncated),
    }


def _update_build_info(root: Path, extra: dict) -> None:
    from lerobot_muvla.data.writer import BUILD_INFO, _atomic_json

    path = root / BUILD_INFO
    info = json.loads(path.read_text())
    info.update(extra)
    _atomic_json(path, info)


def _stage_episodes(stage, index, ids, texts, cfg, stop):
    columns = {
        "stage1": lambda tr: stage1_columns(tr, texts, cfg),
        "stage2": lambda tr: with_history_only(base_columns(tr, texts), 0),
        "stage3": lambda tr: stage3_columns(tr, texts, cfg),
    }[stage]
    position: dict[int, int] = {}
    truncated: dict[int, dict[str, int]] = {}  # texts of each trajectory cut to the id length
    for n, i in enumerate(ids):
        traj = load_trajectory(index.files[i])
        position[i] = n
        before = dict(texts.truncated)
        cols = columns(traj)
        truncated[i] = {k: texts.truncated[k] - before[k] for k in before}
        yield EpisodeFrames(cols, traj.meta["task"], episode_row(traj.meta))
    if stop is None or stop.copies == 0:
        return
    for i in ids:
        if not index.metas[i]["success"]:
            continue
        traj = load_trajectory(index.files[i])
        clip_len = min(stop.clip_frames, len(traj))
        before = dict(texts.truncated)
        clip = columns(traj.tail(clip_len))  # == the last clip_len frames of columns(traj)
        # truncated_texts counts every tokenised trajectory: the clips' once more, whole.
        texts.truncated = {k: before[k] + truncated[i][k] for k in before}
        if stage == "stage2":
            clip = with_history_only(clip, history_only_frames(clip_len))
        # One columns object for all copies: the writer encodes and measures the clip once.
        for _ in range(stop.copies):
            yield EpisodeFrames(clip, traj.meta["task"], episode_row(traj.meta, True, position[i]))


def build_info(stage, cfg: BuildConfig, index: TrajectoryIndex, lengths, tokenizer, stop) -> dict:
    info = {
        "built_by": "lerobot_muvla.data.stages",
        "stage": stage,
        "command": cfg.command or " ".join(shlex.quote(a) for a in sys.argv),
        "trajectories": [os.path.abspath(t) for t in cfg.trajectories],
        "collect": index.collect,
        "map": index.collect["map"],
        "tokenizer": {
            "source": "lerobot_muvla/assets/tokenizer",
            "pad_id": int(tokenizer.pad_token_id),
            "vocab_size": len(tokenizer),
        },
        "text_lengths": lengths,
        "sources": cfg.sources.get(stage),
        "fps": F.FPS,
        "build": {
            k: v
            for k, v in asdict(cfg).items()
            if k not in ("trajectories", "out", "command", "progress", "workers", "writer", "image_workers")
        },
    }
    if stage == "stage1":
        info["ablation"] = {"cot": cfg.with_cot, "description": cfg.with_description}
    if stage == "stage2":
        info["stop_augmentation"] = stop.to_dict()
    if stage == "stage3":
        info["reward"] = {
            "next.reward": cfg.reward,
            "variants": dict(F.REWARD_COLUMNS),
            "horizon": HORIZON,
            "rtg_horizon": cfg.rtg_horizon,
            "rtg_gamma": cfg.rtg_gamma,
        }
    return info
