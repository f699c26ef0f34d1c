"""The evaluation loop: an agent plays episodes in the gym env; per-episode rows come back.

Agents and MUVLA checkpoints are scored by this same loop and the metrics in metrics.py, so their
numbers are comparable.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from tqdm import tqdm

from lerobot_muvla.atomic_write import write_text_atomic
from lerobot_muvla.envs.objectnav_env import ObjectNavEnv, play_episode
from lerobot_muvla.sim.episodes import Episode
from lerobot_muvla.sim.metrics import aggregate


def evaluate(
    agent,
    episodes: list[Episode],
    width: int = 128,
    height: int = 128,
    progress: bool = True,
    on_row: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Every episode's row, in order; on_row (e.g. RowLog.append) sees each as its episode ends."""
    env = ObjectNavEnv(episodes=episodes, width=width, height=height, render_mode=None)
    rows = []
    bar = tqdm(
        range(len(episodes)), desc=f"eval {getattr(agent, 'name', 'agent')}", unit="ep", disable=not progress
    )
    for i in bar:
        rows.append(play_episode(env, agent, i))
        if on_row is not None:
            on_row(rows[-1])
        summary = aggregate(rows)
        bar.set_postfix(sr=f"{summary['success']:.3f}", spl=f"{summary['spl']:.3f}")
    return rows


def _row_line(row: dict) -> str:
    return json.dumps(row, sort_keys=True) + "\n"


def _write_summary(out: Path, summary: dict) -> None:
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")


def write_rows(out_dir: str | os.PathLike, rows: Iterable[dict], summary: dict) -> None:
    """episodes.jsonl and summary.json in out_dir, each written to a temp file then renamed."""
    out = Path(out_dir)
    write_text_atomic(out / "episodes.jsonl", "".join(_row_line(r) for r in rows))
    _write_summary(out, summary)


class RowLog:
    """Rows appended and flushed to OUT/episodes.jsonl.partial as episodes end, so an interrupted run
    keeps the finished ones; finish() renames it to episodes.jsonl and writes summary.json. Opening
    it is the check that OUT can be written, before any episode runs; an earlier run's results in
    OUT stay whole until finish()."""

    PARTIAL = "episodes.jsonl.partial"

    def __init__(self, out_dir: str | os.PathLike):
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.path = self.out / self.PARTIAL
        self._file = open(self.path, "w")  # held open across episodes: closed by finish() or close()
        self.n_rows = 0

    def append(self, row: dict) -> None:
        self._file.write(_row_line(row))
        self._file.flush()
        self.n_rows += 1

    def finish(self, summary: dict) -> None:
        self._file.close()
        os.replace(self.path, self.out / "episodes.jsonl")
        _write_summary(self.out, summary)

    def close(self) -> None:
        """Close without finishing: the rows so far stay in episodes.jsonl.partial (none: no file)."""
        self._file.close()
        if self.n_rows == 0:
            self.path.unlink(missing_ok=True)


def missing_input(prog: str, checkpoint: str, dataset: str) -> bool:
    """For the diagnostics CLIs: print which of --checkpoint / --dataset lacks its config.json /
    meta/info.json and return True, or return False when both are there."""
    for path, what in (
        (Path(checkpoint) / "config.json", "--checkpoint"),
        (Path(dataset) / "meta" / "info.json", "--dataset"),
    ):
        if not path.is_file():
            print(f"{prog}: {what} {path.parent} has no {path.name}", file=sys.stderr)
            return True
    return False
