"""muvla-train end to end on the fixture: three lerobot-train runs in order, each stage continuing
the previous checkpoint, the paper's freezing visible by parameter prefix in the checkpoints, and
resumption at a stage boundary."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from safetensors.torch import load_file

from lerobot_muvla.data.fixture import build_fixture
from lerobot_muvla.lerobot_train import DONE_FILE
from lerobot_muvla.train_pipeline import load_ablations, main, stage_dir
from tests.test_policy_train_eval import SMALL

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE"}
EXTRA = ["--steps=2", "--save_freq=2", "--log_freq=1", "--batch_size=4", "--num_workers=0", *SMALL]


def _train(data: Path, out: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [str(BIN / "muvla-train"), f"--data={data}", f"--output-root={out}", *args, "--", *EXTRA]
    res = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=400, check=False)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return res


def _by_part(ckpt: Path) -> dict[str, dict]:
    weights = load_file(str(ckpt / "model.safetensors"))
    parts: dict[str, dict] = {}
    for key, value in weights.items():
        parts.setdefault(key.split(".")[1], {})[key] = value
    return parts


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)


@pytest.fixture(scope="module")
def three_stages(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    data = build_fixture(root / "data")["stage1"].parent
    out = root / "runs"
    res = _train(data, out)
    return data, out, res


@pytest.mark.slow  # three lerobot-train runs (~40 s); tests/test_policy_train_eval.py keeps one in the default run
def test_three_stages_continue_each_other_and_freeze_by_prefix(three_stages):
    _, out, res = three_stages
    ckpts = [stage_dir(out, "full", s) / "checkpoints" / "last" / "pretrained_model" for s in (1, 2, 3)]
    stages = [json.loads((c / "config.json").read_text())["stage"] for c in ckpts]
    assert stages == ["map_understanding", "behavior_cloning", "reward_amplification"]
    s1, s2, s3 = (_by_part(c) for c in ckpts)
    assert _same(s1["obs_encoder"], s2["obs_encoder"]) and _same(s2["obs_encoder"], s3["obs_encoder"])
    # map_encoder trains in stage 1 only: stages 2 and 3 carry stage 1's exactly.
    assert _same(s1["map_encoder"], s2["map_encoder"]) and _same(s2["map_encoder"], s3["map_encoder"])
    # stage 1 leaves the action path untouched; stages 2 and 3 train llm, fusion, projector, action_head.
    for part in ("llm", "projector"):
        assert not _same(s1[part], s2[part]) and not _same(s2[part], s3[part]), part
    for part in ("fusion", "action_head", "qformer"):
        assert not _same(s1[part], s2[part]) and not _same(s2[part], s3[part]), part
    assert "reward_head" not in s1 and "reward_head" not in s2 and "reward_head" in s3
    log = res.stdout + res.stderr
    assert "loss_cot" in log and "loss_rtg" in log and "--policy.path=" in log


@pytest.mark.slow
def test_rerun_skips_finished_stages_and_resumes_an_interrupted_one(three_stages):
    data, out, _ = three_stages
    stage3 = stage_dir(out, "full", 3)
    (stage3 / DONE_FILE).unlink()  # as if stage 3 had been killed after its checkpoint
    res = _train(data, out)
    assert res.stdout.count("done before, skipping") == 2
    assert "stage 3 (reward_amplification): resuming" in res.stdout and "--resume=true" in res.stdout
    assert (stage3 / DONE_FILE).is_file()


def test_ablations_file_and_errors(tmp_path, capsys):
    ablations = load_ablations(Path(__file__).resolve().parent.parent / "policies")
    assert {
        "full",
        "only_stage2",
        "no_map",
        "no_cot",
        "no_description",
        "no_reward_head",
        "weight_exp",
    } <= set(ablations)
    assert ablations["no_reward_head"].base == "full" and ablations["no_reward_head"].stages == [3]
    assert main(["--data", str(tmp_path), "--ablation", "nope"]) == 1
    assert "unknown ablation 'nope'" in capsys.readouterr().err
    assert main(["--data", str(tmp_path / "missing"), "--output-root", str(tmp_path / "o")]) == 1
    assert "meta/info.json missing" in capsys.readouterr().err
