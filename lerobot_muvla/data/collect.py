"""Resumable, multi-process demonstration collection on train houses.

Each episode index is a pure function of the collection config (plan.py), each finished episode is
one atomically written file named by its index (trajectory.py), and a run skips the indices whose
file exists: ``kill -9`` at any moment, run the same command again, and the folder ends with every
index exactly once. ``collect.json`` pins what defines the episodes (seed, mix, houses, limits, map
and sensor settings); a resume with different values is refused, naming the field.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lerobot_muvla.constants import MAX_EPISODE_STEPS
from lerobot_muvla.data.mapstream import MapConfig
from lerobot_muvla.data.plan import SPLIT, house_episodes, house_index, shard_indices, source_for
from lerobot_muvla.data.sources import DEFAULT_MIX, parse_mix
from lerobot_muvla.data.trajectory import (
    DEFAULT_LEVEL,
    episode_path,
    list_trajectories,
    load_meta,
    remove_stale_temporaries,
    save_trajectory,
)

CONFIG_FILE = "collect.json"
# 2: object facts (and so the texts) limited to the map image's view (MapStream.view_radius()); a
# version-1 folder states every mapped object, so a resume into one is refused.
TRAJECTORY_VERSION = 2
SUMMARY_FILE = "summary.json"
# Fields that decide what episode an index is; they must match on resume.
IDENTITY_FIELDS = ("seed", "mix", "episodes_per_house", "first_house", "max_steps", "map", "driver")
DEFAULT_DRIVER_FACTORY = "lerobot_muvla.eval.policy_agent:PolicyAgent"


@dataclass(frozen=True)
class DriverConfig:
    """On-policy collection (DAgger): an agent built in each worker by ``factory`` ("module:callable",
    called with the checkpoint, ``overrides`` and the seed) drives; the mix's demonstrators only
    label. ``beta``: the probability that a step executes the demonstrator's action instead.
    ``weights_sha256`` pins the checkpoint's weights in collect.json."""

    checkpoint: str
    beta: float = 0.0
    weights_sha256: str = ""
    overrides: tuple[tuple[str, str], ...] = ()
    factory: str = DEFAULT_DRIVER_FACTORY

    def __post_init__(self) -> None:
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"driver beta must lie in [0, 1], got {self.beta}")
        if ":" not in self.factory:
            raise ValueError(f"driver factory {self.factory!r} is not 'module:callable'")

    def build(self, seed: int):
        import importlib

        module, _, name = self.factory.partition(":")
        make = getattr(importlib.import_module(module), name)
        return make(self.checkpoint, overrides=dict(self.overrides), seed=seed)


@dataclass
class CollectConfig:
    out: str
    episodes: int
    seed: int = 0
    mix: str = DEFAULT_MIX
    workers: int | None = None  # None: one per core
    shard: tuple[int, int] = (0, 1)
    episodes_per_house: int = 10
    first_house: int = 0
    max_steps: int = MAX_EPISODE_STEPS
    compress: bool = True  # zlib: ~25x smaller episode files for ~0.25 ms per frame (level 1)
    compress_level: int = DEFAULT_LEVEL  # zlib level 1..9 (6: ~1.5x smaller files, ~2x slower)
    progress: bool = True
    map: MapConfig = field(default_factory=MapConfig)
    driver: DriverConfig | None = None  # None: the demonstrators drive (plain demonstrations)

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if self.episodes_per_house < 1:
            raise ValueError(f"--episodes-per-house must be >= 1, got {self.episodes_per_house}")
        if not 1 <= self.max_steps <= MAX_EPISODE_STEPS:
            raise ValueError(f"--max-steps must lie in 1..{MAX_EPISODE_STEPS}, got {self.max_steps}")
        if not 1 <= self.compress_level <= 9:
            raise ValueError(f"--compress-level must lie in 1..9, got {self.compress_level}")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        parse_mix(self.mix)  # fail early on a bad mix

    def identity(self) -> dict:
        d = asdict(self)
        return {k: d[k] for k in IDENTITY_FIELDS}


def check_or_write_config(cfg: CollectConfig) -> None:
    """Pin the episode-defining fields in out/collect.json, or refuse a resume that changes them."""
    path = Path(cfg.out) / CONFIG_FILE
    ident = {"version": TRAJECTORY_VERSION, "split": SPLIT, **cfg.identity()}
    if path.is_file():
        old = json.loads(path.read_text())
        if isinstance(old.get("map"), dict):  # a folder from before a MapConfig field existed has its default
            old["map"] = MapConfig.from_dict(old["map"]).to_dict()
        for k, v in ident.items():
            if json.dumps(old.get(k), sort_keys=True) != json.dumps(v, sort_keys=True):
                raise ValueError(
                    f"{path}: {k} was {old.get(k)!r} when this collection started, now {v!r}; "
                    "use a new --out folder (or the original value) so episodes stay consistent"
                )
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(ident, indent=2, sort_keys=True))
    os.replace(tmp, path)


# ------------------------------------------------------------------------------ workers
_WORKER_STATE: dict = {}


def _worker_init() -> None:
    """One thread per worker: a worker is one core. OpenCV's own pool (2 threads here) made each
    small labelling or dilation ~7x slower on a loaded machine, and the language model's short
    batches are faster single-threaded."""
    import cv2

    cv2.setNumThreads(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def collect_house(
    cfg: CollectConfig, house: int, indices: list[int], timings: dict[str, float] | None = None
) -> list[dict]:
    """Play and save the given episode indices of one house; returns their small summaries.
    ``timings`` (optional) accumulates seconds per part: house, env, map, facts, agent, text, write."""
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.data.episode_runner import run_episode
    from lerobot_muvla.data.mapstream import MapStream
    from lerobot_muvla.data.sources import NoisyAgent
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv

    mix = parse_mix(cfg.mix)
    t0 = time.perf_counter()
    episodes = house_episodes(house, cfg.seed, cfg.episodes_per_house, cfg.first_house)
    m = cfg.map
    env = ObjectNavEnv(
        episodes=episodes,
        width=m.sensor_width,
        height=m.sensor_height,
        max_episode_steps=cfg.max_steps,
        render_mode=None,
    )
    key = ("stream", m)
    if key not in _WORKER_STATE:
        _WORKER_STATE[key] = MapStream(m)
    stream = _WORKER_STATE[key]
    if timings is not None:
        timings["house"] = timings.get("house", 0.0) + time.perf_counter() - t0
    out = []
    for index in indices:
        source = source_for(index, cfg.seed, mix)
        agent_key = ("agent", source.agent, cfg.seed)
        if agent_key not in _WORKER_STATE:
            _WORKER_STATE[agent_key] = make_agent(source.agent, seed=cfg.seed)
        agent = NoisyAgent(_WORKER_STATE[agent_key], source.noises)
        driver = None
        if cfg.driver is not None:
            driver_key = ("driver", cfg.driver)
            if driver_key not in _WORKER_STATE:
                _WORKER_STATE[driver_key] = cfg.driver.build(cfg.seed)
            driver = _WORKER_STATE[driver_key]
        slot = index % cfg.episodes_per_house
        beta = cfg.driver.beta if cfg.driver is not None else 0.0
        traj = run_episode(env, slot, agent, stream, index, source, cfg.seed, timings, driver, beta)
        t1 = time.perf_counter()
        save_trajectory(cfg.out, traj, compress=cfg.compress, level=cfg.compress_level)
        if timings is not None:
            timings["write"] = timings.get("write", 0.0) + time.perf_counter() - t1
        out.append(_row(traj.meta))
    return out


def _collect_house_star(args) -> list[dict]:
    return collect_house(*args)


def _row(meta: dict) -> dict:
    return {
        "index": meta["index"],
        "source": meta["source"],
        "agent": meta["agent"],
        "success": meta["success"],
        "spl": meta["spl"],
        "frames": meta["num_steps"],
    }


# ------------------------------------------------------------------------------ driver
def pending_work(cfg: CollectConfig) -> tuple[list[int], dict[int, list[int]]]:
    """(this shard's indices, {house: indices still to collect})."""
    mine = shard_indices(cfg.episodes, cfg.shard[0], cfg.shard[1], cfg.episodes_per_house)
    todo: dict[int, list[int]] = defaultdict(list)
    for i in mine:
        if not episode_path(cfg.out, i).is_file():
            todo[house_index(i, cfg.episodes_per_house)].append(i)
    return mine, dict(todo)


def collect(cfg: CollectConfig) -> dict:
    """Collect this shard's missing episodes; returns (and writes) the summary of the shard's files."""
    from tqdm import tqdm

    check_or_write_config(cfg)
    removed = remove_stale_temporaries(cfg.out)
    mine, todo = pending_work(cfg)
    n_todo = sum(len(v) for v in todo.values())
    workers = cfg.workers or os.cpu_count() or 1
    workers = max(1, min(workers, len(todo) or 1))
    tasks = [(cfg, h, idx) for h, idx in sorted(todo.items())]
    t0 = time.perf_counter()
    new_frames = 0
    bar = tqdm(
        total=n_todo, desc=f"collect shard {cfg.shard[0]}/{cfg.shard[1]}", unit="ep", disable=not cfg.progress
    )
    if workers == 1:
        _worker_init()
        results = map(_collect_house_star, tasks)
        pool = None
    else:
        pool = mp.get_context("spawn").Pool(workers, initializer=_worker_init)
        results = pool.imap_unordered(_collect_house_star, tasks)
    try:
        for rows in results:
            new_frames += sum(r["frames"] for r in rows)
            bar.update(len(rows))
            bar.set_postfix(frames=new_frames)
        if pool is not None:
            pool.close()
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()  # after close(): waits for nothing; on an error: stops the workers now
            pool.join()
    elapsed = time.perf_counter() - t0
    summary = summarize(cfg.out, mine)
    summary.update(
        {
            "shard": f"{cfg.shard[0]}/{cfg.shard[1]}",
            "collected_now": n_todo,
            "skipped_existing": len(mine) - n_todo,
            "stale_temporaries_removed": removed,
            "workers": workers,
            "seconds": round(elapsed, 2),
            "new_frames_per_s": round(new_frames / elapsed, 1) if elapsed > 0 and new_frames else 0.0,
        }
    )
    tmp = Path(cfg.out) / f"{SUMMARY_FILE}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True))
    os.replace(tmp, Path(cfg.out) / f"summary_shard{cfg.shard[0]}of{cfg.shard[1]}.json")
    return summary


def summarize(root: str | os.PathLike, indices: list[int] | None = None) -> dict:
    """Episodes, frames and success share per source over the episode files (of ``indices``)."""
    files = list_trajectories(root)
    if indices is not None:
        wanted = set(indices)
        files = {i: p for i, p in files.items() if i in wanted}
    per = defaultdict(lambda: {"episodes": 0, "frames": 0, "successes": 0, "spl_sum": 0.0})
    for _, path in files.items():
        meta = load_meta(path)
        s = per[meta["source"]]
        s["episodes"] += 1
        s["frames"] += meta["num_steps"]
        s["successes"] += int(meta["success"])
        s["spl_sum"] += meta["spl"]
    sources = {
        name: {
            "episodes": s["episodes"],
            "frames": s["frames"],
            "success": round(s["successes"] / s["episodes"], 3),
            "spl": round(s["spl_sum"] / s["episodes"], 3),
        }
        for name, s in sorted(per.items())
    }
    missing = sorted(set(indices) - set(files)) if indices is not None else []
    return {
        "episodes": len(files),
        "frames": sum(s["frames"] for s in sources.values()),
        "success": round(sum(s["successes"] for s in per.values()) / max(len(files), 1), 3),
        "per_source": sources,
        "missing_indices": missing[:20],
        "n_missing": len(missing),
    }


def format_summary(summary: dict) -> str:
    lines = [
        f"{'source':<24} {'episodes':>8} {'frames':>8} {'success':>8} {'spl':>6}",
        *(
            f"{name:<24} {s['episodes']:>8} {s['frames']:>8} {s['success']:>8.3f} {s['spl']:>6.3f}"
            for name, s in summary["per_source"].items()
        ),
        f"{'total':<24} {summary['episodes']:>8} {summary['frames']:>8} {summary['success']:>8.3f}",
    ]
    if summary.get("n_missing"):
        lines.append(f"missing indices: {summary['n_missing']} (first: {summary['missing_indices']})")
    return "\n".join(lines)
