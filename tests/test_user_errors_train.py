"""lerobot-train user errors read clearly: each names the key, file or value and says what to do.

A bad --policy.stage through LeRobot's real command-line parse (lerobot-train's and lerobot-eval's); stage 3 on a stage-2 dataset, a
meta/info.json missing a column of the data and a truncated data file, through LeRobot's own
make_dataset / make_policy (what lerobot-train runs) and one real lerobot-train; and no
torchcodec/FFmpeg loading report in front of lerobot-train's output.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import lerobot_muvla.lerobot_plugin  # noqa: F401  (registers muvla, as plugin discovery does)
from lerobot_muvla.data.fixture import build_fixture
from tests.model_helpers import SMALL_TRAIN_FLAGS

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE"}
STAGE_ERROR = "--policy.stage='bogus' is unknown: expected one of map_understanding, behavior_cloning, reward_amplification"
SMALL = SMALL_TRAIN_FLAGS


@pytest.fixture(scope="module")
def stage2(tmp_path_factory) -> Path:
    return build_fixture(tmp_path_factory.mktemp("user_errors"), stages=("stage2",))["stage2"]


def _flags(root: Path, stage: str, out: Path) -> list[str]:
    return [
        "--policy.type=muvla",
        f"--policy.stage={stage}",
        "--dataset.repo_id=local/stage2",
        f"--dataset.root={root}",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        *SMALL,
        "--steps=1",
        "--batch_size=2",
        "--num_workers=0",
        f"--output_dir={out}",
    ]


def _train_config(args: list[str]):
    import draccus
    from lerobot.configs.train import TrainPipelineConfig

    return draccus.parse(config_class=TrainPipelineConfig, args=args)


def _make_dataset(args: list[str]):
    """LeRobot's make_train_eval_datasets, the first thing lerobot-train does with the dataset."""
    from lerobot.datasets.factory import make_train_eval_datasets

    return make_train_eval_datasets(_train_config(args))


def _assert_no_torchcodec_report(log: str) -> None:
    """At most LeRobot's one line about its video decoder; no torchcodec/FFmpeg loading tracebacks."""
    noisy = [line for line in log.splitlines() if "torchcodec" in line.lower() or "ffmpeg" in line.lower()]
    assert len(noisy) <= 1, "\n".join(noisy[:10])
    assert "libtorchcodec" not in log and "libavutil" not in log


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# ----------------------------------------------------------------------------- 1. --policy.stage
def test_unknown_stage_is_named_by_lerobot_trains_command_line_parse(monkeypatch, capsys):
    """Through lerobot.configs.parser.wrap, as lerobot-train parses: draccus reports our message, not
    "Couldn't instantiate class MUVLAConfig"; built in Python, the config still raises ValueError."""
    from lerobot.configs import parser
    from lerobot.configs.eval import EvalPipelineConfig
    from lerobot.configs.train import TrainPipelineConfig

    from lerobot_muvla.configuration_muvla import MUVLAConfig

    @parser.wrap()
    def parse(cfg: TrainPipelineConfig):
        return cfg

    @parser.wrap()
    def parse_eval(cfg: EvalPipelineConfig):
        return cfg

    for args, shown in (
        (["--policy.stage=bogus"], STAGE_ERROR),
        (
            ["--policy.stage=map_understanding", "--policy.use_map=false"],
            "stage 'map_understanding' needs the map, but --policy.use_map is false",
        ),
        (["--policy.action_temperature=-1"], "--policy.action_temperature must be a finite number >= 0"),
    ):
        argv = ["lerobot-train", "--policy.type=muvla", *args, "--dataset.repo_id=local/x"]
        monkeypatch.setattr(sys, "argv", argv)
        with pytest.raises(SystemExit) as exit_info:
            parse()
        assert exit_info.value.code == 1
        err = capsys.readouterr().err
        assert shown in err and "Couldn't instantiate" not in err, err
    monkeypatch.setattr(sys, "argv", ["lerobot-eval", "--policy.type=muvla", "--policy.stage=bogus"])
    with pytest.raises(SystemExit):
        parse_eval()
    assert STAGE_ERROR in capsys.readouterr().err
    with pytest.raises(ValueError, match="expected one of map_understanding, behavior_cloning"):
        MUVLAConfig(stage="bogus")


# ----------------------------------------------------------------------------- 2. stage 3 on stage 2
@pytest.mark.slow  # a lerobot-train run (~11 s); the policy-level test below stays in the default run
def test_stage3_on_a_stage2_dataset_names_next_reward_in_lerobot_train(stage2, tmp_path):
    """Before: AttributeError: 'float' object has no attribute 'float' at step 0."""
    out = subprocess.run(
        [str(BIN / "lerobot-train"), *_flags(stage2, "reward_amplification", tmp_path / "out")],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=180,
        check=False,
    )
    log = out.stdout + out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert out.returncode == 1, log[-3000:]
    assert last.startswith(
        "ValueError: stage reward_amplification needs the dataset feature 'next.reward' "
        "(built by dataset_scripts/build_stages.py as stage3); local/stage2 ("
    ), last
    assert "has: observation.images.rgb, observation.images.map" in last and "AttributeError" not in log
    assert "Start offline training" not in log  # before the first step, before the data are read
    _assert_no_torchcodec_report(log)


def test_stage3_policy_made_for_a_stage2_dataset_names_next_reward(stage2):
    """The same check where the policy is made (make_policy with ds_meta), and in forward."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    from lerobot_muvla.configuration_muvla import MUVLAConfig
    from lerobot_muvla.modeling_muvla import MUVLAPolicy

    meta = LeRobotDatasetMetadata("local/stage2", root=stage2)
    small = dict(
        map_layers=1, qformer_layers=1, fusion_layers=1, llm_hidden_size=64, llm_layers=1, llm_heads=2
    )
    with pytest.raises(
        ValueError, match=r"stage reward_amplification needs the dataset feature 'next\.reward'"
    ):
        make_policy(MUVLAConfig(stage="reward_amplification", device="cpu", **small), ds_meta=meta)
    policy = make_policy(MUVLAConfig(stage="behavior_cloning", device="cpu", **small), ds_meta=meta)
    assert isinstance(policy, MUVLAPolicy)
    # LeRobot's processor puts next.reward = 0.0 into a batch without rewards.
    policy.config.stage = "reward_amplification"
    with pytest.raises(
        KeyError, match=r"needs the dataset feature 'next\.reward'.*build_stages\.py as stage3"
    ):
        policy.returns_to_go({"next.reward": 0.0, "action": torch.zeros(2, 4)})


# ----------------------------------------------------------------------------- 3. info.json vs data
def test_info_json_without_the_map_names_the_feature_and_the_files(stage2, tmp_path):
    """Before: datasets' CastError ("Couldn't cast ... because column names don't match")."""
    from lerobot_muvla.data.check import check_dataset

    root = _copy(stage2, tmp_path / "nomap")
    info = json.loads((root / "meta" / "info.json").read_text())
    del info["features"]["observation.images.map"]
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    with pytest.raises(ValueError) as err:
        _make_dataset(_flags(root, "behavior_cloning", tmp_path / "out"))
    msg = str(err.value)
    assert f"{root}/meta/info.json does not list the feature(s) 'observation.images.map'" in msg
    assert f"that {root}/data/chunk-000/file-000.parquet holds" in msg and "rebuild the dataset" in msg
    violations, _ = check_dataset(root)
    assert {v.column for v in violations} == {"observation.images.map", "meta/info.json"}
    assert any("does not list the feature(s) 'observation.images.map'" in str(v) for v in violations)


# ----------------------------------------------------------------------------- 4. truncated parquet
def test_truncated_parquet_fails_early_naming_the_file(stage2, tmp_path, capsys):
    """Before: the file named only in an ERROR line mid-log, then DatasetGenerationError."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    from lerobot_muvla.configuration_muvla import MUVLAConfig
    from lerobot_muvla.data.check import check_dataset

    # A sound dataset passes every check and loads.
    dataset, _ = _make_dataset(_flags(stage2, "behavior_cloning", tmp_path / "out"))
    assert dataset.num_frames > 0 and check_dataset(stage2)[0] == []
    root = _copy(stage2, tmp_path / "truncated")
    path = root / "data" / "chunk-000" / "file-000.parquet"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    shown = f"cannot be read (truncated, or not parquet): {path} (Parquet magic bytes not found in footer)"
    with pytest.raises(ValueError) as err:
        _make_dataset(_flags(root, "behavior_cloning", tmp_path / "out"))
    assert shown in str(err.value) and "Rebuild the dataset" in str(err.value)
    meta = LeRobotDatasetMetadata("local/truncated", root=root)  # meta/ is intact
    with pytest.raises(ValueError, match="Parquet magic bytes not found"):
        make_policy(MUVLAConfig(device="cpu"), ds_meta=meta)
    from tests.test_data_stages import _script

    assert _script("check").main([str(root), "--no-card"]) == 2
    assert shown in capsys.readouterr().err


# ----------------------------------------------------------------------------- 5. torchcodec report
def test_a_broken_torchcodec_report_becomes_one_line_once():
    """Where torchcodec is installed without FFmpeg (the subprocess test above sees it only there)."""
    import logging

    from lerobot_muvla.lerobot_plugin import TORCHCODEC_LINE, OneLineTorchcodecWarning

    def record(msg: str) -> logging.LogRecord:
        return logging.LogRecord("lerobot.utils.import_utils", logging.WARNING, __file__, 1, msg, None, None)

    report = (
        "Could not load libtorchcodec. Likely causes:\n[start of libtorchcodec loading traceback]\n"
        "FFmpeg version 8:\nTraceback (most recent call last):\n  ...\n"
        "'torchcodec' is installed but cannot be loaded (see the error above). Falling back to 'pyav'."
    )
    quiet = OneLineTorchcodecWarning()
    first = record(report)
    assert quiet.filter(first) and first.getMessage() == TORCHCODEC_LINE and "\n" not in TORCHCODEC_LINE
    assert not quiet.filter(record(report))  # LeRobot asks twice per command line
    other = record("Device 'None' is not available. Switching to 'cpu'.")
    assert quiet.filter(other) and quiet.filter(record(other.msg))  # anything else passes untouched
    assert any(isinstance(f, OneLineTorchcodecWarning) for f in logging.getLogger(first.name).filters)
