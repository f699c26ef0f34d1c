"""``muvla-dagger``: on-policy rounds (DAgger) after behaviour cloning, resumable.

Behaviour cloning learns from the demonstrators' states only; once the policy leaves them its errors
compound. Each round lets the current checkpoint drive in train houses no earlier round used, labels
every state it reaches with the demonstrator's action computed from the same observations (the mix's
non-privileged explorers, on their own map of the policy's trajectory), writes those frames as new
stage-2 episodes, merges them with all earlier data and continues training the checkpoint on the
aggregate. Round r lives in ``OUTPUT_ROOT/round<r>/``:

    trajectories/   collect.py's folder (the driver pinned in its collect.json)
    stages/stage2   the new episodes as a LeRobotDataset (build_stages.py, checked)
    data/stage2     the aggregate: the previous round's data/stage2 (round 1: --data) + stages/stage2
    train/          lerobot-train, continuing the previous round's checkpoint

Every part that finished is kept and skipped on a rerun; an interrupted collection resumes episode
by episode, an interrupted training from its last checkpoint.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_muvla import lerobot_train

DEFAULT_RECIPE = "navigator_dagger.json"


def weights_sha256(checkpoint: Path) -> str:
    digest = hashlib.sha256()
    with open(checkpoint / "model.safetensors", "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@dataclass
class DaggerArgs:
    data: Path  # folder with the demonstrations' stage2/ (its meta/muvla.json: their mix, seed, map)
    checkpoint: Path  # the behaviour-cloning checkpoint round 1 continues (and, by default, drives)
    output_root: Path
    driver: Path | None = None  # another checkpoint to drive round 1 (e.g. an earlier one of the same run)
    rounds: int = 1
    episodes: int = 300
    first_house: int = 2000
    beta: float = 0.0
    mix: str | None = None  # the labelling demonstrators; None: the demonstrations' mix
    max_steps: int | None = None  # step limit of a driven episode; None: the demonstrations'
    workers: int | None = None
    recipe: Path = lerobot_train.DEFAULT_RECIPES / DEFAULT_RECIPE
    driver_overrides: dict[str, str] = field(default_factory=dict)
    extra: list[str] = field(default_factory=list)  # flags for every lerobot-train run
    check: bool = True  # False: a dry run (muvla-train --dry-run), the inputs need not exist yet

    def __post_init__(self) -> None:
        if self.rounds < 1 or self.episodes < 1:
            raise ValueError(f"--rounds and --episodes must be >= 1, got {self.rounds} and {self.episodes}")
        if self.mix is not None:
            check_labellers(self.mix)
        if not self.check:
            return
        if not (self.data / "stage2" / "meta" / "info.json").is_file():
            raise FileNotFoundError(
                f"{self.data}/stage2/meta/info.json not found: build it with build_stages.py"
            )
        # --checkpoint is needed first by round 1's training (checked there), so collection with
        # another --driver may start while the checkpoint's own run is still training.
        check_pretrained(self.driver or self.checkpoint)
        if not self.recipe.is_file():
            raise FileNotFoundError(f"recipe {self.recipe} not found")


def dagger_command(a: DaggerArgs) -> list[str]:
    """The muvla-dagger command line that runs ``a``."""
    cmd = [
        "muvla-dagger",
        f"--data={a.data}",
        f"--checkpoint={a.checkpoint}",
        f"--output-root={a.output_root}",
        f"--rounds={a.rounds}",
        f"--episodes={a.episodes}",
        f"--first-house={a.first_house}",
        f"--beta={a.beta}",
        f"--recipe={a.recipe}",
    ]
    cmd += [f"--driver={a.driver}"] if a.driver is not None else []
    cmd += [f"--mix={a.mix}"] if a.mix is not None else []
    cmd += [f"--max-steps={a.max_steps}"] if a.max_steps is not None else []
    cmd += [f"--workers={a.workers}"] if a.workers is not None else []
    cmd += [f"--policy.{k}={v}" for k, v in sorted(a.driver_overrides.items())]
    return cmd + (["--", *a.extra] if a.extra else [])


def dagger_final(a: DaggerArgs) -> Path:
    """The checkpoint the last round writes."""
    return lerobot_train.checkpoint_of(a.output_root / f"round{a.rounds}" / "train")


def demonstrations_identity(stage2: Path) -> dict:
    """The collection settings (collect.json) behind a stage-2 dataset: mix, seed, houses, map."""
    from lerobot_muvla.data.writer import read_build_info

    collect = read_build_info(stage2)["collect"]
    if isinstance(collect, list):  # a merge: its first part's settings (a merge checks the map agrees)
        collect = collect[0][0] if isinstance(collect[0], list) else collect[0]
    return collect


def check_stage(root: Path, label: str) -> None:
    """check.py on a round's new episodes, and their dataset card; violations stop the round."""
    from lerobot_muvla.data.card import write_card
    from lerobot_muvla.data.check import check_dataset, format_report
    from lerobot_muvla.data.writer import read_build_info

    violations, summary = check_dataset(root)
    print(format_report(summary, violations), flush=True)
    write_card(root, summary, read_build_info(root), violations)
    if violations:
        raise RuntimeError(f"{label} {root}: check.py found {len(violations)} violation(s) (above)")


def check_pretrained(path: Path) -> None:
    if not (path / "model.safetensors").is_file():
        raise FileNotFoundError(f"{path}/model.safetensors not found: not a pretrained_model folder")


def check_labellers(mix: str) -> None:
    """DAgger's labels must be computable from what the policy observes: no privileged oracle."""
    from lerobot_muvla.data.sources import parse_mix

    privileged = [s.name for s, _ in parse_mix(mix) if s.agent == "oracle"]
    if privileged:
        raise ValueError(
            f"mix {mix!r} labels with the oracle ({', '.join(privileged)}), which reads the house: DAgger's "
            "labels must come from the explorers (e.g. --mix fbe=0.5,l3mvn=0.5)"
        )


class Dagger:
    def __init__(self, args: DaggerArgs):
        self.args = args
        self.base = demonstrations_identity(args.data / "stage2")
        self.mix = args.mix or self.base["mix"]
        check_labellers(self.mix)

    def run(self) -> Path:
        """All rounds; returns the last round's checkpoint."""
        ckpt, data = self.args.checkpoint, self.args.data
        for r in range(1, self.args.rounds + 1):
            driver = self.args.driver if r == 1 and self.args.driver is not None else ckpt
            ckpt, data = self._round(r, driver, ckpt, data)
        return ckpt

    def _round(self, r: int, driver: Path, previous: Path, data: Path) -> tuple[Path, Path]:
        """Collect with ``driver``, build, merge with ``data``, continue training ``previous``."""
        root = self.args.output_root / f"round{r}"
        label = f"[dagger round {r}]"
        traj = self._collect(r, root / "trajectories", driver, label)
        stages = root / "stages"
        if not (stages / "stage2" / lerobot_train.DONE_FILE).is_file():
            from lerobot_muvla.data.stages import BuildConfig, build_stages
            from lerobot_muvla.data.writer import read_build_info

            print(f"{label} building {stages / 'stage2'}", flush=True)
            base = read_build_info(data / "stage2")  # the merge needs the same text id lengths
            build_stages(
                BuildConfig(
                    trajectories=[str(traj)],
                    out=str(stages),
                    stages=("stage2",),
                    repo_prefix=f"local/muvla_dagger{r}",
                    stop_share=0.0,  # the policy's own stops are not demonstrations to repeat
                    description_tokens=base["text_lengths"]["description"],
                    cot_tokens=base["text_lengths"]["cot"],
                    overwrite=True,
                    progress=False,
                )
            )
            check_stage(stages / "stage2", label)
            (stages / "stage2" / lerobot_train.DONE_FILE).write_text("built\n")
        merged = root / "data" / "stage2"
        if not (merged / lerobot_train.DONE_FILE).is_file():
            from lerobot_muvla.data.merge import merge_stage_datasets

            print(f"{label} merging {data / 'stage2'} + {stages / 'stage2'} -> {merged}", flush=True)
            merge_stage_datasets(
                [data / "stage2", stages / "stage2"], merged, f"local/muvla_dagger{r}_stage2", overwrite=True
            )
            (merged / lerobot_train.DONE_FILE).write_text("merged\n")
        return self._train(root / "train", previous, merged, label), root / "data"

    def _collect(self, r: int, out: Path, driver: Path, label: str) -> Path:
        from lerobot_muvla.data.collect import CollectConfig, DriverConfig, collect
        from lerobot_muvla.data.mapstream import MapConfig

        b = self.base
        eph = int(b["episodes_per_house"])
        first_house = self.args.first_house + (r - 1) * -(-self.args.episodes // eph)
        cfg = CollectConfig(
            out=str(out),
            episodes=self.args.episodes,
            seed=int(b["seed"]),
            mix=self.mix,
            workers=self.args.workers,
            episodes_per_house=eph,
            first_house=first_house,
            max_steps=self.args.max_steps or int(b["max_steps"]),
            map=MapConfig.from_dict(b["map"]),
            driver=DriverConfig(
                checkpoint=str(driver.resolve()),
                beta=self.args.beta,
                weights_sha256=weights_sha256(driver),
                overrides=tuple(sorted(self.args.driver_overrides.items())),
            ),
        )
        print(
            f"{label} collecting {self.args.episodes} driven episodes from train house {first_house}",
            flush=True,
        )
        summary = collect(cfg)
        if summary["n_missing"]:
            raise RuntimeError(f"{label} {summary['n_missing']} episodes missing in {out}; rerun to resume")
        return out

    def _train(self, run_dir: Path, previous: Path, dataset: Path, label: str) -> Path:
        check_pretrained(previous)
        ckpt = lerobot_train.checkpoint_of(run_dir)
        if (run_dir / lerobot_train.DONE_FILE).is_file() and ckpt.is_dir():
            print(f"{label} training done before, skipping ({ckpt})", flush=True)
            return ckpt
        if ckpt.is_dir():
            cmd = [
                lerobot_train.lerobot_train_executable(),
                f"--config_path={ckpt / 'train_config.json'}",
                "--resume=true",
            ]
        else:
            if run_dir.exists():
                shutil.rmtree(run_dir)
            recipe = lerobot_train.flatten(json.loads(self.args.recipe.read_text()))
            recipe.pop("policy.type", None)
            recipe.update(
                {
                    "policy.path": str(previous),
                    "dataset.root": str(dataset),
                    "dataset.repo_id": f"local/{dataset.parent.parent.name}_stage2",
                    "output_dir": str(run_dir),
                }
            )
            cmd = [
                lerobot_train.lerobot_train_executable(),
                *(lerobot_train.flag(k, v) for k, v in recipe.items()),
            ]
        cmd += self.args.extra
        print(f"{label} training\n  {shlex.join(cmd)}", flush=True)
        return lerobot_train.run_to_done(cmd, run_dir, label, "muvla-dagger")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="muvla-dagger",
        description="DAgger rounds: the checkpoint drives, the demonstrators label, training continues "
        "on the aggregate (resumable).",
        epilog="--policy.KEY=VALUE sets the driving policy's config (e.g. --policy.action_temperature=1); "
        "flags after `--` go to every lerobot-train run",
    )
    p.add_argument("--data", required=True, type=Path, help="folder with the demonstrations' stage2/")
    p.add_argument("--checkpoint", required=True, type=Path, help="pretrained_model folder round 1 continues")
    p.add_argument(
        "--driver",
        type=Path,
        default=None,
        help="pretrained_model that drives round 1 (default: --checkpoint)",
    )
    p.add_argument("--output-root", required=True, type=Path, help="round<r>/ folders go here")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--episodes", type=int, default=300, help="driven episodes per round")
    p.add_argument("--first-house", type=int, default=2000, help="train house of round 1's first episode")
    p.add_argument(
        "--beta", type=float, default=0.0, help="probability a step executes the demonstrator's action"
    )
    p.add_argument("--mix", default=None, help="labelling demonstrators (default: the demonstrations' mix)")
    p.add_argument("--max-steps", type=int, default=None, help="step limit of a driven episode")
    p.add_argument("--workers", type=int, default=None, help="collection processes (default: one per core)")
    p.add_argument(
        "--recipe",
        type=Path,
        default=lerobot_train.DEFAULT_RECIPES / DEFAULT_RECIPE,
        help="lerobot-train config",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv, extra = lerobot_train.split_extra(sys.argv[1:] if argv is None else argv)
    overrides = {}
    rest = []
    for a in argv:
        if a.startswith("--policy.") and "=" in a:
            key, value = a[len("--policy.") :].split("=", 1)
            overrides[key] = value
        else:
            rest.append(a)
    args = build_parser().parse_args(rest)
    try:
        dagger = Dagger(
            DaggerArgs(
                data=args.data,
                checkpoint=args.checkpoint,
                driver=args.driver,
                output_root=args.output_root,
                rounds=args.rounds,
                episodes=args.episodes,
                first_house=args.first_house,
                beta=args.beta,
                mix=args.mix,
                max_steps=args.max_steps,
                workers=args.workers,
                recipe=args.recipe,
                driver_overrides=overrides,
                extra=extra,
            )
        )
        ckpt = dagger.run()
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        print(f"muvla-dagger: {err}", file=sys.stderr)
        return 1
    print(json.dumps({"checkpoint": str(ckpt)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
