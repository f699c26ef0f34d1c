"""``muvla-train``: the paper's three stages in order through ``lerobot-train``, resumable.

Each stage is one ``lerobot-train`` run built from a recipe in ``policies/`` (a lerobot-train config
file, flattened into command-line flags so that the same flags also override a checkpoint's config
when a stage continues from the previous one with ``--policy.path``). Runs land in
``OUTPUT_ROOT/<ablation>/stage<N>_<stage name>/``; a stage that finished has a ``DONE`` marker and is
skipped, a stage that was interrupted after a checkpoint resumes with LeRobot's ``--resume=true``,
and one interrupted before its first checkpoint starts again. An ablation of ``policies/ablations.json``
says which stages run, which recipe fields change, and which finished run an ablation continues
from (so Table 4's variants retrain stage 3 only, from the full run's stage-2 checkpoint).
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_muvla.constants import STAGE_NUMBERS
from lerobot_muvla.lerobot_train import (
    DEFAULT_RECIPES,
    DONE_FILE,
    checkpoint_of,
    flag,
    flatten,
    lerobot_train_executable,
    run_to_done,
    split_extra,
)

STAGE_NAMES = {number: name for name, number in STAGE_NUMBERS.items()}  # 1 -> "map_understanding"
ABLATIONS_FILE = "ablations.json"


@dataclass
class Ablation:
    """One entry of policies/ablations.json."""

    name: str
    stages: list[int]
    base: str | None = None  # the ablation whose checkpoint of the stage before stages[0] is continued
    overrides: dict[int, dict] = field(default_factory=dict)  # stage -> flat {"policy.use_cot": False}
    data: dict[int, str] = field(default_factory=dict)  # stage -> dataset folder under --data
    description: str = ""
    alias_of: str | None = None  # nothing to train: this is another ablation's checkpoint of stage `upto`
    upto: int | None = None
    # On-policy rounds after the last stage (lerobot_muvla/dagger.py): rounds, episodes, first_house,
    # max_steps, beta, mix, driver_step (the stage checkpoint that drives round 1), driver_overrides,
    # recipe (a file of the recipes folder).
    dagger: dict | None = None


def recipe_path(recipes: Path, stage: int) -> Path:
    return recipes / f"stage{stage}_{STAGE_NAMES[stage]}.json"


def load_ablations(recipes: Path) -> dict[str, Ablation]:
    path = recipes / ABLATIONS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: --recipes must be a folder like policies/")
    raw = json.loads(path.read_text())
    out = {}
    for name, spec in raw.items():
        if name.startswith("_"):
            continue
        if "alias_of" in spec:
            upto = spec.get("upto")
            if upto not in STAGE_NAMES:
                raise ValueError(f"{path}: ablation {name!r} is an alias and needs upto 1/2/3, got {upto!r}")
            out[name] = Ablation(
                name, [], alias_of=spec["alias_of"], upto=upto, description=spec.get("description", "")
            )
            continue
        stages = spec.get("stages")
        if not stages or any(s not in STAGE_NAMES for s in stages) or stages != sorted(set(stages)):
            raise ValueError(f"{path}: ablation {name!r} has stages {stages!r}; expected increasing 1/2/3")
        out[name] = Ablation(
            name=name,
            stages=list(stages),
            base=spec.get("base"),
            overrides={int(k): flatten(v) for k, v in spec.get("overrides", {}).items()},
            data={int(k): v for k, v in spec.get("data", {}).items()},
            description=spec.get("description", ""),
            dagger=spec.get("dagger"),
        )
    for ab in out.values():
        for ref in (ab.base, ab.alias_of):
            if ref is not None and (ref not in out or out[ref].alias_of is not None):
                raise ValueError(
                    f"{path}: ablation {ab.name!r} refers to {ref!r}, which is not a trained ablation"
                )
        if ab.alias_of is not None and ab.upto not in out[ab.alias_of].stages:
            raise ValueError(f"{path}: ablation {ab.name!r}: {ab.alias_of!r} has no stage {ab.upto}")
    return out


def stage_dir(output_root: Path, ablation: str, stage: int) -> Path:
    return output_root / ablation / f"stage{stage}_{STAGE_NAMES[stage]}"


@dataclass
class PipelineArgs:
    data: Path
    output_root: Path
    recipes: Path = DEFAULT_RECIPES
    ablation: str = "full"
    extra: list[str] = field(default_factory=list)  # flags passed to every lerobot-train run
    dry_run: bool = False
    dagger_rounds: int | None = None  # None: the ablation's own "dagger" rounds (0: none)


class Pipeline:
    """Runs (or prints) the lerobot-train commands of an ablation and of the runs it builds on."""

    def __init__(self, args: PipelineArgs):
        self.args = args
        self.ablations = load_ablations(args.recipes)
        if args.ablation not in self.ablations:
            raise ValueError(f"unknown ablation {args.ablation!r}; known: {sorted(self.ablations)}")

    def run(self) -> Path:
        """Train the ablation's stages; returns the last stage's checkpoint."""
        return self._ensure(self.ablations[self.args.ablation], None)

    def _ensure(self, ab: Ablation, upto: int | None) -> Path:
        if ab.alias_of is not None:
            return self._ensure(self.ablations[ab.alias_of], ab.upto)
        previous = None
        first = ab.stages[0]
        if first > 1 and ab.base is not None:
            base = self.ablations[ab.base]
            if first - 1 not in base.stages:
                raise ValueError(f"ablation {ab.name!r}: base {base.name!r} has no stage {first - 1}")
            previous = self._ensure(base, first - 1)
        ckpt = None
        for stage in ab.stages:
            if upto is not None and stage > upto:
                break
            ckpt = self._stage(ab, stage, previous)
            previous = ckpt
        if ab.dagger is not None and upto is None:
            ckpt = self._dagger(ab, ckpt)
        return ckpt

    def _dagger(self, ab: Ablation, ckpt: Path) -> Path:
        """The ablation's DAgger rounds on top of its last stage (run in this process)."""
        from lerobot_muvla.dagger import Dagger, DaggerArgs, dagger_command, dagger_final

        spec = dict(ab.dagger)
        rounds = spec.pop("rounds", 1) if self.args.dagger_rounds is None else self.args.dagger_rounds
        spec.pop("rounds", None)
        if rounds == 0:
            return ckpt
        stage = ab.stages[-1]
        run_dir = stage_dir(self.args.output_root, ab.name, stage)
        driver_step = spec.pop("driver_step", None)
        args = DaggerArgs(
            data=self.args.data / Path(ab.data.get(stage, f"stage{stage}")).parent,
            checkpoint=ckpt,
            output_root=self.args.output_root / ab.name / "dagger",
            driver=None
            if driver_step is None
            else run_dir / "checkpoints" / f"{int(driver_step):06d}" / "pretrained_model",
            rounds=rounds,
            recipe=self.args.recipes / spec.pop("recipe", "navigator_dagger.json"),
            driver_overrides={k: str(v) for k, v in spec.pop("driver_overrides", {}).items()},
            extra=list(self.args.extra),
            check=not self.args.dry_run,
            **spec,
        )
        print(f"[{ab.name}] dagger: {rounds} round(s)\n  {shlex.join(dagger_command(args))}", flush=True)
        if self.args.dry_run:
            return dagger_final(args)
        return Dagger(args).run()

    def _stage(self, ab: Ablation, stage: int, previous: Path | None) -> Path:
        run_dir = stage_dir(self.args.output_root, ab.name, stage)
        ckpt = checkpoint_of(run_dir)
        label = f"[{ab.name}] stage {stage} ({STAGE_NAMES[stage]})"
        if (run_dir / DONE_FILE).is_file() and ckpt.is_dir():
            print(f"{label}: done before, skipping ({ckpt})", flush=True)
            return ckpt
        if ckpt.is_dir():
            cmd = [lerobot_train_executable(), f"--config_path={ckpt / 'train_config.json'}", "--resume=true"]
            print(f"{label}: resuming from {ckpt.resolve()}", flush=True)
        else:
            if run_dir.exists() and not self.args.dry_run:
                print(f"{label}: {run_dir} has no checkpoint yet, starting it again", flush=True)
                shutil.rmtree(run_dir)
            cmd = self._fresh_command(ab, stage, previous, run_dir)
            print(f"{label}: training", flush=True)
        cmd += self.args.extra
        print("  " + shlex.join(cmd), flush=True)
        if self.args.dry_run:
            return ckpt
        run_to_done(cmd, run_dir, f"{label}:", "muvla-train")
        return ckpt

    def _fresh_command(self, ab: Ablation, stage: int, previous: Path | None, run_dir: Path) -> list[str]:
        path = recipe_path(self.args.recipes, stage)
        if not path.is_file():
            raise FileNotFoundError(f"recipe {path} not found")
        recipe = flatten(json.loads(path.read_text()))
        recipe.update(ab.overrides.get(stage, {}))
        dataset = self.args.data / ab.data.get(stage, f"stage{stage}")
        if not (dataset / "meta" / "info.json").is_file():
            raise FileNotFoundError(
                f"[{ab.name}] stage {stage} needs the dataset {dataset} (meta/info.json missing): build it with "
                "dataset_scripts/build_stages.py"
            )
        recipe["dataset.root"] = str(dataset)
        recipe["dataset.repo_id"] = f"local/{dataset.name}"
        recipe["output_dir"] = str(run_dir)
        recipe["policy.stage"] = STAGE_NAMES[stage]
        if previous is not None:
            recipe.pop("policy.type", None)
            recipe["policy.path"] = str(previous)
        return [lerobot_train_executable(), *(flag(k, v) for k, v in recipe.items())]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="muvla-train",
        description="Train MUVLA's stages in order through lerobot-train (resumable at every stage).",
        epilog="Flags after `--` go to every lerobot-train run, e.g. -- --steps=200 --policy.device=cuda",
    )
    p.add_argument(
        "--data", type=Path, help="folder with stage1/ stage2/ stage3/ datasets (required to train)"
    )
    p.add_argument("--output-root", type=Path, default=Path("outputs/muvla"), help="runs go here")
    p.add_argument("--ablation", default="full", help="an entry of policies/ablations.json (default: full)")
    p.add_argument("--recipes", type=Path, default=DEFAULT_RECIPES, help="folder of recipes + ablations.json")
    p.add_argument("--list", action="store_true", help="list the ablations and exit")
    p.add_argument("--dry-run", action="store_true", help="print the lerobot-train commands only")
    p.add_argument(
        "--dagger-rounds",
        type=int,
        default=None,
        help="on-policy rounds after the last stage (default: the ablation's own, e.g. navigator's 1; 0: none)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv, extra = split_extra(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.list:
        for name, ab in load_ablations(args.recipes).items():
            if ab.alias_of:
                print(f"{name:26s} = {ab.alias_of} up to stage {ab.upto}: {ab.description}")
                continue
            base = f" (continues {ab.base})" if ab.base else ""
            print(f"{name:26s} stages {ab.stages}{base}: {ab.description}")
        return 0
    if args.data is None:
        build_parser().error("the following arguments are required: --data")
    try:
        pipeline = Pipeline(
            PipelineArgs(
                args.data,
                args.output_root,
                args.recipes,
                args.ablation,
                extra,
                args.dry_run,
                args.dagger_rounds,
            )
        )
        ckpt = pipeline.run()
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        print(f"muvla-train: {err}", file=sys.stderr)
        return 1
    print(json.dumps({"ablation": args.ablation, "checkpoint": str(ckpt)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
