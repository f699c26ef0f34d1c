#!/usr/bin/env python
"""Regenerate a pinned ObjectNav episode file, bit-identically.

    python envs/make_episodes.py --split val --houses 50 --per-house 10 --seed 0 --out envs/objectnav_val.json.gz
    python envs/make_episodes.py --split val_open_plan --check
    python envs/make_episodes.py --split val_large --check

val_large's harder start rules (SPLIT_START_RULES in lerobot_muvla/sim/episodes.py) apply by split.

The defaults are the ones that produced the pinned files; --check compares instead of writing.
"""

import argparse
import hashlib
import sys
import tempfile
from pathlib import Path

from lerobot_muvla.sim.episodes import SPLIT_SEED_RANGES, generate_split_episodes, save_episodes

PINNED = {
    "val": {"houses": 50, "per_house": 10, "seed": 0},
    "val_open_plan": {"houses": 50, "per_house": 10, "seed": 0},
    "val_large": {"houses": 50, "per_house": 10, "seed": 0},
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--split", default="val", help=f"one of {sorted(SPLIT_SEED_RANGES)} (default: val)")
    p.add_argument("--houses", type=int, default=None)
    p.add_argument("--per-house", type=int, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument(
        "--first-house", type=int, default=0,
        help="index of the split's first house (default 0); e.g. train houses no demonstration used, to tune on",
    )
    p.add_argument("--out", default=None, help="default: envs/objectnav_<split>.json.gz")
    p.add_argument(
        "--check", action="store_true", help="regenerate to a temp file and compare bytes with --out"
    )
    args = p.parse_args(argv)
    if args.split not in SPLIT_SEED_RANGES:
        p.error(f"unknown split {args.split!r}; valid splits: {', '.join(sorted(SPLIT_SEED_RANGES))}")
    pinned = PINNED.get(args.split, {"houses": 50, "per_house": 10, "seed": 0})
    houses = args.houses if args.houses is not None else pinned["houses"]
    per_house = args.per_house if args.per_house is not None else pinned["per_house"]
    seed = args.seed if args.seed is not None else pinned["seed"]
    out = Path(args.out or Path(__file__).parent / f"objectnav_{args.split}.json.gz")
    if args.first_house < 0:
        p.error(f"--first-house must be >= 0, got {args.first_house}")
    episodes = generate_split_episodes(args.split, houses, per_house, seed=seed, first_house=args.first_house)
    meta = {"split": args.split, "houses": houses, "episodes_per_house": per_house, "seed": seed}
    if args.first_house:
        meta["first_house"] = args.first_house  # absent at 0, so the pinned files stay byte-identical
    target = Path(tempfile.mkdtemp()) / out.name if args.check else out
    save_episodes(target, episodes, meta)
    digest = hashlib.sha256(target.read_bytes()).hexdigest()
    n_houses = len({e.house_seed for e in episodes})
    print(f"{len(episodes)} episodes over {n_houses} houses -> {target} sha256 {digest}")
    if args.check:
        same = out.is_file() and out.read_bytes() == target.read_bytes()
        print("identical" if same else f"DIFFERS from {out}")
        return 0 if same else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
