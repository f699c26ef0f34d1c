"""The map-based agents (FBE, L3MVN-style) in the simulator: hand-made houses with known geometry,
collision recovery, determinism, and a few real generated episodes."""

import math

import numpy as np
import pytest

from lerobot_muvla.agents import AGENT_NAMES, make_agent
from lerobot_muvla.agents.explorer import ExplorerAgent
from lerobot_muvla.constants import (
    ACTION_MOVE_FORWARD,
    ACTION_STOP,
    ACTION_TURN_LEFT,
    ACTION_TURN_RIGHT,
    CATEGORY_INDEX,
)
from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
from lerobot_muvla.sim.episodes import Episode, sample_house_episodes, split_seed
from lerobot_muvla.sim.navigation import NavGrid
from lerobot_muvla.sim.scene import STRUCTURE, House
from lerobot_muvla.sim.simulator import ObjectNavSimulator
from lerobot_muvla.sim.world import World
from tests.scenes import open_room, wall_room


def _play(agent, house, x, y, yaw, goal="chair"):
    """Run one episode in a hand-made house; returns (metrics row, actions, simulator)."""
    episode = Episode("t_0", -1, "test", goal, x, y, yaw, 0.0)
    return _run(agent, episode, World(house=house, nav=NavGrid(house)))


def _run(agent, episode, world):
    """Play an episode to its end in a world; returns (metrics row, actions, simulator)."""
    sim = ObjectNavSimulator()
    sim.reset(episode, world=world)
    agent.reset(sim)
    actions = []
    while not sim.done:
        rgb, depth, semantic = sim.render()
        obs = {"pixels": {"rgb": rgb}, "depth": depth, "semantic": semantic, "agent_pos": sim.gps_compass()}
        actions.append(agent.act(obs))
        sim.step(actions[-1])
    return sim.episode_row(), actions, sim


def _with_low_barrier(house: House) -> House:
    """A 15 cm high bar across the room at x = 4 (y 1.6..4.4): below the map's obstacle band
    (25 cm+) and below the camera's view when close, so only collisions reveal it."""
    bar = np.array([[3.9, 1.6, 0.0, 4.1, 4.4, 0.15]], np.float32)
    return House(
        house.seed, house.style, house.width, house.depth, house.wall_height, house.rooms,
        np.concatenate([house.boxes, bar]), np.append(house.box_category, STRUCTURE).astype(np.int16),
        np.append(house.box_instance, 0).astype(np.int32),
        np.concatenate([house.box_color, [[90, 90, 90]]]).astype(np.uint8),
    )  # fmt: skip


def test_registry_and_eval_cli_know_the_agents():
    from lerobot_muvla.agents.registry import agent_class
    from lerobot_muvla.eval.cli import build_parser

    assert isinstance(make_agent("fbe"), ExplorerAgent)
    assert make_agent("l3mvn").name == "l3mvn"
    for name in AGENT_NAMES:  # every entry points at a class of that name (built lazily: no fitting here)
        assert agent_class(name).name == name
    assert {"random", "fbe", "l3mvn", "oracle"} <= set(AGENT_NAMES)
    agent_flag = next(a for a in build_parser()._actions if a.dest == "agent")
    assert tuple(agent_flag.choices) == AGENT_NAMES
    with pytest.raises(ValueError, match="unknown agent 'nope'"):
        make_agent("nope")
    with pytest.raises(ValueError, match="unknown FBEAgent option 'nope'"):
        make_agent("fbe", nope=1)


def test_fbe_turns_around_finds_the_chair_and_stops_within_reach():
    # Start facing away from the chair (7, 3): the initial look-around must find it.
    row, actions, sim = _play(make_agent("fbe"), open_room(), 1.5, 3.0, math.pi)
    assert row["success"] == 1.0 and actions[-1] == ACTION_STOP
    assert row["num_steps"] < 40
    # A straight drive: the path is within 0.5 m of the geodesic start distance (4.3 m).
    assert row["path_length"] == pytest.approx(row["geodesic_distance"], abs=0.5)
    assert row["spl"] > 0.85


def test_fbe_explores_around_a_wall():
    # The chair at (6, 1) is behind the wall at x = 4 (gap at the top): explore, then approach.
    row, _, _ = _play(make_agent("fbe"), wall_room(), 2.0, 1.0, 0.0)
    assert row["success"] == 1.0
    assert row["geodesic_distance"] > 6.0
    assert row["path_length"] < 1.6 * row["geodesic_distance"]


def test_blocked_moves_are_detected_marked_and_avoided():
    agent = make_agent("fbe")
    row, actions, sim = _play(agent, _with_low_barrier(open_room()), 2.0, 3.0, 0.0)
    assert agent.stats["collisions"] >= 1  # the bar was only found by bumping into it
    assert agent.extra_obstacles.sum() > 0
    assert row["success"] == 1.0
    # After a blocked move the agent never repeats the same forward move from the same pose.
    poses = sim.trajectory
    blocked = [
        (round(poses[i][0], 3), round(poses[i][1], 3), round(poses[i][2], 3))
        for i, a in enumerate(actions[:-1])
        if a == ACTION_MOVE_FORWARD and poses[i][:2] == poses[i + 1][:2]
    ]
    assert len(blocked) == len(set(blocked))


def test_steering_skips_headings_blocked_from_this_pose():
    agent = make_agent("fbe")
    _play(agent, open_room(), 1.5, 3.0, 0.0)  # any episode: reset sets the turn angle
    turn = math.radians(30)
    # Target straight ahead (+x), heading 0 blocked: turn to the nearer free heading (left first on a tie).
    assert agent._steer_unblocked(0.0, 10.0, 0.0, [0.0]) == ACTION_TURN_LEFT
    # Target 20 deg to the right: -30 deg is nearer than +30 deg.
    dr, dc = math.sin(-math.radians(20)), math.cos(math.radians(20))
    assert agent._steer_unblocked(dr, dc, 0.0, [0.0]) == ACTION_TURN_RIGHT
    # Facing a free heading that is the best one left: move, even if the bearing is 30 deg off.
    assert agent._steer_unblocked(0.0, 10.0, -turn, [0.0]) == ACTION_MOVE_FORWARD
    # Not blocked: straight on.
    assert agent._steer_unblocked(0.0, 10.0, 0.0, [math.pi]) == ACTION_MOVE_FORWARD


def test_collision_marks_expire_and_failures_are_forgotten_before_giving_up():
    agent = make_agent("fbe", mark_ttl=50)
    _play(agent, open_room(), 1.5, 3.0, math.pi)  # no collision in this episode
    assert agent.stats["collisions"] == 0 and agent.stats["forgets"] == 0
    agent.close_stamp[:] = 0
    agent.steps, agent.last_action, agent.last_pose = 10, ACTION_MOVE_FORWARD, (1.0, 0.0, 0.0)
    agent._check_collision(1.0, 0.0, 0.0)  # the same pose after a forward move: blocked
    assert agent.extra_obstacles.sum() > 0 and agent.blocked_moves == [(1.0, 0.0, 0.0)]
    agent.steps = 10 + 49
    assert agent.extra_obstacles.sum() > 0
    agent.steps = 10 + 50
    assert agent.extra_obstacles.sum() == 0  # the mark was a guess: it lapses
    agent.blacklist.append((480, 500))
    assert agent._forget_failures() and agent.blacklist == []
    assert not agent._forget_failures()  # nothing left to forget: the agent may give up


def test_stop_a_little_farther_when_blocked_on_the_way_in():
    from lerobot_muvla.mapping.grid import CH_CATEGORY0

    agent = make_agent("fbe")
    _play(agent, open_room(), 1.5, 3.0, math.pi)
    agent.goal_map[:] = 0
    agent.mapper.map[0, CH_CATEGORY0 + agent.goal_index] = 0
    agent.view_blockers[:] = 0
    r, c = agent._cont_cell(0.0, 0.0)
    agent.goal_map[int(r), int(c) + 18] = 1  # its centre is 0.925 m away
    agent.collisions_in_row = 0
    assert agent._goal_distance_m(r, c) == pytest.approx(0.925, abs=0.01)
    assert not agent._in_reach(r, c)  # free to go closer: do
    agent.collisions_in_row = 1
    assert agent._in_reach(r, c)  # the last move towards it was blocked: stop here
    agent.goal_map[int(r), int(c) + 18] = 0
    agent.goal_map[int(r), int(c) + 19] = 1  # 0.975 m: too far even so
    assert not agent._in_reach(r, c)


def test_no_retry_of_a_blocked_move_breaks_the_bump_retrace_loop():
    """val_100028_1 (generated house 100028): the old agent bumped a chair it had not mapped from
    (1.17, 0.92) heading 21 deg three times, retraced three moves, came back to the same pose and
    bumped again, a 39-step cycle until the 500-step limit (73 blocked moves, 24 escapes)."""
    from lerobot_muvla.sim.world import load_world

    episode = Episode("val_100028_1", 100028, "default", "toilet", 0.625, 3.175, -2.244268, 14.1641)
    agent = make_agent("fbe")
    row, actions, sim = _run(agent, episode, load_world(100028, "default"))
    assert row["success"] == 1.0 and row["num_steps"] < 300
    poses = sim.trajectory
    blocked = [
        (round(poses[i][0], 3), round(poses[i][1], 3), round(poses[i][2], 3))
        for i, a in enumerate(actions[:-1])
        if a == ACTION_MOVE_FORWARD and poses[i][:2] == poses[i + 1][:2]
    ]
    assert len(blocked) == len(set(blocked)) and agent.stats["escapes"] <= 2


def test_agents_are_deterministic_given_the_seed():
    def actions(name, seed):
        return _play(make_agent(name, seed=seed), _with_low_barrier(open_room()), 2.0, 3.0, 0.0)[1]

    assert actions("fbe", 0) == actions("fbe", 0)
    assert actions("l3mvn", 3) == actions("l3mvn", 3)


def test_goal_above_the_obstacle_band_is_found():
    # A wall-mounted "TV" at 1.1-1.6 m never reaches the semantic map's category channels
    # (25 cm .. 89 cm band); the agents' own goal layer keeps it.
    house = open_room()
    tv = np.array([[7.84, 2.5, 1.1, 7.9, 3.5, 1.6]], np.float32)
    house = House(
        house.seed, house.style, house.width, house.depth, house.wall_height, house.rooms,
        np.concatenate([house.boxes, tv]), np.append(house.box_category, CATEGORY_INDEX["tv_monitor"]).astype(np.int16),
        np.append(house.box_instance, 99).astype(np.int32), np.concatenate([house.box_color, [[20, 20, 20]]]).astype(np.uint8),
    )  # fmt: skip
    agent = make_agent("fbe")
    row, _, _ = _play(agent, house, 2.0, 3.0, 0.0, goal="tv_monitor")
    assert agent.mapper.map[0, 2 + CATEGORY_INDEX["tv_monitor"]].sum() == 0
    assert agent.goal_map.sum() > 10
    assert row["success"] == 1.0


@pytest.fixture(scope="module")
def generated_episodes():
    rng = np.random.default_rng(0)
    episodes = []
    for i in range(2):
        episodes += sample_house_episodes(split_seed("val", i), "default", 3, rng, id_prefix="t_")
    return episodes


@pytest.mark.parametrize("name", ["fbe", "l3mvn"])
def test_agents_succeed_on_generated_houses(name, generated_episodes):
    from lerobot_muvla.agents.language_head import FeedForwardPrior, train_room_sets
    from lerobot_muvla.envs.objectnav_env import play_episode

    env = ObjectNavEnv(episodes=generated_episodes, render_mode=None)
    # The shipped head is fit on 200 train houses (~10 s); 15 keep this test fast.
    kwargs = {"prior": FeedForwardPrior(rooms=train_room_sets(1000, 1015))} if name == "l3mvn" else {}
    agent = make_agent(name, **kwargs)
    rows = [play_episode(env, agent, i) for i in range(len(generated_episodes))]
    assert sum(r["success"] for r in rows) >= len(rows) - 1
    assert np.mean([r["spl"] for r in rows]) > 0.3
    assert all(r["num_steps"] <= 500 for r in rows)


def test_agents_benchmark_reports_ms_per_step(generated_episodes):
    from lerobot_muvla.bench.agents_bench import run_agents_benchmark

    out = run_agents_benchmark(agents=("random", "fbe"), seconds=0.0, episodes=generated_episodes[:2])
    assert out["fbe_episodes"] == 1 and out["fbe_steps"] > 12  # at least the initial look-around
    assert 0.0 < out["random_ms_per_step"] < out["fbe_ms_per_step"]
    assert out["map_agents_max_ms_per_step"] == out["fbe_ms_per_step"]
