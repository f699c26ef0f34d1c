"""The shipped navigator (checkpoints/muvla_objectnav): LeRobot's pretrained_model layout, the
decoding its numbers used, no machine paths, and it acts in the simulator through the same agent
muvla-eval runs."""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_muvla.eval.policy_agent import check_checkpoint

SHIPPED = Path(__file__).resolve().parents[1] / "checkpoints" / "muvla_objectnav"


def test_layout_size_and_settings():
    check_checkpoint(SHIPPED)
    files = {p.name for p in SHIPPED.iterdir()}
    assert {"config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json",
            "train_config.json", "README.md"} <= files  # fmt: skip
    assert sum(p.stat().st_size for p in SHIPPED.iterdir()) < 25 * 2**20
    config = json.loads((SHIPPED / "config.json").read_text())
    assert (
        config["type"] == "muvla" and config["map_mark_goal"] is True and config["action_temperature"] == 1.0
    )
    # its rows decide at every step, and the recipe's DAgger round saves that decoding
    dagger = json.loads((SHIPPED.parents[1] / "policies" / "navigator_dagger.json").read_text())
    assert config["n_action_steps"] == dagger["policy"]["n_action_steps"] == 1
    # the recipe that `make reproduce` trains is the one that made it
    recipe = json.loads((SHIPPED.parents[1] / "policies" / "ablations.json").read_text())["navigator"]
    stage2 = recipe["overrides"]["2"]["policy"]
    assert (
        config["map_encoder"] == stage2["map_encoder"]
        and config["train_map_encoder"] == stage2["train_map_encoder"]
    )
    # its map images are the ones `make reproduce` collects the navigator's demonstrations with
    profile = json.loads((SHIPPED.parents[1] / "policies" / "reproduce.json").read_text())
    assert config["map_horizon_px"] == profile["navigator"]["collect"]["map_horizon_px"] == 4
    assert config["map_crop_m"] == 8.0 and not config["map_crop_max_m"]
    for p in SHIPPED.glob("*.json"):
        assert "/work/" not in p.read_text() and "/root/" not in p.read_text(), p


def test_it_acts_in_the_simulator():
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.eval.policy_agent import PolicyAgent
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    env = ObjectNavEnv(episodes=load_episodes(pinned_episode_file("val"))[:1])
    agent = PolicyAgent(SHIPPED)
    obs, _ = env.reset(options={"episode_index": 0})
    agent.reset(env.sim)
    actions = []
    for _ in range(12):
        actions.append(agent.act(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        if terminated or truncated:
            break
    assert set(actions) <= {0, 1, 2, 3} and len(actions) >= 1


def test_map_overrides_reach_the_online_map():
    from lerobot_muvla.eval.policy_agent import PolicyAgent

    def map_settings(agent):
        (step,) = [s for s in agent.preprocessor.steps if hasattr(s, "map_settings")]
        return step.map_settings

    # the saved processor's settings by default; a --policy.map_* override changes the images too
    assert map_settings(PolicyAgent(SHIPPED))["horizon_px"] == 4
    overridden = PolicyAgent(SHIPPED, overrides={"map_horizon_px": "0"})
    assert overridden.policy.config.map_horizon_px == 0 and map_settings(overridden)["horizon_px"] == 0


def test_its_recorded_rows_match_their_summaries():
    """docs/notes/rows: the shipped checkpoint's muvla-eval rows on the tuning sets, which arms are
    compared with, and on val; each summary is the mean of its rows, and no machine path is in them."""
    rows_root = SHIPPED.parents[1] / "docs" / "notes" / "rows" / "muvla_objectnav"
    sizes = {"tune200": 200, "tune200b": 200, "tune200c": 200, "val": 500}
    assert sorted(p.name for p in rows_root.iterdir() if p.is_dir()) == sorted(sizes)
    seen = set()
    for name, n in sizes.items():
        folder = rows_root / name
        rows = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]
        summary = json.loads((folder / "summary.json").read_text())
        ids = {r["episode_id"] for r in rows}
        assert len(rows) == len(ids) == summary["n_episodes"] == n and not ids & seen
        seen |= ids
        for key in ("success", "spl", "soft_spl", "distance_to_goal"):
            assert abs(sum(r[key] for r in rows) / len(rows) - summary[key]) < 1e-9, (name, key)
        assert summary["agent"] == "policy:muvla"
        if name == "val":
            assert summary["split"] == "val"
        else:
            assert summary["episode_file"].startswith("OUT/")
        for text in ((folder / "episodes.jsonl").read_text(), (folder / "summary.json").read_text()):
            assert "/work/" not in text and "/root/" not in text and "/home/" not in text, name
