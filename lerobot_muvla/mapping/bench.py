"""Mapping benchmark: speed of the mapper and of egocentric map images, and map accuracy against the
ground truth over a few generated houses and both kinds of test trajectory (random walk and
goal-directed). The lead wires ``run_mapping_benchmark`` into ``muvla-bench mapping --json``.

Timings use real rendered frames (rendering excluded), batch 1, 128 x 128 depth, and report the
median per call: the machine is shared, and the median is what a steady loop costs.
"""

from __future__ import annotations

import time

import numpy as np

from lerobot_muvla.mapping.accuracy import evaluate_episode
from lerobot_muvla.mapping.egomap import EgoMapRenderer
from lerobot_muvla.mapping.grid import world_to_episode
from lerobot_muvla.mapping.mapper import SemanticMapper
from lerobot_muvla.mapping.trajectories import goal_directed_walk, random_walk

TRAJECTORY_KINDS = ("random_walk", "goal_directed")


def _trajectory(kind: str, house, seed: int, steps: int) -> np.ndarray:
    if kind == "random_walk":
        return random_walk(house, num_steps=steps, seed=seed)[0]
    return goal_directed_walk(house, seed=seed, max_steps=steps, legs=3)[0]


def _time_calls(fn, args_list, repeats: int = 1) -> float:
    """Median milliseconds of fn(*args) over args_list (each repeated ``repeats`` times)."""
    times = []
    for args in args_list:
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn(*args)
            times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def time_mapper(house, world_poses: np.ndarray, image_size: int = 128) -> dict[str, float]:
    """Per-frame milliseconds over one trajectory's rendered frames: update (median and mean),
    the fixed, the enlarging (24 m at most) and the horizon-ringed (4 px) egocentric image, and
    frame_text (medians)."""
    from lerobot_muvla.mapping.facts import view_radius_m
    from lerobot_muvla.mapping.text import frame_text
    from lerobot_muvla.sim.render import Renderer

    renderer = Renderer(house, width=image_size, height=image_size)
    frames = [renderer.render(*p)[1:] for p in world_poses]
    ex, ey, eyaw = world_to_episode(
        world_poses[:, 0], world_poses[:, 1], world_poses[:, 2], tuple(world_poses[0])
    )
    poses = np.stack([ex, ey, eyaw], 1)
    mapper = SemanticMapper(1, image_height=image_size, image_width=image_size)
    mapper.update(frames[0][0][None], frames[0][1][None], poses[:1])  # compile / load caches
    mapper.reset()
    ego, enlarging, ringed = EgoMapRenderer(), EgoMapRenderer(crop_max_m=24.0), EgoMapRenderer(horizon_px=4)
    ego(mapper)
    enlarging(mapper)
    ringed(mapper)
    radius = view_radius_m(ego.crop_m)
    times, ego_times, enlarging_times, ring_times, text_times = [], [], [], [], []
    for (depth, sem), pose in zip(frames, poses, strict=True):
        t0 = time.perf_counter()
        mapper.update(depth[None], sem[None], pose[None])
        t1 = time.perf_counter()
        ego(mapper)
        t2 = time.perf_counter()
        enlarging(mapper)
        t3 = time.perf_counter()
        frame_text(mapper, 0, goal="chair", view_radius=radius)
        t4 = time.perf_counter()
        ringed(mapper)
        t5 = time.perf_counter()
        times.append(t1 - t0)
        ego_times.append(t2 - t1)
        enlarging_times.append(t3 - t2)
        text_times.append(t4 - t3)
        ring_times.append(t5 - t4)
    return {
        "update_ms": float(np.median(times) * 1e3),
        "update_ms_mean": float(np.mean(times) * 1e3),
        "egomap_ms": float(np.median(ego_times) * 1e3),
        "egomap_enlarging_ms": float(np.median(enlarging_times) * 1e3),
        "egomap_horizon_ms": float(np.median(ring_times) * 1e3),
        "frame_text_ms": float(np.median(text_times) * 1e3),
    }


def run_mapping_benchmark(
    house_seeds: tuple[int, ...] = (0, 1, 2),
    steps: int = 300,
    image_size: int = 128,
    kinds: tuple[str, ...] = TRAJECTORY_KINDS,
    progress: bool = True,
) -> dict:
    """Speed and accuracy of the semantic map; see docs/mapping.md for the metric definitions.

    Returns update_ms, egomap_ms, egomap_enlarging_ms, egomap_horizon_ms, frame_text_ms (medians), obstacle_iou,
    explored_iou, category_recall (means over episodes; recall pooled over all seen instances),
    plus details per episode.
    """
    from tqdm import tqdm

    from lerobot_muvla.sim.houses import generate_house

    for k in kinds:
        if k not in TRAJECTORY_KINDS:
            raise ValueError(f"unknown trajectory kind {k!r}; expected one of {TRAJECTORY_KINDS}")
    jobs = [(s, k) for s in house_seeds for k in kinds]
    episodes = []
    timings: list[dict[str, float]] = []
    t_start = time.perf_counter()
    for seed, kind in tqdm(jobs, desc="mapping benchmark", disable=not progress):
        house = generate_house(seed)
        poses = _trajectory(kind, house, seed, steps)
        timings.append(time_mapper(house, poses, image_size))
        r = evaluate_episode(house, poses, image_size=image_size)
        episodes.append(
            {
                "house_seed": seed,
                "trajectory": kind,
                "steps": int(len(poses)),
                **{k: v for k, v in r.items() if isinstance(v, (int, float)) and not isinstance(v, bool)},
            }
        )
    seen = sum(e["seen_instances"] for e in episodes)
    recalled = sum(e["recalled_instances"] for e in episodes)
    timed = {k: [t[k] for t in timings] for k in timings[0]}
    result = {
        "update_ms": float(np.median(timed["update_ms"])),
        "egomap_ms": float(np.median(timed["egomap_ms"])),
        "egomap_enlarging_ms": float(np.median(timed["egomap_enlarging_ms"])),
        "egomap_horizon_ms": float(np.median(timed["egomap_horizon_ms"])),
        "frame_text_ms": float(np.median(timed["frame_text_ms"])),
        "obstacle_iou": float(np.mean([e["obstacle_iou"] for e in episodes])),
        "explored_iou": float(np.mean([e["explored_iou"] for e in episodes])),
        "category_recall": recalled / seen if seen else 1.0,
        "update_ms_mean": float(np.mean(timed["update_ms_mean"])),
        "obstacle_precision": float(np.mean([e["obstacle_precision"] for e in episodes])),
        "obstacle_recall": float(np.mean([e["obstacle_recall"] for e in episodes])),
        "category_precision": float(np.mean([e["category_precision"] for e in episodes])),
        "seen_instances": seen,
        "image_size": image_size,
        "episodes": episodes,
        "wall_s": round(time.perf_counter() - t_start, 2),
    }
    if progress:
        print(
            f"mapping: update {result['update_ms']:.3f} ms, egomap {result['egomap_ms']:.3f} ms, "
            f"obstacle IoU {result['obstacle_iou']:.3f}, explored IoU {result['explored_iou']:.3f}, "
            f"category recall {result['category_recall']:.3f} ({seen} instances, {len(episodes)} episodes)"
        )
    return result


if __name__ == "__main__":
    import json

    print(json.dumps(run_mapping_benchmark(), indent=2))
