#!/usr/bin/env python
"""Collect mixed-quality ObjectNav demonstrations on train houses, one file per episode (resumable).

Example:
  python dataset_scripts/collect.py --out data/traj --episodes 200 --seed 0
  python dataset_scripts/collect.py --out data/traj_s1 --episodes 2000 --shard 1/4   # machine 2 of 4
Re-running the same command after an interruption (even kill -9) collects only what is missing.
"""

from __future__ import annotations

import argparse
import json
import sys

from lerobot_muvla.data.collect import CollectConfig, collect, format_summary
from lerobot_muvla.data.mapstream import MapConfig
from lerobot_muvla.data.plan import parse_shard
from lerobot_muvla.data.sources import DEFAULT_MIX
from lerobot_muvla.data.trajectory import DEFAULT_LEVEL


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="output folder (episodes/, collect.json, summaries)")
    p.add_argument(
        "--episodes", type=int, required=True, help="episode indices 0..N-1 (this shard does its share)"
    )
    p.add_argument(
        "--seed", type=int, default=0, help="decides houses' episodes, sources and noise (default 0)"
    )
    p.add_argument(
        "--mix",
        default=DEFAULT_MIX,
        help="demonstrator mix SOURCE=WEIGHT,...; SOURCE = agent[+noise...], agents oracle fbe l3mvn random, "
        "noises eps:P premature missed trunc[:F] (default: %(default)s)",
    )
    p.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    p.add_argument(
        "--shard", default="0/1", help="i/N: collect the houses with number %% N == i (default 0/1)"
    )
    p.add_argument("--episodes-per-house", type=int, default=10, help="consecutive indices sharing a house")
    p.add_argument("--first-house", type=int, default=0, help="train house number of index 0 (default 0)")
    p.add_argument("--max-steps", type=int, default=500, help="episode step limit (Habitat: 500)")
    p.add_argument("--map-size", type=int, default=MapConfig.map_size, help="semantic map cells (5 cm)")
    p.add_argument("--image-size", type=int, default=128, help="RGB and map image size (default 128)")
    p.add_argument(
        "--mark-goal",
        action="store_true",
        help="draw the episode's goal category in the map image's goal colour (MapConfig.mark_goal)",
    )
    p.add_argument(
        "--map-crop-m",
        type=float,
        default=MapConfig.crop_m,
        help="side (m) of the map image's fixed crop around the agent (MapConfig.crop_m; default 8)",
    )
    p.add_argument(
        "--map-crop-max-m",
        type=float,
        default=MapConfig.crop_max_m,
        help="enlarge the map image's crop with the explored area, from --map-crop-m up to this side "
        "(MapConfig.crop_max_m; default 0: the fixed crop)",
    )
    p.add_argument(
        "--map-horizon-px",
        type=int,
        default=MapConfig.horizon_px,
        help="width (px) of the map image's horizon ring: the frontiers and the goal beyond the crop, "
        "by bearing (MapConfig.horizon_px; default 0: none)",
    )
    p.add_argument(
        "--no-compress",
        action="store_true",
        help="store episode files uncompressed (~100 KB/frame, not ~4 KB)",
    )
    p.add_argument(
        "--compress-level",
        type=int,
        default=DEFAULT_LEVEL,
        help="zlib level 1..9 of the episode files (default %(default)s: fastest; 6 makes them ~1.5x smaller)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on the last line")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = CollectConfig(
            out=args.out,
            episodes=args.episodes,
            seed=args.seed,
            mix=args.mix,
            workers=args.workers,
            shard=parse_shard(args.shard),
            episodes_per_house=args.episodes_per_house,
            first_house=args.first_house,
            max_steps=args.max_steps,
            compress=not args.no_compress,
            compress_level=args.compress_level,
            progress=not args.no_progress,
            map=MapConfig(
                map_size=args.map_size,
                image_size=args.image_size,
                sensor_width=args.image_size,
                sensor_height=args.image_size,
                mark_goal=args.mark_goal,
                crop_m=args.map_crop_m,
                crop_max_m=args.map_crop_max_m,
                horizon_px=args.map_horizon_px,
            ),
        )
        summary = collect(cfg)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_summary(summary))
    print(
        f"shard {summary['shard']}: {summary['collected_now']} collected now, {summary['skipped_existing']} already "
        f"there, {summary['seconds']} s, {summary['new_frames_per_s']} frames/s with {summary['workers']} workers"
    )
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    return 0 if summary["n_missing"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
