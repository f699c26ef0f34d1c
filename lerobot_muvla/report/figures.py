"""The report's figures from an OUT tree: SR/SPL bars, success against start distance, replayed
trajectories on top-down maps and a map-image sequence from the stage-2 dataset."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from lerobot_muvla.constants import OBS_MAP
from lerobot_muvla.report import plots
from lerobot_muvla.report.results import EvalResult, OutTree, command_arg

# Geodesic start-distance bins (m); the pinned episodes lie in 1..30 m (median ~5).
DISTANCE_EDGES = (0.0, 2.0, 4.0, 6.0, 8.0, 11.0, 15.0, 30.0)


def bars(tree: OutTree, split: str, names: Sequence[tuple[str, str]]) -> Image.Image | None:
    """SR and SPL per agent on one split; None when no agent has a result there."""
    results = [tree.eval(split, name) for _, name in names]
    if not any(results):
        return None
    series = {
        "SR": [r.value("success") if r else None for r in results],
        "SPL": [r.value("spl") if r else None for r in results],
    }
    n = max(r.n for r in results if r)
    title = f"SR and SPL per agent, {split} ({n} pinned episodes)"
    return plots.bar_chart([label for label, _ in names], series, title, "SR / SPL", x_label="agent")


def success_by_distance(rows: Sequence[dict], edges: Sequence[float] = DISTANCE_EDGES):
    """(bin labels, success rate per bin or None for an empty bin, episodes per bin)."""
    labels, rates, counts = [], [], []
    for lo, hi in zip(edges, edges[1:], strict=False):
        inside = [r for r in rows if lo <= float(r["geodesic_distance"]) < hi]
        labels.append(f"{lo:g}-{hi:g}")
        counts.append(len(inside))
        rates.append(sum(float(r["success"]) for r in inside) / len(inside) if inside else None)
    return labels, rates, counts


def distance_chart(tree: OutTree, split: str, names: Sequence[tuple[str, str]]) -> Image.Image | None:
    results: list[tuple[str, EvalResult]] = [
        (label, r) for label, name in names if (r := tree.eval(split, name)) is not None and r.rows
    ]
    if not results:
        return None
    series, counts = {}, None
    for label, r in results:
        labels, rates, n = success_by_distance(r.rows)
        series[label] = rates
        counts = n if counts is None or sum(n) > sum(counts) else counts
    notes = [f"n={c}" for c in counts]
    return plots.line_chart(labels, series, f"Success rate against geodesic start distance, {split}", "SR",
                            "geodesic start distance (m)", notes=notes)  # fmt: skip


# ------------------------------------------------------------------------------ trajectories
def pick_episode(tree: OutTree, episode_id: str | None = None, target_m: float = 6.0):
    """A val episode to replay: the one asked for, else FBE's success nearest target_m, else the
    pinned episode nearest target_m."""
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    episodes = load_episodes(pinned_episode_file("val"))
    by_id = {e.episode_id: e for e in episodes}
    if episode_id is not None:
        if episode_id not in by_id:
            raise ValueError(f"--episode {episode_id!r} is not in the pinned val file")
        return by_id[episode_id]
    fbe = tree.eval("val", "fbe")
    pool = [
        by_id[r["episode_id"]] for r in (fbe.rows if fbe else []) if r["success"] and r["episode_id"] in by_id
    ]
    pool = pool or episodes
    return min(pool, key=lambda e: (abs(e.geodesic_distance - target_m), e.episode_id))


def muvla_checkpoint(tree: OutTree, repo: Path, ablation: str = "full") -> Path | None:
    """The checkpoint muvla_<ablation> was evaluated with (its command.txt), else the last stage
    under OUT/runs/<ablation>."""
    from lerobot_muvla.eval.policy_agent import resolve_checkpoint

    result = tree.eval("val", f"muvla_{ablation}")
    candidates = []
    arg = command_arg(result.command if result else None, "--checkpoint")
    if arg:
        candidates.append(Path(arg) if Path(arg).is_absolute() else repo / arg)
    candidates += sorted((tree.out / "runs" / ablation).glob("stage*_*"), reverse=True)
    for c in candidates:
        try:
            return resolve_checkpoint(c)
        except FileNotFoundError:
            continue
    return None


def replay(episode, agent) -> tuple[np.ndarray, dict]:
    """Play one episode with an agent; its top-down picture with the path, and its result row."""
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv, play_episode
    from lerobot_muvla.sim.topdown import draw_topdown

    env = ObjectNavEnv(episodes=[episode], render_mode=None)
    row = play_episode(env, agent, 0)
    path = [(x, y) for x, y, _ in env.sim.trajectory]
    return draw_topdown(env.sim.world.house, path=path, goal_category=episode.goal, pixels_per_m=28), row


def trajectories(episode, players: Sequence[tuple[str, object]]) -> tuple[Image.Image, list[dict]]:
    images, titles, rows = [], [], []
    for label, agent in players:
        image, row = replay(episode, agent)
        images.append(Image.fromarray(image))
        titles.append(f"{label}: {'success' if row['success'] else 'failure'}, SPL {row['spl']:.2f}, "
                      f"{row['num_steps']} steps")  # fmt: skip
        rows.append(row)
    header = (f"{episode.episode_id}: find a {episode.goal.replace('_', ' ')}, geodesic start distance "
              f"{episode.geodesic_distance:.1f} m (start green, end red, goal instances outlined)")  # fmt: skip
    return plots.tile(images, titles, columns=len(images), header=header), rows


# ------------------------------------------------------------------------------ map sequence
def map_sequence(stage2: Path, n: int = 8) -> tuple[Image.Image, dict] | None:
    """n map images of the longest episode of the stage-2 dataset's first data file, tiled 4 wide
    with their step numbers; None when the dataset is absent."""
    import pyarrow.parquet as pq

    files = sorted((stage2 / "data").glob("*/*.parquet"))
    if not files:
        return None
    index = pq.read_table(files[0], columns=["episode_index", "frame_index"])
    episodes = np.asarray(index.column("episode_index"))
    ids, lengths = np.unique(episodes, return_counts=True)
    episode = int(ids[np.argmax(lengths)])
    table = pq.read_table(files[0], columns=["frame_index", OBS_MAP, "task_index"],
                          filters=[("episode_index", "=", episode)])  # fmt: skip
    frames = np.asarray(table.column("frame_index"))
    order = np.argsort(frames)
    picks = order[np.unique(np.linspace(0, len(order) - 1, min(n, len(order))).round().astype(int))]
    cells = table.column(OBS_MAP).to_pylist()
    images = [Image.open(io.BytesIO(cells[i]["bytes"])).convert("RGB") for i in picks]
    scale = max(1, 256 // max(images[0].width, 1))
    images = [im.resize((im.width * scale, im.height * scale), Image.NEAREST) for im in images]
    task = _task(stage2, int(table.column("task_index")[0].as_py()))
    header = f"stage-2 dataset episode {episode}" + (f" ({task})" if task else "") + ": egocentric map images"
    image = plots.tile(images, [f"step {int(frames[i])}" for i in picks], columns=4, header=header)
    return image, {"episode_index": episode, "steps": [int(frames[i]) for i in picks], "task": task}


def _task(root: Path, task_index: int) -> str | None:
    import pyarrow.parquet as pq

    path = root / "meta" / "tasks.parquet"
    if not path.is_file():
        return None
    for row in pq.read_table(path).to_pylist():
        if row.get("task_index") == task_index:
            return row.get("task") or row.get("__index_level_0__")
    return None
