"""Simulator benchmark: env step rate, render rates and reset latency on this machine."""

from __future__ import annotations

import time

import numpy as np

from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file


def _render_fps(house, width: int, height: int, seconds: float) -> float:
    from lerobot_muvla.sim.render import Renderer
    from lerobot_muvla.sim.world import load_world

    world = load_world(house.seed, house.style)
    r = Renderer(house, width=width, height=height)
    nav = world.nav
    cells = np.argwhere(nav.navigable)
    rng = np.random.default_rng(0)
    poses = [
        ((c + 0.5) * nav.cell, (rr + 0.5) * nav.cell, rng.uniform(-np.pi, np.pi))
        for rr, c in cells[rng.integers(len(cells), size=256)]
    ]
    r.render(*poses[0])  # compile / warm caches
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        r.render(*poses[n % len(poses)])
        n += 1
    return n / (time.perf_counter() - t0)


def run_sim_benchmark(seconds: float = 3.0, n_resets: int = 10) -> dict:
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.sim import world as world_mod

    episodes = load_episodes(pinned_episode_file("val"))
    env = ObjectNavEnv(episodes=episodes, render_mode=None)
    # Cold resets: a house never seen in this process (generation + navigation grid + fast marching).
    cold = []
    for i in range(n_resets):
        world_mod._CACHE.clear()
        t0 = time.perf_counter()
        env.reset(options={"episode_index": (i * 37) % len(episodes)})
        cold.append(time.perf_counter() - t0)
    warm = []
    for _ in range(n_resets):
        t0 = time.perf_counter()
        env.reset(options={"episode_index": env._cursor})
        warm.append(time.perf_counter() - t0)
    # Full steps: action check, motion + collision, geodesic lookup, 128x128 RGB-D-semantic render.
    rng = np.random.default_rng(0)
    env.reset(options={"episode_index": 0})
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(np.array([float(rng.integers(1, 4))], np.float32))
        n += 1
        if term or trunc:
            env.reset()
    steps_per_s = n / (time.perf_counter() - t0)
    house = env.sim.world.house
    return {
        "steps_per_s": round(steps_per_s, 1),
        "render_fps_128": round(_render_fps(house, 128, 128, seconds), 1),
        "render_fps_640x480": round(_render_fps(house, 640, 480, seconds), 1),
        "reset_ms": round(1000 * float(np.mean(cold)), 2),
        "reset_ms_cached_house": round(1000 * float(np.mean(warm)), 3),
        "house_area_m2": round(house.area, 1),
    }
