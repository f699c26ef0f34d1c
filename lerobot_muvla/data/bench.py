"""Data benchmark: demonstration collection + writing speed on one core at 128 x 128.

Collects episodes per demonstrator, then a run of the default mix, in one process (house
generation, episode sampling, simulation, mapping, facts and texts, the demonstrator itself and the
episode file write all included) and reports frames per second overall, per demonstrator and for
the mix, with milliseconds per frame of each part, and the rate of the recording pipeline without
the demonstrator's own decisions. Target: >= 300 frames/s per core.

What is steady state and what is not: a collecting worker pays, once per process, the numba cache
loads and (L3MVN) the language model import and load plus fitting its heads on 200 train houses
(~10 s). A warm-up episode per demonstrator pays them outside the timed runs, and they are
reported as ``setup_s_<agent>``. Houses hold the collection's default 10 episodes, so the
per-house cost (generation, episode sampling) is amortised as in a real run. ``frames_per_cpu_s``
divides by this process's CPU time: on a shared machine it is the per-core rate that other
processes' load does not distort (``load_avg`` says how loaded the machine was).
"""

from __future__ import annotations

import os
import tempfile
import time

AGENTS = ("oracle", "fbe", "l3mvn")


def _timed_collect(cfg, episodes: int) -> tuple[int, float, float, dict[str, float]]:
    """(frames, wall s, cpu s, seconds per part) of collecting episode indices 0..episodes-1."""
    from lerobot_muvla.data.collect import collect_house
    from lerobot_muvla.data.plan import house_index

    houses: dict[int, list[int]] = {}
    for i in range(episodes):
        houses.setdefault(house_index(i, cfg.episodes_per_house), []).append(i)
    parts: dict[str, float] = {}
    frames = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for house, indices in houses.items():
        frames += sum(r["frames"] for r in collect_house(cfg, house, indices, parts))
    return frames, time.perf_counter() - t0, time.process_time() - c0, parts


def _warm_up(cfg, agent: str) -> float:
    """Seconds of one untimed episode of the agent on another house, its prior built first."""
    from lerobot_muvla.data.collect import CollectConfig, collect_house

    t0 = time.perf_counter()
    if agent.startswith("l3mvn"):
        from lerobot_muvla.agents.l3mvn import shared_prior

        shared_prior()
    warm = CollectConfig(**{**cfg.__dict__, "first_house": cfg.first_house + 5000, "episodes": 1})
    collect_house(warm, 0, [0])
    return time.perf_counter() - t0


def _report(out: dict, suffix: str, frames: int, wall: float, cpu: float, parts: dict[str, float]) -> None:
    out[f"frames_per_s{suffix}"] = round(frames / wall, 1)
    out[f"frames_per_cpu_s{suffix}"] = round(frames / cpu, 1)
    out[f"frames{suffix}"] = frames
    out[f"ms_per_frame{suffix}"] = {name: round(1000 * v / frames, 3) for name, v in sorted(parts.items())}


def run_data_benchmark(
    episodes_per_agent: int = 10, mix_episodes: int = 20, max_steps: int = 500, seed: int = 0
) -> dict:
    from lerobot_muvla.data.collect import CollectConfig, _worker_init
    from lerobot_muvla.data.sources import DEFAULT_MIX

    _worker_init()  # what a collecting worker runs with: one thread

    out: dict = {
        "target_frames_per_s": 300,
        "image_size": 128,
        "episodes_per_agent": episodes_per_agent,
        "mix_episodes": mix_episodes,
        "load_avg_start": round(os.getloadavg()[0], 2),
    }
    total = [0, 0.0, 0.0]
    parts_all: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="muvla-bench-") as tmp:
        for k, agent in enumerate(AGENTS):
            cfg = CollectConfig(
                out=os.path.join(tmp, agent), episodes=episodes_per_agent, seed=seed, mix=f"{agent}=1",
                workers=1, first_house=1000 + 10 * k, max_steps=max_steps, progress=False,
            )  # fmt: skip
            out[f"setup_s_{agent}"] = round(_warm_up(cfg, agent), 2)
            frames, wall, cpu, parts = _timed_collect(cfg, episodes_per_agent)
            _report(out, f"_{agent}", frames, wall, cpu, parts)
            for i, v in enumerate((frames, wall, cpu)):
                total[i] += v
            for name, v in parts.items():
                parts_all[name] = parts_all.get(name, 0.0) + v
        cfg = CollectConfig(
            out=os.path.join(tmp, "mix"), episodes=mix_episodes, seed=seed, mix=DEFAULT_MIX, workers=1,
            first_house=3000, max_steps=max_steps, progress=False,
        )  # fmt: skip
        _report(out, "_mix", *_timed_collect(cfg, mix_episodes))
    _report(out, "", total[0], total[1], total[2], parts_all)
    # The recording pipeline alone (everything but the demonstrator's own decision): the part a
    # faster demonstrator, or a policy rollout, would still pay per frame. With a map-building
    # demonstrator the shared map's update counts as the agent's.
    recorder_s = sum(v for k, v in parts_all.items() if k != "agent")
    out["frames_per_s_without_agent"] = round(total[0] / recorder_s, 1)
    out["load_avg_end"] = round(os.getloadavg()[0], 2)
    return out
