"""make_episodes.py --check for a split's pinned episode file: one subprocess call for the tests of
every split (the file is regenerated to a temp file and compared byte for byte)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_make_episodes(*args: str, timeout: float) -> subprocess.CompletedProcess:
    """envs/make_episodes.py with these arguments, in a subprocess, output captured."""
    return subprocess.run(
        [sys.executable, str(ROOT / "envs" / "make_episodes.py"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def check_pinned_file(split: str, timeout: float) -> subprocess.CompletedProcess:
    return run_make_episodes("--split", split, "--check", timeout=timeout)
