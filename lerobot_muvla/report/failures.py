"""``python -m lerobot_muvla.report.failures [LABEL=]FOLDER ...``: why the failed episodes of a
muvla-eval run failed, read by replaying each episode from its recorded actions (episodes.jsonl
"actions"; the simulator is deterministic).

A failed ObjectNav episode failed in one of three places, and each points to a different cure:

- ``goal_never_seen``: no pixel of the goal category came into view (semantic frame, within the
  depth sensor's range): the search went elsewhere, an exploration failure;
- ``seen_never_near``: the goal was in view but the agent never came within ``NEAR_M`` of a view
  point of it: a failure to head for what it saw (``seen_never_near_mapped`` of them had it on
  the map as well);
- ``near_not_stopped``: it came within ``NEAR_M`` and did not end the episode at the goal: stopping.

Over all episodes it also gives the share whose goal came into view, the median step it first did,
the success rate of those episodes, and the share whose goal reached the semantic map the policy
reads (built from the replayed frames with the map pipeline's settings, MapConfig: objects above
the mapped height band, a wall-mounted tv_monitor say, are seen but never mapped). The episodes are
read from the file the run's summary.json names (``--episode-file`` overrides it: a run made
elsewhere). FOLDER takes the same ``LABEL=`` and ``+`` forms as report.paired.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from tqdm import tqdm

from lerobot_muvla.constants import ACTION_LETTERS, CATEGORIES
from lerobot_muvla.report.actions import load_with_actions

NEAR_M = 1.0  # geodesic metres to the nearest view point that count as "at the goal" but for stopping
FAILURE_KINDS = ("goal_never_seen", "seen_never_near", "near_not_stopped")


def replay(env, row: dict) -> dict:
    """Play ``row``'s actions in ``env`` (an ObjectNavEnv holding its episode): the step the goal first
    came into view and the step it first reached the map (indices, or None), the nearest geodesic
    distance reached, and the failure kind (None for a success). Raises ValueError where the replay
    does not end as the row says: the episode file is not the one the run played."""
    from lerobot_muvla.data.mapstream import MapConfig, MapStream
    from lerobot_muvla.mapping.grid import CH_CATEGORY0

    obs, _ = env.reset(options={"episode_id": row["episode_id"]})
    sim = env.sim
    config = MapConfig()
    mapper = MapStream(config).mapper  # the pipeline's settings (a 48 m map), not the mapper's defaults
    goal_index = CATEGORIES.index(sim.episode.goal)
    first_seen = first_mapped = None
    nearest = sim.distance_to_goal
    for t, letter in enumerate(row["actions"]):
        if first_seen is None:
            depth = obs["depth"]
            in_range = (depth > config.min_depth) & (depth < config.max_depth)
            if ((obs["semantic"] == goal_index + 1) & in_range).any():
                first_seen = t
        if first_mapped is None:
            mapper.update(obs["depth"][None], obs["semantic"][None], obs["agent_pos"][None])
            if mapper.map[0, CH_CATEGORY0 + goal_index].any():
                first_mapped = t
        action = ACTION_LETTERS.index(letter)
        if first_seen is None or first_mapped is None:
            obs, *_ = env.step(action)
        else:  # nothing more to look for: step without rendering
            sim.step(action)
        nearest = min(nearest, sim.distance_to_goal)
    replayed = sim.metrics()
    if (
        replayed["success"] != row["success"]
        or abs(replayed["distance_to_goal"] - row["distance_to_goal"]) > 1e-6
    ):
        raise ValueError(
            f"episode {row['episode_id']}: the replay ends {replayed['distance_to_goal']:.3f} m from the goal "
            f"(success {replayed['success']}), the row says {row['distance_to_goal']:.3f} m "
            f"(success {row['success']}): not the episode file this run played"
        )
    kind = None
    if not row["success"]:
        if nearest <= NEAR_M:
            kind = "near_not_stopped"
        else:
            kind = "seen_never_near" if first_seen is not None else "goal_never_seen"
    return {
        "episode_id": row["episode_id"],
        "first_seen": first_seen,
        "first_mapped": first_mapped,
        "nearest": nearest,
        "failure": kind,
    }


def failure_stats(rows: list[dict], replays: list[dict]) -> dict[str, float]:
    """The counts of the module docstring over one run's rows and their replays."""
    pairs = list(zip(rows, replays, strict=True))
    failed = [(r, p) for r, p in pairs if not r["success"]]
    seen = [(r, p) for r, p in pairs if p["first_seen"] is not None]
    stats: dict[str, float] = {"episodes": len(rows), "failures": len(failed)}
    for kind in FAILURE_KINDS:
        stats[kind] = sum(p["failure"] == kind for _, p in failed)
    stats["seen_never_near_mapped"] = sum(
        p["failure"] == "seen_never_near" and p["first_mapped"] is not None for _, p in failed
    )  # the goal was marked on the map the policy reads, and still not reached
    stats["failures_ended_by_stop"] = sum(bool(r["called_stop"]) for r, _ in failed)
    stats["goal_seen_share"] = len(seen) / max(len(rows), 1)
    stats["median_first_seen_step"] = (
        statistics.median(p["first_seen"] for _, p in seen) if seen else float("nan")
    )
    stats["sr_when_seen"] = sum(r["success"] for r, _ in seen) / len(seen) if seen else float("nan")
    stats["goal_mapped_share"] = sum(p["first_mapped"] is not None for _, p in pairs) / max(len(rows), 1)
    return stats


def _episodes_for(summary: dict, override: str | None):
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    if override:
        return load_episodes(override)
    if summary.get("episode_file"):
        path = Path(summary["episode_file"])
        if not path.is_file():
            raise FileNotFoundError(
                f"the run's episode file {path} is not here: pass --episode-file with a copy of it"
            )
        return load_episodes(path)
    if summary.get("split"):
        return load_episodes(pinned_episode_file(summary["split"]))
    raise ValueError("summary.json names neither an episode file nor a split: pass --episode-file")


def replays_of(spec: str, episode_file: str | None = None) -> tuple[str, list[dict], list[dict]]:
    """A run's label, its rows and their replays (replay's dicts, in row order): what the counts
    are made of, for questions that compare runs episode by episode."""
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv

    label, result = load_with_actions(spec)
    episodes = {e.episode_id: e for e in _episodes_for(result.summary, episode_file)}
    unknown = [r["episode_id"] for r in result.rows if r["episode_id"] not in episodes]
    if unknown:
        raise ValueError(f"{spec}: episode {unknown[0]} is not in the episode file ({len(unknown)} missing)")
    env = ObjectNavEnv(episodes=[episodes[r["episode_id"]] for r in result.rows], render_mode=None)
    replays = [replay(env, r) for r in tqdm(result.rows, desc=f"replay {label}", unit="ep")]
    return label, result.rows, replays


def stats_of(spec: str, episode_file: str | None = None) -> tuple[str, dict[str, float]]:
    label, rows, replays = replays_of(spec, episode_file)
    return label, failure_stats(rows, replays)


def markdown(stats: dict[str, dict[str, float]]) -> str:
    lines = [
        "| | episodes | failures | goal never seen | seen, never within 1 m | within 1 m, not stopped "
        "| failures ended by STOP | goal seen | median step seen | SR when seen | goal mapped |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for label, s in stats.items():
        lines.append(
            f"| {label} | {s['episodes']} | {s['failures']} | {s['goal_never_seen']} | "
            f"{s['seen_never_near']} | {s['near_not_stopped']} | {s['failures_ended_by_stop']} | "
            f"{s['goal_seen_share']:.3f} | {s['median_first_seen_step']:.0f} | {s['sr_when_seen']:.3f} | "
            f"{s['goal_mapped_share']:.3f} |"
        )
    return "\n".join(lines)


OUTCOMES = (
    ("success", "success"),
    ("goal never seen", "goal_never_seen"),
    ("seen, never within 1 m", "seen_never_near"),
    ("within 1 m, not stopped", "near_not_stopped"),
)


def chart(stats: dict[str, dict[str, float]], title: str):
    """Grouped bars: the share of episodes that ended each way, one bar per run."""
    from lerobot_muvla.report.plots import bar_chart

    series = {}
    for label, s in stats.items():
        n = max(s["episodes"], 1)
        shares = {"success": (s["episodes"] - s["failures"]) / n} | {k: s[k] / n for k in FAILURE_KINDS}
        series[label] = [shares[key] for _, key in OUTCOMES]
    return bar_chart([name for name, _ in OUTCOMES], series, title, "share of episodes")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m lerobot_muvla.report.failures", description=__doc__.splitlines()[0]
    )
    p.add_argument("folders", nargs="+", help="[LABEL=]FOLDER of each muvla-eval --out folder")
    p.add_argument(
        "--episode-file", help="the episode file the runs played (default: the one summary.json names)"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the markdown table")
    p.add_argument("--chart", metavar="PNG", help="also draw how the episodes ended, as grouped bars")
    p.add_argument("--title", default="How the episodes ended", help="the chart's title")
    args = p.parse_args(argv)
    try:
        stats = dict(stats_of(spec, args.episode_file) for spec in args.folders)
    except (FileNotFoundError, ValueError) as err:
        print(f"failures: {err}", file=sys.stderr)
        return 1
    print(json.dumps(stats, indent=2) if args.json else markdown(stats))
    if args.chart:
        from lerobot_muvla.report.plots import save_png

        save_png(chart(stats, args.title), args.chart)
    return 0


if __name__ == "__main__":
    sys.exit(main())
