"""Push a stage dataset (LeRobotDataset v3.0) to the hub with its card and the ``v3.0`` tag that
``LeRobotDataset(repo_id)`` resolves, in one commit plus the tag.

LeRobot's own ``LeRobotDataset.push_to_hub`` is not used: it replaces our card with its generic
one in a second commit, and its card validation posts to huggingface.co whatever HF_ENDPOINT
says. The local dataset is only read: the card is built in memory.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from lerobot_muvla.hub.errors import hub_step
from lerobot_muvla.hub.upload import PushResult, check_repo_id, folder_files, push_files

CODEBASE_VERSION = "v3.0"  # lerobot.datasets.dataset_metadata.CODEBASE_VERSION in LeRobot 0.6.x
CARD_TAGS = ["muvla", "objectnav", "navigation", "simulation"]
PAPER = "MUVLA: Learning to Explore Object Navigation via Map Understanding"


def stage_repo_id(repo_id: str, stage: str) -> str:
    """build_stages.py --push-to-hub --repo-id NS/NAME pushes OUT/<stage> to NS/NAME_<stage>."""
    return f"{repo_id}_{stage}"


def read_info(root: Path) -> dict:
    """meta/info.json of a v3.0 dataset, or a ValueError / FileNotFoundError naming the file."""
    path = root / "meta" / "info.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: {root} is not a LeRobotDataset root")
    info = json.loads(path.read_text())
    version = info.get("codebase_version")
    if version != CODEBASE_VERSION:
        raise ValueError(
            f"{path}: codebase_version {version!r}, but LeRobot loads datasets by repo id only at "
            f"{CODEBASE_VERSION!r}"
        )
    return info


def dataset_files(root: Path) -> dict[str, Path]:
    """What is pushed: the dataset's files, without README.md (the card is rebuilt) and without
    LeRobot's ``images/`` staging folder (LeRobot's push skips it too)."""
    files = folder_files(root, skip_top=("images",))
    files.pop("README.md", None)
    return files


def dataset_card_text(
    root: Path, repo_id: str, info: dict, push_command: str | None
) -> tuple[str, list, dict]:
    """The card (README.md): our stage card (sources, sizes, features, build command) on LeRobot's
    dataset template, plus how to load it by repo id. Returns (text, violations, check summary)."""
    from lerobot.datasets.utils import create_lerobot_dataset_card

    from lerobot_muvla.data.card import card_markdown
    from lerobot_muvla.data.check import check_dataset
    from lerobot_muvla.data.writer import BUILD_INFO

    violations, summary = check_dataset(root)
    build = json.loads((root / BUILD_INFO).read_text()) if (root / BUILD_INFO).is_file() else {}
    body = card_markdown(summary, build, violations).replace("'<repo_id>'", repr(repo_id))
    size = sum(p.stat().st_size for p in dataset_files(root).values())
    body += "\n".join(
        [
            "",
            "",
            "### On the hub",
            "",
            f"- **Repo:** `{repo_id}`, tagged `{CODEBASE_VERSION}` (the revision LeRobot resolves by repo id)",
            f"- **Size:** {len(dataset_files(root))} files, {size / 1e6:.2f} MB",
            f"- **Pushed with:** `{push_command or 'lerobot_muvla.hub.push_dataset'}`",
            "",
            "```python",
            "from lerobot.datasets.lerobot_dataset import LeRobotDataset",
            f"ds = LeRobotDataset({repo_id!r})  # downloads into $HF_LEROBOT_HOME/hub",
            "```",
        ]
    )
    structure = f"[meta/info.json](meta/info.json):\n```json\n{json.dumps(info, indent=4)}\n```\n"
    card = create_lerobot_dataset_card(
        tags=CARD_TAGS,
        dataset_description=body,
        dataset_structure=structure,
        license="apache-2.0",
        paper=PAPER,
        repo_id=repo_id,
    )
    return str(card), violations, summary


def push_dataset(
    root: str | os.PathLike,
    repo_id: str | None,
    *,
    private: bool = False,
    endpoint: str | None = None,
    allow_invalid: bool = False,
    push_command: str | None = None,
) -> PushResult:
    """Push the dataset at ``root`` to dataset repo ``repo_id``: one commit (files + card), then tag
    it ``v3.0``. Refuses a dataset that check.py finds violations in unless ``allow_invalid``."""
    root = Path(root)
    repo_id = check_repo_id(repo_id, f"dataset {root}")
    info = read_info(root)
    card, violations, summary = dataset_card_text(root, repo_id, info, push_command)
    if violations and not allow_invalid:
        first = "; ".join(str(v) for v in violations[:3])
        raise ValueError(
            f"{root} has {len(violations)} check violation(s) ({first}); fix them or pass --allow-invalid"
        )
    files: dict[str, Path | bytes] = {**dataset_files(root), "README.md": card.encode()}
    result, api = push_files(
        files,
        repo_id=repo_id,
        repo_type="dataset",
        message=f"Upload MUVLA {summary['stage']} dataset ({info.get('total_episodes')} episodes, "
        f"{info.get('total_frames')} frames)",
        local=root,
        private=private,
        endpoint=endpoint,
    )
    _tag(api, result, root)
    return result


def _tag(api, result: PushResult, root: Path) -> None:
    """Point the v3.0 tag at the commit just made (moving it if an older push set it)."""
    from huggingface_hub.errors import RevisionNotFoundError

    target = f"{result.endpoint} (dataset {result.repo_id})"
    untagged = (
        f"The files are on the hub (commit {result.commit[:10]}) but LeRobot cannot load them by repo id "
        f"until they are tagged {CODEBASE_VERSION}: run the same push again (it skips unchanged files)."
    )
    with hub_step(f"tagging commit {result.commit[:10]} {CODEBASE_VERSION}", target, str(root), untagged):
        try:
            api.delete_tag(result.repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        except RevisionNotFoundError:
            pass
        api.create_tag(result.repo_id, tag=CODEBASE_VERSION, revision=result.commit, repo_type="dataset")
    result.tags.append(CODEBASE_VERSION)


def push_built_stages(
    roots: dict[str, Path], repo_id: str, private: bool = False, command: str | None = None
) -> list[str]:
    """build_stages.py --push-to-hub: push each stage to ``<repo_id>_<stage>``; returns the
    summary lines. Stops at the first failure (a HubPushError naming the stage's folder)."""
    lines = []
    for stage, root in roots.items():
        result = push_dataset(root, stage_repo_id(repo_id, stage), private=private, push_command=command)
        lines.append(result.summary(root))
    return lines
