"""The local test hub (tests/hub_server.py) through huggingface_hub's real client: the ids are real
git ids, LFS files go through the batch API and come back through the resolve redirect, and errors
carry the codes huggingface_hub turns into its exceptions. In-process, endpoint passed explicitly."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess

import httpx
import pytest
from huggingface_hub import CommitOperationAdd, HfApi, hf_hub_download
from huggingface_hub.errors import (
    EntryNotFoundError,
    HfHubHTTPError,
    RepositoryNotFoundError,
    RevisionNotFoundError,
)

from tests.hub_server import DEFAULT_USER, GITATTRIBUTES, LocalHub


@pytest.fixture
def hub(tmp_path, monkeypatch):
    with LocalHub(tmp_path / "hub") as h:
        h.point_client(monkeypatch, tmp_path)
        yield h


def _api(hub: LocalHub) -> HfApi:
    return HfApi(endpoint=hub.url, token=False)


def _git(repo, *args, env=None) -> str:
    out = subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, env=env, check=True)
    return out.stdout.strip()


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_hub_server_commit_tree_and_blob_ids_are_git_ids(hub, tmp_path):
    api = _api(hub)
    api.create_repo("ns/ids", repo_type="dataset")
    files = {
        "README.md": b"# hi\n",
        "meta/info.json": b'{"a": 1}\n',
        "meta/sub/x.txt": b"x\n",
        "meta.txt": b"m\n",
    }
    ops = [CommitOperationAdd(p, c) for p, c in files.items()]
    info = api.create_commit("ns/ids", ops, commit_message="add files", repo_type="dataset")

    # the same history, made by git itself
    work = tmp_path / "git"
    work.mkdir()
    _git(work, "init", "-q")
    repo = hub.repo("dataset", "ns/ids")
    head = repo.commits[info.oid]
    first = repo.commits[head.parent]
    env = {**os.environ, "GIT_AUTHOR_NAME": DEFAULT_USER, "GIT_AUTHOR_EMAIL": f"{DEFAULT_USER}@127.0.0.1"}
    env.update(GIT_COMMITTER_NAME=env["GIT_AUTHOR_NAME"], GIT_COMMITTER_EMAIL=env["GIT_AUTHOR_EMAIL"])

    def commit(tree: str, message: str, date: float, parent: str | None) -> str:
        stamp = {"GIT_AUTHOR_DATE": f"@{int(date)} +0000", "GIT_COMMITTER_DATE": f"@{int(date)} +0000"}
        return _git(
            work,
            "commit-tree",
            tree,
            *(["-p", parent] if parent else []),
            "-m",
            message,
            env={**env, **stamp},
        )

    (work / ".gitattributes").write_bytes(GITATTRIBUTES)
    _git(work, "add", "-A")
    first_git = commit(_git(work, "write-tree"), "initial commit", first.date, None)
    for path, content in files.items():
        (work / path).parent.mkdir(parents=True, exist_ok=True)
        (work / path).write_bytes(content)
    _git(work, "add", "-A")
    tree = _git(work, "write-tree")
    assert first_git == first.oid
    assert tree == head.trees[""] and _git(work, "rev-parse", f"{tree}:meta") == head.trees["meta"]
    assert commit(tree, "add files", head.date, first_git) == info.oid
    listed = {f.path: f for f in api.list_repo_tree("ns/ids", repo_type="dataset", recursive=True)}
    assert listed["meta/info.json"].blob_id == _git(work, "hash-object", "meta/info.json")
    assert listed["meta/sub"].tree_id == _git(work, "rev-parse", f"{tree}:meta/sub")


def test_hub_server_lfs_round_trip_redirect_and_unchanged_files(hub, tmp_path):
    api = _api(hub)
    url = api.create_repo("ns/weights")
    assert (
        url.repo_id == "ns/weights" and api.create_repo("ns/weights", exist_ok=True).repo_id == "ns/weights"
    )
    blob = os.urandom(70_000)
    ops = [CommitOperationAdd("model.safetensors", blob), CommitOperationAdd("config.json", b"{}")]
    first = api.create_commit("ns/weights", ops, commit_message="weights")
    routes = [r[1] for r in hub.requests]
    assert {"preupload", "lfs-batch", "lfs-upload", "lfs-verify", "commit"} <= set(routes)
    assert routes.count("lfs-upload") == 1  # config.json went inline in the commit

    (entry,) = api.get_paths_info("ns/weights", ["model.safetensors"])
    assert entry.lfs.sha256 == hashlib.sha256(blob).hexdigest() and entry.lfs.size == len(blob)
    n = len(hub.requests)
    path = hf_hub_download(
        "ns/weights", "model.safetensors", endpoint=hub.url, cache_dir=tmp_path / "c", token=False
    )
    assert open(path, "rb").read() == blob
    assert [r[1] for r in hub.requests[n:]] == ["resolve", "lfs-file", "lfs-file"]  # HEAD 302 -> HEAD, GET

    again = api.create_commit(
        "ns/weights", [CommitOperationAdd("model.safetensors", blob)], commit_message="same"
    )
    assert again.oid == first.oid  # unchanged file: the client skips the commit (preupload oid)
    api.create_repo("ns/other")
    n = len(hub.requests)
    api.create_commit("ns/other", [CommitOperationAdd("w.safetensors", blob)], commit_message="copy")
    assert [r[1] for r in hub.requests[n:]].count("lfs-upload") == 1  # LFS storage is per repo
    with httpx.Client() as client:  # ranges, as hf_hub_download uses to resume
        r = client.get(f"{hub.url}/ns/weights/resolve/main/config.json", headers={"Range": "bytes=1-"})
        assert r.status_code == 206 and r.content == b"}" and r.headers["X-Repo-Commit"] == first.oid


def test_hub_server_refs_and_error_codes(hub, tmp_path):
    api = _api(hub)
    api.create_repo("ns/refs", repo_type="dataset", private=True)
    c = api.create_commit(
        "ns/refs", [CommitOperationAdd("a.txt", b"a")], commit_message="a", repo_type="dataset"
    )
    api.create_tag("ns/refs", tag="v3.0", revision=c.oid, repo_type="dataset")
    api.create_branch("ns/refs", branch="dev", repo_type="dataset")
    refs = api.list_repo_refs("ns/refs", repo_type="dataset")
    assert [(t.name, t.target_commit) for t in refs.tags] == [("v3.0", c.oid)]
    assert sorted(b.name for b in refs.branches) == ["dev", "main"]
    info = api.dataset_info("ns/refs", revision="v3.0")
    assert (
        info.sha == c.oid
        and info.private
        and [s.rfilename for s in info.siblings] == [".gitattributes", "a.txt"]
    )

    with pytest.raises(HfHubHTTPError) as e:
        api.create_tag("ns/refs", tag="v3.0", repo_type="dataset")
    assert e.value.response.status_code == 409
    with pytest.raises(RevisionNotFoundError):
        api.delete_tag("ns/refs", tag="v9", repo_type="dataset")
    with pytest.raises(RepositoryNotFoundError):
        api.dataset_info("ns/missing")
    with pytest.raises(RevisionNotFoundError):
        api.dataset_info("ns/refs", revision="nope")
    with pytest.raises(EntryNotFoundError):
        hf_hub_download(
            "ns/refs", "b.txt", repo_type="dataset", endpoint=hub.url, cache_dir=tmp_path, token=False
        )

    hub.fail("commit", 507, "disk full")
    with pytest.raises(HfHubHTTPError, match="disk full") as e:
        api.create_commit(
            "ns/refs", [CommitOperationAdd("b.txt", b"b")], commit_message="b", repo_type="dataset"
        )
    assert e.value.response.status_code == 507
    assert hub.repo("dataset", "ns/refs").branches["main"] == c.oid  # nothing committed
    assert httpx.get(f"{hub.url}/api/spaces/ns/x").status_code == 501
    assert hub.requests[-1][1] == "unknown"
