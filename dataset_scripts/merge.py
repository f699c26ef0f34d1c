#!/usr/bin/env python
"""Merge stage datasets built per collection shard into one, with LeRobot's aggregate_datasets.

Each input is a build_stages.py output folder (holding stage1/, stage2/, stage3/); every stage
present in all inputs is merged into OUT/<stage> and checked. Build the shards with fixed
--description-tokens / --cot-tokens so their features match.

Example:
  python dataset_scripts/merge.py --out data/stages data/stages_s0 data/stages_s1
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lerobot_muvla.data.features import STAGES
from lerobot_muvla.data.merge import merge_stage_datasets


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("inputs", nargs="+", help="build_stages.py output folders, in merge order")
    p.add_argument("--out", required=True, help="output folder for the merged stages")
    p.add_argument("--repo-prefix", default="local/muvla", help="repo_id prefix of the merged datasets")
    p.add_argument("--overwrite", action="store_true", help="replace existing merged stage folders")
    p.add_argument("--no-check", action="store_true", help="skip check.py and the dataset cards")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stages = [s for s in STAGES if all((Path(i) / s / "meta" / "info.json").is_file() for i in args.inputs)]
    if not stages:
        print(f"error: no stage folder is present in all of {args.inputs}", file=sys.stderr)
        return 2
    failed = 0
    for stage in stages:
        try:
            root = merge_stage_datasets(
                [Path(i) / stage for i in args.inputs],
                Path(args.out) / stage,
                f"{args.repo_prefix}_{stage}",
                overwrite=args.overwrite,
            )
        except (ValueError, FileNotFoundError, FileExistsError) as e:
            print(f"error: {stage}: {e}", file=sys.stderr)
            return 2
        print(f"{stage}: merged {len(args.inputs)} datasets -> {root}")
        if not args.no_check:
            from lerobot_muvla.data.card import write_card
            from lerobot_muvla.data.check import check_dataset, format_report
            from lerobot_muvla.data.writer import read_build_info

            violations, summary = check_dataset(root)
            print(format_report(summary, violations))
            write_card(root, summary, read_build_info(root), violations)
            failed += bool(violations)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
