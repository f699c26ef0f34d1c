"""The gym env: gymnasium's checker, Habitat's action rules, and LeRobot's vector envs and rollout."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from lerobot_muvla.envs import GYM_ID
from lerobot_muvla.envs.objectnav_config import ObjectNavEnvConfig
from lerobot_muvla.envs.objectnav_env import ObjectNavEnv, action_to_id
from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file, save_episodes


@pytest.fixture(scope="module")
def episodes():
    return load_episodes(pinned_episode_file("val"))[:6]


@pytest.fixture(scope="module")
def episode_file(episodes, tmp_path_factory):
    path = tmp_path_factory.mktemp("eps") / "few.json.gz"
    save_episodes(path, episodes)
    return str(path)


def test_gymnasium_check_env(episodes):
    env = ObjectNavEnv(episodes=episodes)
    check_env(env, skip_render_check=False)


def test_observation_keys_and_task(episodes):
    env = ObjectNavEnv(episodes=episodes)
    obs, info = env.reset(seed=1)
    assert set(obs) == {"pixels", "depth", "semantic", "agent_pos"}
    assert obs["pixels"]["rgb"].shape == (128, 128, 3) and obs["pixels"]["rgb"].dtype == np.uint8
    assert obs["depth"].dtype == np.float32 and obs["semantic"].dtype == np.uint8
    np.testing.assert_array_equal(obs["agent_pos"], [0.0, 0.0, 0.0])
    assert env.task_description() == f"Find a {episodes[1].goal.replace('_', ' ')}."
    assert set(info) >= {"is_success", "spl", "soft_spl", "distance_to_goal"}
    assert info["distance_to_goal"] == pytest.approx(episodes[1].geodesic_distance, abs=1e-3)
    frame = env.render()
    assert frame.shape == (256, 512, 3) and frame.dtype == np.uint8
    # Same frame shape in every house (lerobot-eval stacks frames of sub-envs in different houses).
    several_houses = load_episodes(pinned_episode_file("val"))[::50][:5]
    assert len({e.house_seed for e in several_houses}) == 5
    env = ObjectNavEnv(episodes=several_houses)
    shapes = set()
    for seed in range(len(several_houses)):
        env.reset(seed=seed)
        shapes.add(env.render().shape)
    assert shapes == {(256, 512, 3)}


def test_reset_seed_selects_episode_and_is_deterministic(episodes):
    a, b = ObjectNavEnv(episodes=episodes), ObjectNavEnv(episodes=episodes)
    oa, _ = a.reset(seed=len(episodes) + 2)
    ob, _ = b.reset(seed=2)
    assert a.episode == b.episode == episodes[2]
    for _ in range(5):
        oa, *_ = a.step(1)
        ob, *_ = b.step(np.array([1.0], np.float32))
    np.testing.assert_array_equal(oa["pixels"]["rgb"], ob["pixels"]["rgb"])
    np.testing.assert_array_equal(oa["depth"], ob["depth"])
    # Without a seed, reset moves on to the next episode.
    a.reset()
    assert a.episode == episodes[3]


@pytest.mark.parametrize(
    "bad", [np.array([np.nan]), np.array([4.0]), np.array([-0.6]), 7, np.array([1.0, 2.0])]
)
def test_bad_actions_rejected(episodes, bad):
    env = ObjectNavEnv(episodes=episodes)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_float_actions_holding_an_id_map_to_it():
    assert action_to_id(np.array([2.0], np.float32)) == 2
    assert action_to_id(np.array([[1.0]])) == 1
    assert action_to_id(3) == 3


def test_stop_terminates_and_step_limit_truncates(episodes):
    env = ObjectNavEnv(episodes=episodes, max_episode_steps=4)
    env.reset(seed=0)
    _, _, term, trunc, info = env.step(0)
    assert term and not trunc and info["is_success"] is False  # start is >= 1 m from the goal
    env.reset(seed=0)
    for _ in range(3):
        assert env.step(2)[3] is False
    _, _, term, trunc, _ = env.step(2)
    assert trunc and not term


@pytest.mark.parametrize("use_async", [False, pytest.param(True, marks=pytest.mark.slow)])  # async: ~8 s
def test_lerobot_builds_vector_envs(episode_file, use_async):
    cfg = ObjectNavEnvConfig(episode_file=episode_file)
    assert cfg.gym_id == GYM_ID and GYM_ID in gym.registry
    envs = cfg.create_envs(n_envs=2, use_async_envs=use_async)
    vec = envs["objectnav"][0]
    try:
        expected = gym.vector.AsyncVectorEnv if use_async else gym.vector.SyncVectorEnv
        assert isinstance(vec, expected)
        obs, _ = vec.reset(seed=[0, 1])
        assert obs["pixels"]["rgb"].shape == (2, 128, 128, 3)
        obs, reward, term, trunc, info = vec.step(np.array([[1.0], [2.0]], np.float32))
        assert reward.shape == (2,) and info["distance_to_goal"].shape == (2,)
        assert list(vec.call("task_description"))[0].startswith("Find a")
    finally:
        vec.close()


def _turn_then_stop_policy():
    """A scripted PreTrainedPolicy: three left turns, then STOP (never succeeds: starts are >= 1 m
    away). eval_policy insists on the PreTrainedPolicy type; the scripted policy needs no config."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.pretrained import PreTrainedPolicy

    class TurnThenStop(PreTrainedPolicy):
        config_class = PreTrainedConfig
        name = "turn_then_stop"

        def __init__(self):
            torch.nn.Module.__init__(self)
            self.anchor = torch.nn.Parameter(torch.zeros(1))  # eval reads the device off a parameter
            self.t = 0

        def reset(self):
            self.t = 0

        def select_action(self, batch, **kwargs):
            self.t += 1
            b = batch["observation.state"].shape[0]
            return torch.full((b, 1), 2.0 if self.t <= 3 else 0.0)

        def get_optim_params(self):
            return self.parameters()

        def forward(self, batch):
            raise NotImplementedError("scripted policy: nothing to train")

        def predict_action_chunk(self, batch, **kwargs):
            return self.select_action(batch)[:, None]

    return TurnThenStop()


def test_lerobot_eval_policy_runs_on_objectnav(episode_file, tmp_path):
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
    from lerobot.scripts.lerobot_eval import eval_policy

    cfg = ObjectNavEnvConfig(episode_file=episode_file)
    env_pre, env_post = cfg.get_env_processors()
    vec = cfg.create_envs(n_envs=2)["objectnav"][0]
    pre = PolicyProcessorPipeline(steps=[])
    post = PolicyProcessorPipeline(
        steps=[], to_transition=policy_action_to_transition, to_output=transition_to_policy_action
    )
    try:
        info = eval_policy(
            vec,
            _turn_then_stop_policy(),
            env_pre,
            env_post,
            pre,
            post,
            n_episodes=4,
            max_episodes_rendered=1,
            videos_dir=tmp_path,
            start_seed=0,
        )
    finally:
        vec.close()
    assert info["aggregated"]["pc_success"] == 0.0
    assert len(info["per_episode"]) == 4
    # Three turns then STOP: slack reward only, no progress, no success bonus.
    for e in info["per_episode"]:
        assert math.isclose(e["sum_reward"], 4 * -0.01, abs_tol=1e-5) and not e["success"]
    assert list(tmp_path.rglob("*.mp4"))
