"""Rewards, RTG, stop augmentation, the mix and the noise wrappers: numbers computed by hand."""

import math

import numpy as np
import pytest

from lerobot_muvla.data.augment import plan_stop_augmentation
from lerobot_muvla.data.plan import shard_indices, source_for
from lerobot_muvla.data.rewards import episode_rewards, progress, raw_reward, rtg, turn_counts, zscore
from lerobot_muvla.data.sources import NoisyAgent, parse_mix, parse_source

# T = 6 actions, d_0..d_6.
D = np.array([5.0, 4.75, 4.75, 4.5, 4.25, 4.25, 4.0])
A = np.array([2, 1, 1, 3, 1, 1])
a = math.sqrt(1.5)


def test_progress_uses_the_final_distance_in_the_last_four_steps():
    # d_t - d_min(t+4, T): 5-4.25, 4.75-4.25, 4.75-4.0, 4.5-4.0, 4.25-4.0, 4.25-4.0
    np.testing.assert_allclose(progress(D, 4), [0.75, 0.5, 0.75, 0.5, 0.25, 0.25])
    np.testing.assert_allclose(progress(D, 1), [0.25, 0.0, 0.25, 0.25, 0.0, 0.25])


def test_paper_reward_zscored_by_hand():
    # raw mean 0.5, population std sqrt(0.25/6) -> R = [a, 0, a, 0, -a, -a] with a = sqrt(1.5)
    r = episode_rewards(D, A)
    np.testing.assert_allclose(r["progress4"], [a, 0, a, 0, -a, -a], rtol=1e-6)
    assert abs(r["progress4"].mean()) < 1e-6 and abs(r["progress4"].std() - 1) < 1e-6


def test_rtg_by_hand():
    # K = 4, gamma = 0.5 on R = [a, 0, a, 0, -a, -a]; terms past the end are 0
    r = np.array([a, 0, a, 0, -a, -a])
    want = np.array([1.25, 0.375, 0.625, -0.75, -1.5, -1.0]) * a
    np.testing.assert_allclose(rtg(r, 4, 0.5), want, rtol=1e-6)
    np.testing.assert_allclose(rtg(r[:2], 4, 0.5), [a, 0.0], rtol=1e-6)  # shorter than K


def test_instant_and_turning_variants_by_hand():
    r = episode_rewards(D, A)
    s, h = math.sqrt(0.5), math.sqrt(2)
    np.testing.assert_allclose(r["instant"], [s, -h, s, s, -h, s], rtol=1e-5)
    np.testing.assert_allclose(turn_counts(A, 4), [2, 1, 1, 1, 0, 0])
    np.testing.assert_allclose(raw_reward("turning", D, A), [0.25, 0.25, 0.5, 0.25, 0.25, 0.25])
    q = 1 / math.sqrt(5)
    np.testing.assert_allclose(r["turning"], [-q, -q, math.sqrt(5), -q, -q, -q], rtol=1e-5)


def test_zero_sigma_gives_zero_rewards():
    for d in ([3.0, 3.0, 3.0], [2.0, 1.75]):
        acts = np.ones(len(d) - 1, int)
        for v in episode_rewards(np.array(d), acts).values():
            np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(zscore(np.array([0.1, 0.1 + 1e-9])), 0.0)


def test_zscore_is_per_episode():
    rng = np.random.default_rng(0)
    for _ in range(5):
        raw = rng.normal(3.0, 2.0, size=int(rng.integers(5, 50)))
        z = zscore(raw)
        assert abs(z.mean()) < 1e-9 and abs(z.std() - 1) < 1e-9


def test_reward_input_errors():
    with pytest.raises(ValueError, match="finite"):
        progress(np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="T actions"):
        raw_reward("progress4", D, A[:3])
    with pytest.raises(ValueError, match="unknown reward"):
        raw_reward("exp", D, A)


def test_stop_augmentation_reaches_the_target():
    # N = 78, S = 1, C = 1, W = 4: k = ceil((7.8 - 1) / (1 - 0.4)) = 12; share 13 / 126
    plan = plan_stop_augmentation([18, 30, 30], [True, False, False], [True, False, False], 0.10, 4)
    assert plan.copies == 12 and plan.reachable
    assert plan.frames_after == 78 + 48 and plan.stop_frames_after == 13
    assert plan.share_after >= 0.10 and (1 + 11) / (78 + 44) < 0.10  # 11 copies would fall short
    # 7-frame clips: 3 history-only frames each, 4 trained; the share counts trained frames
    seven = plan_stop_augmentation([18, 30, 30], [True, False, False], [True, False, False], 0.10, 7)
    assert seven.copies == 12 and seven.frames_after == 78 + 84 and seven.trained_frames_after == 78 + 48
    assert seven.history_only_frames == 36 and seven.share_after == 13 / 126
    assert seven.to_dict()["history_only_frames"] == 36
    none = plan_stop_augmentation([10], [True], [True], 0.05)
    assert none.copies == 0  # 1/10 already above 5 %
    cap = plan_stop_augmentation([50], [True], [True], 0.30, clip_frames=4, max_copies=7)
    assert not cap.reachable and cap.copies == 7  # a clip is 1/4 STOP: 30 % is out of reach


def test_mix_parsing_and_errors():
    mix = parse_mix("oracle=2,fbe+eps:0.1+trunc=1,l3mvn+missed=1")
    assert [s.name for s, _ in mix] == ["oracle", "fbe+eps:0.1+trunc", "l3mvn+missed"]
    assert [w for _, w in mix] == [0.5, 0.25, 0.25]
    for bad, msg in [
        ("robot=1", "unknown agent"),
        ("oracle", "needs a weight"),
        ("oracle+eps=1", "eps needs"),
        ("oracle+fog=1", "unknown noise"),
        ("oracle=-1", "positive"),
        ("oracle=1,oracle=2", "twice"),
    ]:
        with pytest.raises(ValueError, match=msg):
            parse_mix(bad)


def test_source_shares_follow_the_weights_for_every_prefix():
    mix = parse_mix("oracle=0.2,fbe=0.3,l3mvn=0.5")
    names = [source_for(i, 3, mix).agent for i in range(1000)]
    for n in (50, 200, 1000):
        for agent, w in (("oracle", 0.2), ("fbe", 0.3), ("l3mvn", 0.5)):
            assert abs(names[:n].count(agent) - w * n) <= 3, (n, agent)


def test_shards_partition_by_house():
    parts = [shard_indices(23, s, 3, 4) for s in range(3)]
    assert sorted(i for p in parts for i in p) == list(range(23))
    for s, p in enumerate(parts):
        assert all((i // 4) % 3 == s for i in p)


class _Sim:
    def __init__(self):
        self.distance_to_goal, self.start_distance = 5.0, 4.0


class _Base:
    name = "scripted"

    def __init__(self, actions):
        self.actions, self.last_action = list(actions), None

    def reset(self, sim):
        self.i = 0

    def act(self, obs):
        self.i += 1
        return self.actions[min(self.i - 1, len(self.actions) - 1)]


def test_noise_missed_stop_and_eps_and_budget():
    agent = NoisyAgent(_Base([1, 0]), parse_source("oracle+missed").noises)
    agent.reset(_Sim(), np.random.default_rng(0))
    k = agent.miss_window
    out = [agent.act({}) for _ in range(k + 2)]
    assert out[0] == 1 and 0 not in out[1 : k + 1] and out[k + 1] == 0  # k STOPs suppressed, then one passes
    assert agent.events["suppressed_stops"] == k and agent.base.last_action == 0

    eps = NoisyAgent(_Base([1] * 50), parse_source("oracle+eps:1").noises)
    eps.reset(_Sim(), np.random.default_rng(1))
    acts = [eps.act({}) for _ in range(50)]
    assert set(acts) <= {1, 2, 3} and len(set(acts)) == 3 and eps.events["random_actions"] == 50
    assert eps.base.last_action == acts[-1]  # the explorer is told what was executed

    trunc = NoisyAgent(_Base([1]), parse_source("oracle+trunc:0.5").noises)
    trunc.reset(_Sim(), np.random.default_rng(0))
    assert trunc.budget == round(0.5 * (4.0 / 0.25 + 12))


def test_noise_premature_stop():
    sim = _Sim()
    agent = NoisyAgent(_Base([1] * 20), parse_source("oracle+premature").noises)
    agent.reset(sim, np.random.default_rng(0))
    assert 1.0 <= agent.stop_radius <= 3.0
    assert agent.act({}) == 1
    sim.distance_to_goal = agent.stop_radius - 0.01
    assert agent.act({}) == 0 and agent.events["premature_stop"] == 1
