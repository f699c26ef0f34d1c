"""``muvla-bench``: performance benchmarks; the last stdout line is one JSON object."""

from __future__ import annotations

import argparse
import json
import platform


def _sim(args) -> dict:
    from lerobot_muvla.bench.sim_bench import run_sim_benchmark

    return run_sim_benchmark(seconds=args.seconds)


def _mapping(args) -> dict:
    from lerobot_muvla.mapping.bench import run_mapping_benchmark

    return run_mapping_benchmark()


def _agents(args) -> dict:
    from lerobot_muvla.bench.agents_bench import run_agents_benchmark

    return run_agents_benchmark(seconds=args.seconds)


def _data(args) -> dict:
    from lerobot_muvla.data.bench import run_data_benchmark

    return run_data_benchmark()


def _policy(args) -> dict:
    from lerobot_muvla.bench.policy_bench import run_policy_benchmark

    return run_policy_benchmark(seconds=args.seconds, checkpoint=args.checkpoint)


SUBCOMMANDS = {
    "sim": (_sim, "simulator: steps_per_s, render_fps_128, render_fps_640x480, reset_ms"),
    "mapping": (_mapping, "semantic map: update_ms, egomap_ms, obstacle_iou, explored_iou, category_recall"),
    "agents": (_agents, "non-learned agents: <agent>_ms_per_step (mapping and planning included)"),
    "data": (_data, "demonstration collection + writing per core: frames_per_s (per agent), ms_per_frame"),
    "policy": (
        _policy,
        "MUVLA policy, default config: infer_ms (one decision, mapping included), train_samples_per_s",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="muvla-bench",
        description=__doc__.splitlines()[0] + " Available: " + ", ".join(SUBCOMMANDS) + ".",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="{" + ",".join(SUBCOMMANDS) + "}")
    for name, (_, help_text) in SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=help_text)
        sp.add_argument("--json", action="store_true", help="print only the JSON result")
        sp.add_argument("--seconds", type=float, default=3.0, help="time per timed section")
        if name == "policy":
            sp.add_argument(
                "--checkpoint",
                default=None,
                help="time a trained policy's decisions (pretrained_model folder) instead of the default config's",
            )
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    fn, _ = SUBCOMMANDS[args.command]
    result = {
        "benchmark": args.command,
        **fn(args),
        "machine": platform.machine(),
        "python": platform.python_version(),
    }
    if not args.json:
        for k, v in result.items():
            print(f"{k:>24}: {v}")
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
