"""muvla-eval --workers: shards over contiguous slices, merged into the rows one process writes;
a rerun plays only the unfinished shards; a failed shard is named with its log. And the per-episode
seeding that makes a sampling policy's rows independent of the split."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lerobot_muvla.eval.cli import main as eval_main
from lerobot_muvla.eval.shards import ShardError, plan_shards, run_shards, shard_slices

SHIPPED = Path(__file__).resolve().parents[1] / "checkpoints" / "muvla_objectnav"


def rows_of(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]


def test_slices_cover_the_episodes_in_order():
    assert shard_slices(10, 7, 3) == [(10, 3), (13, 2), (15, 2)]
    assert shard_slices(0, 2, 5) == [(0, 1), (1, 1)]  # never an empty shard
    slices = shard_slices(3, 500, 4)
    assert sum(c for _, c in slices) == 500
    assert all(f + c == g for (f, c), (g, _) in zip(slices, slices[1:], strict=False))


def test_sharded_rows_and_summary_equal_one_process_and_a_rerun_keeps_finished_shards(tmp_path, capsys):
    flags = ["--agent", "random", "--split", "val", "--first", "2", "--episodes", "5", "--json"]
    assert eval_main([*flags, "--out", str(tmp_path / "one")]) == 0
    assert eval_main([*flags, "--out", str(tmp_path / "two"), "--workers", "2"]) == 0
    one, two = rows_of(tmp_path / "one"), rows_of(tmp_path / "two")
    assert [r["episode_id"] for r in two] == [r["episode_id"] for r in one] and two == one
    summary = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert summary == json.loads((tmp_path / "one" / "summary.json").read_text())
    assert summary["first"] == 2 and summary["n_episodes"] == 5

    # An interrupted run: shard 1 never finished. The rerun replays it alone and merges the same rows.
    shard0, shard1 = tmp_path / "two" / "shards" / "0", tmp_path / "two" / "shards" / "1"
    (shard1 / "summary.json").unlink()
    (shard0 / "log.txt").write_text("kept\n")
    assert eval_main([*flags, "--out", str(tmp_path / "two"), "--workers", "2"]) == 0
    assert (shard0 / "log.txt").read_text() == "kept\n" and (shard1 / "summary.json").is_file()
    assert rows_of(tmp_path / "two") == one
    # Another command (another seed) does not reuse them.
    assert eval_main([*flags, "--seed", "1", "--out", str(tmp_path / "two"), "--workers", "2"]) == 0
    assert (shard0 / "log.txt").read_text() != "kept\n"


def test_workers_need_out(capsys):
    with pytest.raises(SystemExit) as e:
        eval_main(["--agent", "random", "--episodes", "2", "--workers", "2"])
    assert e.value.code == 2 and "--workers needs --out" in capsys.readouterr().err


def test_a_failed_shard_is_named_with_its_episodes_and_log(tmp_path):
    missing = tmp_path / "no_such_episodes.json.gz"
    shards = plan_shards(["--agent", "random", "--episode-file", str(missing), "--json"], 0, 4, tmp_path, 2)
    with pytest.raises(ShardError) as e:
        run_shards(shards, "random", progress=False)
    message = str(e.value)
    assert "shard 0 (episodes 0..1) failed" in message and str(tmp_path / "shards" / "0" / "log.txt") in message
    assert str(missing) in message  # the shard's own error, read from its log


def _first_actions(agent, env, index: int, n: int) -> list[int]:
    obs, _ = env.reset(options={"episode_index": index})
    agent.reset(env.sim)
    actions = []
    for _ in range(n):
        actions.append(agent.act(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        if terminated or truncated:
            break
    return actions


@pytest.mark.slow
def test_a_sampling_policy_plays_an_episode_the_same_after_any_other():
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.eval.policy_agent import PolicyAgent
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    env = ObjectNavEnv(episodes=load_episodes(pinned_episode_file("val"))[:2])
    agent = PolicyAgent(SHIPPED, overrides={"action_temperature": "1.0"})
    alone = _first_actions(agent, env, 1, 40)
    _first_actions(agent, env, 0, 25)  # another episode draws from torch's generator in between
    after_another = _first_actions(agent, env, 1, 40)
    assert after_another == alone
    other_seed = PolicyAgent(SHIPPED, overrides={"action_temperature": "1.0"}, seed=1)
    assert _first_actions(other_seed, env, 1, 40) != alone  # the seed does decide the draws
