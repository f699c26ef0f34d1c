"""Sharing through a hub, end to end, against the local hub of tests/hub_server.py on 127.0.0.1
(huggingface_hub's real client, HF_ENDPOINT pointed at it; LeRobot's CLIs in fresh processes):

- dataset_scripts/push.py pushes a fixture stage dataset with its card and the v3.0 tag, and
  ``LeRobotDataset(repo_id)`` loads it into an empty HF_LEROBOT_HOME, frame for frame;
- ``lerobot-train`` trains on that dataset by repo id and pushes the checkpoint
  (``--policy.push_to_hub=true --policy.repo_id``) with the MUVLA model card, and ``lerobot-eval
  --policy.path=<repo_id>`` runs it from an empty cache;
- pushing without a repo id, to a closed port, or through a failing upload fails with a message
  naming the problem and leaves the local files byte for byte as they were.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_muvla.data.fixture import build_fixture
from tests.hub_server import LocalHub
from tests.model_helpers import SMALL_TRAIN_FLAGS

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
PUSH = str(REPO / "dataset_scripts" / "push.py")
DATASET, POLICY = "muvla-test/stage2", "muvla-test/policy"
SMALL = SMALL_TRAIN_FLAGS
LOAD = """
import json, sys, torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
hub = LeRobotDataset(sys.argv[1])
local = LeRobotDataset("local/stage2", root=sys.argv[2])
same = all(
    torch.equal(hub[i][k], local[i][k])
    for i in range(0, len(local), len(local) // 5)
    for k in ("action", "observation.state", "observation.images.rgb", "observation.images.map")
)
print(json.dumps({"root": str(hub.root), "revision": hub.revision, "frames": hub.num_frames,
                  "episodes": hub.num_episodes, "same_frames": same}))
"""


def _hashes(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _run(cmd: list[str], env: dict, cwd: Path, timeout: int = 300, ok: bool = True):
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout, check=False)
    if ok:
        assert out.returncode == 0, f"{cmd[:2]} failed:\n{out.stdout[-3000:]}\n{out.stderr[-5000:]}"
    return out


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    with LocalHub(tmp_path_factory.mktemp("hub")) as h:
        yield h


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("hub_work")


def _env(hub: LocalHub, home: Path) -> dict:
    """A fresh process talking only to the local hub, with empty caches under ``home``."""
    # TRANSFORMERS_OFFLINE too: huggingface_hub reads it as HF_HUB_OFFLINE, and loading MiniLM
    # (agents/language.py) sets it in this process when the agent tests ran first.
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("HF_", "HUGGINGFACE_")) and k != "TRANSFORMERS_OFFLINE"
    }
    env.update(
        HF_ENDPOINT=hub.url,
        HF_HUB_DISABLE_XET="1",  # the local hub has no Xet storage
        HF_TOKEN="hf_local_test_token",
        HF_HOME=str(home / "hf"),
        HF_LEROBOT_HOME=str(home / "lerobot"),
        NO_PROXY="127.0.0.1",
        no_proxy="127.0.0.1",
        OMP_NUM_THREADS="1",
        OMP_WAIT_POLICY="PASSIVE",
        WANDB_MODE="disabled",
    )
    return env


@pytest.fixture(scope="module")
def stage2(work) -> Path:
    return build_fixture(work / "data", stages=("stage2",))["stage2"]


def _push_cli():
    """dataset_scripts/push.py's main(), run in this process (its imports are already paid for)."""
    spec = importlib.util.spec_from_file_location("push_cli", PUSH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


@contextlib.contextmanager
def _in_process_client(hub: LocalHub, cache: Path):
    with pytest.MonkeyPatch.context() as mp:
        hub.point_client(mp, cache)
        yield


@pytest.fixture(scope="module")
def pushed_dataset(hub, work, stage2) -> dict:
    before = _hashes(stage2)
    argv = [str(stage2), "--repo-id", DATASET, "--private", "--endpoint", hub.url]
    with _in_process_client(hub, work), contextlib.redirect_stdout(io.StringIO()) as out:
        assert _push_cli()(argv) == 0
    assert _hashes(stage2) == before
    return json.loads(out.getvalue().strip().splitlines()[-1])


def test_hub_dataset_push_carries_card_and_tag_and_loads_by_repo_id(hub, work, stage2, pushed_dataset):
    repo = hub.repo("dataset", DATASET)
    assert pushed_dataset["tags"] == ["v3.0"] and repo.private
    assert repo.tags["v3.0"] == repo.branches["main"] == pushed_dataset["commit"]
    files = repo.commits[pushed_dataset["commit"]].files
    local = {p: h for p, h in _hashes(stage2).items() if p != "README.md"}
    assert {p: files[p].sha256 for p in local} == local
    assert set(files) == set(local) | {"README.md", ".gitattributes"}
    assert files["data/chunk-000/file-000.parquet"].lfs and not files["meta/info.json"].lfs

    home = work / "load"
    res = _run([sys.executable, "-c", LOAD, DATASET, str(stage2)], _env(hub, home), work)
    got = json.loads(res.stdout.strip().splitlines()[-1])
    info = json.loads((stage2 / "meta" / "info.json").read_text())
    assert got["revision"] == "v3.0" and got["same_frames"]
    assert (got["frames"], got["episodes"]) == (info["total_frames"], info["total_episodes"])
    assert Path(got["root"]).is_relative_to(home / "lerobot" / "hub")

    card = (Path(got["root"]) / "README.md").read_text()
    assert card.startswith("---\n") and "- LeRobot" in card and "- muvla" in card
    for text in (
        "### Source agents",
        "| oracle | 1 |",  # sources
        f"**Frames:** {info['total_frames']}",  # sizes
        "Habitat action id as float32",  # what each feature means
        "**Built with:** `build_fixture`",  # the command that built it
        f"python dataset_scripts/push.py {stage2} --repo-id {DATASET} --private --endpoint {hub.url}",
        f"LeRobotDataset({DATASET!r})",
        '"codebase_version": "v3.0"',
    ):
        assert text in card, text
    assert not [r for r in hub.requests if r[1] == "unknown"]


def test_hub_build_stages_push_to_hub_pushes_each_built_stage(hub, work, stage2, capsys):
    spec = importlib.util.spec_from_file_location(
        "build_stages_cli", REPO / "dataset_scripts" / "build_stages.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    argv = ["--trajectories", str(stage2.parents[1] / "trajectories"), "--out", str(work / "built")]
    argv += [
        "--stages",
        "stage2",
        "--workers",
        "1",
        "--no-progress",
        "--push-to-hub",
        "--repo-id",
        "muvla-test/b",
    ]
    with _in_process_client(hub, work):
        assert module.main(argv) == 0
    out = capsys.readouterr().out
    repo = hub.repo("dataset", "muvla-test/b_stage2")
    assert repo.tags["v3.0"] == repo.branches["main"] and f"commit {repo.tags['v3.0'][:10]}" in out
    card = hub.store.blob_path(repo.commits[repo.tags["v3.0"]].files["README.md"].sha256).read_text()
    assert "**Built with:** `python dataset_scripts/build_stages.py --trajectories" in card


@pytest.fixture(scope="module")
def trained(hub, work, pushed_dataset) -> Path:
    """lerobot-train on the hub dataset (by repo id), pushing the checkpoint."""
    out = work / "train"
    _run(
        [
            str(BIN / "lerobot-train"),
            "--policy.type=muvla",
            "--policy.stage=behavior_cloning",
            f"--dataset.repo_id={DATASET}",
            "--policy.push_to_hub=true",
            f"--policy.repo_id={POLICY}",
            "--policy.device=cpu",
            *SMALL,
            "--steps=2",
            "--batch_size=4",
            "--num_workers=0",
            "--save_freq=2",
            f"--output_dir={out}",
        ],
        _env(hub, work / "train_home"),
        work,
    )
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.slow  # lerobot-eval from the hub (~15 s); the pushes and their failures stay in the default run
def test_hub_checkpoint_pushed_by_lerobot_train_runs_with_lerobot_eval_by_repo_id(hub, work, trained):
    repo = hub.repo("model", POLICY)
    head = repo.commits[repo.branches["main"]]
    for name in ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json"):
        assert head.files[name].sha256 == hashlib.sha256((trained / name).read_bytes()).hexdigest(), name
    assert "policy_postprocessor.json" in head.files and "README.md" in head.files
    card = hub.store.blob_path(head.files["README.md"].sha256).read_text()
    assert (
        "# MUVLA, stage 2 (behavior_cloning)" in card and "**Frozen parts:** map_encoder, obs_encoder" in card
    )
    assert (
        f"**Dataset:** `{DATASET}`" in card
        and "| oracle | 1 |" in card
        and "built with `build_fixture`" in card
    )
    rows = [
        [c.strip() for c in line.strip("|").split("|")] for line in card.splitlines() if line.startswith("|")
    ]
    metrics = {r[0]: r[1] for r in rows if len(r) == 2}
    assert 0.0 <= float(metrics["action_accuracy"]) <= 1.0 and float(metrics["loss_bc"]) > 0.0
    assert "Measured at push time on " in card and "frames of training episodes (not held out)" in card
    assert f"lerobot-eval --policy.path={POLICY}" in card

    n = len(hub.requests)
    out = work / "eval"
    _run(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={POLICY}",
            "--env.type=objectnav",
            "--env.episode_length=6",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={out}",
        ],
        _env(hub, work / "eval_home"),  # empty cache: everything comes from the hub
        work,
    )
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 1
    fetched = {r[2].rsplit("/", 1)[-1] for r in hub.requests[n:] if r[1] == "resolve" and r[0] == "GET"}
    assert {"config.json", "policy_preprocessor.json", "policy_postprocessor.json"} <= fetched
    assert any(r[1] == "lfs-file" for r in hub.requests[n:])  # model.safetensors, through the redirect
    assert not [r for r in hub.requests if r[1] == "unknown"]


# ------------------------------------------------------------------ errors
@pytest.fixture
def client(hub, tmp_path):
    with _in_process_client(hub, tmp_path):
        yield hub


def test_hub_push_without_repo_id_is_refused_before_any_request(hub, work, stage2):
    from lerobot_muvla.hub.dataset import push_dataset

    before, n = _hashes(stage2), len(hub.requests)
    env = _env(hub, work / "noid")
    res = _run([sys.executable, PUSH, str(stage2)], env, work, ok=False)
    assert res.returncode == 2 and "--repo-id" in res.stderr
    res = _run(
        [sys.executable, str(REPO / "dataset_scripts" / "build_stages.py"), "--trajectories", str(work / "none"),
         "--out", str(work / "none_out"), "--push-to-hub"],
        env,
        work,
        ok=False,
    )  # fmt: skip
    assert res.returncode == 2 and "no repo id given for --push-to-hub" in res.stderr
    assert not (work / "none_out").exists()
    for bad in (None, "", "a/b/c", "bad name"):
        with pytest.raises(ValueError, match="repo id"):
            push_dataset(stage2, bad)
    assert len(hub.requests) == n and _hashes(stage2) == before


def test_hub_push_to_unreachable_endpoint_names_it_and_keeps_local_files(client, stage2, trained):
    from lerobot_muvla.hub.checkpoint import push_checkpoint
    from lerobot_muvla.hub.dataset import push_dataset
    from lerobot_muvla.hub.errors import HubPushError

    endpoint = f"http://127.0.0.1:{_closed_port()}"
    for root, push in (
        (stage2, push_dataset),
        (trained, lambda r, i, **k: push_checkpoint(r, i, measure=False, **k)),
    ):
        before = _hashes(root)
        with pytest.raises(HubPushError) as e:
            push(root, "muvla-test/unreachable", endpoint=endpoint)
        message = str(e.value)
        assert endpoint in message and "creating the repo" in message and "cannot connect" in message
        assert f"{root} is intact" in message
        assert _hashes(root) == before


def test_hub_failed_upload_leaves_hub_repo_and_local_files_unchanged(client, stage2, trained):
    from huggingface_hub import HfApi

    from lerobot_muvla.hub.checkpoint import push_checkpoint
    from lerobot_muvla.hub.dataset import push_dataset
    from lerobot_muvla.hub.errors import HubPushError

    hub = client
    cases = (
        ("dataset", stage2, "lfs-upload", push_dataset),
        ("model", trained, "commit", lambda r, i, **k: push_checkpoint(r, i, measure=False, **k)),
    )
    for repo_type, root, route, push in cases:
        before = _hashes(root)
        repo_id = f"muvla-test/failing-{repo_type}"
        hub.fail(route, 507, "Insufficient storage on the test hub")
        with pytest.raises(HubPushError) as e:
            push(root, repo_id, endpoint=hub.url)
        message = str(e.value)
        assert "while uploading" in message and "HTTP 507" in message and "Insufficient storage" in message
        assert repo_id in message and f"{root} is intact" in message
        repo = hub.repo(repo_type, repo_id)
        assert list(repo.commits[repo.branches["main"]].files) == [".gitattributes"] and not repo.tags
        assert _hashes(root) == before
        result = push(root, repo_id, endpoint=hub.url)  # the same push, once the hub is healthy again
        assert repo.branches["main"] == result.commit
    refs = HfApi(endpoint=hub.url).list_repo_refs("muvla-test/failing-dataset", repo_type="dataset")
    assert [t.name for t in refs.tags] == ["v3.0"]

    hub.fail("tag", 507, "tag service down")  # files committed, tag missing: says how to recover
    with pytest.raises(HubPushError, match="run the same push again") as e:
        push_dataset(stage2, "muvla-test/untagged", endpoint=hub.url)
    assert "tagging commit" in str(e.value) and "tag service down" in str(e.value)
    repo = hub.repo("dataset", "muvla-test/untagged")
    assert not repo.tags and "meta/info.json" in repo.commits[repo.branches["main"]].files
    first = repo.branches["main"]
    assert push_dataset(stage2, "muvla-test/untagged", endpoint=hub.url).commit == first  # no new commit
    assert repo.tags == {"v3.0": first}
