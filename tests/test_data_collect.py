"""Collection: the fast facts equal the mapping package's, resume after kill -9, determinism, refusals."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lerobot_muvla.agents import make_agent
from lerobot_muvla.data.collect import TRAJECTORY_VERSION, CollectConfig, collect, summarize
from lerobot_muvla.data.map_config import MapConfig
from lerobot_muvla.data.mapstream import MapStream
from lerobot_muvla.data.plan import house_episodes
from lerobot_muvla.data.trajectory import list_trajectories, load_trajectory, remove_stale_temporaries
from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
from lerobot_muvla.mapping import mapper_facts

ROOT = Path(__file__).resolve().parents[1]
MIX = "oracle=0.5,oracle+eps:0.3=0.5"


@pytest.mark.parametrize("crop_max_m", [0.0, 32.0])
def test_fast_facts_equal_mapping_facts(crop_max_m):
    """The texts' objects are those the map image shows: within half its crop, which the
    enlarging crop (crop_max_m) grows over an episode."""
    episodes = house_episodes(0, 0, 3)
    env = ObjectNavEnv(episodes=episodes, render_mode=None, max_episode_steps=40)
    stream = MapStream(MapConfig(crop_max_m=crop_max_m))
    agent = make_agent("oracle")
    rng = np.random.default_rng(0)
    compared = cut = 0
    radii = set()
    for k in range(2):
        obs, _ = env.reset(options={"episode_index": k})
        agent.reset(env.sim)
        stream.reset()
        for _ in range(40):
            image = stream.update(obs["depth"], obs["semantic"], obs["agent_pos"])
            radius = stream.view_radius()
            radii.add(radius)
            if not crop_max_m:
                assert radius == 4.0  # half the default 8 m crop
            else:  # the image is the enlarged crop's: the same as rendering at that side
                again = stream.renderer.render_labels(
                    stream.mapper.labels[0],
                    np.asarray(obs["agent_pos"], np.float64),
                    goal=None,
                    crop_m=2 * radius,
                )
                assert np.array_equal(image[0], again)
            goal = env.sim.episode.goal
            fast = stream.facts(0, goal)
            assert fast == mapper_facts(stream.mapper, 0, goal, view_radius=radius)
            # The view keeps exactly the object groups whose nearest instance is within the radius.
            whole = mapper_facts(stream.mapper, 0, goal)
            assert fast.sectors == whole.sectors and fast.trajectory == whole.trajectory
            assert all(o.distance_m < radius for o in fast.objects)
            assert {o.key for o in whole.objects if o.distance_m < radius} == fast.object_keys()
            cut += len(whole.object_keys() - fast.object_keys())
            compared += 1
            action = agent.act(obs) if rng.random() < 0.7 else int(rng.integers(1, 4))
            obs, _, term, trunc, _ = env.step(np.array([action], np.float32))
            if term or trunc:
                break
    assert compared > 20
    if crop_max_m:  # the crop grew and showed every mapped object (below its 32 m cap)
        assert len(radii) > 1 and cut == 0
    else:
        assert cut > 0  # some mapped objects lay beyond the view: the filter was exercised


def _collect_cmd(out: Path, n: int) -> list[str]:
    return [
        sys.executable,
        str(ROOT / "dataset_scripts" / "collect.py"),
        "--out",
        str(out),
        "--episodes",
        str(n),
        "--episodes-per-house",
        "4",
        "--max-steps",
        "30",
        "--workers",
        "1",
        "--mix",
        MIX,
        "--no-progress",
    ]


def test_resume_after_kill_9(tmp_path):
    out, n = tmp_path / "traj", 8
    proc = subprocess.Popen(
        _collect_cmd(out, n),
        cwd=ROOT,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list_trajectories(out)) < 2 and proc.poll() is None:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = set(list_trajectories(out))
    assert 0 < len(before) < n, f"kill came too late or too early: {sorted(before)}"
    # Resume: only the missing indices are collected, each exactly once.
    summary = collect(
        CollectConfig(
            out=str(out), episodes=n, mix=MIX, workers=1, episodes_per_house=4, max_steps=30, progress=False
        )
    )
    files = list_trajectories(out)
    assert sorted(files) == list(range(n))
    assert summary["collected_now"] == n - len(before) and summary["skipped_existing"] == len(before)
    assert summary["n_missing"] == 0 and not list((out / "episodes").glob("*.tmp"))
    trajs = {i: load_trajectory(p) for i, p in files.items()}
    assert all(t.meta["index"] == i for i, t in trajs.items())
    assert summarize(out)["frames"] == sum(len(t) for t in trajs.values())
    # Determinism: the first index collected after the kill equals a fresh, uninterrupted collection.
    first_new = min(set(range(n)) - before)
    fresh = tmp_path / "fresh"
    collect(
        CollectConfig(
            out=str(fresh),
            episodes=first_new + 1,
            mix=MIX,
            workers=1,
            episodes_per_house=4,
            max_steps=30,
            progress=False,
        )
    )
    a, b = trajs[first_new], load_trajectory(list_trajectories(fresh)[first_new])
    assert a.meta == b.meta
    for key in ("rgb", "map", "state", "action", "distance"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert a.description == b.description and a.cot == b.cot


def test_resume_refuses_changed_settings_and_cleans_temporaries(tmp_path):
    out = tmp_path / "traj"
    cfg = dict(
        out=str(out), episodes=1, mix="oracle=1", workers=1, episodes_per_house=1, max_steps=5, progress=False
    )
    collect(CollectConfig(**cfg))
    with pytest.raises(ValueError, match="seed was 0"):
        collect(CollectConfig(**{**cfg, "seed": 1}))
    with pytest.raises(ValueError, match="mix"):
        collect(CollectConfig(**{**cfg, "mix": "fbe=1"}))
    # A folder of version-1 trajectories (whole-map facts) is not extended with version-2 ones.
    pinned = json.loads((out / "collect.json").read_text())
    assert pinned["version"] == TRAJECTORY_VERSION == 2
    (out / "collect.json").write_text(json.dumps({**pinned, "version": 1}))
    with pytest.raises(ValueError, match="version was 1"):
        collect(CollectConfig(**cfg))
    (out / "collect.json").write_text(json.dumps(pinned))
    stale = out / "episodes" / "episode_0000003.npz.999999999.abc.tmp"
    stale.write_bytes(b"half")
    assert remove_stale_temporaries(out) == 1 and not stale.exists()
    traj = load_trajectory(list_trajectories(out)[0])
    assert traj.meta["agent"] == "oracle" and len(traj) == len(traj.description) == traj.distance.size - 1
    assert traj.rgb.shape[1:] == (128, 128, 3) and traj.map.shape[1:] == (128, 128, 3)
    assert traj.description[0].startswith("Objects:") and traj.cot[0].startswith("[template]")
    np.testing.assert_allclose(traj.state[0], 0.0, atol=1e-6)  # GPS+compass starts at the origin
