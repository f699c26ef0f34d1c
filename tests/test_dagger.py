"""muvla-dagger end to end on the fixture: a behaviour-cloning checkpoint drives, FBE labels, the new
episodes are built, merged with the demonstrations and trained on; a rerun skips every finished part."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_muvla.dagger import check_labellers
from lerobot_muvla.data.fixture import build_fixture
from lerobot_muvla.data.trajectory import list_trajectories, load_trajectory
from tests.test_policy_train_eval import SMALL

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE"}
TRAIN = ["--steps=2", "--save_freq=2", "--log_freq=1", "--batch_size=4", "--num_workers=0", *SMALL]


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=500, check=False)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return res


def test_the_oracle_cannot_label():
    with pytest.raises(ValueError, match="reads the house"):
        check_labellers("fbe=0.5,oracle+eps:0.2=0.5")
    check_labellers("fbe=0.5,l3mvn=0.5")


@pytest.mark.slow  # two lerobot-train runs and a driven collection (~60 s)
def test_dagger_round_drives_labels_merges_and_resumes(tmp_path):
    stages = build_fixture(tmp_path / "data", stages=("stage2",))
    data = stages["stage2"].parent
    bc = tmp_path / "bc"
    _run(
        [
            str(BIN / "lerobot-train"),
            "--policy.type=muvla",
            "--policy.stage=behavior_cloning",
            "--policy.train_map_encoder=true",
            "--policy.push_to_hub=false",
            "--policy.device=cpu",
            f"--dataset.root={data / 'stage2'}",
            "--dataset.repo_id=local/stage2",
            f"--output_dir={bc}",
            *TRAIN,
        ]
    )
    ckpt = bc / "checkpoints" / "last" / "pretrained_model"
    cmd = [
        str(BIN / "muvla-dagger"),
        f"--data={data}",
        f"--checkpoint={ckpt}",
        f"--output-root={tmp_path / 'dagger'}",
        "--episodes=2",
        "--first-house=5",
        "--mix=fbe=1",
        "--max-steps=20",
        "--workers=1",
        "--policy.action_temperature=1.0",
        "--",
        *TRAIN,
    ]
    _run(cmd)
    round1 = tmp_path / "dagger" / "round1"
    collect_json = json.loads((round1 / "trajectories" / "collect.json").read_text())
    assert collect_json["driver"]["checkpoint"] == str(ckpt.resolve())
    assert collect_json["driver"]["overrides"] == [["action_temperature", "1.0"]]
    assert collect_json["first_house"] == 5 and collect_json["mix"] == "fbe=1"
    for path in list_trajectories(round1 / "trajectories").values():
        traj = load_trajectory(path)
        assert traj.meta["driver"]["beta"] == 0.0 and traj.meta["agent"] == "fbe"
        assert len(traj.meta["executed_actions"]) == len(traj)
    infos = [
        json.loads((d / "meta" / "info.json").read_text())
        for d in (data / "stage2", round1 / "stages" / "stage2", round1 / "data" / "stage2")
    ]
    assert infos[2]["total_episodes"] == infos[0]["total_episodes"] + infos[1]["total_episodes"]
    assert infos[2]["total_frames"] == infos[0]["total_frames"] + infos[1]["total_frames"]
    out = round1 / "train" / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((out / "config.json").read_text())
    assert config["train_map_encoder"] is True and config["map_mark_goal"] is False
    again = _run(cmd)
    assert "training done before, skipping" in again.stdout
    assert "collecting" in again.stdout and "0 collected now" not in again.stderr  # nothing re-played
    assert len(list_trajectories(round1 / "trajectories")) == 2


def test_muvla_train_runs_the_navigators_dagger_round_after_its_stage(tmp_path, capsys):
    from lerobot_muvla.train_pipeline import main

    (tmp_path / "data" / "navigator" / "stage2" / "meta").mkdir(parents=True)
    (tmp_path / "data" / "navigator" / "stage2" / "meta" / "info.json").write_text("{}")
    runs = tmp_path / "runs"
    assert (
        main([f"--data={tmp_path / 'data'}", f"--output-root={runs}", "--ablation=navigator", "--dry-run"])
        == 0
    )
    text = capsys.readouterr().out
    stage = runs / "navigator" / "stage2_behavior_cloning"
    assert "--policy.train_map_encoder=true" in text and "--policy.text_loss_weight=0.0" in text
    assert "--policy.map_encoder=conv" in text  # the shipped navigator's E_map
    assert f"--driver={stage / 'checkpoints' / '002000' / 'pretrained_model'}" in text
    assert f"--checkpoint={stage / 'checkpoints' / 'last' / 'pretrained_model'}" in text
    assert f"--data={tmp_path / 'data' / 'navigator'}" in text and "--policy.action_temperature=1.0" in text
    final = runs / "navigator" / "dagger" / "round1" / "train" / "checkpoints" / "last" / "pretrained_model"
    assert json.loads(text.strip().splitlines()[-1])["checkpoint"] == str(final)
    assert main([f"--data={tmp_path / 'data'}", f"--output-root={runs}", "--ablation=navigator", "--dry-run",
                 "--dagger-rounds=0"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "muvla-dagger" not in text
    assert json.loads(text.strip().splitlines()[-1])["checkpoint"] == str(
        stage / "checkpoints" / "last" / "pretrained_model"
    )


def test_merge_lets_a_dagger_shard_differ_only_in_its_per_shard_build_options():
    from lerobot_muvla.data.merge import _shared

    cli = {
        "stop_share": 0.1,
        "sources": {"stage1": None, "stage2": None},
        "description_tokens": None,
        "reward": "progress4",
    }
    dagger = {"stop_share": 0.0, "sources": {}, "description_tokens": 416, "reward": "progress4"}
    assert _shared({"build": cli}, "build") == _shared({"build": dagger}, "build")
    assert _shared({"build": cli}, "build") != _shared({"build": {**dagger, "reward": "instant"}}, "build")
    assert _shared({"build": cli}, "build") != _shared(
        {"build": {**dagger, "sources": {"stage2": ["fbe"]}}}, "build"
    )


def test_merge_reads_a_map_setting_missing_from_an_older_build_as_its_default():
    """Demonstrations built before a MapConfig field existed merge with a DAgger shard that records
    it at its default; a value other than the default still differs."""
    from lerobot_muvla.data.map_config import MapConfig
    from lerobot_muvla.data.merge import _shared

    current = MapConfig().to_dict()
    older = {k: v for k, v in current.items() if k != "crop_max_m"}
    assert _shared({"map": older}, "map") == _shared({"map": current}, "map")
    assert _shared({"map": older}, "map") != _shared({"map": {**current, "crop_max_m": 16.0}}, "map")


def test_a_merged_dataset_merges_again(tmp_path):
    """Round 2 merges round 1's aggregate (which records merged_from) with its own driven episodes."""
    from lerobot_muvla.data.merge import merge_stage_datasets
    from lerobot_muvla.data.writer import read_build_info

    stage2 = build_fixture(tmp_path / "data", stages=("stage2",))["stage2"]
    once = merge_stage_datasets([stage2, stage2], tmp_path / "round1", "local/round1")
    twice = merge_stage_datasets([once, stage2], tmp_path / "round2", "local/round2")
    infos = [json.loads((d / "meta" / "info.json").read_text()) for d in (stage2, twice)]
    assert infos[1]["total_frames"] == 3 * infos[0]["total_frames"]
    assert read_build_info(twice)["merged_from"] == [str(once.resolve()), str(stage2.resolve())]
