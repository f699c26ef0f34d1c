"""The navigator's options: the goal marked in the map image, E_map trained by the action loss,
and on-policy (DAgger) episodes driven by another agent and labelled by the demonstrator."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_muvla.constants import GOAL_CATEGORIES, goal_from_task, task_description
from lerobot_muvla.data.mapstream import MapConfig, MapStream
from lerobot_muvla.mapping import EgoMapRenderer
from lerobot_muvla.mapping.palette import CATEGORY_COLORS, GOAL_COLOR, PALETTE
from tests.test_mapping_egomap import map_with_object


def _has(img, colour) -> int:
    return int(np.all(img == np.array(colour, np.uint8), axis=-1).sum())


def test_goal_colour_is_not_in_the_palette():
    assert not any(tuple(int(v) for v in c) == GOAL_COLOR for c in PALETTE)


@pytest.mark.parametrize("goal", GOAL_CATEGORIES)
def test_task_and_goal_round_trip(goal):
    assert goal_from_task(task_description(goal)) == goal


@pytest.mark.parametrize("task", ["Find a unicorn.", "find a chair", "Go to the chair.", ""])
def test_goal_from_task_names_the_bad_instruction(task):
    with pytest.raises(ValueError, match="names no goal category"):
        goal_from_task(task)


def test_goal_category_drawn_in_goal_colour_only_when_it_is_the_goal():
    pose = (0.0, 0.0, 0.3)
    grid = map_with_object(pose, 2.0, 0.0, "chair")
    ego = EgoMapRenderer()
    plain = ego.render_map(grid, pose)
    assert _has(plain, CATEGORY_COLORS["chair"]) > 0 and _has(plain, GOAL_COLOR) == 0
    from lerobot_muvla.mapping.projection import label_layer

    labels = label_layer(grid, np.zeros(grid.shape[1:], np.uint8))
    marked = ego.render_labels(labels, np.asarray(pose), goal="chair")
    assert _has(marked, GOAL_COLOR) == _has(plain, CATEGORY_COLORS["chair"])
    assert _has(marked, CATEGORY_COLORS["chair"]) == 0
    other = ego.render_labels(labels, np.asarray(pose), goal="bed")  # the chair is not the goal
    assert np.array_equal(other, plain)
    assert np.array_equal(ego.palette, PALETTE)  # the renderer's own palette is never changed
    with pytest.raises(ValueError, match="unknown goal category 'unicorn'"):
        ego.render_labels(labels, np.asarray(pose), goal="unicorn")


def _frames(n_steps=6):
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    env = ObjectNavEnv(episodes=load_episodes(pinned_episode_file("val"))[:1])
    obs, _ = env.reset(seed=0)
    frames = [obs]
    for action in [2] * n_steps:
        obs, *_ = env.step(action)
        frames.append(obs)
    return env, frames


def test_mapstream_marks_the_goal_and_refuses_a_missing_one():
    env, frames = _frames()
    goal = env.sim.episode.goal
    plain, marked = MapStream(MapConfig()), MapStream(MapConfig(mark_goal=True))
    with pytest.raises(RuntimeError, match="mark_goal is set but env"):
        marked.update(frames[0]["depth"][None], frames[0]["semantic"][None], frames[0]["agent_pos"][None])
    marked.reset()
    marked.set_goal(0, goal)
    for obs in frames:
        args = (obs["depth"][None], obs["semantic"][None], obs["agent_pos"][None])
        a, b = plain.update(*args)[0], marked.update(*args)[0]
    goal_pixels = np.all(b == np.array(GOAL_COLOR, np.uint8), axis=-1)
    # Every other pixel is the same; goal pixels are where the plain image shows the goal's colour.
    assert np.array_equal(a[~goal_pixels], b[~goal_pixels])
    assert np.array_equal(goal_pixels, np.all(a == np.array(CATEGORY_COLORS[goal], np.uint8), axis=-1))
    marked.reset()
    assert marked.goals == [None]


def test_online_map_reads_the_goal_from_the_task():
    """The online map is the data pipeline's, the goal marked and the horizon ring drawn as the
    policy's map settings say."""
    from lerobot.envs.utils import preprocess_observation

    from lerobot_muvla.configuration_muvla import MAP_KEY
    from lerobot_muvla.mapping.egomap import HORIZON_EMPTY_COLOR, HORIZON_GOAL_COLOR
    from lerobot_muvla.modeling_muvla import MUVLAPolicy
    from lerobot_muvla.processor_muvla import make_muvla_pre_post_processors
    from tests.test_policy import tiny_config

    ring_colors = {HORIZON_EMPTY_COLOR, HORIZON_GOAL_COLOR} | {(0, g, 0) for g in range(80, 256)}
    env, frames = _frames(3)
    cfg = tiny_config(map_mark_goal=True, map_horizon_px=4)
    MUVLAPolicy(cfg).reset()
    pre, _ = make_muvla_pre_post_processors(cfg)
    stream = MapStream(MapConfig.from_dict(cfg.map_settings()))
    stream.set_goal(0, env.sim.episode.goal)
    for obs in frames:
        batched = {
            k: ({kk: vv[None] for kk, vv in v.items()} if isinstance(v, dict) else v[None])
            for k, v in obs.items()
        }
        o = preprocess_observation(batched)
        o["task"] = [env.task_description()]
        got = pre(o)[MAP_KEY][0]
        ref = stream.update(obs["depth"][None], obs["semantic"][None], obs["agent_pos"][None])[0]
        assert torch.equal(got, torch.from_numpy(ref).permute(2, 0, 1).float() / 255.0)
    assert {tuple(c) for c in ref[0, :].tolist()} <= ring_colors  # the top row is the ring
    o = preprocess_observation(
        {
            k: ({kk: vv[None] for kk, vv in v.items()} if isinstance(v, dict) else v[None])
            for k, v in frames[0].items()
        }
    )
    with pytest.raises(KeyError, match="no 'task'"):
        pre(o)


def test_train_map_encoder_makes_e_map_train_in_stage_2():
    from tests.test_policy import tiny_policy, train_batch

    frozen, trained = tiny_policy(), tiny_policy(train_map_encoder=True)
    assert not any(p.requires_grad for p in frozen.model.map_encoder.parameters())
    assert all(p.requires_grad for p in trained.model.map_encoder.parameters())
    before = {k: v.clone() for k, v in trained.model.map_encoder.state_dict().items()}
    opt = torch.optim.AdamW(trained.get_optim_params(), lr=1e-3)
    trained.train()
    loss, _ = trained.forward(train_batch())
    loss.backward()
    assert all(p.grad is not None for p in trained.model.map_encoder.parameters())
    opt.step()
    after = trained.model.map_encoder.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


class _TurnLeft:
    """A driver that always turns left and records what it saw."""

    name = "turn_left"

    def __init__(self):
        self.seen = 0

    def reset(self, sim):
        self.seen = 0

    def act(self, obs):
        self.seen += 1
        return 2


@pytest.mark.parametrize("beta", [0.0, 1.0])
def test_driven_episode_is_labelled_by_the_demonstrator(beta):
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.data.episode_runner import run_episode
    from lerobot_muvla.data.plan import house_episodes
    from lerobot_muvla.data.sources import NoisyAgent, Source
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv

    env = ObjectNavEnv(episodes=house_episodes(0, 0, 1, 0), max_episode_steps=40)
    stream = MapStream(MapConfig(mark_goal=True))
    driver = _TurnLeft()
    agent = NoisyAgent(make_agent("fbe"), ())
    traj = run_episode(env, 0, agent, stream, 0, Source("fbe"), 0, driver=driver, beta=beta)
    executed = traj.meta["executed_actions"]
    assert traj.meta["driver"] == {"name": "turn_left", "beta": beta}
    assert len(executed) == len(traj) == driver.seen
    if beta == 0.0:
        assert set(executed) == {2}  # the driver drove every step...
        assert len(set(traj.action.tolist())) > 1  # ...and the labels are the demonstrator's own
        assert 1 in traj.action.tolist()
        # Turning in place: the pose never moves, only the heading.
        assert np.allclose(traj.state[:, :2], traj.state[0, :2])
    else:
        assert executed == traj.action.tolist()


class _AlwaysStop(_TurnLeft):
    name = "always_stop"

    def act(self, obs):
        self.seen += 1
        return 0


def test_a_drivers_wrong_stop_is_labelled_not_executed():
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.data.episode_runner import run_episode
    from lerobot_muvla.data.plan import house_episodes
    from lerobot_muvla.data.sources import NoisyAgent, Source
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv

    env = ObjectNavEnv(episodes=house_episodes(0, 0, 1, 0), max_episode_steps=30)
    agent = NoisyAgent(make_agent("fbe"), ())
    traj = run_episode(env, 0, agent, MapStream(MapConfig()), 0, Source("fbe"), 0, driver=_AlwaysStop())
    # The driver stops every step; the demonstrator's moves are executed until it stops itself.
    assert len(traj) > 1 and traj.meta["executed_actions"] == traj.action.tolist()
    assert 0 not in traj.action.tolist()[:-1]


def test_driven_episodes_build_stage_2_but_not_stage_3(tmp_path):
    from lerobot_muvla.data.fixture import collect_fixture
    from lerobot_muvla.data.stages import BuildConfig, build_stages
    from lerobot_muvla.data.trajectory import list_trajectories, load_trajectory, save_trajectory

    traj = collect_fixture(tmp_path / "traj", n_episodes=1, max_steps=10)
    path = next(iter(list_trajectories(traj).values()))
    t = load_trajectory(path)
    t.meta["driver"] = {"name": "policy:muvla", "beta": 0.0}
    path.unlink()
    save_trajectory(traj, t)
    with pytest.raises(ValueError, match="driven by a policy"):
        build_stages(
            BuildConfig(
                trajectories=[str(traj)], out=str(tmp_path / "out"), stages=("stage3",), progress=False
            )
        )
    assert not (tmp_path / "out" / "stage3").exists()
