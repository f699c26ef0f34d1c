"""Running ``lerobot-train`` for muvla-train and muvla-dagger: recipes as flags, the checkpoint a run
writes, and the DONE marker that makes a finished run skipped on a rerun."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

DONE_FILE = "DONE"
REPO_ROOT = Path(__file__).resolve().parent.parent
# The checkout's policies/ (editable installs), else the copy a wheel installs under <prefix>/share.
DEFAULT_RECIPES = next(
    (
        d
        for d in (REPO_ROOT / "policies", Path(sys.prefix) / "share" / "lerobot_muvla" / "policies")
        if d.is_dir()
    ),
    REPO_ROOT / "policies",
)


def flatten(tree: dict, prefix: str = "") -> dict[str, object]:
    """{"policy": {"stage": "x"}} -> {"policy.stage": "x"} (the dotted names lerobot-train parses)."""
    out: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def flag(name: str, value: object) -> str:
    if isinstance(value, bool):
        value = str(value).lower()
    elif isinstance(value, list | tuple):
        value = json.dumps(list(value))
    elif value is None:
        value = "null"
    return f"--{name}={value}"


def checkpoint_of(run_dir: Path) -> Path:
    return run_dir / "checkpoints" / "last" / "pretrained_model"


def run_to_done(cmd: list[str], run_dir: Path, label: str, rerun: str) -> Path:
    """Run a lerobot-train command into ``run_dir``; on success write its DONE marker (the command and
    wall time), else raise naming ``rerun``, the command that resumes it. Returns the checkpoint."""
    ckpt = checkpoint_of(run_dir)
    start = time.time()
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1")}
    result = subprocess.run(cmd, env=env, check=False)
    if result.returncode != 0 or not ckpt.is_dir():
        raise RuntimeError(
            f"{label} lerobot-train exited with {result.returncode}"
            f"{'' if ckpt.is_dir() else ' and wrote no checkpoint'}; rerun {rerun} to resume"
        )
    (run_dir / DONE_FILE).write_text(
        json.dumps({"command": cmd, "seconds": round(time.time() - start, 1)}, indent=2) + "\n"
    )
    return ckpt


def split_extra(argv: list[str]) -> tuple[list[str], list[str]]:
    """(our arguments, the lerobot-train flags after ``--``)."""
    if "--" not in argv:
        return list(argv), []
    i = argv.index("--")
    return argv[:i], argv[i + 1 :]


def lerobot_train_executable() -> str:
    exe = Path(sys.executable).parent / "lerobot-train"
    return str(exe) if exe.exists() else "lerobot-train"
