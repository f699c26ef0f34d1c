"""Agent benchmark: milliseconds per decision (``act``) of each non-learned agent.

Timed: everything an agent does per step (semantic map update, goal layer, frontiers, fast
marching, language scoring with its cache). Not timed: the simulator (render and physics), which
``muvla-bench sim`` measures. Each agent first plays one untimed warm-up episode (numba
compilation, loading the language model), then plays val episodes until `seconds` of agent time
have been spent (at least one episode).
"""

from __future__ import annotations

import time

import numpy as np

from lerobot_muvla.sim.episodes import Episode, load_episodes, pinned_episode_file

DEFAULT_AGENTS = ("random", "fbe", "l3mvn", "oracle")


def _val_episodes(n_houses: int = 10) -> list[Episode]:
    """The pinned val episodes, or (while that file is being regenerated) fresh ones from val houses."""
    try:
        return load_episodes(pinned_episode_file("val"))
    except FileNotFoundError:
        from lerobot_muvla.sim.episodes import generate_split_episodes

        return generate_split_episodes("val", n_houses, 10, seed=0)


def _time_agent(env, agent, indices, seconds: float) -> tuple[float, int, int]:
    """(seconds spent in act, steps, episodes) playing episodes in order until the budget is spent."""
    spent, steps, played = 0.0, 0, 0
    for i in indices:
        obs, _ = env.reset(options={"episode_index": i})
        agent.reset(env.sim)
        done = False
        while not done:
            t0 = time.perf_counter()
            action = agent.act(obs)
            spent += time.perf_counter() - t0
            steps += 1
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        played += 1
        if spent >= seconds:
            break
    return spent, steps, played


def run_agents_benchmark(
    agents: tuple[str, ...] = DEFAULT_AGENTS,
    seconds: float = 3.0,
    episodes: list[Episode] | None = None,
    seed: int = 0,
) -> dict:
    """{"<agent>_ms_per_step": float, "<agent>_steps": int, "<agent>_episodes": int, ...}."""
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv

    episodes = episodes if episodes is not None else _val_episodes()
    env = ObjectNavEnv(episodes=episodes, render_mode=None)
    out: dict = {}
    for name in agents:
        agent = make_agent(name, seed=seed)
        _time_agent(env, agent, [len(episodes) - 1], 0.0)  # warm-up on the last episode
        spent, steps, played = _time_agent(env, agent, range(len(episodes)), seconds)
        out[f"{name}_ms_per_step"] = round(1000.0 * spent / max(steps, 1), 3)
        out[f"{name}_steps"] = steps
        out[f"{name}_episodes"] = played
    timed = [out[f"{n}_ms_per_step"] for n in agents if n in ("fbe", "l3mvn")]
    if timed:
        out["map_agents_max_ms_per_step"] = float(np.max(timed))
    return out
