"""Play one episode with a demonstrator and record what the stage datasets need, frame by frame.

Per frame t the recorder keeps the observation the policy would get (RGB, GPS+compass), the map
image built by MapStream from that frame's depth, semantics and pose, the action a_t, the privileged
d_t and the map texts: D_t = {I_t, a_0..a_t} (the paper's definition, a_t included: it is a training
target, never an input) and the template CoT. d_T after the last action closes the distance series.

A map-building demonstrator (FBE, L3MVN) fuses every frame into its own SemanticMapper; when that
mapper has the stream's settings it builds the very same map, so the recorder reads it
(MapStream.update_from) instead of fusing each frame a second time.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import asdict

import numpy as np

from lerobot_muvla.agents.explorer import ExplorerAgent
from lerobot_muvla.constants import ACTION_STOP
from lerobot_muvla.data.mapstream import MapStream
from lerobot_muvla.data.sources import NoisyAgent, Source
from lerobot_muvla.data.trajectory import Trajectory
from lerobot_muvla.envs.objectnav_env import ObjectNavEnv


def episode_rng(seed: int, index: int) -> np.random.Generator:
    """The noise stream of one episode index (independent of which episodes ran before)."""
    return np.random.default_rng([int(seed), int(index), zlib.crc32(b"muvla-noise")])


def driver_rng(seed: int, index: int) -> np.random.Generator:
    """The stream deciding, step by step, whether a driven episode executes the demonstrator's action."""
    return np.random.default_rng([int(seed), int(index), zlib.crc32(b"muvla-driver")])


def run_episode(
    env: ObjectNavEnv,
    env_index: int,
    agent: NoisyAgent,
    stream: MapStream,
    index: int,
    source: Source,
    seed: int,
    timings: dict[str, float] | None = None,
    driver=None,
    beta: float = 0.0,
) -> Trajectory:
    """Play episode ``env_index`` of ``env``; ``timings`` (optional) accumulates seconds per part.

    With a ``driver`` (an agent, e.g. a policy) the episode is on-policy data for DAgger: the driver
    acts, except that with probability ``beta`` a step executes the demonstrator's action, and every
    frame is labelled with the demonstrator's action for the state the driver reached. A driver's
    STOP where the demonstrator would not stop is labelled and not executed (the demonstrator's
    action is), so one wrong STOP does not end the episode's labelled states. The demonstrator sees
    every observation and is told the executed action (its map stays current, and its collision
    check reads the right move)."""
    clock = _Clock(timings)
    obs, _ = env.reset(options={"episode_index": env_index})
    clock.lap("env")
    sim = env.sim
    agent.reset(sim, episode_rng(seed, index))
    if driver is not None:
        driver.reset(sim)
        mixing = driver_rng(seed, index)
    executed: list[int] = []
    stream.reset()
    shared = shared_mapper(agent, stream)
    goal = sim.episode.goal
    stream.set_goal(0, goal)
    rgb, maps, states, actions, dist, collided = [], [], [], [], [], []
    descriptions, cots, facts_json = [], [], []
    truncated = False
    while True:
        if shared is None:
            map_image = stream.update(obs["depth"], obs["semantic"], obs["agent_pos"])[0]
            clock.lap("map")
            action = agent.act(obs)
            clock.lap("agent")
        else:
            action = agent.act(obs)  # fuses this frame into the shared map first thing
            clock.lap("agent")
            map_image = stream.update_from(shared, obs["agent_pos"])[0]
            clock.lap("map")
        facts = stream.facts(0, goal)
        clock.lap("facts")
        actions.append(action)
        if driver is not None:
            driven = int(driver.act(obs))
            clock.lap("driver")
            if mixing.random() >= beta and not (driven == ACTION_STOP and action != ACTION_STOP):
                action = driven
            if hasattr(agent.base, "last_action"):
                agent.base.last_action = action
        executed.append(action)
        description, cot = stream.texts(facts, executed)
        rgb.append(obs["pixels"]["rgb"])
        maps.append(map_image)
        states.append(np.asarray(obs["agent_pos"], np.float32))
        dist.append(sim.distance_to_goal)
        descriptions.append(description)
        cots.append(cot)
        facts_json.append(stream.facts_json(facts))
        clock.lap("text")
        obs, _, terminated, env_truncated, info = env.step(np.array([action], np.float32))
        collided.append(bool(sim.collided))
        clock.lap("env")
        if terminated or env_truncated:
            truncated = bool(env_truncated)
            break
        if agent.budget is not None and sim.num_steps >= agent.budget:
            truncated = True
            break
    dist.append(sim.distance_to_goal)
    m = sim.metrics()
    e = sim.episode
    meta = {
        "index": int(index),
        "source": source.name,
        "agent": source.agent,
        "noises": [str(n) for n in source.noises],
        "seed": int(seed),
        "episode": asdict(e),
        "house_seed": int(e.house_seed),
        "goal": goal,
        "task": env.task_description(),
        "success": bool(m["success"]),
        "spl": float(m["spl"]),
        "soft_spl": float(m["soft_spl"]),
        "start_distance": float(sim.start_distance),
        "final_distance": float(m["distance_to_goal"]),
        "path_length": float(sim.path_length),
        "num_steps": int(sim.num_steps),
        "called_stop": bool(sim.called_stop),
        "truncated": truncated,
        "noise_events": dict(agent.events),
    }
    if driver is not None:
        meta["driver"] = {"name": getattr(driver, "name", type(driver).__name__), "beta": float(beta)}
        meta["executed_actions"] = executed
    return Trajectory(
        index=int(index),
        meta=meta,
        rgb=np.stack(rgb),
        map=np.stack(maps),
        state=np.stack(states),
        action=np.asarray(actions, np.int64),
        distance=np.asarray(dist, np.float32),
        collided=np.asarray(collided, bool),
        description=descriptions,
        cot=cots,
        facts=facts_json,
    )


def shared_mapper(agent: NoisyAgent, stream: MapStream):
    """The demonstrator's own mapper when it builds exactly the stream's map (else None). An
    ExplorerAgent fuses the observation into it at the start of every act()."""
    base = getattr(agent, "base", agent)
    mapper = getattr(base, "mapper", None)
    if isinstance(base, ExplorerAgent) and stream.can_follow(mapper):
        return mapper
    return None


class _Clock:
    """Accumulates wall time per named part into a dict (a no-op without one)."""

    def __init__(self, timings: dict[str, float] | None):
        self.timings = timings
        self.t = time.perf_counter()

    def lap(self, name: str) -> None:
        if self.timings is None:
            return
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self.t
        self.t = now
