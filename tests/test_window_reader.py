"""The window reader (lerobot_muvla/data/window_reader.py) gives exactly LeRobot's training samples,
for every frame of every stage with each stage's delta indices, only on our datasets, and travels
into spawned DataLoader workers with the dataset."""

from __future__ import annotations

import pickle

import pytest
import torch

from lerobot_muvla.data import window_reader
from lerobot_muvla.data.fixture import build_fixture

H, A = [-0.3, -0.2, -0.1, 0.0], [0.0, 0.1, 0.2, 0.3]


@pytest.fixture(scope="module")
def fx(tmp_path_factory):
    assert window_reader.install()
    return build_fixture(tmp_path_factory.mktemp("fixture"))


def _dataset(root, stage: str):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(f"local/{root.name}", root=root)
    deltas = {k: H for k in meta.features if k.startswith("observation.")} | {"action": A}
    if stage == "stage3":
        deltas["next.reward"] = A
    return LeRobotDataset(f"local/{root.name}", root=root, delta_timestamps=deltas, return_uint8=True)


def _same(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k, v in a.items():
        w = b[k]
        if isinstance(v, torch.Tensor):
            if not (isinstance(w, torch.Tensor) and v.dtype == w.dtype and torch.equal(v, w)):
                return False
        elif v != w:
            return False
    return True


@pytest.mark.parametrize("stage, stride", [("stage1", 3), ("stage2", 1), ("stage3", 3)])
def test_samples_equal_lerobots_own_reader(fx, stage, stride):
    """Every sample of stage 2 (stop clips: padding at both ends), every third of stages 1 and 3."""
    ds = _dataset(fx[stage], stage)
    window = ds.reader.__dict__["_query_hf_dataset"]  # installed on our dataset's reader
    frames = range(0, len(ds), stride)
    samples = [ds[i] for i in frames]
    del ds.reader._query_hf_dataset  # LeRobot's own method again
    assert "_query_hf_dataset" not in ds.reader.__dict__
    plain = [ds[i] for i in frames]
    assert all(_same(a, b) for a, b in zip(samples, plain, strict=True))
    assert window.func is window_reader.query_window
    # the windows really had padding and several keys
    assert any(s["action_is_pad"].any() for s in plain) and any(
        s["observation.images.rgb_is_pad"].any() for s in plain
    )


def test_only_our_datasets_and_the_reader_survives_pickling(fx, tmp_path):
    import shutil

    other = tmp_path / "other"
    shutil.copytree(fx["stage2"], other)
    (other / window_reader.BUILD_INFO).unlink()  # not built by lerobot_muvla
    assert "_query_hf_dataset" not in _dataset(other, "stage2").reader.__dict__

    ds = _dataset(fx["stage2"], "stage2")
    copy = pickle.loads(pickle.dumps(ds))  # what a spawned DataLoader worker receives
    assert copy.reader.__dict__["_query_hf_dataset"].func is window_reader.query_window
    assert _same(copy[5], ds[5])


def test_switched_off_by_the_environment(monkeypatch):
    monkeypatch.setenv(window_reader.SWITCH, "0")
    assert window_reader.install() is False
