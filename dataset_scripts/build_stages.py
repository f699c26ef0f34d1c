#!/usr/bin/env python
"""Build the three MUVLA stage datasets (LeRobotDataset v3.0, images as images) from collected
trajectories: OUT/stage1 (map understanding), OUT/stage2 (behaviour cloning), OUT/stage3 (reward).
Each stage is checked (dataset_scripts/check.py) and gets its dataset card.

Examples:
  python dataset_scripts/build_stages.py --trajectories data/traj --out data/stages
  python dataset_scripts/build_stages.py --trajectories data/traj --out data/abl --stages stage1 --no-cot
  python dataset_scripts/build_stages.py --trajectories data/traj --out data/rw --stages stage3 --reward instant
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys

from lerobot_muvla.data.features import STAGES
from lerobot_muvla.data.rewards import REWARD_TYPES
from lerobot_muvla.data.stages import BuildConfig, build_stages
from lerobot_muvla.data.writer import WRITERS


def _sources(text: str | None) -> list[str] | None:
    return [s.strip() for s in text.split(",") if s.strip()] if text else None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trajectories", nargs="+", required=True, help="collect.py output folder(s)")
    p.add_argument("--out", required=True, help="output folder: OUT/stage1, OUT/stage2, OUT/stage3")
    p.add_argument("--stages", default=",".join(STAGES), help="comma list of stages (default: all three)")
    p.add_argument("--repo-prefix", default="local/muvla", help="repo_id prefix: <prefix>_stage1 ...")
    p.add_argument("--no-cot", action="store_true", help="stage1 without the CoT target (ablation)")
    p.add_argument("--no-description", action="store_true", help="stage1 without the D_t target (ablation)")
    p.add_argument("--stop-share", type=float, default=0.10, help="stage2 target share of STOP frames")
    p.add_argument(
        "--stop-clip-frames",
        type=int,
        default=7,
        help="frames per stop-augmentation clip (>= chunk 4 + history 3, so no padded-history sample's chunk reaches the STOP)",
    )
    p.add_argument("--max-stop-copies", type=int, default=50, help="cap on copies per correct STOP")
    p.add_argument("--reward", choices=REWARD_TYPES, default="progress4", help="what next.reward holds")
    p.add_argument("--rtg-horizon", type=int, default=4, help="K of the reference reward.rtg column")
    p.add_argument("--rtg-gamma", type=float, default=0.9, help="gamma of the reference reward.rtg column")
    p.add_argument(
        "--description-tokens", type=int, default=None, help="D_t id length (default: longest, /32)"
    )
    p.add_argument("--cot-tokens", type=int, default=None, help="CoT id length (default: longest, /32)")
    for s in STAGES:
        p.add_argument(f"--{s}-sources", default=None, help=f"comma list of source or agent names for {s}")
    p.add_argument("--workers", type=int, default=3, help="stages built in parallel processes (default 3)")
    p.add_argument(
        "--image-workers",
        type=int,
        default=0,
        help="processes encoding each stage's PNGs and image statistics (default 0: the stage's own)",
    )
    p.add_argument(
        "--writer",
        choices=WRITERS,
        default="fast",
        help="fast: LeRobot's files written directly (default); lerobot: LeRobot's add_frame/save_episode "
        "(the reference, ~10x slower, same dataset)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace existing stage folders")
    p.add_argument("--no-check", action="store_true", help="skip check.py and the dataset cards")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--push-to-hub", action="store_true", help="push OUT/<stage> to <repo-id>_<stage>")
    p.add_argument("--repo-id", default=None, help="with --push-to-hub: NAMESPACE/NAME (docs/hub.md)")
    p.add_argument("--private", action="store_true", help="with --push-to-hub: create the repos private")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    try:
        if args.push_to_hub:  # before building: a missing or bad repo id must not cost a build
            from lerobot_muvla.hub.upload import check_repo_id

            check_repo_id(args.repo_id, "--push-to-hub")
        cfg = BuildConfig(
            trajectories=args.trajectories,
            out=args.out,
            stages=tuple(s.strip() for s in args.stages.split(",") if s.strip()),
            repo_prefix=args.repo_prefix,
            with_cot=not args.no_cot,
            with_description=not args.no_description,
            stop_share=args.stop_share,
            stop_clip_frames=args.stop_clip_frames,
            max_stop_copies=args.max_stop_copies,
            reward=args.reward,
            rtg_horizon=args.rtg_horizon,
            rtg_gamma=args.rtg_gamma,
            description_tokens=args.description_tokens,
            cot_tokens=args.cot_tokens,
            sources={s: _sources(getattr(args, f"{s}_sources")) for s in STAGES},
            overwrite=args.overwrite,
            progress=not args.no_progress,
            workers=args.workers,
            image_workers=args.image_workers,
            writer=args.writer,
            command="python dataset_scripts/build_stages.py " + " ".join(shlex.quote(a) for a in argv),
        )
        report = build_stages(cfg)
    except (ValueError, FileNotFoundError, FileExistsError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    failed = 0
    for stage, r in report.items():
        sa = r["stop_augmentation"]
        line = f"{stage}: {r['episodes']} episodes -> {r['root']}"
        if sa:
            line += (
                f"; stop share {sa['share_before']:.3f} -> {sa['share_after']:.3f} (target {sa['target_share']:.3f}, "
                f"{sa['copies']} copies of {sa['correct_stops']} correct stops"
                f"{'' if sa['reachable'] else ', TARGET NOT REACHABLE'})"
            )
        if any(r["truncated_texts"].values()):
            line += f"; truncated texts {r['truncated_texts']}"
        print(line)
        if not args.no_check:
            from lerobot_muvla.data.card import write_card
            from lerobot_muvla.data.check import check_dataset, format_report
            from lerobot_muvla.data.writer import read_build_info

            violations, summary = check_dataset(r["root"])
            print(format_report(summary, violations))
            write_card(r["root"], summary, read_build_info(r["root"]), violations)
            failed += bool(violations)
    print(
        json.dumps(
            {s: {k: v for k, v in r.items() if k != "root"} for s, r in report.items()}, sort_keys=True
        )
    )
    if args.push_to_hub:
        if failed:
            print("error: not pushed: check.py found violations (see above)", file=sys.stderr)
            return 1
        from lerobot_muvla.hub.dataset import push_built_stages
        from lerobot_muvla.hub.errors import HubPushError

        roots = {s: r["root"] for s, r in report.items()}
        try:
            for line in push_built_stages(roots, args.repo_id, args.private, cfg.command):
                print(line)
        except (HubPushError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
