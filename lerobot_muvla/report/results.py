"""Reading a reproduce output tree (see lerobot_muvla.reproduce for its layout).

Every reader returns None (or an empty list) for what is absent, so the report can say "not run";
a file that exists but is malformed raises a ValueError naming the file and the key, because a
broken result must not turn silently into a missing one.
"""

from __future__ import annotations

import json
import math
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

from lerobot_muvla.sim.metrics import METRIC_KEYS as METRICS

COMMAND_FILE = "command.txt"
REPO = Path(__file__).resolve().parents[2]


def read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None


def read_command(path: Path) -> str | None:
    return path.read_text().strip() if path.is_file() else None


def portable_path(word: str, out: Path, repo: Path) -> str:
    """A path as a fresh clone would write it: under the output folder as OUT/..., a program of the
    environment by its name, under the repository relative to it. Relative paths are relative to
    the repository, where the pipeline runs its commands."""
    out = out.resolve()
    path = Path(word) if Path(word).is_absolute() else (repo / word).resolve()
    if path.is_relative_to(out) and (Path(word).is_absolute() or "/" in word):
        rest = path.relative_to(out).as_posix()
        return "OUT" if rest == "." else f"OUT/{rest}"
    if not Path(word).is_absolute():
        return word
    if path.parent == Path(sys.executable).parent or path.parent.name == "bin":
        return "python" if path.name.startswith("python") else path.name  # .venv/bin/lerobot-train
    if path.is_relative_to(repo.resolve()):
        return path.relative_to(repo.resolve()).as_posix() or "."
    return word


def portable_command(command: str, out: Path, repo: Path) -> str:
    """A recorded command line with its machine's paths rewritten by portable_path (also in
    --flag=/path words), so that the report quotes commands a fresh clone can run."""
    words = []
    for word in shlex.split(command):
        flag, eq, value = word.partition("=")
        if eq and flag.startswith("--"):
            words.append(f"{flag}={portable_path(value, out, repo)}")
        else:
            words.append(portable_path(word, out, repo))
    return shlex.join(words)


def command_arg(command: str | None, flag: str) -> str | None:
    """The value after ``flag`` in a recorded command line (``--flag value`` or ``--flag=value``)."""
    if not command:
        return None
    words = shlex.split(command)
    for i, word in enumerate(words):
        if word == flag and i + 1 < len(words):
            return words[i + 1]
        if word.startswith(flag + "="):
            return word.split("=", 1)[1]
    return None


@dataclass
class EvalResult:
    """One muvla-eval output folder: OUT/eval/<split>/<name>/."""

    split: str
    name: str
    summary: dict
    rows: list[dict]
    command: str | None
    folder: Path

    def value(self, metric: str) -> float:
        return float(self.summary[metric])

    @property
    def n(self) -> int:
        return int(self.summary["n_episodes"])


def load_eval(folder: Path, split: str, name: str) -> EvalResult | None:
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        return None
    summary = read_json(summary_path)
    for key in (*METRICS, "n_episodes"):
        if key not in summary:
            raise ValueError(f"{summary_path}: no key {key!r}")
        if key != "n_episodes" and not isinstance(summary[key], int | float):
            raise ValueError(f"{summary_path}: {key} = {summary[key]!r} is not a number")
    rows = []
    rows_path = folder / "episodes.jsonl"
    if rows_path.is_file():
        for n, line in enumerate(rows_path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as e:
                raise ValueError(f"{rows_path}:{n}: not valid JSON ({e})") from None
            for key in ("episode_id", "success", "spl", "geodesic_distance"):
                if key not in row:
                    raise ValueError(f"{rows_path}:{n}: no key {key!r}")
            rows.append(row)
    return EvalResult(split, name, summary, rows, read_command(folder / COMMAND_FILE), folder)


class OutTree:
    """Lazy, cached access to what a reproduce OUT folder holds."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        if not self.out.is_dir():
            raise FileNotFoundError(
                f"{self.out} is not a folder (run python -m lerobot_muvla.reproduce first)"
            )
        self._evals: dict[tuple[str, str], EvalResult | None] = {}

    def portable(self, command: str) -> str:
        """command with this tree's folder as OUT and the repository's paths relative to it."""
        return portable_command(command, self.out, REPO)

    # evaluations --------------------------------------------------------------------------
    def eval(self, split: str, name: str) -> EvalResult | None:
        key = (split, name)
        if key not in self._evals:
            self._evals[key] = load_eval(self.out / "eval" / split / name, split, name)
        return self._evals[key]

    def eval_names(self, split: str) -> list[str]:
        d = self.out / "eval" / split
        return sorted(p.name for p in d.iterdir() if (p / "summary.json").is_file()) if d.is_dir() else []

    # map understanding ----------------------------------------------------------------------
    def map_understanding(self) -> dict[str, dict]:
        d = self.out / "map_understanding"
        out = {}
        for path in sorted(d.glob("*.json")) if d.is_dir() else []:
            doc = read_json(path)
            if "conditions" not in doc:
                raise ValueError(f"{path}: no key 'conditions'")
            for cond, scores in doc["conditions"].items():
                for key in ("fact_precision", "fact_recall", "fact_f1", "category_f1"):
                    if key not in scores:
                        raise ValueError(f"{path}: conditions.{cond} has no key {key!r}")
            out[path.stem] = doc
        return out

    # data, runs, timings ---------------------------------------------------------------------
    def collection(self, name: str) -> dict | None:
        """OUT/<name> of collect.py: its summary, pinned config and command, or None."""
        folder = self.out / name
        summary = folder / "summary_shard0of1.json"
        if not summary.is_file():
            return None
        config = folder / "collect.json"
        return {
            "folder": folder,
            "summary": read_json(summary),
            "config": read_json(config) if config.is_file() else {},
            "command": read_command(folder / COMMAND_FILE),
        }

    def demonstrators(self, collection: str = "traj") -> list[str] | None:
        """The agents behind a collection's mix (noise variants count as their agent)."""
        c = self.collection(collection)
        mix = (c or {}).get("config", {}).get("mix")
        if not mix:
            return None
        agents = []
        for item in mix.split(","):
            source, _, weight = item.partition("=")
            agent = source.strip().split("+")[0]
            try:
                share = float(weight)
            except ValueError:
                raise ValueError(
                    f"{c['folder'] / 'collect.json'}: mix item {item!r} has no numeric weight"
                ) from None
            if agent and share > 0 and agent not in agents:
                agents.append(agent)
        return agents

    def datasets(self) -> list[dict]:
        """Every built stage dataset under OUT/stages and OUT/stages_heldout with its sizes."""
        out = []
        for base in ("stages", "stages_heldout"):
            root = self.out / base
            for info_path in sorted(root.glob("**/meta/info.json")) if root.is_dir() else []:
                folder = info_path.parent.parent
                if folder.name.startswith("."):
                    continue
                info = read_json(info_path)
                command_dir = folder.parent
                out.append(
                    {
                        "name": str(folder.relative_to(self.out)),
                        "episodes": info.get("total_episodes"),
                        "frames": info.get("total_frames"),
                        "command": read_command(command_dir / COMMAND_FILE),
                    }
                )
        return out

    def runs(self) -> list[dict]:
        """Every lerobot-train run under OUT/runs: steps, batch size, wall time, whether finished."""
        out = []
        root = self.out / "runs"
        for run in sorted(root.glob("*/stage*_*")) if root.is_dir() else []:
            config_path = run / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
            config = read_json(config_path) if config_path.is_file() else {}
            done_path = run / "DONE"
            done = read_json(done_path) if done_path.is_file() else None
            out.append(
                {
                    "ablation": run.parent.name,
                    "stage": run.name,
                    "steps": config.get("steps"),
                    "batch_size": config.get("batch_size"),
                    "seed": config.get("seed"),
                    "finished": done is not None,
                    "seconds": (done or {}).get("seconds"),
                    "command": read_command(run.parent / COMMAND_FILE),
                }
            )
        return out

    def timings(self) -> dict:
        path = self.out / "timings.json"
        return read_json(path) if path.is_file() else {}

    def profile(self) -> dict | None:
        path = self.out / "profile.json"
        return read_json(path) if path.is_file() else None

    def ablation_descriptions(self) -> dict[str, str]:
        """Descriptions from the ablations.json the run used (OUT/recipes, else the profile's, else policies/)."""
        candidates = [self.out / "recipes" / "ablations.json"]
        recipes = ((self.profile() or {}).get("profile", {}).get("train", {}) or {}).get("recipes")
        if recipes:
            candidates.append((REPO / recipes) / "ablations.json")
        candidates.append(REPO / "policies" / "ablations.json")
        for path in candidates:
            if path.is_file():
                raw = read_json(path)
                return {k: v.get("description", "") for k, v in raw.items() if not k.startswith("_")}
        return {}


def finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)
