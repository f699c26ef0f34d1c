"""The fast writer (data/v3_writer.py) writes the dataset LeRobot's own add_frame/save_episode path
writes: the fixture's three stages built both ways, compared file by file and frame by frame through
LeRobotDataset; and its parts (statistics, tokenizer, dataset card) against LeRobot's own."""

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from lerobot_muvla.data import features as F
from lerobot_muvla.data.check import check_dataset
from lerobot_muvla.data.episode_stats import aggregate, episode_stats, image_stats
from lerobot_muvla.data.fixture import collect_fixture
from lerobot_muvla.data.stages import BuildConfig, build_stages
from lerobot_muvla.data.trajectory import list_trajectories, load_trajectory

STAGES = ("stage1", "stage2", "stage3")
RTOL = 1e-6


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("writers")
    traj = collect_fixture(root / "trajectories")
    out = {}
    for writer in ("lerobot", "fast"):
        cfg = BuildConfig(
            trajectories=[str(traj)],
            out=str(root / writer),
            stages=STAGES,
            progress=False,
            command="same command",
            writer=writer,
        )
        out[writer] = {s: Path(r["root"]) for s, r in build_stages(cfg).items()}
    return {"trajectories": traj, **out}


def _dataset(root):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")


def _files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def _close(a, b, where: str) -> None:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    assert a.shape == b.shape, where
    assert np.allclose(a, b, rtol=RTOL, atol=1e-12), where


@pytest.mark.parametrize("stage", STAGES)
def test_same_files_meta_and_tables(built, stage):
    ref, fast = built["lerobot"][stage], built["fast"][stage]
    assert _files(ref) == _files(fast)
    for rel in ("meta/info.json", "meta/tasks.parquet", "meta/muvla.json"):
        assert (ref / rel).read_bytes() == (fast / rel).read_bytes(), rel
    for rel in (p for p in _files(ref) if p.parts[0] == "data"):
        a, b = pq.ParquetFile(ref / rel), pq.ParquetFile(fast / rel)
        assert a.metadata.num_row_groups == b.metadata.num_row_groups  # one per episode
        assert a.read().equals(b.read()), rel  # every column, PNG bytes included
    ea, eb = (
        pa.concat_tables(pq.read_table(p) for p in sorted((r / "meta/episodes").rglob("*.parquet")))
        for r in (ref, fast)
    )
    assert ea.column_names == eb.column_names and ea.num_rows == eb.num_rows
    for col in ea.column_names:
        if col.startswith("stats/"):
            _close(ea.column(col).to_pylist(), eb.column(col).to_pylist(), col)
        else:
            assert ea.column(col).to_pylist() == eb.column(col).to_pylist(), col
    sa, sb = (json.loads((r / "meta/stats.json").read_text()) for r in (ref, fast))
    assert sorted(sa) == sorted(sb) and not any(k in sb for k in F.TEXT_ID_KEYS)
    for key in sa:
        assert list(sa[key]) == list(sb[key]), key
        for name in sa[key]:
            _close(sa[key][name], sb[key][name], f"{key}/{name}")
    assert check_dataset(fast)[0] == []


@pytest.mark.parametrize("stage", STAGES)
def test_every_frame_through_lerobot_dataset(built, stage):
    ref, fast = _dataset(built["lerobot"][stage]), _dataset(built["fast"][stage])
    assert len(ref) == len(fast) and ref.meta.total_episodes == fast.meta.total_episodes
    for i in range(len(ref)):
        a, b = ref[i], fast[i]
        assert a.keys() == b.keys()
        for key, va in a.items():
            if isinstance(va, torch.Tensor):
                assert va.dtype == b[key].dtype and torch.equal(va, b[key]), (i, key)
            else:
                assert va == b[key], (i, key)


def test_image_workers_write_the_same_dataset(built, tmp_path):
    cfg = BuildConfig(
        trajectories=[str(built["trajectories"])],
        out=str(tmp_path),
        stages=("stage2",),
        progress=False,
        command="same command",
        image_workers=1,
    )
    pooled = Path(build_stages(cfg)["stage2"]["root"])
    serial = built["fast"]["stage2"]
    assert _files(pooled) == _files(serial)
    for rel in _files(serial):
        if rel.name == "muvla.json":  # the build settings name the stages built: ["stage2"] here
            a, b = (json.loads((r / rel).read_text()) for r in (pooled, serial))
            assert a["build"].pop("stages") == ["stage2"] and b["build"].pop("stages") == list(STAGES)
            assert a == b
        else:
            assert (pooled / rel).read_bytes() == (serial / rel).read_bytes(), rel


def test_files_roll_over_where_lerobots_do(built, tmp_path, monkeypatch):
    """With tiny file-size limits (LeRobot's are 100 MB and 1000 files per chunk) the data and
    meta/episodes files roll over, across chunk folders, at the same episodes."""
    from lerobot.datasets import feature_utils

    from lerobot_muvla.data import v3_format

    monkeypatch.setattr(feature_utils, "DEFAULT_DATA_FILE_SIZE_IN_MB", 0.005)
    monkeypatch.setattr(feature_utils, "DEFAULT_CHUNK_SIZE", 4)
    monkeypatch.setattr(v3_format, "DATA_FILES_SIZE_IN_MB", 0.005)
    monkeypatch.setattr(v3_format, "CHUNKS_SIZE", 4)
    roots = {}
    for writer in ("lerobot", "fast"):
        cfg = BuildConfig(
            trajectories=[str(built["trajectories"])],
            out=str(tmp_path / writer),
            stages=("stage2",),
            progress=False,
            writer=writer,
        )
        roots[writer] = Path(build_stages(cfg)["stage2"]["root"])
    ref, fast = roots["lerobot"], roots["fast"]
    files = _files(ref)
    assert files == _files(fast)
    assert Path("data/chunk-001/file-000.parquet") in files
    assert Path("meta/episodes/chunk-000/file-001.parquet") in files
    for rel in (f for f in files if f.suffix == ".parquet"):
        assert pq.read_table(ref / rel).equals(pq.read_table(fast / rel)), rel
    assert (ref / "meta/info.json").read_bytes() == (fast / "meta/info.json").read_bytes()
    assert len(_dataset(fast)) == len(_dataset(ref)) and check_dataset(fast)[0] == []


# ------------------------------------------------------------------------------ parts
def _lerobot_image_stats(frames: np.ndarray) -> dict:
    """LeRobot's statistics of frames saved as PNG files, as save_episode computes them."""
    from lerobot.datasets.compute_stats import compute_episode_stats
    from PIL import Image

    with tempfile.TemporaryDirectory() as d:
        paths = []
        for i, f in enumerate(frames):
            paths.append(os.path.join(d, f"frame-{i:06d}.png"))
            Image.fromarray(f).save(paths[-1], compress_level=6)
        return compute_episode_stats({"img": paths}, {"img": {"dtype": "image"}})["img"]


def _assert_identical(a: dict, b: dict, where: str = "") -> None:
    assert list(a) == list(b), where
    for key in a:
        if isinstance(a[key], dict):
            _assert_identical(a[key], b[key], f"{where}/{key}")
        else:
            x, y = np.asarray(a[key]), np.asarray(b[key])
            assert x.dtype == y.dtype and np.array_equal(x, y), f"{where}/{key}"


def test_image_statistics_are_lerobots(built):
    """Real frames (1, 2, 7 and all of an episode) and random ones: long episodes (LeRobot samples
    100 frames) and images of 320 px (it downsamples) included; equal bit for bit."""
    rng = np.random.default_rng(0)
    traj = load_trajectory(next(iter(list_trajectories(built["trajectories"]).values())))
    stacks = [traj.rgb[:1], traj.rgb[:2], traj.map[-7:], traj.rgb, traj.map]
    stacks += [rng.integers(0, 256, (150, 24, 24, 3), dtype=np.uint8)]
    stacks += [rng.integers(0, 256, (n, 320, 200, 3), dtype=np.uint8) for n in (1, 3)]
    stacks += [np.full((4, 8, 8, 3), 9, np.uint8)]
    for frames in stacks:
        _assert_identical(image_stats(frames), _lerobot_image_stats(frames), str(frames.shape))


def test_numeric_statistics_and_aggregation_are_lerobots():
    from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats

    rng = np.random.default_rng(1)
    feats = {
        "state": {"dtype": "float32", "shape": (3,)},
        "action": {"dtype": "float32", "shape": (1,)},
        "done": {"dtype": "bool", "shape": (1,)},
        "index": {"dtype": "int64", "shape": (1,)},
        "timestamp": {"dtype": "float32", "shape": (1,)},
        "text": {"dtype": "string", "shape": (1,)},
    }
    ours = theirs = None
    for n in (1, 2, 7, 300, 5):
        cols = {
            "state": rng.normal(size=(n, 3)).astype(np.float32),
            "action": rng.integers(0, 4, n).astype(np.float32),
            "done": np.arange(n) == n - 1,
            "index": np.arange(10, 10 + n),
            "timestamp": np.arange(n) / 10,
            "text": ["x"] * n,
        }
        mine = episode_stats(cols, feats)
        _assert_identical(mine, compute_episode_stats(dict(cols), feats), f"episode of {n}")
        ours = aggregate(ours, mine)
        theirs = mine if theirs is None else aggregate_stats([theirs, mine])
    _assert_identical(ours, {k: theirs[k] for k in ours}, "aggregate")


def test_tokenizer_gives_the_shipped_tokenizers_ids(built):
    from lerobot_muvla.data.text import shipped_tokenizer
    from lerobot_muvla.data.trajectory import load_texts
    from lerobot_muvla.model.tokenizer import load_tokenizer

    ours, theirs = shipped_tokenizer(), load_tokenizer()
    texts = [
        t
        for p in list_trajectories(built["trajectories"]).values()
        for v in load_texts(p).values()
        for t in v
    ]
    texts += [
        "Find a chair.",
        "stop <stop> then <left>",
        "café, 3-4 m",
        "a\x1fb",
        "tab\tand\nnew",
        "-x- y--z",
        "",
        " ",
    ]
    texts += ["UNKNOWNWORD ahead-left 12.5"]
    assert (
        ours(texts, add_special_tokens=False)["input_ids"]
        == theirs(texts, add_special_tokens=False)["input_ids"]
    )
    assert len(ours) == len(theirs) and ours.pad_token_id == theirs.pad_token_id


def test_card_is_lerobots():
    from lerobot.datasets.utils import create_lerobot_dataset_card

    from lerobot_muvla.data.card import lerobot_card

    kwargs = {"dataset_description": "a | b\n\n- c", "license": "apache-2.0", "paper": "P"}
    assert str(lerobot_card(tags=["muvla"], **kwargs)) == str(
        create_lerobot_dataset_card(tags=["muvla"], **kwargs)
    )
