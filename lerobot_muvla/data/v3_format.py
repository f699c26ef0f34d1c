"""The LeRobotDataset v3.0 layout as LeRobot 0.6.1 writes it for image (not video) features: paths,
file-size limits, meta/info.json, the data files' arrow schema and the JSON files' formatting.

Spelled out here, not imported, because ``import lerobot.datasets`` costs ~7 s (torch and
transformers come with it). tests/test_data_fast_writer.py builds datasets both through LeRobot and
through data/v3_writer.py and requires these files to agree, so a LeRobot upgrade that changes the
format fails there.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pyarrow as pa

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder
DATA_FILES_SIZE_IN_MB = 100  # a data (or episodes) file is closed before it would pass this
VIDEO_FILES_SIZE_IN_MB = 200
METADATA_BUFFER_SIZE = 10  # episodes per write to meta/episodes (LeRobotDataset.create's default)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
IMAGE_FILE = "frame-{frame_index:06d}.png"  # the staging file name LeRobot embeds as the image's path
PARQUET_OPTIONS = {"compression": "snappy", "use_dictionary": True}

# LeRobot's bookkeeping features, appended after the user's (lerobot.utils.constants).
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": (1,), "names": None},
    "frame_index": {"dtype": "int64", "shape": (1,), "names": None},
    "episode_index": {"dtype": "int64", "shape": (1,), "names": None},
    "index": {"dtype": "int64", "shape": (1,), "names": None},
    "task_index": {"dtype": "int64", "shape": (1,), "names": None},
}
_ARROW_TYPES = {
    "bool": pa.bool_(),
    "int8": pa.int8(),
    "int16": pa.int16(),
    "int32": pa.int32(),
    "int64": pa.int64(),
    "uint8": pa.uint8(),
    "float16": pa.float16(),
    "float32": pa.float32(),
    "float64": pa.float64(),
    "string": pa.string(),
}
IMAGE_TYPE = pa.struct([pa.field("bytes", pa.binary()), pa.field("path", pa.string())])


def dataset_features(features: dict) -> dict:
    """The features LeRobotDatasetMetadata.create stores: the user's, then the defaults."""
    return {**copy.deepcopy(features), **copy.deepcopy(DEFAULT_FEATURES)}


def next_file(chunk_index: int, file_index: int) -> tuple[int, int]:
    """LeRobot's update_chunk_file_indices."""
    if file_index == CHUNKS_SIZE - 1:
        return chunk_index + 1, 0
    return chunk_index, file_index + 1


def info_dict(features: dict, fps: int, episodes: int, frames: int, tasks: int) -> dict:
    """meta/info.json as DatasetInfo.to_dict() gives it (field order, shapes as lists, no tools)."""
    feats = copy.deepcopy(features)
    for ft in feats.values():
        if isinstance(ft.get("shape"), tuple):
            ft["shape"] = list(ft["shape"])
    return {
        "codebase_version": CODEBASE_VERSION,
        "fps": fps,
        "features": feats,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "data_path": DATA_PATH,
        "video_path": None,
        "robot_type": None,
        "splits": {"train": f"0:{episodes}"},
    }


def write_json(obj, path: Path) -> None:
    """LeRobot's write_json: indent 4, UTF-8, no trailing newline."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=4, ensure_ascii=False)


def _hf_feature(spec: dict) -> tuple[pa.DataType, dict]:
    """(arrow type, HF ``datasets`` feature dict) of one LeRobot feature, as get_hf_features_from_features
    maps it: images -> Image, shape (1,) -> Value, shape (n,) -> List(length=n)."""
    dtype, shape = spec["dtype"], tuple(spec["shape"])
    if dtype == "image":
        return IMAGE_TYPE, {"_type": "Image"}
    if dtype not in _ARROW_TYPES:
        raise ValueError(f"dtype {dtype!r} is not written by the fast writer (use writer='lerobot')")
    value = {"dtype": dtype, "_type": "Value"}
    if shape == (1,):
        return _ARROW_TYPES[dtype], value
    if len(shape) == 1:
        return pa.list_(_ARROW_TYPES[dtype], shape[0]), {
            "feature": value,
            "length": shape[0],
            "_type": "List",
        }
    raise ValueError(f"shape {shape} is not written by the fast writer (use writer='lerobot')")


def data_schema(features: dict) -> pa.Schema:
    """The data files' schema, with the HF features in its metadata as ``datasets`` writes them
    (LeRobot's files also carry the ``fingerprint`` of the last in-memory ``datasets.map``, which
    includes its staging paths, so it differs from build to build; it is left out here)."""
    fields, hf = [], {}
    for key, spec in features.items():
        typ, hf[key] = _hf_feature(spec)
        fields.append(pa.field(key, typ))
    return pa.schema(fields, metadata={"huggingface": json.dumps({"info": {"features": hf}})})
