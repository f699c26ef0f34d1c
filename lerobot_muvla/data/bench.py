"""Data benchmark: demonstration collection + writing speed on one core at 128 x 128.

Collects a few episodes per demonstrator in one process (house generation, episode sampling,
simulation, mapping, facts and texts, the demonstrator itself and the episode file write all
included) and reports frames per second overall and per demonstrator, with milliseconds per frame
of each part, and the rate of the recording pipeline without the demonstrator's own decisions.
Target (issue 6): >= 300 frames/s per core.
"""

from __future__ import annotations

import tempfile
import time

AGENTS = ("oracle", "fbe", "l3mvn")


def run_data_benchmark(episodes_per_agent: int = 3, max_steps: int = 150, seed: int = 0) -> dict:
    from lerobot_muvla.data.collect import CollectConfig, collect_house

    out: dict = {"target_frames_per_s": 300, "image_size": 128, "episodes_per_agent": episodes_per_agent}
    total_frames, total_s = 0, 0.0
    parts_all: dict[str, float] = {}
    for k, agent in enumerate(AGENTS):
        with tempfile.TemporaryDirectory(prefix="muvla-bench-") as tmp:
            cfg = CollectConfig(
                out=tmp, episodes=episodes_per_agent, seed=seed, mix=f"{agent}=1", workers=1,
                episodes_per_house=episodes_per_agent, first_house=1000 + k, max_steps=max_steps, progress=False,
            )  # fmt: skip
            # Warm-up (numba caches, the L3MVN language model load) on a different house, not timed.
            warm = CollectConfig(**{**cfg.__dict__, "first_house": 2000 + k, "episodes_per_house": 1,
                                    "max_steps": 5, "episodes": 1})  # fmt: skip
            collect_house(warm, 0, [0])
            parts: dict[str, float] = {}
            t0 = time.perf_counter()
            rows = collect_house(cfg, 0, list(range(episodes_per_agent)), parts)
            elapsed = time.perf_counter() - t0
        frames = sum(r["frames"] for r in rows)
        total_frames += frames
        total_s += elapsed
        for name, v in parts.items():
            parts_all[name] = parts_all.get(name, 0.0) + v
        out[f"frames_per_s_{agent}"] = round(frames / elapsed, 1)
        out[f"ms_per_frame_{agent}"] = {
            name: round(1000 * v / frames, 3) for name, v in sorted(parts.items())
        }
    out["frames_per_s"] = round(total_frames / total_s, 1)
    # The recording pipeline alone (everything but the demonstrator's own decision): the part a
    # faster demonstrator, or a policy rollout, would still pay per frame.
    recorder_s = sum(v for k, v in parts_all.items() if k != "agent")
    out["frames_per_s_without_agent"] = round(total_frames / recorder_s, 1)
    out["frames"] = total_frames
    out["ms_per_frame"] = {name: round(1000 * v / total_frames, 3) for name, v in sorted(parts_all.items())}
    return out
