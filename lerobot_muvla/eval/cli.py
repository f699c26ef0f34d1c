"""``muvla-eval``: ObjectNav SR / SPL / SoftSPL / DTG of an agent on a split's pinned episodes.

The last stdout line is one JSON object; per-episode rows go to --out as JSONL, appended as each
episode ends (episodes.jsonl.partial until the run finishes); progress on stderr. Bad input (episode
file, slice, checkpoint, --out) is one ``muvla-eval: error: ...`` line before any episode runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lerobot_muvla.agents.registry import AGENT_NAMES
from lerobot_muvla.sim.episodes import EVAL_SPLITS, load_episodes, pinned_episode_file
from lerobot_muvla.sim.metrics import aggregate


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="muvla-eval", description=__doc__.splitlines()[0])
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--agent", choices=AGENT_NAMES, help="which non-learned agent to evaluate")
    who.add_argument(
        "--checkpoint",
        default=None,
        help="a MUVLA checkpoint (lerobot-train output, a checkpoint step or its pretrained_model)",
    )
    p.add_argument("--device", default="cpu", help="device of the --checkpoint policy")
    p.add_argument(
        "--split",
        default="val",
        help=f"split whose pinned episode file to play: {', '.join(EVAL_SPLITS)} (default: val)",
    )
    p.add_argument("--episode-file", default=None, help="an explicit episode file instead of the split's")
    p.add_argument("--episodes", type=int, default=None, help="N episodes of the file (default: all)")
    p.add_argument(
        "--first",
        type=int,
        default=0,
        help="index of the first episode to play (default 0), e.g. a held-out "
        "slice for choosing decoding settings before the reported run",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="agent seed (agents, and a sampling policy, are deterministic given it)",
    )
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--height", type=int, default=128)
    p.add_argument("--out", default=None, help="directory for episodes.jsonl and summary.json")
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes, each playing a contiguous slice into OUT/shards/ (needs --out); the merged "
        "rows are those of one process, and a rerun after an interruption plays only unfinished shards",
    )
    p.add_argument("--json", action="store_true", help="print only the summary JSON on stdout")
    p.epilog = (
        "With --checkpoint, --policy.KEY=VALUE sets a field of the checkpoint's config as in "
        "lerobot-eval, e.g. --policy.action_temperature=1.0 (MUVLA: sample moves, greedy STOP)."
    )
    return p


def split_policy_overrides(argv: list[str]) -> tuple[list[str], dict[str, str]]:
    """(the other arguments, {KEY: VALUE} of every --policy.KEY=VALUE / --policy.KEY VALUE)."""
    rest, overrides, i = [], {}, 0
    while i < len(argv):
        arg = argv[i]
        if arg.startswith("--policy."):
            key, eq, value = arg[len("--policy.") :].partition("=")
            if not eq:
                if i + 1 >= len(argv):
                    raise ValueError(f"{arg} needs a value")
                value, i = argv[i + 1], i + 1
            overrides[key] = value
        else:
            rest.append(arg)
        i += 1
    return rest, overrides


def fail(message: str, status: int = 2) -> int:
    """Report a user error as argparse does (one ``muvla-eval: error: ...`` line on stderr)."""
    print(f"muvla-eval: error: {message}", file=sys.stderr)
    return status


def select_episodes(episodes: list, first: int, count: int | None, source: str) -> list:
    """episodes[first : first + count], all of them or an error naming the source, its size and the
    valid range: a slice cut short would score fewer episodes than asked without a word."""
    n = len(episodes)
    if not 0 <= first < n:
        raise ValueError(f"--first must lie in [0, {n - 1}], got {first}: {source} has {n} episodes")
    if count is None:
        return episodes[first:]
    if count < 1:
        raise ValueError(f"--episodes must be >= 1, got {count}")
    if first + count > n:
        raise ValueError(
            f"--first {first} --episodes {count} asks for episodes {first}..{first + count - 1}, but "
            f"{source} has {n} (0..{n - 1}); use --episodes {n - first} or fewer, or a smaller --first"
        )
    return episodes[first : first + count]


def open_row_log(out: str):
    """The RowLog of --out, created now so an unwritable folder fails before the first episode."""
    from lerobot_muvla.eval.run import RowLog

    try:
        return RowLog(out)
    except OSError as e:
        blocker = next((p for p in (Path(out), *Path(out).parents) if p.exists()), None)
        why = f"{blocker} is a file, not a folder" if blocker and not blocker.is_dir() else e.strerror or e
        raise ValueError(
            f"--out {out} cannot be written: {why}; give a folder that can be created and written"
        ) from None


def make_player(args, checkpoint, overrides: dict[str, str]):
    """(agent, its name): the checked --checkpoint as a PolicyAgent, or the --agent."""
    if checkpoint is None:
        from lerobot_muvla.agents import make_agent

        return make_agent(args.agent, seed=args.seed), args.agent
    from lerobot_muvla.eval.policy_agent import PolicyAgent

    agent = PolicyAgent(checkpoint, device=args.device, overrides=overrides, seed=args.seed)
    return agent, agent.name


def shard_argv(args, checkpoint, overrides: dict[str, str], episode_file) -> list[str]:
    """The flags every shard shares: who plays, which episodes file, seed and size, the overrides."""
    who = (
        ["--agent", args.agent]
        if checkpoint is None
        else ["--checkpoint", str(checkpoint), "--device", args.device]
    )
    source = ["--split", args.split] if args.episode_file is None else ["--episode-file", str(episode_file)]
    sizes = ["--seed", str(args.seed), "--width", str(args.width), "--height", str(args.height), "--json"]
    return [*who, *source, *sizes, *(f"--policy.{k}={v}" for k, v in overrides.items())]


class EvalFailed(Exception):
    """A run that could not finish: the message for the user, and the exit status."""

    def __init__(self, message: str, status: int = 2):
        super().__init__(message)
        self.status = status


def play(args, checkpoint, overrides: dict[str, str], episodes: list, log) -> tuple[list, str]:
    """(rows, agent name) of the episodes played in this process, each row appended to log as it ends."""
    from lerobot_muvla.eval.run import evaluate

    try:
        agent, name = make_player(args, checkpoint, overrides)
    except (FileNotFoundError, ValueError) as e:  # e.g. a --policy.* value the config refuses
        if log is not None:
            log.close()
        raise EvalFailed(str(e)) from None
    try:
        on_row = log.append if log is not None else None
        return evaluate(agent, episodes, width=args.width, height=args.height, on_row=on_row), name
    except BaseException as e:
        if log is not None:
            log.close()
            if log.n_rows:
                print(f"muvla-eval: the {log.n_rows} finished episodes are in {log.path}", file=sys.stderr)
        if isinstance(e, KeyboardInterrupt):
            raise EvalFailed("interrupted", status=130) from None
        raise


def run_sharded(args, checkpoint, overrides: dict[str, str], episode_file, count: int) -> tuple[list, str]:
    """(rows in order, agent name) of --workers shards of the selected episodes, each shard a
    muvla-eval process of its own."""
    from lerobot_muvla.eval.shards import ShardError, plan_shards, run_shards

    name = args.agent
    if checkpoint is not None:
        from lerobot_muvla.eval.policy_agent import load_policy_config

        try:  # a --policy.* value the config refuses fails here, not in every shard
            name = f"policy:{load_policy_config(checkpoint, args.device, overrides).type}"
        except ValueError as e:
            raise EvalFailed(str(e)) from None
    shards = plan_shards(
        shard_argv(args, checkpoint, overrides, episode_file), args.first, count, Path(args.out), args.workers
    )
    try:
        return run_shards(shards, name), name
    except ShardError as e:
        raise EvalFailed(str(e), status=1) from None
    except KeyboardInterrupt:
        raise EvalFailed(
            f"interrupted; the finished shards are kept in {Path(args.out) / 'shards'}", 130
        ) from None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        argv, overrides = split_policy_overrides(sys.argv[1:] if argv is None else list(argv))
    except ValueError as e:
        parser.error(str(e))
    args = parser.parse_args(argv)
    if overrides and args.checkpoint is None:
        parser.error(f"--policy.{next(iter(overrides))} needs --checkpoint")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.workers > 1 and not args.out:
        parser.error("--workers needs --out (the shards' rows are kept there)")
    from lerobot_muvla.eval.policy_agent import check_checkpoint
    from lerobot_muvla.eval.run import RowLog, write_rows

    # Every input is checked before the first episode (the slow policy load comes last).
    try:
        path = args.episode_file or pinned_episode_file(args.split)
        where = f"episode file {path}" if args.episode_file else f"split {args.split!r} ({path})"
        episodes = select_episodes(load_episodes(path), args.first, args.episodes, where)
        checkpoint = check_checkpoint(args.checkpoint) if args.checkpoint is not None else None
        log = open_row_log(args.out) if args.out else None
    except (FileNotFoundError, ValueError) as e:
        return fail(str(e))
    try:
        if args.workers > 1:
            log.close()  # it was the check that --out can be written: the shards write the rows
            rows, name = run_sharded(args, checkpoint, overrides, path, len(episodes))
        else:
            rows, name = play(args, checkpoint, overrides, episodes, log)
    except EvalFailed as e:
        return fail(str(e), e.status)
    # Which episodes these are: a split's pinned file, or an explicit file (then no split is claimed).
    source = (
        {"split": args.split}
        if args.episode_file is None
        else {"split": None, "episode_file": str(args.episode_file)}
    )
    summary = {"agent": name, **source, "first": args.first, **aggregate(rows)}
    write_error = None
    if args.out:
        try:
            if args.workers == 1:
                log.finish(summary)
            else:
                write_rows(args.out, rows, summary)
        except OSError as e:
            rows_at = Path(args.out) / ("shards" if args.workers > 1 else RowLog.PARTIAL)
            rows_at = rows_at if rows_at.exists() else Path(args.out) / "episodes.jsonl"
            write_error = f"writing {args.out} failed ({e}); the episode rows are in {rows_at}"
    if not args.json:
        label = args.split if args.episode_file is None else str(args.episode_file)
        print(
            f"{name} on {summary['n_episodes']} {label} episodes: SR {summary['success']:.3f}  "
            f"SPL {summary['spl']:.3f}  SoftSPL {summary['soft_spl']:.3f}  DTG {summary['distance_to_goal']:.2f} m"
        )
    print(json.dumps(summary, sort_keys=True))
    return fail(write_error, status=1) if write_error else 0


if __name__ == "__main__":
    raise SystemExit(main())
