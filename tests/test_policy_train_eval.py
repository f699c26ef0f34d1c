"""End to end through LeRobot's own CLIs: lerobot-train (stage 2) on the fixture dataset, then
lerobot-eval and muvla-eval --checkpoint on the checkpoint, each in a fresh process (so the muvla
processor steps are rebuilt from policy_preprocessor.json by plugin discovery); and lerobot-train
data-parallel over two processes (torchrun, gloo on the CPU: the path multi-GPU training takes)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_muvla.data.fixture import build_fixture
from tests.model_helpers import SMALL_TRAIN_FLAGS

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE"}
SMALL = SMALL_TRAIN_FLAGS


def _train_flags(stage2: Path, out: Path) -> list[str]:
    """A 3-step stage-2 lerobot-train run of the small network on the fixture."""
    return [
        "--policy.type=muvla",
        "--policy.stage=behavior_cloning",
        "--dataset.repo_id=local/stage2",
        f"--dataset.root={stage2}",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        *SMALL,
        "--steps=3",
        "--batch_size=4",
        "--num_workers=0",
        "--log_freq=1",
        "--save_freq=3",
        f"--output_dir={out}",
    ]


def _run(cmd: list[str], timeout: int = 240) -> subprocess.CompletedProcess:
    out = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=timeout, check=False)
    assert out.returncode == 0, f"{cmd[0]} failed:\n{out.stdout[-2000:]}\n{out.stderr[-4000:]}"
    return out


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("policy_e2e")
    stage2 = build_fixture(root / "data", stages=("stage2",))["stage2"]
    out = root / "train"
    res = _run(
        [
            str(BIN / "lerobot-train"),
            *_train_flags(stage2, out),
        ]
    )
    log = res.stdout + res.stderr
    accuracies = [float(a) for a in re.findall(r"action_accuracy:([0-9.]+)", log)]
    assert len(accuracies) == 3 and all(0.0 <= a <= 1.0 for a in accuracies), log[-2000:]
    assert re.search(r"loss_text:[0-9.]+", log)
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    cfg = json.loads((ckpt / "config.json").read_text())
    assert cfg["type"] == "muvla" and cfg["stage"] == "behavior_cloning" and cfg["map_size"] == 960
    steps = [s["registry_name"] for s in json.loads((ckpt / "policy_preprocessor.json").read_text())["steps"]]
    assert "muvla/online_map" in steps and "muvla/instruction_tokenizer" in steps
    return ckpt


# T = 1 is also run by test_muvla_eval_checkpoint_reports_sr_spl in the default suite.
@pytest.mark.parametrize("temperature", ["0.0", pytest.param("1.0", marks=pytest.mark.slow)])
def test_lerobot_eval_runs_the_trained_checkpoint(checkpoint, tmp_path, temperature):
    _run(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={checkpoint}",
            f"--policy.action_temperature={temperature}",
            "--env.type=objectnav",
            "--env.episode_length=6",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={tmp_path}",
        ]
    )
    info = json.loads((tmp_path / "eval_info.json").read_text())
    overall = info["overall"]
    assert overall["n_episodes"] == 1 and 0.0 <= overall["pc_success"] <= 100.0


def test_muvla_eval_checkpoint_reports_sr_spl(checkpoint):
    res = _run(
        [
            str(BIN / "muvla-eval"),
            "--checkpoint",
            str(checkpoint.parents[2]),  # the lerobot-train output dir
            "--split",
            "val",
            "--episodes",
            "1",
            "--json",
            "--policy.action_temperature=1.0",
        ]
    )
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["agent"] == "policy:muvla" and summary["n_episodes"] == 1
    assert 0.0 <= summary["success"] <= 1.0 and 0.0 <= summary["spl"] <= 1.0


@pytest.mark.slow  # two torchrun processes (~20 s)
def test_lerobot_train_data_parallel_over_two_processes(tmp_path):
    """DDP wraps the policy (find_unused_parameters, as LeRobot sets it): the frozen parts, the
    optional text loss and the frozen-feature caches must all work under it."""
    stage2 = build_fixture(tmp_path / "data", stages=("stage2",))["stage2"]
    out = tmp_path / "train"
    res = _run(
        [
            str(BIN / "torchrun"),
            "--standalone",
            "--nproc_per_node=2",
            "-m",
            "lerobot.scripts.lerobot_train",
            *_train_flags(stage2, out),
        ]
    )
    log = res.stdout + res.stderr
    assert "Effective batch size: 4 x 2 = 8" in log, log[-2000:]
    assert re.search(r"step:3 smpl:24 .*action_accuracy", log), log[-2000:]
    cfg = json.loads((out / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text())
    assert cfg["type"] == "muvla"
