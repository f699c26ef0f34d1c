"""User errors of the evaluation path: a damaged episode file, a bad env action, a checkpoint that is
not a whole MUVLA checkpoint, an --out that cannot be written, an episode slice past the split's
end. Each is one clear line naming the file, key or value, found before any episode runs, and
nothing already written is lost."""

import gzip
import json
import re

import numpy as np
import pytest

from lerobot_muvla.envs.objectnav_env import ObjectNavEnv, action_to_id
from lerobot_muvla.eval import run
from lerobot_muvla.eval.cli import main as eval_main
from lerobot_muvla.eval.policy_agent import check_checkpoint
from lerobot_muvla.sim.episodes import EpisodeFileError, load_episodes, pinned_episode_file
from lerobot_muvla.sim.simulator import ObjectNavSimulator

VALID_IDS = "0 (stop), 1 (move_forward), 2 (turn_left), 3 (turn_right)"


def one_error_line(capsys) -> str:
    """The single stderr line of a refused muvla-eval run (no traceback)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("muvla-eval: error: "), err
    return err[0]


@pytest.fixture
def no_episode_may_run(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("an episode ran before the error was reported")

    monkeypatch.setattr(run, "play_episode", refuse)


# -- 1. episode files ------------------------------------------------------------------------
def test_truncated_episode_file_names_the_file_and_the_command_that_rewrites_it(tmp_path, capsys):
    data = pinned_episode_file("val").read_bytes()
    pinned_name = tmp_path / "objectnav_val.json.gz"
    pinned_name.write_bytes(data[: len(data) // 2])
    with pytest.raises(EpisodeFileError, match=r"objectnav_val\.json\.gz is truncated") as e:
        load_episodes(pinned_name)
    assert isinstance(e.value, ValueError)
    assert f"python envs/make_episodes.py --split val --out {pinned_name}" in str(e.value)
    custom = tmp_path / "mine.json.gz"
    custom.write_bytes(data[:100])
    with pytest.raises(EpisodeFileError, match=r"mine\.json\.gz is truncated.*make_episodes\.py --out"):
        load_episodes(custom)
    assert eval_main(["--agent", "oracle", "--episode-file", str(custom), "--json"]) == 2
    assert "mine.json.gz is truncated" in one_error_line(capsys)


@pytest.mark.parametrize(
    ("payload", "what"),
    [
        (gzip.compress(b'{"version": 1, "episodes": ['), "gzip'd, but not JSON"),
        (gzip.compress(b"\xff\xfe{"), "gzip'd, but not JSON"),
        (gzip.compress(b"[1, 2]"), "is not an episode file"),
        (gzip.compress(b'{"version": 1, "episodes": 3}'), "is not an episode file"),
    ],
)
def test_gzip_of_invalid_json_names_the_file(tmp_path, payload, what):
    path = tmp_path / "odd.json.gz"
    path.write_bytes(payload)
    with pytest.raises(EpisodeFileError, match=r"odd\.json\.gz") as e:
        load_episodes(path)
    assert what in str(e.value) and "make_episodes.py" in str(e.value)


def test_corrupt_gzip_is_named_corrupt(tmp_path):
    data = bytearray(pinned_episode_file("val").read_bytes())
    data[len(data) // 2] ^= 0xFF
    path = tmp_path / "flipped.json.gz"
    path.write_bytes(bytes(data))
    with pytest.raises(EpisodeFileError, match=r"flipped\.json\.gz is corrupt"):
        load_episodes(path)


# -- 2. env actions --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("bad", "why"),
    [
        ("forward", "a str is not an action id"),
        ("1", "a str is not an action id"),
        (True, "a bool is not an action id"),
        (np.True_, "a bool is not an action id"),
        (None, "None is not an action id"),
        (2.5, "2.5 is not a whole number"),
        (np.array([2.4], np.float32), "is not a whole number"),
        (float("nan"), "not a finite number"),
        (np.array([np.nan], np.float32), "not a finite number"),
        (np.array([True]), "dtype bool is not numeric"),
        (np.array([1.0, 2.0]), "holds 2 values"),
        (7, "7 is outside 0..3"),
        (np.array([-1.0]), "-1.0 is outside 0..3"),
    ],
)
def test_bad_action_is_named_with_the_valid_ids(bad, why):
    with pytest.raises(ValueError) as e:
        action_to_id(bad)
    message = str(e.value)
    assert message.startswith(f"invalid action {bad!r}: ") and why in message
    assert message.endswith(f"valid action ids: {VALID_IDS}")


@pytest.mark.parametrize(
    ("good", "expected"),
    [
        (0, 0),
        (np.int64(3), 3),
        (np.uint8(2), 2),
        (np.float32(1.0), 1),
        (np.array(2), 2),
        (np.array([3.0], np.float32), 3),  # what LeRobot's rollout hands each sub-env
        (np.array([[1]], np.int32), 1),
    ],
)
def test_integral_actions_are_accepted(good, expected):
    assert action_to_id(good) == expected and type(action_to_id(good)) is int


def test_env_and_simulator_refuse_bools_and_strings():
    episodes = load_episodes(pinned_episode_file("val"))[:1]
    env = ObjectNavEnv(episodes=episodes, render_mode=None)
    env.reset(seed=0)
    for bad in ("1", True):
        with pytest.raises(
            ValueError, match=f"invalid action {re.escape(repr(bad))}.*{re.escape(VALID_IDS)}"
        ):
            env.step(bad)
    assert env.sim.num_steps == 0  # nothing was taken for move_forward
    sim = ObjectNavSimulator()
    sim.reset(episodes[0])
    for bad in (True, np.True_, "1", 1.5):
        with pytest.raises(
            ValueError, match=rf"action .*is not a Habitat ObjectNav action id; valid ids: {re.escape(VALID_IDS)}"
        ):
            sim.step(bad)
    assert sim.num_steps == 0


# -- 3. --checkpoint -------------------------------------------------------------------------
def fake_checkpoint(folder, config: dict | str | None = None, weights: bytes | None = None):
    """The files of a pretrained_model folder, small: enough for check_checkpoint, not to load."""
    from safetensors.numpy import save

    folder.mkdir(parents=True)
    text = config if isinstance(config, str) else json.dumps(config or {"type": "muvla"})
    (folder / "config.json").write_text(text)
    whole = save({"w": np.zeros(64, np.float32)})
    (folder / "model.safetensors").write_bytes(whole if weights is None else weights)
    for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
        (folder / name).write_text("{}")
    return folder, whole


def test_a_whole_muvla_checkpoint_passes_the_checks(tmp_path):
    folder, _ = fake_checkpoint(tmp_path / "run" / "pretrained_model")
    assert check_checkpoint(tmp_path / "run") == folder


def test_checkpoint_errors_name_the_file_before_any_episode(tmp_path, capsys, no_episode_may_run):
    cases = {}
    folder, whole = fake_checkpoint(tmp_path / "truncated")
    (folder / "model.safetensors").write_bytes(whole[: len(whole) // 2])
    cases[folder] = f"{folder / 'model.safetensors'} is truncated or corrupt"
    act, _ = fake_checkpoint(tmp_path / "act", {"type": "act", "chunk_size": 100})
    cases[act] = f"{act / 'config.json'} is an ACT checkpoint (type 'act'), not MUVLA"
    bad_json, _ = fake_checkpoint(tmp_path / "bad_json", '{"type": "muvla",')
    cases[bad_json] = f"{bad_json / 'config.json'} is not valid JSON"
    untyped, _ = fake_checkpoint(tmp_path / "untyped", {"stage": "behavior_cloning"})
    cases[untyped] = f'{untyped / "config.json"} names no policy type (no "type" key)'
    no_processor, _ = fake_checkpoint(tmp_path / "no_processor")
    (no_processor / "policy_preprocessor.json").unlink()
    cases[no_processor] = f"{no_processor} has no policy_preprocessor.json"
    no_weights, _ = fake_checkpoint(tmp_path / "no_weights")
    (no_weights / "model.safetensors").unlink()
    cases[no_weights] = f"{no_weights} has config.json but no model.safetensors"
    (tmp_path / "empty").mkdir()
    cases[tmp_path / "empty"] = f"no policy checkpoint at {tmp_path / 'empty'}: no config.json"
    cases[tmp_path / "missing"] = f"no policy checkpoint at {tmp_path / 'missing'}: no such file or folder"
    out = tmp_path / "out"
    for ckpt, expected in cases.items():
        assert eval_main(["--checkpoint", str(ckpt), "--episodes", "1", "--json", "--out", str(out)]) == 2
        assert expected in one_error_line(capsys), ckpt
        assert not out.exists()  # refused before --out was even created


# -- 4. --out --------------------------------------------------------------------------------
def test_unwritable_out_fails_before_the_first_episode(tmp_path, capsys, no_episode_may_run):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me\n")
    for out in (blocker / "results", blocker):
        assert eval_main(["--agent", "oracle", "--episodes", "2", "--json", "--out", str(out)]) == 2
        line = one_error_line(capsys)
        assert f"--out {out} cannot be written: {blocker} is a file, not a folder" in line
    assert blocker.read_text() == "keep me\n"


def test_rows_are_written_as_episodes_end_and_an_interruption_keeps_them(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert eval_main(["--agent", "oracle", "--episodes", "1", "--json", "--out", str(out)]) == 0
    before = {name: (out / name).read_text() for name in ("episodes.jsonl", "summary.json")}
    capsys.readouterr()
    real, seen = run.play_episode, []

    def interrupted_third(env, agent, i):
        seen.append(len((out / run.RowLog.PARTIAL).read_text().splitlines()))
        if i == 2:
            raise KeyboardInterrupt
        return real(env, agent, i)

    monkeypatch.setattr(run, "play_episode", interrupted_third)
    assert eval_main(["--agent", "oracle", "--episodes", "4", "--json", "--out", str(out)]) == 130
    assert seen == [0, 1, 2]  # each row was on disk before the next episode began
    err = capsys.readouterr().err
    assert f"the 2 finished episodes are in {out / run.RowLog.PARTIAL}" in err
    kept = [json.loads(line) for line in (out / run.RowLog.PARTIAL).read_text().splitlines()]
    assert [r["episode_id"] for r in kept] == ["val_100000_0", "val_100000_1"]
    # The earlier run's results are whole until a new run finishes.
    assert {name: (out / name).read_text() for name in before} == before
    monkeypatch.setattr(run, "play_episode", real)
    assert eval_main(["--agent", "oracle", "--episodes", "2", "--json", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rows = (out / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(r) for r in rows] == kept and summary["n_episodes"] == 2
    assert json.loads((out / "summary.json").read_text()) == summary
    assert not (out / run.RowLog.PARTIAL).exists()


def test_a_failed_final_write_still_prints_the_summary(tmp_path, capsys, monkeypatch):
    def disk_full(path, text):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(run, "write_text_atomic", disk_full)
    out = tmp_path / "out"
    assert eval_main(["--agent", "oracle", "--episodes", "1", "--json", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out.strip().splitlines()[-1])["n_episodes"] == 1
    assert f"the episode rows are in {out / 'episodes.jsonl'}" in captured.err.strip().splitlines()[-1]
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1


# -- 5. --first / --episodes -----------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ["--first", "499", "--episodes", "5"],
            ("--first 499 --episodes 5 asks for episodes 499..503", "split 'val' (", "has 500 (0..499)"),
        ),
        (["--episodes", "501"], ("split 'val' (", "has 500 (0..499)", "use --episodes 500 or fewer")),
        (["--first", "-1"], ("--first must lie in [0, 499], got -1", "split 'val' (", "has 500 episodes")),
        (["--first", "500"], ("--first must lie in [0, 499], got 500",)),
        (["--episodes", "-3"], ("--episodes must be >= 1, got -3",)),
    ],
)
def test_an_episode_slice_past_the_split_is_an_error(args, expected, capsys, no_episode_may_run):
    assert eval_main(["--agent", "oracle", "--json", *args]) == 2
    line = one_error_line(capsys)
    assert all(part in line for part in expected), line
