"""The fast collection path records exactly what the straightforward one does.

run_episode shares a map-building demonstrator's map, caches each category's components between
frames, summarises the trajectory pose by pose, writes facts JSON without dataclasses.asdict and
deflates at level 1. Here each recorded episode is replayed action by action in a fresh env through the
plain pipeline (own SemanticMapper, EgoMapRenderer, mapping.mapper_facts, map_description,
generate_cot, json.dumps(asdict)) and every frame must match bit for bit; the episode file must
read back as what np.savez_compressed would have stored.
"""

import json
import math
from dataclasses import asdict

import cv2
import numpy as np
import pytest

from lerobot_muvla.agents import make_agent
from lerobot_muvla.agents.l3mvn import L3MVNAgent
from lerobot_muvla.constants import CATEGORIES
from lerobot_muvla.data.episode_runner import run_episode, shared_mapper
from lerobot_muvla.data.mapstream import MapConfig, MapStream
from lerobot_muvla.data.plan import house_episodes
from lerobot_muvla.data.sources import NoisyAgent, parse_source
from lerobot_muvla.data.trajectory import load_trajectory, save_trajectory
from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
from lerobot_muvla.mapping import EgoMapRenderer, SemanticMapper, generate_cot, map_description, mapper_facts
from lerobot_muvla.mapping.egomap import arrow_mask
from lerobot_muvla.mapping.facts import (
    MERGE_RADIUS_CELLS,
    TrajectoryFact,
    TrajectorySummary,
    direction_of,
    find_objects,
    summarize_trajectory,
    view_radius_m,
)
from lerobot_muvla.mapping.grid import CH_CATEGORY0
from lerobot_muvla.mapping.palette import AGENT_COLOR, PALETTE


class _CountPrior:
    """A deterministic stand-in for the language prior (the map sharing does not depend on it)."""

    def relevance(self, goal, categories):
        return 0.5 * len(set(categories)) - 1.0


def _env(steps: int = 60) -> ObjectNavEnv:
    return ObjectNavEnv(
        episodes=house_episodes(2, 0, 3, first_house=40), render_mode=None, max_episode_steps=steps
    )


def _replay_reference(env: ObjectNavEnv, slot: int, actions: np.ndarray) -> dict[str, list]:
    """The plain recorder: an independent mapper fed the same frames, facts from its whole
    trajectory without the component cache, and asdict."""
    c = MapConfig()
    mapper = SemanticMapper(
        1, map_size=c.map_size, image_height=c.sensor_height, image_width=c.sensor_width,
        hfov_deg=c.hfov_deg, camera_height=c.camera_height, min_depth=c.min_depth, max_depth=c.max_depth,
    )  # fmt: skip
    renderer = EgoMapRenderer(crop_m=c.crop_m, size=c.image_size)
    obs, _ = env.reset(options={"episode_index": slot})
    goal = env.sim.episode.goal
    out: dict[str, list] = {k: [] for k in ("rgb", "map", "state", "distance", "description", "cot", "facts")}
    for t, action in enumerate(actions.tolist()):
        mapper.update(obs["depth"], obs["semantic"], obs["agent_pos"])
        facts = mapper_facts(mapper, 0, goal, view_radius=view_radius_m(c.crop_m))
        description = map_description(facts, actions[: t + 1].tolist())
        out["rgb"].append(obs["pixels"]["rgb"])
        out["map"].append(renderer(mapper)[0])
        out["state"].append(np.asarray(obs["agent_pos"], np.float32))
        out["distance"].append(env.sim.distance_to_goal)
        out["description"].append(description)
        out["cot"].append(generate_cot(facts, description))
        out["facts"].append(json.dumps(asdict(facts), separators=(",", ":")))
        obs, *_ = env.step(np.array([action], np.float32))
    out["distance"].append(env.sim.distance_to_goal)
    return out


@pytest.mark.parametrize("source", ["fbe+eps:0.2", "oracle+missed", "l3mvn"])
def test_recorded_frames_equal_the_plain_pipeline(source, tmp_path):
    src = parse_source(source)
    base = L3MVNAgent(prior=_CountPrior()) if src.agent == "l3mvn" else make_agent(src.agent)
    env, stream, frames = _env(), MapStream(), 0
    for slot in range(2):
        agent = NoisyAgent(base, src.noises)
        traj = run_episode(env, slot, agent, stream, index=slot, source=src, seed=0)
        # The explorers' own map is the recording map (same settings); the oracle has none.
        assert (shared_mapper(agent, stream) is not None) == (src.agent != "oracle")
        ref = _replay_reference(_env(), slot, traj.action)
        frames += len(traj)
        for key in ("rgb", "map", "state", "distance"):
            want = np.stack(ref[key]).astype(getattr(traj, key).dtype)  # distances: float32 as stored
            np.testing.assert_array_equal(getattr(traj, key), want, err_msg=f"{source} {key}")
        for key in ("description", "cot", "facts"):
            assert getattr(traj, key) == ref[key], f"{source}: {key} differs"
        # The file written at level 1 reads back as what np.savez_compressed stores.
        path = save_trajectory(tmp_path, traj, compress=True)
        back = load_trajectory(path)
        np.savez_compressed(tmp_path / "numpy.npz", rgb=traj.rgb, map=traj.map)
        with np.load(path) as ours, np.load(tmp_path / "numpy.npz") as theirs:
            assert {"rgb.npy", "map.npy"} <= set(ours.zip.namelist())
            for key in ("rgb", "map"):
                assert ours[key].dtype == theirs[key].dtype
                np.testing.assert_array_equal(ours[key], theirs[key])
        assert back.meta == traj.meta and back.facts == traj.facts and back.description == traj.description
        np.testing.assert_array_equal(back.action, traj.action)
    assert frames >= 50  # both slots together: long enough to see objects, turns and collisions


def test_update_from_refuses_what_would_not_be_the_same_map():
    env, stream = _env(), MapStream()
    obs, _ = env.reset(options={"episode_index": 0})
    other = SemanticMapper(1, map_size=480)
    assert not stream.can_follow(other)
    with pytest.raises(ValueError, match="settings differ"):
        stream.update_from(other, obs["agent_pos"])
    same = SemanticMapper(1, map_size=MapConfig().map_size)
    assert stream.can_follow(same)
    with pytest.raises(RuntimeError, match="holds 0 frames"):
        stream.update_from(same, obs["agent_pos"])  # not fused yet
    same.update(obs["depth"], obs["semantic"], obs["agent_pos"])
    assert stream.update_from(same, obs["agent_pos"]).shape == (1, 128, 128, 3)
    with pytest.raises(RuntimeError, match="after update_from"):
        stream.update(obs["depth"], obs["semantic"], obs["agent_pos"])
    stream.reset()
    stream.update(obs["depth"], obs["semantic"], obs["agent_pos"])
    with pytest.raises(RuntimeError, match="after update"):
        stream.update_from(same, obs["agent_pos"])


def test_component_cache_notices_a_reset_it_was_not_told_of():
    env, stream = _env(40), MapStream()
    agent = make_agent("oracle")
    for slot in (0, 1):
        obs, _ = env.reset(options={"episode_index": slot})
        agent.reset(env.sim)
        stream.mapper.reset()  # the map is emptied behind the stream's back
        stream.summaries[0].reset()
        goal, done, frames = env.sim.episode.goal, False, 0
        while not done:
            stream.update(obs["depth"], obs["semantic"], obs["agent_pos"])
            assert stream.facts(0, goal) == mapper_facts(
                stream.mapper, 0, goal, view_radius=stream.view_radius()
            )
            obs, _, term, trunc, _ = env.step(np.array([agent.act(obs)], np.float32))
            done, frames = term or trunc, frames + 1
        assert frames > 5


def _reference_egomap(labels: np.ndarray, pose, crop_m: float, size: int) -> np.ndarray:
    """egomap's rule in numpy: per pixel centre, the top label of the 2 x 2 cells around it."""
    m, cell = labels.shape[0], 0.05
    x, y, yaw = pose
    k = crop_m / size / cell
    c, s = math.cos(yaw), math.sin(yaw)
    gc_u, gr_u, gc_v, gr_v = s * k, -c * k, -c * k, -s * k
    gc0 = x / cell + m // 2 - size * 0.5 * (gc_u + gc_v)
    gr0 = y / cell + m // 2 - size * 0.5 * (gr_u + gr_v)
    v, u = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    gc = gc0 + u * gc_u + v * gc_v - 0.5
    gr = gr0 + u * gr_u + v * gr_v - 0.5
    best = np.zeros((size, size), np.uint8)
    valid = (gc >= -1.0) & (gr >= -1.0)
    col0 = np.where(valid, (gc + 1.0).astype(np.int64) - 1, -10)
    row0 = np.where(valid, (gr + 1.0).astype(np.int64) - 1, -10)
    for dr in (0, 1):
        for dc in (0, 1):
            r, cc = row0 + dr, col0 + dc
            ok = valid & (r >= 0) & (r < m) & (cc >= 0) & (cc < m)
            best[ok] = np.maximum(best[ok], labels[r[ok], cc[ok]])
    img = PALETTE[best]
    img[arrow_mask(size)] = AGENT_COLOR
    return img


def test_egomap_fast_path_equals_the_rule_inside_and_at_the_map_edge():
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 19, size=(96, 96)).astype(np.uint8)
    renderer = EgoMapRenderer(crop_m=8.0, size=128)  # 1.25 cells per pixel: one sample per pixel
    for pose in [(0.0, 0.0, 0.3), (2.1, -1.7, 2.9), (2.3, 2.35, -1.2), (-2.5, 0.4, 0.0), (9.0, 9.0, 1.0)]:
        np.testing.assert_array_equal(
            renderer.render_labels(labels, np.array(pose)), _reference_egomap(labels, pose, 8.0, 128)
        )


def _reference_recent_moves(t, n):
    """describe.recent_moves before it read the runs from the end."""
    from lerobot_muvla.mapping.describe import segment_text

    phrases = [p for p in (segment_text(k, v) for k, v in t.segments) if p is not None]
    return ", ".join(phrases[-n:]) if phrases else "did not move"


def _reference_actions_text(actions, max_runs):
    """describe.actions_text before it read the last runs from the end."""
    from lerobot_muvla.mapping.describe import ACTION_WORDS, action_runs, count_phrase, number

    runs = action_runs(actions)
    if not runs:
        return "Actions: none yet."
    shown = runs[-max_runs:]
    body = ", ".join(f"{ACTION_WORDS[a]} ({number(n)})" for a, n in shown)
    earlier = sum(n for _, n in runs[: len(runs) - len(shown)])
    if earlier:
        body = f"{count_phrase(earlier, 'earlier action', 'earlier actions')}, then {body}"
    return f"Actions: {body}."


def _reference_summarize_trajectory(poses: np.ndarray) -> TrajectoryFact:
    """Runs of forward motion and of turning over the whole pose sequence at once."""
    poses = np.asarray(poses, np.float64).reshape(-1, 3)
    segments: list[list] = []
    total = 0.0
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        step = math.hypot(b[0] - a[0], b[1] - a[1])
        turn = math.degrees(math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2])))
        if step > 1e-3:
            total += step
            if segments and segments[-1][0] == "forward":
                segments[-1][1] += step
            else:
                segments.append(["forward", step])
        if abs(turn) > 1e-3:
            if segments and segments[-1][0] == "turn":
                segments[-1][1] += turn
            else:
                segments.append(["turn", turn])
    start_d, start_dir = 0.0, "ahead"
    if len(poses):
        x, y, yaw = poses[-1]
        sx, sy = poses[0][0] - x, poses[0][1] - y
        start_d = math.hypot(sx, sy)
        start_dir = direction_of(math.atan2(sy, sx) - yaw) if start_d > 1e-6 else "ahead"
    return TrajectoryFact(
        steps=max(len(poses) - 1, 0),
        distance_m=round(total, 3),
        segments=tuple((k, round(v, 3)) for k, v in segments),
        start_distance_m=round(start_d, 3),
        start_direction=start_dir,
    )


def _reference_find_objects(semantic_map, pose, cell_size, bounds) -> list[tuple[str, float, float]]:
    """find_objects as a full scan: every category channel of the window, labelled whole, the
    nearest cell of each component picked by a stable lexsort."""
    m = semantic_map.shape[1]
    r0, r1, c0, c1 = bounds
    x, y, yaw = (float(v) for v in pose)
    kernel = np.ones((2 * MERGE_RADIUS_CELLS + 1,) * 2, np.uint8)
    found = []
    for c, name in enumerate(CATEGORIES):
        window = semantic_map[CH_CATEGORY0 + c, r0:r1, c0:c1] > 0
        if not window.any():
            continue
        _, comp = cv2.connectedComponents(cv2.dilate(window.astype(np.uint8), kernel), connectivity=8)
        rows, cols = np.nonzero(window)
        ids = comp[rows, cols]
        px = (cols + c0 - m // 2 + 0.5) * cell_size - x
        py = (rows + r0 - m // 2 + 0.5) * cell_size - y
        dist = np.hypot(px, py)
        order = np.lexsort((dist, ids))
        for i in order[np.flatnonzero(np.r_[True, ids[order][1:] != ids[order][:-1]])]:
            bearing = math.atan2(py[i], px[i]) - yaw
            found.append((name, float(dist[i]), math.atan2(math.sin(bearing), math.cos(bearing))))
    return found


def test_find_objects_equals_the_full_scan_on_episode_maps():
    """find_objects (category cells from the label layer, each category labelled in its own box,
    components cached between frames) finds what a scan of every channel of the window finds."""
    env, stream = _env(60), MapStream()
    agent = make_agent("oracle")
    rng = np.random.default_rng(5)
    frames = with_objects = 0
    for slot in (0, 1):
        obs, _ = env.reset(options={"episode_index": slot})
        agent.reset(env.sim)
        stream.reset()
        cache: dict = {}
        done = False
        while not done:
            stream.update(obs["depth"], obs["semantic"], obs["agent_pos"])
            mapper = stream.mapper
            pose, bounds = mapper.trajectory(0)[-1], mapper.bounds(0)
            expected = _reference_find_objects(mapper.map[0], pose, mapper.cell_size, bounds)
            for labels, kept in ((mapper.labels[0], cache), (None, None)):
                assert find_objects(mapper.map[0], pose, mapper.cell_size, bounds, labels, kept) == expected
            frames, with_objects = frames + 1, with_objects + bool(expected)
            action = agent.act(obs) if rng.random() < 0.8 else int(rng.integers(1, 4))
            obs, _, term, trunc, _ = env.step(np.array([action], np.float32))
            done = term or trunc
    assert frames > 40 and with_objects > 20


def test_text_fast_paths_equal_the_full_scans():
    """recent_moves and actions_text read only the end of the history, the trajectory summary is
    fed pose by pose; the texts stay the same."""
    from lerobot_muvla.mapping.describe import actions_text, recent_moves

    rng = np.random.default_rng(11)
    for trial in range(300):
        n = int(rng.integers(0, 120))
        # Runs of repeated actions (as agents act), sometimes a single action id, numpy ints or a tuple.
        ids = np.repeat(rng.integers(0, 4, size=n), rng.integers(1, 6, size=n))[: int(rng.integers(0, 400))]
        if trial % 7 == 0:
            ids = np.zeros(len(ids), np.int64) + int(rng.integers(0, 4))
        actions = ids if trial % 3 == 0 else (tuple(ids.tolist()) if trial % 3 == 1 else ids.tolist())
        for max_runs in (16, 1, 3, 0, -2, 500):
            assert actions_text(actions, max_runs) == _reference_actions_text(actions, max_runs)
        # A pose history with forward runs, turns of every size (some too small to mention) and stays.
        steps = rng.choice([0.0, 0.25, 0.0005], size=len(ids), p=[0.3, 0.6, 0.1])
        turns = rng.choice([0.0, math.radians(30), -math.radians(30), math.radians(10), 1e-4], size=len(ids))
        yaw = np.cumsum(turns) + rng.uniform(-3, 3)
        poses = np.stack([np.cumsum(steps * np.cos(yaw)), np.cumsum(steps * np.sin(yaw)), yaw], 1)
        summary = TrajectorySummary()
        for i, pose in enumerate(poses):
            summary.add(pose)
            if i % 17 == 0 or i == len(poses) - 1:
                t = summary.fact()
                assert t == _reference_summarize_trajectory(poses[: i + 1])
                assert t == summarize_trajectory(poses[: i + 1])
                for k in (4, 1, 2, 0, -1, 50):
                    assert recent_moves(t, k) == _reference_recent_moves(t, k)
    for bad in ([0, 1, 7, "x"], [1, "x", 9], [2, 2, 4]):
        with pytest.raises(ValueError) as ours:
            actions_text(bad)
        with pytest.raises(ValueError) as theirs:
            _reference_actions_text(bad, 16)
        assert str(ours.value) == str(theirs.value)
    assert actions_text(iter([1, 1, 2])) == _reference_actions_text([1, 1, 2], 16)
