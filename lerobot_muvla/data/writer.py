"""Write one LeRobotDataset v3.0 (images as images) from per-episode frame arrays, atomically.

The dataset is written under a temporary sibling folder and renamed into place when complete, so a
crash never leaves a half-written dataset under the final name. Two writers produce the same
dataset (tests/test_data_fast_writer.py): ``"fast"`` (default) writes LeRobot's files directly with
pyarrow (data/v3_writer.py, ~7x faster, no LeRobot import), ``"lerobot"`` goes through
``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` / ``finalize`` and is the reference.
Then, for both:
- per-episode metadata (source agent, success, SPL, house seed, goal, ...) is added as ``muvla/*``
  columns of LeRobot's own meta/episodes table (LeRobot's aggregation keeps extra columns);
- the token-id features get no normalisation statistics: LeRobot's normaliser passes a key through
  unchanged when it has no stats for it, whatever the policy's normalization_mapping says, so ids
  reach forward as ids (with stats, MEAN_STD would turn them into floats);
- meta/muvla.json records how the dataset was built (the dataset card and check.py read it).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_muvla.data.features import FPS, TEXT_ID_KEYS

BUILD_INFO = "meta/muvla.json"


@dataclass
class EpisodeFrames:
    """One dataset episode: per-feature arrays of equal length, the task, and its metadata row.
    Consecutive episodes sharing one ``columns`` dict (stop-clip copies) are encoded once by the
    fast writer."""

    columns: dict[str, np.ndarray | list]
    task: str
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(next(iter(self.columns.values())))


def _frame_value(spec: dict, value):
    if spec["dtype"] == "string":
        return str(value)
    if spec["dtype"] in ("image", "video"):
        return np.asarray(value, np.uint8)
    arr = np.asarray(value, dtype=spec["dtype"])
    return arr.reshape(spec["shape"])


def _replace_dir(tmp: Path, final: Path) -> None:
    trash = None
    if final.exists():
        trash = final.with_name(f".{final.name}.old-{os.getpid()}")
        os.replace(final, trash)
    os.replace(tmp, final)
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)


@contextmanager
def _no_stats_for(keys: Iterable[str]):
    """LeRobot computes per-episode statistics (with quantile histograms) of every numeric feature
    in save_episode; those of the token-id features are dropped again afterwards (drop_stats), and
    over a 480-wide id vector they were most of the build's time. Skip them at the source."""
    from lerobot.datasets import dataset_writer

    skip = set(keys)
    original = dataset_writer.compute_episode_stats

    def without(episode_data, features, *args, **kwargs):
        data = {k: v for k, v in episode_data.items() if k not in skip}
        return original(data, features, *args, **kwargs)

    dataset_writer.compute_episode_stats = without
    try:
        yield
    finally:
        dataset_writer.compute_episode_stats = original


WRITERS = ("fast", "lerobot")


def write_dataset(
    root: str | os.PathLike,
    repo_id: str,
    features: dict,
    episodes: Iterable[EpisodeFrames],
    build_info: dict,
    overwrite: bool = False,
    progress: str | None = None,
    total: int | None = None,
    writer: str = "fast",
    image_workers: int = 0,
) -> Path:
    """Create the dataset at root from the episodes; returns root. ``image_workers`` processes
    encode and measure the fast writer's images (0: this process)."""
    from tqdm import tqdm

    if writer not in WRITERS:
        raise ValueError(f"writer {writer!r}: expected one of {WRITERS}")
    root = Path(root)
    if root.exists() and not overwrite:
        raise FileExistsError(f"{root} exists; pass --overwrite to replace it")
    tmp = root.with_name(f".{root.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    root.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    try:
        checked = tqdm(
            _checked(episodes, features, repo_id, rows),
            desc=progress,
            total=total,
            unit="ep",
            disable=progress is None,
        )
        if writer == "lerobot":
            _write_with_lerobot(tmp, repo_id, features, checked)
        else:
            _write_fast(tmp, features, checked, image_workers)
        if not rows:
            raise ValueError(f"no episodes to write for {repo_id}")
        _postprocess(tmp, rows, build_info)
        _replace_dir(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return root


def _checked(episodes: Iterable[EpisodeFrames], features: dict, repo_id: str, rows: list[dict]):
    """The episodes, each checked (every column a feature, all of one length); their metadata rows
    are collected into ``rows`` as they pass."""
    for ep in episodes:
        n = len(ep)
        for k, col in ep.columns.items():
            if k not in features:
                raise KeyError(f"episode {len(rows)}: column {k!r} is not a feature of {repo_id}")
            if len(col) != n:
                raise ValueError(f"episode {len(rows)}: column {k!r} has {len(col)} frames, expected {n}")
        yield ep
        rows.append(ep.meta)


def _write_fast(tmp: Path, features: dict, episodes: Iterable[EpisodeFrames], image_workers: int) -> None:
    from lerobot_muvla.data.v3_writer import V3Writer

    out = V3Writer(tmp, features, FPS, no_stats=TEXT_ID_KEYS, image_workers=image_workers)
    try:
        for ep in episodes:
            out.add_episode(ep.columns, ep.task)
    except BaseException:
        out.abort()
        raise
    out.finalize()


def _write_with_lerobot(tmp: Path, repo_id: str, features: dict, episodes: Iterable[EpisodeFrames]) -> None:
    """The reference: LeRobot's own recording API, frame by frame."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(
        repo_id=repo_id,
        fps=FPS,
        features=features,
        root=tmp,
        use_videos=False,
        image_writer_threads=2,
        video_backend="pyav",  # no videos here; naming it skips the torchcodec probe and its warning
    )
    with _no_stats_for(TEXT_ID_KEYS):
        for ep in episodes:
            for t in range(len(ep)):
                frame = {k: _frame_value(features[k], col[t]) for k, col in ep.columns.items()}
                frame["task"] = ep.task
                ds.add_frame(frame)
            ds.save_episode()
        ds.finalize()


def _atomic_json(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=_json_default))
    os.replace(tmp, path)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def _postprocess(root: Path, rows: list[dict], build_info: dict) -> None:
    # LeRobot's image staging folders stay behind, empty, once the images are embedded in parquet.
    staging = root / "images"
    if staging.is_dir() and not any(p.is_file() for p in staging.rglob("*")):
        shutil.rmtree(staging)
    add_episode_columns(root, rows)
    drop_stats(root, TEXT_ID_KEYS)
    _atomic_json(root / BUILD_INFO, build_info)


def add_episode_columns(root: Path, rows: list[dict]) -> None:
    """Add ``muvla/<key>`` columns (rows[i] for episode i) to every meta/episodes parquet file."""
    import pandas as pd

    files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root}: no meta/episodes parquet files")
    keys = sorted({k for r in rows for k in r})
    for path in files:
        df = pd.read_parquet(path)
        for k in keys:
            df[f"muvla/{k}"] = [rows[int(i)].get(k) for i in df["episode_index"]]
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        df.to_parquet(tmp, index=False)
        os.replace(tmp, path)


def drop_stats(root: Path, keys: Iterable[str]) -> None:
    """Remove the statistics of ``keys`` from meta/stats.json and the per-episode stats columns."""
    import pandas as pd

    keys = tuple(keys)
    stats_path = root / "meta" / "stats.json"
    if stats_path.is_file():
        stats = json.loads(stats_path.read_text())
        if any(k in stats for k in keys):
            _atomic_json(stats_path, {k: v for k, v in stats.items() if k not in keys})
    for path in sorted((root / "meta" / "episodes").rglob("*.parquet")):
        df = pd.read_parquet(path)
        drop = [c for c in df.columns if any(c.startswith(f"stats/{k}/") for k in keys)]
        if drop:
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            df.drop(columns=drop).to_parquet(tmp, index=False)
            os.replace(tmp, path)


def read_build_info(root: str | os.PathLike) -> dict:
    path = Path(root) / BUILD_INFO
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: {root} was not built by lerobot_muvla's build_stages")
    return json.loads(path.read_text())
