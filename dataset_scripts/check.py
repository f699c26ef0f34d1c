#!/usr/bin/env python
"""Validate a MUVLA stage dataset, print its summary and write its dataset card (ROOT/README.md).

Checks features and dtypes, action ids in 0..3, finite values, per-episode z-scored rewards
(mean ~ 0, std ~ 1 where defined), RTG, text present and equal to its token ids, episode metadata.
Exits 1 with one line per violation naming the episode and the column.

Example:  python dataset_scripts/check.py data/stages/stage2
"""

from __future__ import annotations

import argparse
import json
import sys

from lerobot_muvla.data.card import write_card
from lerobot_muvla.data.check import check_dataset, format_report


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", help="dataset root (the folder holding meta/info.json)")
    p.add_argument("--no-card", action="store_true", help="do not (re)write ROOT/README.md")
    p.add_argument("--json", action="store_true", help="also print the summary as JSON on the last line")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        violations, summary = check_dataset(args.root)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_report(summary, violations))
    if not args.no_card:
        from lerobot_muvla.data.writer import read_build_info

        try:
            build = read_build_info(args.root)
        except FileNotFoundError:
            build = {}
        print(f"dataset card: {write_card(args.root, summary, build, violations)}")
    if args.json:
        print(json.dumps({**summary, "violations": [str(v) for v in violations]}, sort_keys=True))
    if violations:
        for v in violations[:50]:
            print(f"error: {v}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
