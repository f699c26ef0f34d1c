"""The reproduce driver without running the pipeline: the dry runs of both shipped profiles, and a
fake subprocess runner that writes each tool's outputs, to check skipping, redoing, dependencies,
the recipes copy and timings."""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import pytest

from lerobot_muvla import reproduce as R
from lerobot_muvla.lerobot_train import DONE_FILE, checkpoint_of
from lerobot_muvla.train_pipeline import load_ablations

POLICIES = R.REPO / "policies"


def test_dry_run_full_profile_lists_every_step(tmp_path, capsys):
    out = tmp_path / "full"
    assert R.main(["--profile", str(POLICIES / "reproduce.json"), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert not out.exists(), "a dry run writes nothing"
    assert "collect.py --out" in text and "--episodes 4000 --seed 0" in text
    assert "--first-house 1000" in text  # the held-out houses
    assert "--stages stage3 --reward instant" in text and "--stages stage3 --reward turning" in text
    for name in load_ablations(
        POLICIES
    ):  # every entry of policies/ablations.json is trained and evaluated on val
        assert f"train/{name}: would run" in text
        assert f"--ablation {name} --recipes policies" in text
        assert f"eval/val/muvla_{name}: would run" in text
    for split in ("val", "val_open_plan", "val_large"):
        for agent in ("random", "fbe", "l3mvn", "oracle"):
            assert f"muvla-eval --agent {agent} --split {split} --episodes 500 --seed 0 --json" in text
        assert f"eval/{split}/muvla_navigator: would run" in text
    for split in ("val", "val_open_plan"):
        assert f"eval/{split}/muvla_full: would run" in text
    # The navigator: its own explorer demonstrations with the goal marked and the horizon ring,
    # stage 2 only, evaluated from the checkpoint of its DAgger round.
    navigator_collect = "--mix fbe=0.5,l3mvn=0.5 --episodes-per-house 10 --first-house 0 --mark-goal"
    assert navigator_collect + " --map-horizon-px 4" in text
    assert "/stages/navigator --stages stage2" in text
    assert (
        "--checkpoint " + str(tmp_path / "full" / "runs" / "navigator" / "dagger" / "round1" / "train")
        in text
    )
    assert "eval/val_open_plan/muvla_no_map" not in text  # ablations on val only
    for name in ("full", "no_cot", "no_description", "no_description_no_stage3"):
        assert f"map_understanding/{name}: would run" in text
    assert "lerobot_muvla.report" in text and "--results docs/RESULTS.md" in text
    for split in ("val", "val_open_plan", "val_large"):  # the shipped checkpoint, beside the agents
        assert (
            f"--checkpoint checkpoints/muvla_objectnav --device cpu --split {split} --episodes 500 --seed 0"
            in text
        )
    # collect, build, train, agents, MUVLA evaluations (the navigator on 3 splits, full on 2, the
    # shipped checkpoint on 3), map, report
    assert text.count("would run") == 3 + 5 + 16 + 12 + (3 + 2 + 14 + 3) + 4 + 1


def test_dry_run_small_profile_uses_a_recipes_copy(tmp_path, capsys):
    out = tmp_path / "small"
    assert R.main(["--profile", str(POLICIES / "reproduce_small.json"), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert not out.exists()
    assert "--episodes 240" in text and "--episodes 50" in text
    assert f"--recipes {out / 'recipes'} -- --batch_size=16" in text
    assert "reward_instant" not in text
    assert "[23/23] report" in text


def test_dry_run_demo_profile_is_the_pipeline_at_its_smallest(tmp_path, capsys):
    """make demo runs policies/demo.json: every tool of the pipeline once, the shipped checkpoint
    evaluated beside the smoke run on the same 30 val episodes."""
    out = tmp_path / "demo"
    assert R.main(["--profile", str(POLICIES / "demo.json"), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert not out.exists()
    assert "--episodes 16 --seed 0 --episodes-per-house 4" in text
    assert (
        "--ablation full" in text and f"--recipes {out / 'recipes'} -- --batch_size=16 --log_freq=50" in text
    )
    for name in ("random", "fbe", "l3mvn", "oracle", "muvla_full", "muvla_stage1_stage2", "muvla_shipped"):
        assert f"eval/val/{name}: would run" in text
    assert text.count("--episodes 30") == 7 and "val_open_plan" not in text
    assert "[12/12] report" in text


def test_profile_checkpoints_are_checked(tmp_path):
    for checkpoints, message in (
        ({"shipped": "checkpoints/nowhere"}, "eval.checkpoints.shipped = 'checkpoints/nowhere': no"),
        ({"a/b": "checkpoints/muvla_objectnav"}, "eval.checkpoints.a/b"),
        ({"full": "checkpoints/muvla_objectnav"}, "the name of an ablation"),
    ):
        doc = json.loads(_profile(tmp_path).read_text())
        doc["eval"]["checkpoints"] = checkpoints
        (tmp_path / "profile.json").write_text(json.dumps(doc))
        with pytest.raises(R.ProfileError, match=message.replace(".", r"\.")):
            R.load_profile(tmp_path / "profile.json")


def _profile(tmp_path: Path, **changes) -> Path:
    doc = {
        "name": "tiny",
        "collect": {"episodes": 4, "seed": 0, "episodes_per_house": 2},
        "heldout": {"episodes": 2, "first_house": 500, "episodes_per_house": 2},
        "build": {"reward_variants": ["instant"]},
        "train": {"stage_steps": {"2": 30}, "extra_flags": ["--batch_size=4"]},
        "ablations": ["full", "only_stage2", "stage2_stage3", "reward_instant"],
        "eval": {
            "episodes": 3,
            "agents": ["random", "fbe"],
            "agent_splits": ["val"],
            "main_splits": ["val"],
            "ablation_splits": ["val"],
        },  # fmt: skip
        "map_understanding": {"ablations": ["full"], "frames": 5},
        "env": {"HF_HUB_OFFLINE": "1"},
        "report": {"results": "{out}/RESULTS.md", "images": "{out}/images"},
    }
    for key, value in changes.items():
        doc[key] = value
    path = tmp_path / "profile.json"
    path.write_text(json.dumps(doc))
    return path


class FakeTools:
    """Stands in for the subprocesses: writes what each real tool would leave as complete output."""

    def __init__(self, plan: R.Plan, fail: set[str] = frozenset()):
        self.by_cmd = {tuple(s.cmd): s for s in plan.steps}
        self.plan, self.fail, self.ran, self.seen = plan, fail, [], {}

    def __call__(self, cmd, *, log, env, cwd) -> int:
        step = self.by_cmd[tuple(cmd)]
        self.ran.append(step.id)
        assert env["HF_HUB_OFFLINE"] == "1" and cwd == R.REPO
        found = step.output.rglob("*") if step.output.is_dir() else []
        self.seen[step.id] = sorted(str(p.relative_to(step.output)) for p in found if p.is_file())
        if step.id in self.fail:
            return 1
        if isinstance(step, R.CollectStep):
            (step.output / "episodes").mkdir(parents=True, exist_ok=True)
            for i in range(step.episodes):
                (step.output / "episodes" / f"episode_{i:07d}.npz").touch()
        elif isinstance(step, R.BuildStep):
            for stage in step.stages:
                for name in ("meta/info.json", "meta/muvla.json", "README.md"):
                    (step.output / stage / name).parent.mkdir(parents=True, exist_ok=True)
                    (step.output / stage / name).write_text("{}")
        elif isinstance(step, R.TrainStep):
            checkpoint_of(step.final_run).mkdir(parents=True)
            (step.final_run / DONE_FILE).write_text("{}")
        elif isinstance(step, R.EvalStep):
            step.output.mkdir(parents=True)
            (step.output / "episodes.jsonl").write_text("{}\n" * step.episodes)
            (step.output / "summary.json").write_text(json.dumps({"n_episodes": step.episodes}))
        elif isinstance(step, R.MapStep):
            step.output.parent.mkdir(parents=True, exist_ok=True)
            step.output.write_text(json.dumps({"conditions": {}}))
        return 0


def test_fake_pipeline_skips_complete_steps_and_redoes_half_written_ones(tmp_path):
    plan = R.Plan(R.load_profile(_profile(tmp_path)), tmp_path / "out")
    tools = FakeTools(plan)
    assert R.execute(plan, runner=tools) == 0
    assert tools.ran == [s.id for s in plan.steps]
    assert tools.ran.index("train/full") < tools.ran.index("train/reward_instant")
    # only_stage2 is listed first but is stage2_stage3's stage-2 checkpoint: it comes after it
    assert tools.ran.index("train/stage2_stage3") < tools.ran.index("train/only_stage2")
    out = plan.out
    assert (out / "eval/val/fbe/command.txt").read_text().startswith("HF_HUB_OFFLINE=1 ")
    assert "muvla-eval --agent fbe --split val --episodes 3" in (out / "eval/val/fbe/command.txt").read_text()
    assert "--reward instant" in (out / "stages/reward_instant/command.txt").read_text()
    assert "lerobot_muvla.eval.map_understanding" in json.loads((out / "map_understanding/full.json").read_text())[
        "command"]  # fmt: skip
    timings = json.loads((out / "timings.json").read_text())
    assert timings["steps"]["collect"]["status"] == "done" and timings["steps"]["collect"]["seconds"] >= 0
    recipe = json.loads((out / "recipes/stage2_behavior_cloning.json").read_text())
    assert recipe["steps"] == 30 and recipe["policy"]["scheduler_decay_steps"] == 30
    assert recipe["policy"]["scheduler_warmup_steps"] == 1 and recipe["save_freq"] == 30
    assert json.loads((out / "recipes/stage1_map_understanding.json").read_text())["steps"] == 2000

    # everything complete: only the report runs again
    tools = FakeTools(plan)
    assert R.execute(plan, runner=tools) == 0
    assert tools.ran == ["report"]

    # half-written outputs: an eval without summary.json, a stage without its card, a missing episode
    (out / "eval/val/fbe/summary.json").unlink()
    (out / "stages/stage2/README.md").unlink()
    (out / "traj/episodes/episode_0000003.npz").unlink()
    tools = FakeTools(plan)
    assert R.execute(plan, runner=tools) == 0
    assert tools.ran == ["collect", "build", "eval/val/fbe", "report"]
    assert tools.seen["eval/val/fbe"] == [], "the half-written eval folder was cleared first"
    assert all(p.startswith("reward_instant/") for p in tools.seen["build"]), "stage1-3 cleared, not siblings"
    assert tools.seen["collect"] == [f"episodes/episode_{i:07d}.npz" for i in range(3)], "collect.py resumes"
    assert (out / "traj/command.txt").is_file() and (out / "stages/command.txt").is_file()


def test_half_written_build_is_cleared_but_its_siblings_kept(tmp_path):
    plan = R.Plan(R.load_profile(_profile(tmp_path)), tmp_path / "out")
    assert R.execute(plan, runner=FakeTools(plan)) == 0
    stages = plan.out / "stages"
    (stages / "stage2" / "README.md").unlink()
    (stages / ".stage2.tmp-123").mkdir()  # what a killed writer leaves
    build = plan.step("build")
    assert build.state() == (False, "half-written (stage2/README.md missing): rebuilding")
    build.prepare()
    assert sorted(p.name for p in stages.iterdir()) == ["reward_instant"]


def test_failure_stops_and_keep_going_blocks_dependents(tmp_path, capsys):
    plan = R.Plan(R.load_profile(_profile(tmp_path)), tmp_path / "out")
    tools = FakeTools(plan, fail={"build"})
    assert R.execute(plan, runner=tools) == 1
    assert tools.ran == ["collect", "collect_heldout", "build"]
    assert "build: FAILED (exited with 1)" in capsys.readouterr().out
    tools = FakeTools(plan, fail={"build"})
    assert R.execute(plan, runner=tools, keep_going=True) == 1
    text = capsys.readouterr().out
    assert (
        "train/full: blocked, needs build" in text
        and "eval/val/muvla_full: blocked, needs train/full" in text
    )
    assert tools.ran == ["build", "build_heldout", "build_reward_instant", "eval/val/random", "eval/val/fbe",
                         "report"]  # fmt: skip


def test_profile_errors_name_the_key(tmp_path):
    with pytest.raises(R.ProfileError, match=r"ablations \['nope'\] are not in"):
        R.load_profile(_profile(tmp_path, ablations=["full", "nope"]))
    with pytest.raises(R.ProfileError, match=r"heldout.first_house = 1: houses 1..1 overlap"):
        R.load_profile(_profile(tmp_path, heldout={"episodes": 2, "first_house": 1, "episodes_per_house": 2}))
    with pytest.raises(R.ProfileError, match=r"eval.episodes = 0: must be >= 1"):
        R.load_profile(_profile(tmp_path, eval={"episodes": 0}))
    with pytest.raises(R.ProfileError, match=r"collect.map_horizon_px = -1: must be >= 0"):
        R.load_profile(_profile(tmp_path, collect={"episodes": 4, "map_horizon_px": -1}))
    with pytest.raises(R.ProfileError, match=r"report.notes \['docs/notes/nowhere.md'\]: no such file"):
        R.load_profile(_profile(tmp_path, report={"notes": ["docs/notes/nowhere.md"]}))
    with pytest.raises(R.ProfileError, match=r"report.notes = 'docs/notes/navigator.md': expected list"):
        R.load_profile(_profile(tmp_path, report={"notes": "docs/notes/navigator.md"}))
    with pytest.raises(
        R.ProfileError, match=r"'reward_turning' trains stage 3 on stages/reward_turning/stage3"
    ):
        R.Plan(R.load_profile(_profile(tmp_path, ablations=["full", "reward_turning"])), tmp_path / "o")
    # an OUT folder keeps the data-defining values it was started with
    plan = R.Plan(R.load_profile(_profile(tmp_path)), tmp_path / "out")
    plan.write_setup()
    changed = _profile(tmp_path, collect={"episodes": 8, "seed": 0, "episodes_per_house": 2})
    with pytest.raises(R.ProfileError, match=r"profile.json: collect was .* now says"):
        R.Plan(R.load_profile(changed), tmp_path / "out").check_binding()


def test_subprocess_runner_logs_and_echoes(tmp_path):
    lines = []

    class Stream:
        def write(self, text):
            lines.append(text)

        def flush(self):
            pass

    runner = R.SubprocessRunner(every_s=3600, stream=Stream(), max_echo=40)
    code = "import sys; print('hello'); sys.stdout.write('bar 1\\rbar 2\\r'); print('done'); print('x' * 90); sys.exit(3)"
    rc = runner([sys.executable, "-c", code], log=tmp_path / "x.log", env={}, cwd=tmp_path)
    assert rc == 3
    log = (tmp_path / "x.log").read_bytes()
    assert b"hello\n" in log and b"bar 1\rbar 2\r" in log
    echoed = "".join(lines)
    assert "| hello" in echoed and "| done" in echoed and "| bar 2" not in echoed  # bar updates throttled
    assert b"x" * 90 + b"\n" in log and f"| {'x' * 40} ... (90 characters, whole in the log)" in echoed

    lines.clear()
    quiet = R.SubprocessRunner(every_s=3600, stream=Stream(), throttle_lines=True)
    assert quiet([sys.executable, "-c", code], log=tmp_path / "y.log", env={}, cwd=tmp_path) == 3
    assert "".join(lines) == "    | hello\n"  # only the first line: the rest fall within every_s


def test_subprocess_runner_echoes_first_line_on_a_fresh_boot(tmp_path):
    """The throttle must not read the monotonic clock's origin: on a machine up for seconds,
    time.monotonic() is far below every_s, and the first line must still show."""
    echoed = io.StringIO()
    quiet = R.SubprocessRunner(every_s=3600, stream=echoed, throttle_lines=True, clock=lambda: 5.0)
    code = "print('first'); print('second')"
    assert quiet([sys.executable, "-c", code], log=tmp_path / "z.log", env={}, cwd=tmp_path) == 0
    assert echoed.getvalue() == "    | first\n"
