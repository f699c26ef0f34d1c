"""Write a LeRobotDataset v3.0 (images stored as PNG in parquet) directly with pyarrow: the files
``LeRobotDataset.create`` + ``add_frame`` + ``save_episode`` + ``finalize`` write, in a stage build
~7x faster (docs/datasets.md).

LeRobot's path per episode: a PNG file per frame and image feature (image writer threads), a
``datasets.Dataset`` built from the episode with ``from_dict`` and an in-memory ``map`` that reads
the PNG files back into the table (~0.1 s per episode whatever its length, a third of it
fingerprinting the map's arguments with dill), statistics of the decoded images over a 3-wide
numpy reduction, and meta/info.json and meta/stats.json rewritten. Here
the PNG bytes are made in memory with the same settings (data/png.py), the arrow table is built
straight from the arrays, the statistics are LeRobot's numbers computed from the arrays
(data/episode_stats.py), and the JSON files are written once. Consecutive episodes holding the same
column arrays (stop-augmentation copies) reuse the first one's PNGs and statistics.

What is the same: the file layout, row groups (one per episode), data-file rollover at the same size
rule, every column's type and value, the PNG bytes, meta/info.json and meta/tasks.parquet byte for
byte, the meta/episodes table and every statistic bit for bit. What differs: the data files' schema
metadata has no ``datasets`` fingerprint, and meta/stats.json lists features in feature order
(LeRobot's order comes from a set and changes from run to run).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lerobot_muvla.data import v3_format as V3
from lerobot_muvla.data.episode_stats import IMAGE_DTYPES, aggregate, episode_stats
from lerobot_muvla.data.png import ImagePool

PER_EPISODE = ("episode_index", "index")  # the only columns that differ between repeated episodes


@dataclass
class _Pending:
    """An episode whose columns and numeric statistics are ready and whose images may still be
    encoding (``images``: key -> handle of (PNG bytes, statistics))."""

    index: int
    length: int
    task: str
    columns: dict
    images: dict
    stats: dict


class V3Writer:
    """add_episode(columns, task) for each episode in order, then finalize(); ``no_stats`` are
    features whose statistics LeRobot should not compute (data/writer.py's token ids);
    ``image_workers`` processes encode and measure the images (0: this process)."""

    def __init__(self, root: str | Path, features: dict, fps: int, no_stats=(), image_workers: int = 0):
        self.root = Path(root)
        self.features = V3.dataset_features(features)
        self.fps = int(fps)
        self.no_stats = tuple(no_stats)
        self.schema = V3.data_schema(self.features)
        self.image_keys = [k for k, s in self.features.items() if s["dtype"] in IMAGE_DTYPES]
        self.tasks: dict[str, int] = {}
        self.stats: dict | None = None
        self.episodes = 0
        self.frames = 0
        self._images = ImagePool(image_workers)
        self._pending: collections.deque[_Pending] = collections.deque()
        self._max_pending = 4 * image_workers
        self._last: tuple | None = None  # (columns object, task, image handles, buffer, statistics)
        self._data = _DataFiles(self.root, self.schema)
        self._meta = _EpisodeMeta(self.root)
        self.root.mkdir(parents=True, exist_ok=True)

    # ---------------------------------------------------------------- episodes
    def add_episode(self, columns: dict, task: str) -> None:
        """Queue one episode: ``columns`` holds every user feature (T frames each). An episode
        passing the previous episode's very ``columns`` object (unchanged) and task reuses its PNGs
        and statistics; only its index columns differ."""
        missing = [k for k in self.features if k not in columns and k not in V3.DEFAULT_FEATURES]
        extra = [k for k in columns if k not in self.features or k in V3.DEFAULT_FEATURES]
        if missing or extra:
            raise ValueError(f"episode {self.episodes}: missing features {missing}, unexpected {extra}")
        n = _length(columns)
        index = self.episodes
        if task not in self.tasks:
            self.tasks[task] = len(self.tasks)
        same = self._last is not None and self._last[0] is columns and self._last[1] == task
        if same:
            _, _, images, buffer, kept = self._last
        else:
            buffer = {k: _buffer_column(self.features[k], columns[k], n) for k in columns}
            images = {k: self._images.submit(buffer[k]) for k in self.image_keys}
        full = {**buffer, **self._bookkeeping(n, index, task)}
        full = {k: full[k] for k in self.features}  # LeRobot's episode buffer is in feature order
        numeric = {k: v for k, v in full.items() if k not in images}
        if same:
            stats = {**kept, **episode_stats({k: full[k] for k in PER_EPISODE}, self.features)}
        else:
            stats = episode_stats(numeric, self.features, skip=self.no_stats)
            kept = {k: v for k, v in stats.items() if k not in PER_EPISODE}
        self._last = (columns, task, images, buffer, kept)
        self._pending.append(_Pending(index, n, task, full, images, stats))
        self.episodes += 1
        self.frames += n
        while len(self._pending) > self._max_pending:
            self._flush_one()

    def _bookkeeping(self, n: int, episode: int, task: str) -> dict:
        """LeRobot's timestamp (frame_index / fps as float64 until it is stored as float32),
        frame_index, episode_index, index and task_index columns of one episode."""
        frame_index = np.arange(n, dtype=np.int64)
        return {
            "timestamp": frame_index / self.fps,
            "frame_index": frame_index,
            "episode_index": np.full(n, episode, dtype=np.int64),
            "index": np.arange(self.frames, self.frames + n, dtype=np.int64),
            "task_index": np.full(n, self.tasks[task], dtype=np.int64),
        }

    def _flush_one(self) -> None:
        ep = self._pending.popleft()
        done = {k: ImagePool.result(h) for k, h in ep.images.items()}
        images = {k: pngs for k, (pngs, _) in done.items()}
        measured = {**ep.stats, **{k: stats for k, (_, stats) in done.items()}}
        stats = {k: measured[k] for k in self.features if k in measured}  # feature order
        self.stats = aggregate(self.stats, stats)
        table = _episode_table(self.schema, self.features, ep.columns, images, ep.length)
        where = self._data.write(table, ep.length)
        self._meta.add(ep.index, ep.task, ep.length, where, stats)

    # ---------------------------------------------------------------- finish
    def finalize(self) -> None:
        """Write what is pending, close the files, write tasks, info and stats."""
        import pandas as pd

        try:
            while self._pending:
                self._flush_one()
        finally:
            self._images.close()
            self._data.close()
        self._meta.close()
        tasks = pd.DataFrame(
            {"task_index": range(len(self.tasks))}, index=pd.Index(list(self.tasks), name="task")
        )
        (self.root / V3.TASKS_PATH).parent.mkdir(parents=True, exist_ok=True)
        tasks.to_parquet(self.root / V3.TASKS_PATH)
        info = V3.info_dict(self.features, self.fps, self.episodes, self.frames, len(self.tasks))
        V3.write_json(info, self.root / V3.INFO_PATH)
        if self.stats is not None:
            V3.write_json(_serialised(self.stats), self.root / V3.STATS_PATH)

    def abort(self) -> None:
        self._images.close()
        self._data.close()
        self._meta.close(flush=False)


# ------------------------------------------------------------------------------ columns
def _length(columns: dict) -> int:
    lengths = {len(v) for v in columns.values()}
    if len(lengths) != 1:
        raise ValueError(f"columns of different lengths {sorted(lengths)}")
    return lengths.pop()


def _buffer_column(spec: dict, col, n: int):
    """One column as LeRobot's episode buffer holds it after save_episode's stacking: images
    (T, H, W, C) uint8, strings a list, shape (1,) flat (T,), other shapes (T, *shape)."""
    dtype, shape = spec["dtype"], tuple(spec["shape"])
    if dtype == "string":
        return [str(v) for v in col]
    if dtype in IMAGE_DTYPES:
        arr = np.asarray(col)
        if arr.dtype != np.uint8 or arr.shape[1:] != shape:
            raise ValueError(f"images must be uint8 {shape}, got {arr.dtype} {arr.shape[1:]}")
        return arr
    arr = np.asarray(col, dtype=dtype)
    return arr.reshape(n) if shape == (1,) else arr.reshape(n, *shape)


def _episode_table(schema: pa.Schema, features: dict, columns: dict, images: dict, n: int) -> pa.Table:
    arrays = []
    for field in schema:
        key, spec = field.name, features[field.name]
        if key in images:
            paths = pa.array([V3.IMAGE_FILE.format(frame_index=i) for i in range(n)], pa.string())
            arrays.append(
                pa.StructArray.from_arrays(
                    [pa.array(images[key], pa.binary()), paths], fields=list(field.type)
                )
            )
        elif spec["dtype"] == "string" or tuple(spec["shape"]) == (1,):
            arrays.append(pa.array(columns[key], field.type))
        else:
            flat = pa.array(np.ascontiguousarray(columns[key]).reshape(-1), field.type.value_type)
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, field.type.list_size))
    return pa.Table.from_arrays(arrays, schema=schema)


def _serialised(stats: dict) -> dict:
    return {k: {s: np.asarray(v).tolist() for s, v in ft.items()} for k, ft in stats.items()}


# ------------------------------------------------------------------------------ files
class _DataFiles:
    """data/chunk-*/file-*.parquet: one row group per episode, a new file when LeRobot would open
    one (the open file's size on disk plus this episode's share at the file's average frame size
    reaching the limit)."""

    def __init__(self, root: Path, schema: pa.Schema):
        self.root, self.schema = root, schema
        self.chunk = self.file = 0
        self.path: Path | None = None
        self.writer: pq.ParquetWriter | None = None
        self.frames = 0
        self.file_start = 0

    def write(self, table: pa.Table, n: int) -> dict:
        if self.path is not None:
            size_mb = self.path.stat().st_size / 1024**2
            in_file = self.frames - self.file_start
            per_frame = size_mb / in_file if in_file > 0 else 0
            if size_mb + per_frame * n >= V3.DATA_FILES_SIZE_IN_MB:
                self.chunk, self.file = V3.next_file(self.chunk, self.file)
                self.close()
                self.file_start = self.frames
        self.path = self.root / V3.DATA_PATH.format(chunk_index=self.chunk, file_index=self.file)
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = pq.ParquetWriter(self.path, schema=self.schema, **V3.PARQUET_OPTIONS)
        self.writer.write_table(table)
        where = {
            "data/chunk_index": self.chunk,
            "data/file_index": self.file,
            "dataset_from_index": self.frames,
            "dataset_to_index": self.frames + n,
        }
        self.frames += n
        return where

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


class _EpisodeMeta:
    """meta/episodes/chunk-*/file-*.parquet as LeRobotDatasetMetadata writes it: rows buffered and
    written METADATA_BUFFER_SIZE at a time, a new file by LeRobot's rule (its size on disk, per
    episode index, times this episode's frames)."""

    def __init__(self, root: Path):
        self.root = root
        self.buffer: list[dict] = []
        self.latest: dict | None = None
        self.writer: pq.ParquetWriter | None = None

    def add(self, index: int, task: str, length: int, where: dict, stats: dict) -> None:
        row = {"episode_index": index, "tasks": [task], "length": length, **where}
        for key, ft in stats.items():
            for name, value in ft.items():
                row[f"stats/{key}/{name}"] = value.tolist() if isinstance(value, np.ndarray) else value
        if self.latest is None:
            chunk, file = 0, 0
        else:
            chunk, file = self.latest["meta/episodes/chunk_index"], self.latest["meta/episodes/file_index"]
            path = self._path(chunk, file) if self.writer is None else Path(self.writer.where)
            if path.exists():
                size_mb = path.stat().st_size / 1024**2
                latest_index = self.latest["episode_index"]
                per = size_mb / latest_index if latest_index > 0 else 0.0
                if size_mb + per * length >= V3.DATA_FILES_SIZE_IN_MB:
                    self._flush()
                    chunk, file = V3.next_file(chunk, file)
                    self.close()
            row["dataset_from_index"] = self.latest["dataset_to_index"]
            row["dataset_to_index"] = self.latest["dataset_to_index"] + length
        row["meta/episodes/chunk_index"] = chunk
        row["meta/episodes/file_index"] = file
        self.buffer.append(row)
        self.latest = row
        if len(self.buffer) >= V3.METADATA_BUFFER_SIZE:
            self._flush()

    def _path(self, chunk: int, file: int) -> Path:
        return self.root / V3.EPISODES_PATH.format(chunk_index=chunk, file_index=file)

    def _flush(self) -> None:
        if not self.buffer:
            return
        table = pa.Table.from_pydict({k: [row[k] for row in self.buffer] for k in self.buffer[0]})
        if self.writer is None:
            first = self.buffer[0]
            path = self._path(first["meta/episodes/chunk_index"], first["meta/episodes/file_index"])
            path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = pq.ParquetWriter(path, schema=table.schema, **V3.PARQUET_OPTIONS)
        else:
            table = table.select(self.writer.schema.names)
        self.writer.write_table(table)
        self.buffer.clear()

    def close(self, flush: bool = True) -> None:
        if flush:
            self._flush()
        if self.writer is not None:
            self.writer.close()
            self.writer = None
