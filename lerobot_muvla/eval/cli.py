"""``muvla-eval``: ObjectNav SR / SPL / SoftSPL / DTG of an agent on a split's pinned episodes.

The last stdout line is one JSON object; per-episode rows go to --out as JSONL; progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys

from lerobot_muvla.eval.metrics import aggregate
from lerobot_muvla.sim.episodes import EVAL_SPLITS, load_episodes, pinned_episode_file

AGENT_CHOICES = ("oracle", "random", "fbe", "l3mvn", "l3mvn_zs", "l3mvn_fh")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="muvla-eval", description=__doc__.splitlines()[0])
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--agent", choices=AGENT_CHOICES, help="which non-learned agent to evaluate")
    who.add_argument(
        "--checkpoint",
        default=None,
        help="a LeRobot policy checkpoint (lerobot-train output or pretrained_model)",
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        argv, overrides = split_policy_overrides(sys.argv[1:] if argv is None else list(argv))
    except ValueError as e:
        parser.error(str(e))
    args = parser.parse_args(argv)
    if overrides and args.checkpoint is None:
        parser.error(f"--policy.{next(iter(overrides))} needs --checkpoint")
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.eval.run import evaluate, write_rows

    try:
        episodes = load_episodes(args.episode_file or pinned_episode_file(args.split))
    except (FileNotFoundError, ValueError) as e:
        print(f"muvla-eval: {e}", file=sys.stderr)
        return 2
    if not 0 <= args.first < len(episodes):
        print(f"muvla-eval: --first must lie in [0, {len(episodes) - 1}], got {args.first}", file=sys.stderr)
        return 2
    episodes = episodes[args.first :]
    if args.episodes is not None:
        if args.episodes < 1:
            print(f"muvla-eval: --episodes must be >= 1, got {args.episodes}", file=sys.stderr)
            return 2
        episodes = episodes[: args.episodes]
    if args.checkpoint is not None:
        from lerobot_muvla.eval.policy_agent import PolicyAgent

        try:
            agent = PolicyAgent(args.checkpoint, device=args.device, overrides=overrides, seed=args.seed)
        except (FileNotFoundError, ValueError) as e:
            print(f"muvla-eval: {e}", file=sys.stderr)
            return 2
        name = agent.name
    else:
        agent, name = make_agent(args.agent, seed=args.seed), args.agent
    rows = evaluate(agent, episodes, width=args.width, height=args.height)
    # Which episodes these are: a split's pinned file, or an explicit file (then no split is claimed).
    source = (
        {"split": args.split}
        if args.episode_file is None
        else {"split": None, "episode_file": str(args.episode_file)}
    )
    summary = {"agent": name, **source, "first": args.first, **aggregate(rows)}
    if args.out:
        write_rows(args.out, rows, summary)
    if not args.json:
        label = args.split if args.episode_file is None else str(args.episode_file)
        print(
            f"{name} on {summary['n_episodes']} {label} episodes: SR {summary['success']:.3f}  "
            f"SPL {summary['spl']:.3f}  SoftSPL {summary['soft_spl']:.3f}  DTG {summary['distance_to_goal']:.2f} m"
        )
    print(json.dumps(summary, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
