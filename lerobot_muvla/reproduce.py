"""``python -m lerobot_muvla.reproduce``: the whole pipeline behind docs/RESULTS.md from one profile.

A profile (``policies/reproduce.json``, ``policies/reproduce_small.json``) fixes data sizes, seeds,
stage steps, the ablations and the evaluation episodes. Every step is a subprocess of the project's
real command-line tools — dataset_scripts/collect.py, build_stages.py, muvla-train, muvla-eval,
``python -m lerobot_muvla.eval.map_understanding``, ``python -m lerobot_muvla.report`` — so what runs
here is exactly what a person would type; the command is written next to the step's output
(``command.txt``, or a ``command`` key in the map-understanding JSON) once the step has finished.
That marker plus a check of the output decides whether a step is complete: a complete step is
skipped, a half-written one is cleared and redone (collect.py and muvla-train resume by
themselves, so their steps are simply run again). Wall time per step goes to OUT/timings.json.

Output tree (the report reads it)::

    OUT/traj, OUT/traj_heldout                       collect.py
    OUT/traj_navigator                               collect.py --mark-goal (the navigator's explorers)
    OUT/stages/{stage1,stage2,stage3}                build_stages.py (+ OUT/stages/reward_<r>/stage3)
    OUT/stages/navigator/stage2                      build_stages.py on OUT/traj_navigator
    OUT/stages_heldout/stage1                        build_stages.py on the held-out houses
    OUT/runs/<ablation>/stage<N>_<name>/             muvla-train (command.txt in OUT/runs/<ablation>/)
    OUT/runs/navigator/dagger/round<r>/              muvla-train's DAgger rounds of the navigator
    OUT/eval/<split>/<agent | muvla_<name>>/         muvla-eval: summary.json, episodes.jsonl, command.txt
                                                     (<name>: an ablation, or an eval.checkpoints entry)
    OUT/map_understanding/<ablation>.json            the stage-1 map check
    OUT/recipes/                                     recipe copies when the profile changes stage steps
    OUT/logs/<step>.log, OUT/timings.json, OUT/profile.json

    python -m lerobot_muvla.reproduce --profile policies/reproduce.json --out outputs/reproduce \\
        [--only collect,build,train,eval,report] [--dry-run] [--keep-going]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_muvla.agents.registry import AGENT_NAMES
from lerobot_muvla.atomic_write import write_text_atomic
from lerobot_muvla.lerobot_train import DONE_FILE, checkpoint_of
from lerobot_muvla.sim.episodes import EVAL_SPLITS
from lerobot_muvla.subprocess_runner import SubprocessRunner
from lerobot_muvla.train_pipeline import (
    ABLATIONS_FILE,
    STAGE_NAMES,
    Ablation,
    load_ablations,
    recipe_path,
    stage_dir,
)

REPO = Path(__file__).resolve().parent.parent
PHASES = ("collect", "build", "train", "eval", "report")
REWARD_VARIANTS = ("instant", "turning")
COMMAND_FILE = "command.txt"
# Train houses of an index range are first_house + i // E and, as a fallback, FALLBACK + that.
FALLBACK_HOUSE_OFFSET = 50_000


class ProfileError(ValueError):
    """A profile that cannot be run, with the file, key and value in the message."""


# ----------------------------------------------------------------------------------- profile
@dataclass
class CollectSpec:
    episodes: int
    seed: int
    episodes_per_house: int
    first_house: int
    mix: str | None = None
    workers: int | None = None
    mark_goal: bool = False  # collect.py --mark-goal (the navigator's demonstrations)
    map_horizon_px: int = 0  # collect.py --map-horizon-px (the navigator's horizon ring)

    def houses(self) -> range:
        return range(self.first_house, self.first_house + -(-self.episodes // self.episodes_per_house))


@dataclass
class EvalSpec:
    episodes: int
    seed: int
    agents: list[str]
    agent_splits: list[str]
    main_ablation: str
    main_splits: list[str]
    ablation_splits: list[str]
    device: str = "cpu"
    # name -> checkpoint folder (repository-relative): evaluated as muvla_<name> on agent_splits,
    # beside the agents, e.g. {"shipped": "checkpoints/muvla_objectnav"}; nothing is trained for them.
    checkpoints: dict[str, str] = field(default_factory=dict)


@dataclass
class Profile:
    path: Path
    raw: dict
    name: str
    collect: CollectSpec
    heldout: CollectSpec | None
    reward_variants: list[str]
    recipes: Path
    stage_steps: dict[int, int]
    extra_flags: list[str]
    ablations: list[str]
    eval: EvalSpec
    map_ablations: list[str]
    map_frames: int
    map_seed: int
    env: dict[str, str]
    results: str
    images: str
    notes: list[str] = field(default_factory=list)  # hand-written Markdown the report links (report --notes)
    navigator: CollectSpec | None = None  # the navigator's demonstrations (ablation "navigator")
    navigator_splits: list[str] = field(default_factory=list)

    def bound(self) -> dict:
        """The sections that define data and checkpoints: an OUT folder keeps them for good."""
        clean = {k: _strip_comments(self.raw.get(k)) for k in ("collect", "heldout", "build", "navigator")}
        train = _strip_comments(self.raw.get("train", {}))
        clean["train"] = {k: train.get(k) for k in ("recipes", "stage_steps")}
        return clean


def _strip_comments(value):
    if isinstance(value, dict):
        return {k: _strip_comments(v) for k, v in value.items() if not k.startswith("_")}
    return value


class _Reader:
    """Typed access to one profile section, naming the file and key in every error."""

    def __init__(self, path: Path, section: str, data):
        if not isinstance(data, dict):
            raise ProfileError(f"{path}: {section} must be an object, got {data!r}")
        self.path, self.section, self.data = path, section, data

    def fail(self, key: str, why: str):
        raise ProfileError(f"{self.path}: {self.section}.{key} = {self.data.get(key)!r}: {why}")

    def get(self, key: str, kind, default=..., minimum: int | None = None):
        if key not in self.data:
            if default is ...:
                raise ProfileError(f"{self.path}: {self.section} has no key {key!r}")
            return default
        value = self.data[key]
        if value is None and default is None:
            return None
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if not ok:
            self.fail(key, f"expected {getattr(kind, '__name__', kind)}")
        if minimum is not None and value < minimum:
            self.fail(key, f"must be >= {minimum}")
        return value

    def names(self, key: str, allowed, default=...) -> list[str]:
        value = self.get(key, list, default)
        if any(not isinstance(v, str) for v in value):
            self.fail(key, "expected a list of strings")
        bad = [v for v in value if allowed is not None and v not in allowed]
        if bad:
            self.fail(key, f"unknown {bad}; expected some of {list(allowed)}")
        if len(set(value)) != len(value):
            self.fail(key, "has duplicates")
        return list(value)


def _collect_spec(path: Path, section: str, data, mix_default: str | None = None) -> CollectSpec:
    r = _Reader(path, section, data)
    return CollectSpec(
        episodes=r.get("episodes", int, minimum=1),
        seed=r.get("seed", int, 0),
        episodes_per_house=r.get("episodes_per_house", int, 10, minimum=1),
        first_house=r.get("first_house", int, 0, minimum=0),
        mix=r.get("mix", str, mix_default),
        workers=r.get("workers", int, None, minimum=1),
        mark_goal=r.get("mark_goal", bool, False),
        map_horizon_px=r.get("map_horizon_px", int, 0, minimum=0),
    )


def load_profile(path: str | os.PathLike) -> Profile:
    """Read and check a reproduce profile (see policies/reproduce.json and docs/reproduce.md)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"profile {path} not found")
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ProfileError(f"{path}: not valid JSON ({e})") from None
    top = _Reader(path, "profile", raw)
    collect = _collect_spec(path, "collect", top.get("collect", dict))
    heldout_raw = top.get("heldout", dict, None)
    heldout = _collect_spec(path, "heldout", heldout_raw, collect.mix) if heldout_raw is not None else None
    build = _Reader(path, "build", top.get("build", dict, {}))
    train = _Reader(path, "train", top.get("train", dict, {}))
    recipes = Path(train.get("recipes", str, "policies"))
    recipes = recipes if recipes.is_absolute() else REPO / recipes
    steps_raw = train.get("stage_steps", dict, {})
    stage_steps: dict[int, int] = {}
    for key, value in steps_raw.items():
        if key not in {str(s) for s in STAGE_NAMES} or isinstance(value, bool) or not isinstance(value, int):
            raise ProfileError(f"{path}: train.stage_steps.{key} = {value!r}: expected stage 1/2/3 -> steps")
        if value < 1:
            raise ProfileError(f"{path}: train.stage_steps.{key} = {value!r}: must be >= 1")
        stage_steps[int(key)] = value
    extra = train.names("extra_flags", None, [])
    ev = _Reader(path, "eval", top.get("eval", dict))
    eval_spec = EvalSpec(
        episodes=ev.get("episodes", int, minimum=1),
        seed=ev.get("seed", int, 0),
        agents=ev.names("agents", AGENT_NAMES, ["random", "fbe", "l3mvn", "oracle"]),
        agent_splits=ev.names("agent_splits", EVAL_SPLITS, list(EVAL_SPLITS)),
        main_ablation=ev.get("main_ablation", str, "full"),
        main_splits=ev.names("main_splits", EVAL_SPLITS, list(EVAL_SPLITS)),
        ablation_splits=ev.names("ablation_splits", EVAL_SPLITS, ["val"]),
        device=ev.get("device", str, "cpu"),
        checkpoints=ev.get("checkpoints", dict, {}),
    )
    mu = _Reader(path, "map_understanding", top.get("map_understanding", dict, {}))
    env = top.get("env", dict, {})
    if any(not isinstance(v, str) for v in env.values()):
        raise ProfileError(f"{path}: env = {env!r}: values must be strings")
    report = _Reader(path, "report", top.get("report", dict, {}))
    nav_raw = top.get("navigator", dict, None)
    nav = _Reader(path, "navigator", nav_raw) if nav_raw is not None else None
    profile = Profile(
        path=path,
        raw=raw,
        name=top.get("name", str, path.stem),
        collect=collect,
        heldout=heldout,
        reward_variants=build.names("reward_variants", REWARD_VARIANTS, []),
        recipes=recipes,
        stage_steps=stage_steps,
        extra_flags=extra,
        ablations=top.names("ablations", None),
        eval=eval_spec,
        map_ablations=mu.names("ablations", None, []),
        map_frames=mu.get("frames", int, 200, minimum=1),
        map_seed=mu.get("seed", int, 0),
        env=dict(env),
        results=report.get("results", str, "{out}/RESULTS.md"),
        images=report.get("images", str, "{out}/images"),
        notes=report.names("notes", None, []),
        navigator=_collect_spec(path, "navigator.collect", nav.get("collect", dict)) if nav else None,
        navigator_splits=nav.names("splits", EVAL_SPLITS, ["val"]) if nav else [],
    )
    _check_profile(profile)
    return profile


def _check_profile(p: Profile) -> None:
    known = load_ablations(p.recipes)
    for name, folder in p.eval.checkpoints.items():
        if not re.fullmatch(r"[A-Za-z0-9_]+", name) or not isinstance(folder, str):
            raise ProfileError(
                f"{p.path}: eval.checkpoints.{name} = {folder!r}: expected a name of letters, digits and _ "
                "mapped to a checkpoint folder"
            )
        if name in p.ablations:
            raise ProfileError(f"{p.path}: eval.checkpoints.{name} has the name of an ablation of the profile")
        if not (REPO / folder / "config.json").is_file():
            raise ProfileError(f"{p.path}: eval.checkpoints.{name} = {folder!r}: no {folder}/config.json here")
    unknown = [a for a in p.ablations if a not in known]
    if unknown:
        raise ProfileError(f"{p.path}: ablations {unknown} are not in {p.recipes / ABLATIONS_FILE}")
    absent = [n for n in p.notes if not (REPO / n).is_file()]
    if absent:
        raise ProfileError(f"{p.path}: report.notes {absent}: no such file in the repository")
    if p.eval.main_ablation not in p.ablations:
        raise ProfileError(
            f"{p.path}: eval.main_ablation = {p.eval.main_ablation!r} is not in the profile's ablations"
        )
    for name in p.map_ablations:
        if name not in p.ablations:
            raise ProfileError(f"{p.path}: map_understanding.ablations has {name!r}, not in ablations")
        if 1 not in known[name].stages:
            raise ProfileError(
                f"{p.path}: map_understanding.ablations has {name!r}, which trains no stage 1 of its own"
            )
    if p.map_ablations and p.heldout is None:
        raise ProfileError(f"{p.path}: map_understanding.ablations needs a heldout collection")
    if p.heldout is not None:
        main, held = p.collect.houses(), p.heldout.houses()
        used = {h + o for h in main for o in (0, FALLBACK_HOUSE_OFFSET)}
        if used & {h + o for h in held for o in (0, FALLBACK_HOUSE_OFFSET)}:
            raise ProfileError(
                f"{p.path}: heldout.first_house = {p.heldout.first_house}: houses {held.start}..{held.stop - 1} "
                f"overlap the demonstrations' houses {main.start}..{main.stop - 1} (or their fallbacks)"
            )


# ----------------------------------------------------------------------------------- steps
def _same_command(recorded: str, cmd: list[str]) -> bool:
    """The recorded shell line runs cmd (environment prefix and executable path aside)."""
    try:
        words = shlex.split(recorded)
    except ValueError:
        return False
    while words and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*=.*", words[0]):
        words.pop(0)
    return words[1:] == cmd[1:]


def _read_marker(path: Path) -> str | None:
    return path.read_text().strip() if path.is_file() else None


@dataclass
class Step:
    """One subprocess of the pipeline; subclasses say when its output is complete."""

    id: str
    phase: str
    cmd: list[str]
    output: Path
    env: dict[str, str] = field(default_factory=dict)
    deps: list[str] = field(default_factory=list)

    @property
    def marker(self) -> Path:
        return self.output / COMMAND_FILE

    def text(self) -> str:
        prefix = [f"{k}={shlex.quote(v)}" for k, v in self.env.items()]
        return " ".join([*prefix, shlex.join(self.cmd)])

    def recorded(self) -> bool:
        text = _read_marker(self.marker)
        return text is not None and _same_command(text, self.cmd)

    def state(self) -> tuple[bool, str]:
        """(complete, why) from what is on disk."""
        raise NotImplementedError

    def prepare(self) -> None:
        """Clear what a half-written run left, so the step starts clean."""
        self.marker.unlink(missing_ok=True)

    def finish(self) -> None:
        write_text_atomic(self.marker, self.text() + "\n")


class CollectStep(Step):
    episodes: int = 0

    def state(self) -> tuple[bool, str]:
        from lerobot_muvla.data.trajectory import list_trajectories

        if not self.output.exists():
            return False, "not started"
        have = sum(1 for i in list_trajectories(self.output) if i < self.episodes)
        if have < self.episodes:
            return False, f"{have}/{self.episodes} episodes, collect.py resumes"
        if not self.recorded():
            return False, f"{have} episodes but {COMMAND_FILE} missing or another command: collect.py checks"
        return True, f"{have} episodes"


class BuildStep(Step):
    stages: tuple[str, ...] = ()

    def state(self) -> tuple[bool, str]:
        missing = []
        for stage in self.stages:
            root = self.output / stage
            for name in ("meta/info.json", "meta/muvla.json", "README.md"):
                if not (root / name).is_file():
                    missing.append(f"{stage}/{name}")
                    break
        if len(missing) == len(self.stages):
            return False, "not built"
        if missing:
            return False, f"half-written ({', '.join(missing)} missing): rebuilding"
        if not self.recorded():
            return False, f"{COMMAND_FILE} missing or another command: rebuilding"
        return True, f"{', '.join(self.stages)} built"

    def prepare(self) -> None:
        super().prepare()
        for stage in self.stages:
            shutil.rmtree(self.output / stage, ignore_errors=True)
            if self.output.is_dir():
                for leftover in self.output.glob(f".{stage}.*"):  # writer's .tmp-PID / .old-PID folders
                    shutil.rmtree(leftover, ignore_errors=True)


class TrainStep(Step):
    final_run: Path = Path()

    def state(self) -> tuple[bool, str]:
        done = (self.final_run / DONE_FILE).is_file() and checkpoint_of(self.final_run).is_dir()
        if done and self.recorded():
            return True, f"trained ({self.final_run.name} has {DONE_FILE})"
        if done:
            return False, f"trained, {COMMAND_FILE} missing or another command: muvla-train confirms"
        if checkpoint_of(self.final_run).is_dir():
            return False, "interrupted after a checkpoint: muvla-train resumes"
        return False, "not trained (muvla-train resumes finished or interrupted stages)"


class EvalStep(Step):
    episodes: int = 0

    def state(self) -> tuple[bool, str]:
        summary = self.output / "summary.json"
        if not self.output.exists():
            return False, "not run"
        try:
            n = json.loads(summary.read_text())["n_episodes"]
        except (OSError, ValueError, KeyError, TypeError):
            return False, "half-written (no readable summary.json): redoing"
        rows = self.output / "episodes.jsonl"
        lines = rows.read_text().count("\n") if rows.is_file() else 0
        if n != self.episodes or lines != self.episodes:
            return False, f"{n} episodes in summary.json, {lines} rows, want {self.episodes}: redoing"
        if not self.recorded():
            return False, f"{COMMAND_FILE} missing or another command: redoing"
        return True, f"{n} episodes"

    def prepare(self) -> None:
        shutil.rmtree(self.output, ignore_errors=True)


class MapStep(Step):
    @property
    def marker(self) -> Path:
        return self.output

    def recorded(self) -> bool:
        try:
            doc = json.loads(self.output.read_text())
        except (OSError, ValueError):
            return False
        return "conditions" in doc and _same_command(str(doc.get("command", "")), self.cmd)

    def state(self) -> tuple[bool, str]:
        if not self.output.exists():
            return False, "not run"
        if not self.recorded():
            return False, "half-written or another command: redoing"
        return True, "scored"

    def prepare(self) -> None:
        self.output.unlink(missing_ok=True)

    def finish(self) -> None:
        doc = json.loads(self.output.read_text())
        doc["command"] = self.text()
        write_text_atomic(self.output, json.dumps(doc, indent=2) + "\n")


class ReportStep(Step):
    def state(self) -> tuple[bool, str]:
        return False, "always rewritten from what OUT holds"

    def prepare(self) -> None:
        pass

    def finish(self) -> None:
        pass


# ----------------------------------------------------------------------------------- plan
def _bin(name: str) -> str:
    exe = Path(sys.executable).parent / name
    return str(exe) if exe.exists() else name


class Plan:
    """The steps of a profile for one OUT folder, in the order they run."""

    def __init__(self, profile: Profile, out: str | os.PathLike, python: str | None = None):
        self.profile = profile
        self.out = Path(os.path.abspath(out))
        self.python = python or sys.executable
        self.ablations: dict[str, Ablation] = load_ablations(profile.recipes)
        self.recipes = self.out / "recipes" if profile.stage_steps else profile.recipes
        self.steps: list[Step] = []
        self._build()
        self.by_id = {s.id: s for s in self.steps}

    # paths ---------------------------------------------------------------------------------
    def arg(self, path: Path) -> str:
        """A path as the commands spell it: relative to the repository (their cwd) when inside it."""
        path = Path(os.path.abspath(path))  # abspath, not resolve: a venv's python is a symlink
        try:
            return str(path.relative_to(REPO))
        except ValueError:
            return str(path)

    def exe(self, path: str) -> str:
        return self.arg(Path(path)) if os.sep in path else path

    def final_run(self, name: str) -> Path:
        ab = self.ablations[name]
        if ab.alias_of is not None:
            return stage_dir(self.out / "runs", ab.alias_of, ab.upto)
        if ab.dagger is not None and ab.dagger.get("rounds", 1) > 0:  # muvla-train's rounds after the stages
            return self.out / "runs" / name / "dagger" / f"round{ab.dagger.get('rounds', 1)}" / "train"
        return stage_dir(self.out / "runs", name, ab.stages[-1])

    def step(self, step_id: str) -> Step:
        return self.by_id[step_id]

    # steps ---------------------------------------------------------------------------------
    def _add(self, cls, step_id: str, phase: str, cmd: list, output: Path, deps=(), **attrs) -> Step:
        step = cls(step_id, phase, [str(c) for c in cmd], output, dict(self.profile.env), list(deps))
        for k, v in attrs.items():
            setattr(step, k, v)
        self.steps.append(step)
        return step

    def _collect_cmd(self, spec: CollectSpec, folder: Path) -> list:
        cmd = [self.exe(self.python), "dataset_scripts/collect.py", "--out", self.arg(folder)]
        cmd += ["--episodes", spec.episodes, "--seed", spec.seed]
        if spec.mix is not None:
            cmd += ["--mix", spec.mix]
        cmd += ["--episodes-per-house", spec.episodes_per_house, "--first-house", spec.first_house]
        if spec.workers is not None:
            cmd += ["--workers", spec.workers]
        if spec.mark_goal:
            cmd += ["--mark-goal"]
        if spec.map_horizon_px:
            cmd += ["--map-horizon-px", spec.map_horizon_px]
        return cmd

    def _build_cmd(self, traj: Path, out: Path, *extra) -> list:
        return [
            self.exe(self.python),
            "dataset_scripts/build_stages.py",
            "--trajectories",
            self.arg(traj),
            "--out",
            self.arg(out),
            *extra,
        ]

    def _build(self) -> None:
        p, out = self.profile, self.out
        stages = out / "stages"
        self._add(CollectStep, "collect", "collect", self._collect_cmd(p.collect, out / "traj"), out / "traj",
                  episodes=p.collect.episodes)  # fmt: skip
        if p.heldout is not None:
            held = out / "traj_heldout"
            self._add(CollectStep, "collect_heldout", "collect", self._collect_cmd(p.heldout, held), held,
                      episodes=p.heldout.episodes)  # fmt: skip
        produced = {f"stage{s}": "build" for s in STAGE_NAMES}
        self._add(BuildStep, "build", "build", self._build_cmd(out / "traj", stages), stages, ["collect"],
                  stages=("stage1", "stage2", "stage3"))  # fmt: skip
        if p.heldout is not None:
            cmd = self._build_cmd(out / "traj_heldout", out / "stages_heldout", "--stages", "stage1")
            self._add(BuildStep, "build_heldout", "build", cmd, out / "stages_heldout", ["collect_heldout"],
                      stages=("stage1",))  # fmt: skip
        if p.navigator is not None:
            traj = out / "traj_navigator"
            self._add(CollectStep, "collect_navigator", "collect", self._collect_cmd(p.navigator, traj), traj,
                      episodes=p.navigator.episodes)  # fmt: skip
            cmd = self._build_cmd(traj, stages / "navigator", "--stages", "stage2")
            self._add(BuildStep, "build_navigator", "build", cmd, stages / "navigator", ["collect_navigator"],
                      stages=("stage2",))  # fmt: skip
            produced["navigator/stage2"] = "build_navigator"
        for reward in p.reward_variants:
            folder = stages / f"reward_{reward}"
            cmd = self._build_cmd(out / "traj", folder, "--stages", "stage3", "--reward", reward)
            self._add(
                BuildStep, f"build_reward_{reward}", "build", cmd, folder, ["collect"], stages=("stage3",)
            )
            produced[f"reward_{reward}/stage3"] = f"build_reward_{reward}"
        for name in self._training_order(p.ablations):
            self._add_train(name, produced)
        ev = p.eval
        for split in ev.agent_splits:
            for agent in ev.agents:
                folder = out / "eval" / split / agent
                cmd = [self.exe(_bin("muvla-eval")), "--agent", agent, "--split", split]
                cmd += ["--episodes", ev.episodes, "--seed", ev.seed, "--json", "--out", self.arg(folder)]
                self._add(EvalStep, f"eval/{split}/{agent}", "eval", cmd, folder, episodes=ev.episodes)
        for name in p.ablations:
            splits = ev.main_splits if name == ev.main_ablation else ev.ablation_splits
            if name == "navigator" and p.navigator_splits:
                splits = p.navigator_splits
            for split in splits:
                folder = out / "eval" / split / f"muvla_{name}"
                cmd = [self.exe(_bin("muvla-eval")), "--checkpoint", self.arg(self.final_run(name))]
                cmd += ["--device", ev.device, "--split", split, "--episodes", ev.episodes, "--json"]
                cmd += ["--out", self.arg(folder)]
                self._add(EvalStep, f"eval/{split}/muvla_{name}", "eval", cmd, folder, [f"train/{name}"],
                          episodes=ev.episodes)  # fmt: skip
        for name, checkpoint in ev.checkpoints.items():
            for split in ev.agent_splits:
                folder = out / "eval" / split / f"muvla_{name}"
                cmd = [self.exe(_bin("muvla-eval")), "--checkpoint", self.arg(REPO / checkpoint)]
                cmd += ["--device", ev.device, "--split", split, "--episodes", ev.episodes, "--seed", ev.seed]
                cmd += ["--json", "--out", self.arg(folder)]
                self._add(EvalStep, f"eval/{split}/muvla_{name}", "eval", cmd, folder, episodes=ev.episodes)
        for name in p.map_ablations:
            ckpt = checkpoint_of(stage_dir(out / "runs", name, 1))
            target = out / "map_understanding" / f"{name}.json"
            cmd = [self.exe(self.python), "-m", "lerobot_muvla.eval.map_understanding"]
            cmd += ["--checkpoint", self.arg(ckpt), "--dataset", self.arg(out / "stages_heldout" / "stage1")]
            cmd += ["--frames", p.map_frames, "--seed", p.map_seed, "--json", "--out", self.arg(target)]
            self._add(
                MapStep, f"map_understanding/{name}", "eval", cmd, target, [f"train/{name}", "build_heldout"]
            )
        results, images = self.report_paths()
        cmd = [self.exe(self.python), "-m", "lerobot_muvla.report", self.arg(out)]
        cmd += ["--results", self.arg(results), "--images", self.arg(images)]
        self._add(ReportStep, "report", "report", cmd, results)

    def _training_order(self, names: list[str]) -> list[str]:
        """The profile's ablations, each after the ones it continues or aliases (only_stage2 is
        stage2_stage3's stage-2 checkpoint, so it may be listed first); otherwise in profile order."""
        order: list[str] = []

        def visit(name: str) -> None:
            if name in order:
                return
            ab = self.ablations.get(name)  # an unknown name stays in place for _add_train to refuse
            for ref in (ab.alias_of, ab.base) if ab else ():
                if ref is not None and ref in names:
                    visit(ref)
            order.append(name)

        for name in names:
            visit(name)
        return order

    def _add_train(self, name: str, produced: dict[str, str]) -> None:
        ab = self.ablations[name]
        deps: list[str] = []
        if ab.alias_of is not None:
            deps.append(f"train/{ab.alias_of}")
        else:
            for stage in ab.stages:
                folder = ab.data.get(stage, f"stage{stage}")
                if folder not in produced:
                    raise ProfileError(
                        f"{self.profile.path}: ablation {name!r} trains stage {stage} on stages/{folder}, which no "
                        f"build step makes (build.reward_variants = {self.profile.reward_variants})"
                    )
                deps.append(produced[folder])
            if ab.base is not None:
                deps.append(f"train/{ab.base}")
        for dep in deps:
            if dep.startswith("train/") and dep[6:] not in self.profile.ablations:
                raise ProfileError(
                    f"{self.profile.path}: ablation {name!r} builds on {dep[6:]!r}; add it to ablations"
                )
        cmd = [self.exe(_bin("muvla-train")), "--data", self.arg(self.out / "stages")]
        cmd += [
            "--output-root",
            self.arg(self.out / "runs"),
            "--ablation",
            name,
            "--recipes",
            self.arg(self.recipes),
        ]
        if self.profile.extra_flags:
            cmd += ["--", *self.profile.extra_flags]
        self._add(TrainStep, f"train/{name}", "train", cmd, self.out / "runs" / name, sorted(set(deps)),
                  final_run=self.final_run(name))  # fmt: skip

    def report_paths(self) -> tuple[Path, Path]:
        def resolve(template: str) -> Path:
            path = Path(template.replace("{out}", str(self.out)))
            return path if path.is_absolute() else REPO / path

        return resolve(self.profile.results), resolve(self.profile.images)

    # what a real run writes before its steps ----------------------------------------------------
    def check_binding(self) -> None:
        """Refuse an OUT folder started with other data-defining profile values (naming the key)."""
        path = self.out / "profile.json"
        if not path.is_file():
            return
        old = json.loads(path.read_text()).get("bound", {})
        for key, value in self.profile.bound().items():
            if json.dumps(old.get(key), sort_keys=True) != json.dumps(value, sort_keys=True):
                raise ProfileError(
                    f"{path}: {key} was {old.get(key)!r} when this folder was started, the profile "
                    f"{self.profile.path} now says {value!r}; use a new --out (or the original values)"
                )

    def write_setup(self) -> None:
        self.check_binding()
        doc = {
            "profile_file": str(self.profile.path),
            "bound": self.profile.bound(),
            "profile": self.profile.raw,
        }
        write_text_atomic(self.out / "profile.json", json.dumps(doc, indent=2) + "\n")
        if self.profile.stage_steps:
            write_recipes(self.profile.recipes, self.recipes, self.profile.stage_steps)


def write_recipes(source: Path, target: Path, stage_steps: dict[int, int]) -> None:
    """Copies of the stage recipes and ablations.json with the run lengths changed.

    ``steps`` is set, ``policy.scheduler_decay_steps`` follows it (the recipes decay over the whole
    run), ``policy.scheduler_warmup_steps`` is capped at steps / 20 and ``save_freq`` at steps."""
    target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source / ABLATIONS_FILE, target / ABLATIONS_FILE)
    for stage in STAGE_NAMES:
        src = recipe_path(source, stage)
        recipe = json.loads(src.read_text())
        if stage in stage_steps:
            steps = stage_steps[stage]
            recipe["steps"] = steps
            policy = recipe.setdefault("policy", {})
            policy["scheduler_decay_steps"] = steps
            policy["scheduler_warmup_steps"] = min(
                policy.get("scheduler_warmup_steps", 1), max(1, steps // 20)
            )
            recipe["save_freq"] = min(recipe.get("save_freq", steps), steps)
        write_text_atomic(recipe_path(target, stage), json.dumps(recipe, indent=2) + "\n")


# ----------------------------------------------------------------------------------- running
Runner = Callable[..., int]


class Timings:
    """OUT/timings.json: per step its command, status and wall time, and one entry per invocation."""

    def __init__(self, path: Path):
        self.path = path
        self.doc = json.loads(path.read_text()) if path.is_file() else {"steps": {}, "invocations": []}

    def record(self, step: Step, status: str, seconds: float | None, rc: int | None = None) -> None:
        entry = self.doc["steps"].get(step.id, {})
        if status == "complete" and entry.get("status") == "done":
            entry["last_checked"] = _now()
        else:
            entry.update({"phase": step.phase, "command": step.text(), "status": status, "rc": rc,
                          "seconds": None if seconds is None else round(seconds, 1), "finished": _now()})  # fmt: skip
        self.doc["steps"][step.id] = entry
        self.save()

    def invocation(self, entry: dict) -> None:
        self.doc["invocations"].append(entry)
        self.save()

    def save(self) -> None:
        write_text_atomic(self.path, json.dumps(self.doc, indent=2) + "\n")


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S")


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def execute(
    plan: Plan,
    phases: tuple[str, ...] = PHASES,
    runner: Runner | None = None,
    dry_run: bool = False,
    keep_going: bool = False,
    stream=None,
) -> int:
    """Run (or, dry, list) the plan's steps of the given phases; 0 when every one is complete."""
    stream = stream or sys.stdout
    runner = runner or SubprocessRunner(stream=stream)

    def say(text: str) -> None:
        print(text, file=stream, flush=True)

    steps = [s for s in plan.steps if s.phase in phases]
    if dry_run:
        plan.check_binding()
        timings = None
    else:
        plan.write_setup()
        timings = Timings(plan.out / "timings.json")
    status: dict[str, str] = {}
    t_start = time.perf_counter()
    say(f"reproduce: profile {plan.profile.path} ({plan.profile.name}), out {plan.out}, {len(steps)} steps"
        f"{' (dry run: nothing is run or written)' if dry_run else ''}")  # fmt: skip

    def dep_ok(dep: str) -> bool:
        if dep in status:
            return status[dep] in ("complete", "done", "planned")
        return plan.step(dep).state()[0]

    for i, step in enumerate(steps, 1):
        tag = f"[{i}/{len(steps)}] {step.id}"
        complete, why = step.state()
        if complete:
            say(f"{tag}: complete ({why}), skipping")
            status[step.id] = "complete"
            if timings:
                timings.record(step, "complete", None)
            continue
        blocked = [d for d in step.deps if not dep_ok(d)]
        if blocked:
            say(f"{tag}: blocked, needs {', '.join(blocked)}")
            status[step.id] = "blocked"
            continue
        log = plan.out / "logs" / (step.id.replace("/", "__") + ".log")
        say(f"{tag}: {'would run' if dry_run else 'running'} ({why})")
        say(f"    $ {step.text()}")
        if dry_run:
            status[step.id] = "planned"
            continue
        say(f"    log {log}")
        step.prepare()
        t0 = time.perf_counter()
        rc = runner(step.cmd, log=log, env={**os.environ, **step.env}, cwd=REPO)
        seconds = time.perf_counter() - t0
        ok, why = False, f"exited with {rc}"
        if rc == 0:
            step.finish()
            ok, why = step.state() if not isinstance(step, ReportStep) else (True, "")
        status[step.id] = "done" if ok else "failed"
        timings.record(step, status[step.id], seconds, rc)
        if ok:
            say(f"{tag}: done in {_hms(seconds)}")
            continue
        if rc == 0:
            why = f"exited 0 but the output is not complete: {why}"
        say(f"{tag}: FAILED ({why}); see {log}")
        if not keep_going:
            break
    counts = {
        k: sum(1 for v in status.values() if v == k)
        for k in ("done", "complete", "planned", "blocked", "failed")
    }
    not_reached = len(steps) - len(status)
    elapsed = time.perf_counter() - t_start
    say("reproduce: " + ", ".join(f"{v} {k}" for k, v in counts.items() if v)
        + (f", {not_reached} not reached" if not_reached else "") + f" in {_hms(elapsed)}")  # fmt: skip
    if timings:
        timings.invocation(
            {"started": _now(), "seconds": round(elapsed, 1), "phases": list(phases), **counts}
        )
    if counts["failed"] or counts["blocked"] or not_reached:
        say("reproduce: not finished; run the same command again to resume (complete steps are skipped)")
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m lerobot_muvla.reproduce",
        description=__doc__.splitlines()[0],
        epilog="Steps and the output tree: docs/reproduce.md",
    )
    p.add_argument(
        "--profile", required=True, help="policies/reproduce.json or policies/reproduce_small.json"
    )
    p.add_argument("--out", required=True, help="output folder (resumable: rerun with the same folder)")
    p.add_argument("--only", default=",".join(PHASES), help=f"comma list of phases: {','.join(PHASES)}")
    p.add_argument("--dry-run", action="store_true", help="list the steps, their state and commands only")
    p.add_argument(
        "--keep-going", action="store_true", help="after a failed step, run the ones not needing it"
    )
    return p


def main(argv: list[str] | None = None, runner: Runner | None = None) -> int:
    args = build_parser().parse_args(argv)
    phases = tuple(s.strip() for s in args.only.split(",") if s.strip())
    bad = [s for s in phases if s not in PHASES]
    if bad or not phases:
        print(
            f"reproduce: --only {args.only!r}: unknown phases {bad}; expected some of {PHASES}",
            file=sys.stderr,
        )
        return 2
    try:
        plan = Plan(load_profile(args.profile), args.out)
        return execute(plan, phases, runner=runner, dry_run=args.dry_run, keep_going=args.keep_going)
    except (ProfileError, FileNotFoundError, ValueError) as e:
        print(f"reproduce: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("reproduce: interrupted; run the same command again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
