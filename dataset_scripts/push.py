#!/usr/bin/env python
"""Push a stage dataset or a MUVLA checkpoint to the hub huggingface_hub points at (HF_ENDPOINT,
default https://huggingface.co; log in with `hf auth login` or HF_TOKEN).

ROOT is a stage dataset (meta/info.json: pushed with its card and tagged v3.0, so that
`LeRobotDataset(repo_id)` loads it) or a checkpoint (a lerobot-train output folder, a step folder
or its pretrained_model/: pushed like lerobot-train --policy.push_to_hub=true does, with the MUVLA
model card; `lerobot-eval --policy.path=<repo_id>` loads it). Nothing local is written.

Examples:
  python dataset_scripts/push.py data/stages/stage2 --repo-id you/muvla_stage2
  python dataset_scripts/push.py outputs/muvla_stage2 --repo-id you/muvla_stage2_policy --private
  HF_ENDPOINT=http://127.0.0.1:8765 HF_HUB_DISABLE_XET=1 python dataset_scripts/push.py ...   # a local hub
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", help="stage dataset root, or checkpoint / lerobot-train output folder")
    p.add_argument("--repo-id", required=True, help="NAMESPACE/NAME of the hub repo (created if missing)")
    p.add_argument(
        "--private",
        action="store_true",
        help="create the repo private (an existing repo keeps its visibility)",
    )
    p.add_argument(
        "--endpoint", default=None, help="hub URL (default: HF_ENDPOINT or https://huggingface.co)"
    )
    p.add_argument(
        "--allow-invalid", action="store_true", help="push a dataset even if check.py finds violations"
    )
    p.add_argument(
        "--eval-json", default=None, help="checkpoints: a muvla-eval JSON summary to put on the card"
    )
    p.add_argument(
        "--no-metrics", action="store_true", help="checkpoints: do not measure metrics for the card"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    root = Path(args.root)
    from lerobot_muvla.hub.errors import HubPushError

    try:
        if (root / "meta" / "info.json").is_file():
            from lerobot_muvla.hub.dataset import push_dataset

            command = "python dataset_scripts/push.py " + " ".join(shlex.quote(a) for a in argv)
            result = push_dataset(
                root,
                args.repo_id,
                private=args.private,
                endpoint=args.endpoint,
                allow_invalid=args.allow_invalid,
                push_command=command,
            )
        else:
            from lerobot_muvla.hub.checkpoint import push_checkpoint, resolve_checkpoint

            resolve_checkpoint(root)  # a clear error before the slow imports
            evaluation = _read_eval(args.eval_json)
            result = push_checkpoint(
                root,
                args.repo_id,
                private=args.private,
                endpoint=args.endpoint,
                evaluation=evaluation,
                measure=not args.no_metrics,
            )
    except (HubPushError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(result.summary(root))
    print(json.dumps({k: v for k, v in vars(result).items()}, sort_keys=True))
    return 0


def _read_eval(path: str | None) -> dict | None:
    if path is None:
        return None
    text = Path(path).read_text().strip()
    try:
        obj = json.loads(text.splitlines()[-1] if text else "")
    except (json.JSONDecodeError, IndexError) as e:
        raise ValueError(
            f"{path}: the last line is not a JSON object (muvla-eval --json prints one): {e}"
        ) from e
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(obj).__name__}")
    return obj


if __name__ == "__main__":
    raise SystemExit(main())
