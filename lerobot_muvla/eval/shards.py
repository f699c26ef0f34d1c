"""``muvla-eval --workers N``: one evaluation run as N processes over contiguous slices of the
episodes, merged into the rows and summary one process would write.

Each shard is a plain ``muvla-eval`` of its slice into ``OUT/shards/<k>/`` (its stderr in
``log.txt``). A shard whose earlier run finished the same command is kept, so after an interruption
the same command plays only the unfinished shards. The agents and PolicyAgent seed every episode
from (seed, episode id), so the merged rows do not depend on how the episodes were split.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

COMMAND_FILE = "command.json"
LOG_FILE = "log.txt"


def shard_slices(first: int, count: int, workers: int) -> list[tuple[int, int]]:
    """(first, count) of each shard: contiguous, in order, sizes differing by at most one."""
    workers = max(1, min(workers, count))
    base, extra = divmod(count, workers)
    slices, start = [], first
    for k in range(workers):
        size = base + (k < extra)
        slices.append((start, size))
        start += size
    return slices


@dataclass
class Shard:
    index: int
    first: int
    count: int
    folder: Path
    argv: list[str]

    def finished(self) -> bool:
        """Its summary.json exists and was written by this very command."""
        command = self.folder / COMMAND_FILE
        if not (self.folder / "summary.json").is_file() or not command.is_file():
            return False
        try:
            return json.loads(command.read_text()) == self.argv
        except ValueError:
            return False

    def rows_done(self) -> int:
        for name in ("episodes.jsonl", "episodes.jsonl.partial"):
            path = self.folder / name
            if path.is_file():
                with open(path, "rb") as f:
                    return sum(1 for line in f if line.strip())
        return 0

    def rows(self) -> list[dict]:
        text = (self.folder / "episodes.jsonl").read_text()
        return [json.loads(line) for line in text.splitlines() if line.strip()]

    def log_tail(self, lines: int = 5) -> str:
        path = self.folder / LOG_FILE
        text = path.read_text(errors="replace") if path.is_file() else ""
        return "\n".join(text.replace("\r", "\n").strip().splitlines()[-lines:])


def plan_shards(shared_argv: list[str], first: int, count: int, out: Path, workers: int) -> list[Shard]:
    """The shards of episodes first..first+count-1; shared_argv is every flag but the slice and --out."""
    return [
        Shard(
            index=k,
            first=f,
            count=c,
            folder=out / "shards" / str(k),
            argv=[
                *shared_argv,
                "--first",
                str(f),
                "--episodes",
                str(c),
                "--out",
                str(out / "shards" / str(k)),
            ],
        )
        for k, (f, c) in enumerate(shard_slices(first, count, workers))
    ]


def child_env(workers: int) -> dict[str, str]:
    """The cores shared out among the shards (no oversubscription), and no progress bar of their own."""
    threads = max(1, (os.cpu_count() or 1) // workers)
    return {**os.environ, "OMP_NUM_THREADS": str(threads), "TQDM_DISABLE": "1"}


class ShardError(RuntimeError):
    pass


def run_shards(shards: list[Shard], label: str, progress: bool = True) -> list[dict]:
    """Play the unfinished shards at once, one process each; the rows of all shards in order. A failed
    shard raises ShardError naming its episodes and log, after the others have ended."""
    todo = [s for s in shards if not s.finished()]
    procs: dict[int, subprocess.Popen] = {}
    env = child_env(len(todo) or 1)
    for shard in todo:
        shard.folder.mkdir(parents=True, exist_ok=True)
        (shard.folder / "summary.json").unlink(missing_ok=True)
        (shard.folder / COMMAND_FILE).write_text(json.dumps(shard.argv) + "\n")
        with open(shard.folder / LOG_FILE, "w") as log:
            procs[shard.index] = subprocess.Popen(
                [sys.executable, "-m", "lerobot_muvla.eval.cli", *shard.argv],
                stdout=subprocess.DEVNULL,
                stderr=log,
                env=env,
            )
    total = sum(s.count for s in shards)
    bar = tqdm(total=total, desc=f"eval {label} ({len(todo)} shards)", unit="ep", disable=not progress)
    try:
        while any(p.poll() is None for p in procs.values()):
            bar.n = sum(s.rows_done() for s in shards)
            bar.refresh()
            time.sleep(1.0)
        bar.n = sum(s.rows_done() for s in shards)
        bar.refresh()
    except BaseException:
        for p in procs.values():
            p.terminate()
        for p in procs.values():
            p.wait()
        raise
    finally:
        bar.close()
    failed = [s for s in shards if s.index in procs and procs[s.index].returncode != 0]
    if failed:
        s = failed[0]
        raise ShardError(
            f"shard {s.index} (episodes {s.first}..{s.first + s.count - 1}) failed with exit status "
            f"{procs[s.index].returncode}; its log {s.folder / LOG_FILE} ends:\n{s.log_tail()}\n"
            f"{len(shards) - len(failed)} of {len(shards)} shards finished and are kept: "
            "run the same command again to play only the others"
        )
    return [row for s in shards for row in s.rows()]
