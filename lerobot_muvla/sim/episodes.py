"""ObjectNav episodes: generation by Habitat's rules, splits, and pinned episode files.

Rules (Habitat ObjectNav): the start is navigable, the goal category has a reachable view point,
and the geodesic start distance lies in [1, 30] m; like Habitat, a start is kept only when a
shortest-path follower (our lattice A*) can actually get from it to the goal. Episode files are gzip'd JSON like Habitat's
``*.json.gz``, written with a fixed gzip header so regeneration is bit-identical.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import sys
import tempfile
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lerobot_muvla.constants import CATEGORY_INDEX, GOAL_CATEGORIES, SUCCESS_DISTANCE

# House seeds per split and style: ranges never overlap, so no val house is ever trained on.
# val_open_plan is the zero-shot split (the paper's Gibson column): another house style, its own
# seeds, and no training data ever comes from it. val_large is the harder split: the
# "large" style (the default style in 180-420 m² houses of 9-18 rooms) and harder starts.
SPLIT_SEED_RANGES: dict[str, tuple[int, int]] = {
    "train": (0, 100_000),
    "val": (100_000, 110_000),
    "val_open_plan": (200_000, 210_000),
    "val_large": (300_000, 310_000),
}
SPLIT_STYLES: dict[str, str] = {
    "train": "default",
    "val": "default",
    "val_open_plan": "open_plan",
    "val_large": "large",
}
TRAIN_SPLIT = "train"  # the only split demonstrations, priors and encoders may be fitted on
EVAL_SPLITS: tuple[str, ...] = ("val", "val_open_plan", "val_large")  # the splits with a pinned episode file
MIN_START_DISTANCE = 1.0
MAX_START_DISTANCE = 30.0
# Start rules beyond Habitat's, per split (the others use sample_house_episodes' defaults): in
# val_large a start is at least 4 m (geodesic) from the goal and sees no instance of it.
SPLIT_START_RULES: dict[str, dict] = {"val_large": {"min_distance": 4.0, "hidden_goal": True}}
EPISODE_FILE_VERSION = 1
# The pinned files live in the repository's envs/ (editable installs) and are also installed as
# data files under <prefix>/share/lerobot_muvla/envs (wheel installs).
ENVS_DIRS = (
    Path(__file__).resolve().parents[2] / "envs",
    Path(sys.prefix) / "share" / "lerobot_muvla" / "envs",
)


@dataclass(frozen=True)
class Episode:
    """One ObjectNav episode: a house (by seed and style), a start pose and a goal category."""

    episode_id: str
    house_seed: int
    style: str
    goal: str
    start_x: float
    start_y: float
    start_yaw: float
    geodesic_distance: float  # metres from the start to the nearest goal view point

    def __post_init__(self) -> None:
        if self.goal not in CATEGORY_INDEX:
            raise ValueError(f"episode {self.episode_id}: unknown goal category {self.goal!r}")


def split_seed(split: str, index: int) -> int:
    """The index-th house seed of a split, with a clear error outside its range."""
    if split not in SPLIT_SEED_RANGES:
        raise ValueError(f"unknown split {split!r}; expected one of {sorted(SPLIT_SEED_RANGES)}")
    lo, hi = SPLIT_SEED_RANGES[split]
    if not 0 <= index < hi - lo:
        raise ValueError(f"house index {index} outside split {split!r} (0..{hi - lo - 1})")
    return lo + index


def split_of_seed(seed: int) -> str:
    for name, (lo, hi) in SPLIT_SEED_RANGES.items():
        if lo <= seed < hi:
            return name
    raise ValueError(f"house seed {seed} belongs to no split")


def sample_house_episodes(
    house_seed: int,
    style: str,
    n_episodes: int,
    rng: np.random.Generator,
    id_prefix: str = "",
    min_distance: float = MIN_START_DISTANCE,
    hidden_goal: bool = False,
) -> list[Episode]:
    """Episodes in one house: goals cycle over the goal categories the house can offer.

    min_distance: the least geodesic start distance (m). hidden_goal: reject a start from which any
    instance of the goal is in line of sight (NavGrid.sees_category: any distance, any heading), so
    the goal must be searched for. With the defaults the draws are those of the pinned val files.
    """
    from lerobot_muvla.sim.lattice_planner import plan_actions  # local: keeps file IO light
    from lerobot_muvla.sim.world import load_world

    world = load_world(house_seed, style)
    nav = world.nav
    goals = [g for g in GOAL_CATEGORIES if nav.view_points(g).any()]
    episodes: list[Episode] = []
    if not goals:
        return episodes
    order = rng.permutation(len(goals))
    attempts = 0
    while len(episodes) < n_episodes and attempts < 50 * n_episodes:
        goal = goals[order[len(episodes) % len(goals)]]
        attempts += 1
        field = nav.distance_field(goal)
        ok = np.isfinite(field) & (field >= min_distance) & (field <= MAX_START_DISTANCE)
        cells = np.flatnonzero(ok)
        if len(cells) == 0:
            continue
        r, c = np.unravel_index(cells[rng.integers(len(cells))], field.shape)
        x, y = (c + 0.5) * nav.cell, (r + 0.5) * nav.cell
        yaw = float(rng.uniform(-math.pi, math.pi))
        if hidden_goal and nav.sees_category(x, y, goal):
            continue
        # Grid-connected is not enough: the agent's 0.25 m moves must be able to get there.
        if plan_actions(nav, goal, x, y, yaw, SUCCESS_DISTANCE / 2) is None:
            continue
        episodes.append(
            Episode(
                episode_id=f"{id_prefix}{house_seed}_{len(episodes)}",
                house_seed=int(house_seed),
                style=style,
                goal=goal,
                start_x=round(float(x), 4),
                start_y=round(float(y), 4),
                start_yaw=round(yaw, 6),
                geodesic_distance=round(float(field[r, c]), 4),
            )
        )
    return episodes


def generate_split_episodes(
    split: str, n_houses: int, episodes_per_house: int, seed: int = 0, first_house: int = 0
) -> list[Episode]:
    """Episodes over n_houses consecutive houses of a split, deterministic given seed."""
    from tqdm import tqdm

    style = SPLIT_STYLES[split]
    out: list[Episode] = []
    for i in tqdm(range(first_house, first_house + n_houses), desc=f"episodes {split}", unit="house"):
        house_seed = split_seed(split, i)
        rng = np.random.default_rng([seed, house_seed])
        out.extend(
            sample_house_episodes(
                house_seed,
                style,
                episodes_per_house,
                rng,
                id_prefix=f"{split}_",
                **SPLIT_START_RULES.get(split, {}),
            )
        )
    return out


def save_episodes(path: str | os.PathLike, episodes: list[Episode], meta: dict | None = None) -> None:
    """Write episodes atomically (temp file, then rename) with a fixed gzip header."""
    path = Path(path)
    doc = {"version": EPISODE_FILE_VERSION, "meta": meta or {}, "episodes": [asdict(e) for e in episodes]}
    raw = json.dumps(doc, indent=None, separators=(",", ":"), sort_keys=True).encode()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f, gzip.GzipFile(filename="", mode="wb", fileobj=f, mtime=0) as gz:
            gz.write(raw)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class EpisodeFileError(ValueError):
    """An episode file that is there but unreadable (truncated, corrupt, not an episode file): the
    message names the file and the make_episodes.py command that writes it again."""


def regenerate_hint(path: Path) -> str:
    """How to write the episode file at path again: its split's command for a pinned file name."""
    for split in EVAL_SPLITS:
        if path.name == f"objectnav_{split}.json.gz":
            return f"regenerate it with: python envs/make_episodes.py --split {split} --out {path}"
    return (
        f"regenerate it with: python envs/make_episodes.py --out {path} and the --split, --houses, "
        "--per-house, --seed and --first-house it was made with"
    )


def _read_episode_doc(path: Path):
    """The parsed JSON of a gzip'd episode file; a truncated or corrupt file is an EpisodeFileError."""
    try:
        with gzip.open(path, "rb") as f:
            raw = f.read()
    except EOFError as e:
        raise EpisodeFileError(
            f"episode file {path} is truncated (its gzip stream ends early); {regenerate_hint(path)}"
        ) from e
    except (gzip.BadGzipFile, zlib.error) as e:
        raise EpisodeFileError(
            f"episode file {path} is corrupt (not a readable gzip file: {e}); {regenerate_hint(path)}"
        ) from e
    except OSError as e:
        raise EpisodeFileError(f"episode file {path} cannot be read: {e}") from e
    try:
        return json.loads(raw)
    except ValueError as e:  # JSONDecodeError, UnicodeDecodeError
        raise EpisodeFileError(
            f"episode file {path} is corrupt (gzip'd, but not JSON: {e}); {regenerate_hint(path)}"
        ) from e


def load_episodes(path: str | os.PathLike) -> list[Episode]:
    """Read an episode file, with errors that name the file and the offending entry."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"episode file not found: {path}")
    doc = _read_episode_doc(path)
    if (
        not isinstance(doc, dict)
        or doc.get("version") != EPISODE_FILE_VERSION
        or not isinstance(doc.get("episodes"), list)
    ):
        raise EpisodeFileError(
            f"episode file {path} is not an episode file: expected a JSON object with version "
            f"{EPISODE_FILE_VERSION} and an 'episodes' list; {regenerate_hint(path)}"
        )
    episodes = []
    for i, row in enumerate(doc["episodes"]):
        try:
            episodes.append(Episode(**row))
        except (TypeError, ValueError) as e:
            raise EpisodeFileError(f"episode file {path}: entry {i} has bad fields: {e}") from e
    if not episodes:
        raise EpisodeFileError(f"episode file {path} holds no episodes")
    return episodes


def check_eval_split(split: str) -> str:
    """The split if it is one with a pinned episode file, else a ValueError listing those splits."""
    if split not in EVAL_SPLITS:
        why = " (its houses are for training only)" if split == TRAIN_SPLIT else ""
        raise ValueError(f"unknown evaluation split {split!r}{why}; valid splits: {', '.join(EVAL_SPLITS)}")
    return split


def pinned_episode_file(split: str) -> Path:
    """The pinned episode file of an evaluation split (e.g. envs/objectnav_val.json.gz)."""
    name = f"objectnav_{check_eval_split(split)}.json.gz"
    for d in ENVS_DIRS:
        if (d / name).is_file():
            return d / name
    raise FileNotFoundError(f"no pinned episode file {name} in {', '.join(str(d) for d in ENVS_DIRS)}")
