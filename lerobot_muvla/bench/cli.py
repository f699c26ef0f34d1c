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


def _train(args) -> dict:
    from lerobot_muvla.bench.train_bench import run_train_benchmark

    return run_train_benchmark(
        stage=args.stage,
        dataset=args.dataset,
        steps=tuple(args.steps),
        batch_size=args.batch_size,
        num_workers=args.num_workers,
        extra=args.lerobot_args,
        seconds=args.seconds,
        keep=args.keep,
        reader=args.reader,
    )


SUBCOMMANDS = {
    "sim": (_sim, "simulator: steps_per_s, render_fps_128, render_fps_640x480, reset_ms"),
    "mapping": (_mapping, "semantic map: update_ms, egomap_ms, obstacle_iou, explored_iou, category_recall"),
    "agents": (_agents, "non-learned agents: <agent>_ms_per_step (mapping and planning included)"),
    "data": (_data, "demonstration collection + writing per core: frames_per_s (per agent), ms_per_frame"),
    "policy": (
        _policy,
        "MUVLA policy, default config: infer_ms (one decision, mapping included), train_samples_per_s",
    ),
    "train": (
        _train,
        "the real lerobot-train rate of one stage on a built dataset (two runs inside the first epoch), "
        "beside the model-only rate",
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
        sp.add_argument(
            "--seconds", type=float, default=10.0 if name == "train" else 3.0, help="time per timed section"
        )
        if name == "policy":
            sp.add_argument(
                "--checkpoint",
                default=None,
                help="time a trained policy's decisions (pretrained_model folder) instead of the default config's",
            )
        if name == "train":
            sp.add_argument(
                "--stage",
                required=True,
                choices=("map_understanding", "behavior_cloning", "reward_amplification"),
            )
            sp.add_argument(
                "--dataset", required=True, help="the stage's dataset folder (build_stages.py OUT/stageN)"
            )
            sp.add_argument(
                "--steps",
                type=int,
                nargs=2,
                default=(5, 25),
                metavar=("SHORT", "LONG"),
                help="the two run lengths, both inside the first epoch (default 5 25)",
            )
            sp.add_argument("--batch-size", type=int, default=32)
            sp.add_argument(
                "--num-workers", type=int, default=None, help="DataLoader workers (default: lerobot-train's)"
            )
            sp.add_argument("--keep", default=None, help="keep both runs' output folders here")
            sp.add_argument(
                "--reader",
                choices=("window", "plain"),
                default="window",
                help="lerobot-train's dataset reader: lerobot_muvla's window reader (default) or LeRobot's own",
            )
            sp.add_argument(
                "lerobot_args", nargs="*", help="after --: more lerobot-train flags for both runs"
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
