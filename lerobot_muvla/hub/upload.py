"""Create a hub repo and put a set of files into it in ONE commit: a failed upload then leaves
the repo as it was (no half-pushed dataset), and nothing local is ever written."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_muvla.hub.errors import HubPushError, hub_step

REPO_ID = re.compile(r"^(?:[A-Za-z0-9][\w.-]*/)?[A-Za-z0-9][\w.-]*$")


@dataclass
class PushResult:
    """Where a push went: repo, commit, url, and what was sent."""

    repo_id: str
    repo_type: str
    endpoint: str
    commit: str
    url: str
    files: int
    bytes: int
    tags: list[str] = field(default_factory=list)

    def summary(self, local: str | os.PathLike) -> str:
        tags = f", tag {', '.join(self.tags)}" if self.tags else ""
        return (
            f"pushed {local} -> {self.url} (commit {self.commit[:10]}, {self.files} files, "
            f"{self.bytes / 1e6:.2f} MB{tags})"
        )


def check_repo_id(repo_id: str | None, what: str) -> str:
    """A usable repo id, or a ValueError naming the value and the expected form."""
    if not repo_id or not str(repo_id).strip():
        raise ValueError(
            f"no repo id given for {what}: pass --repo-id NAMESPACE/NAME (e.g. you/muvla_stage2)"
        )
    repo_id = str(repo_id).strip()
    if not REPO_ID.match(repo_id) or ".." in repo_id or len(repo_id) > 96:
        raise ValueError(
            f"repo id {repo_id!r} for {what} is not of the form NAMESPACE/NAME (letters, digits, '-', '_', '.')"
        )
    return repo_id


def hub_endpoint(endpoint: str | None = None) -> str:
    """The endpoint huggingface_hub will talk to (HF_ENDPOINT unless given)."""
    from huggingface_hub import constants

    return (endpoint or constants.ENDPOINT).rstrip("/")


def repo_url(endpoint: str, repo_type: str, repo_id: str) -> str:
    return f"{endpoint}/{'datasets/' if repo_type == 'dataset' else ''}{repo_id}"


def push_files(
    files: dict[str, Path | bytes],
    *,
    repo_id: str,
    repo_type: str,
    message: str,
    local: str | os.PathLike,
    private: bool = False,
    endpoint: str | None = None,
) -> tuple[PushResult, object]:
    """Create ``repo_id`` if needed and commit ``files`` (path in repo -> local file or bytes) in one
    commit. Returns (result, HfApi) so callers can tag; every failure is a HubPushError."""
    from huggingface_hub import CommitOperationAdd, HfApi

    endpoint = hub_endpoint(endpoint)
    if not files:
        raise HubPushError(f"nothing to push from {local}: no files selected")
    target = f"{endpoint} ({repo_type} {repo_id})"
    api = HfApi(endpoint=endpoint)
    with hub_step("creating the repo", target, str(local)):
        created = api.create_repo(repo_id, repo_type=repo_type, private=private, exist_ok=True)
    repo_id = created.repo_id or repo_id
    ops = [
        CommitOperationAdd(path_in_repo=p, path_or_fileobj=src if isinstance(src, bytes) else str(src))
        for p, src in sorted(files.items())
    ]
    size = sum(len(s) if isinstance(s, bytes) else Path(s).stat().st_size for s in files.values())
    unchanged = "No commit was made: the repo on the hub is as it was."
    with hub_step(f"uploading {len(ops)} files ({size / 1e6:.2f} MB)", target, str(local), unchanged):
        info = api.create_commit(repo_id, operations=ops, commit_message=message, repo_type=repo_type)
    result = PushResult(
        repo_id, repo_type, endpoint, info.oid, repo_url(endpoint, repo_type, repo_id), len(ops), size
    )
    return result, api


def folder_files(root: Path, skip_top: tuple[str, ...] = ()) -> dict[str, Path]:
    """Every plain file under root as {posix path in repo: path}, without hidden or temporary files
    (our writers' ``.name.pid.tmp``) and without the top-level entries in ``skip_top``."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root)
        if not path.is_file():
            continue
        if any(part.startswith(".") for part in rel.parts) or path.name.endswith((".tmp", ".lock")):
            continue
        if rel.parts[0] in skip_top:
            continue
        out[rel.as_posix()] = path
    return out
