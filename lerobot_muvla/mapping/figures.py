"""Figures for docs/mapping.md: the palette legend, a strip of egocentric map images along an
oracle-like (shortest-path) episode, the fixed against the enlarging crop along it, and a top-down
comparison of a global map with the ground truth.

    python -m lerobot_muvla.mapping.figures --out docs/images [--house 0] [--every 25]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2
import numpy as np

from lerobot_muvla.mapping.accuracy import evaluate_episode
from lerobot_muvla.mapping.egomap import EgoMapRenderer
from lerobot_muvla.mapping.grid import world_to_episode
from lerobot_muvla.mapping.mapper import SemanticMapper
from lerobot_muvla.mapping.palette import legend_image
from lerobot_muvla.mapping.trajectories import goal_directed_walk


def _save_png(path: Path, rgb: np.ndarray) -> None:
    """Write atomically (temp file, then rename)."""
    tmp = path.with_suffix(".tmp.png")
    if not cv2.imwrite(str(tmp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {tmp}")
    os.replace(tmp, path)


def _label(tile: np.ndarray, text: str) -> np.ndarray:
    out = tile.copy()
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _mapped_walk(house_seed: int, every: int, image_size: int):
    """(t, RGB frame, mapper) every ``every`` steps (and at the last) of a shortest-path walk,
    the mapper having fused every frame up to t."""
    from lerobot_muvla.sim.houses import generate_house
    from lerobot_muvla.sim.render import Renderer

    house = generate_house(house_seed)
    poses, _ = goal_directed_walk(house, seed=house_seed, legs=3)
    renderer = Renderer(house, width=image_size, height=image_size)
    ex, ey, eyaw = world_to_episode(poses[:, 0], poses[:, 1], poses[:, 2], tuple(poses[0]))
    mapper = SemanticMapper(1, image_height=image_size, image_width=image_size)
    for t, pw in enumerate(poses):
        rgb, depth, sem = renderer.render(*pw)
        mapper.update(depth, sem, (ex[t], ey[t], eyaw[t]))
        if t % every == 0 or t == len(poses) - 1:
            yield t, rgb, mapper


def _two_row_strip(pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Columns of (top, bottom) tiles, 2 px white between rows and columns."""
    size = pairs[0][0].shape[1]
    columns = [np.vstack([top, np.full((2, size, 3), 255, np.uint8), bottom]) for top, bottom in pairs]
    gap = np.full((columns[0].shape[0], 2, 3), 255, np.uint8)
    return np.hstack([c for col in columns for c in (col, gap)][:-1])


def episode_strip(house_seed: int = 0, every: int = 25, image_size: int = 128) -> np.ndarray:
    """Two rows (RGB view over the egocentric map image) every ``every`` steps of a shortest-path walk."""
    ego = EgoMapRenderer(size=image_size)
    return _two_row_strip(
        [
            (_label(rgb, f"t={t}"), ego(mapper)[0])
            for t, rgb, mapper in _mapped_walk(house_seed, every, image_size)
        ]
    )


def enlarging_strip(
    house_seed: int = 0, every: int = 25, image_size: int = 128, crop_max_m: float = 24.0
) -> np.ndarray:
    """Two rows (the fixed 8 m crop over the enlarging one, labelled with its side) every ``every``
    steps of the shortest-path walk of episode_strip."""
    fixed, enlarging = EgoMapRenderer(size=image_size), EgoMapRenderer(size=image_size, crop_max_m=crop_max_m)
    pairs = []
    for t, _, mapper in _mapped_walk(house_seed, every, image_size):
        big = enlarging(mapper)[0]
        pairs.append((_label(fixed(mapper)[0], f"t={t} 8 m"), _label(big, f"{enlarging.last_crop_m[0]:g} m")))
    return _two_row_strip(pairs)


def horizon_strip(house_seed: int = 0, every: int = 25, image_size: int = 128, horizon_px: int = 4) -> np.ndarray:
    """Two rows (the plain 8 m crop over the same crop with its horizon ring) every ``every`` steps
    of the shortest-path walk of episode_strip."""
    plain, ringed = EgoMapRenderer(size=image_size), EgoMapRenderer(size=image_size, horizon_px=horizon_px)
    pairs = [
        (_label(plain(mapper)[0], f"t={t}"), ringed(mapper)[0])
        for t, _, mapper in _mapped_walk(house_seed, every, image_size)
    ]
    return _two_row_strip(pairs)


def topdown_comparison(house_seed: int = 0, scale: int = 2) -> np.ndarray:
    """Global map beside the ground truth of the same episode (map frame, +y down)."""
    from lerobot_muvla.sim.houses import generate_house

    house = generate_house(house_seed)
    poses, _ = goal_directed_walk(house, seed=house_seed, legs=3)
    r = evaluate_episode(house, poses)
    m, gt, vis = r["mapper"], r["ground_truth"], r["visible"]
    ego = EgoMapRenderer()
    pred = ego.palette[m.labels[0]]
    truth = np.full(pred.shape, 255, np.uint8)
    truth[vis] = ego.palette[1]
    truth[gt.obstacle] = (200, 200, 200)
    truth[gt.obstacle & r["surfaces_seen"]] = ego.palette[3]
    for c in range(gt.categories.shape[0]):
        truth[gt.categories[c] & r["surfaces_seen"]] = ego.palette[4 + c]
    rows, cols = np.nonzero(vis | (m.map[0, 0] > 0))
    sl = (slice(max(rows.min() - 10, 0), rows.max() + 10), slice(max(cols.min() - 10, 0), cols.max() + 10))
    a, b = pred[sl], truth[sl]
    a = np.kron(a, np.ones((scale, scale, 1), np.uint8))
    b = np.kron(b, np.ones((scale, scale, 1), np.uint8))
    a, b = _label(a, "mapper"), _label(b, "ground truth (seen)")
    return np.hstack([a, np.full((a.shape[0], 6, 3), 255, np.uint8), b])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/images")
    parser.add_argument("--house", type=int, default=0)
    parser.add_argument("--every", type=int, default=25)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _save_png(out / "mapping_legend.png", legend_image())
    _save_png(out / "mapping_strip.png", episode_strip(args.house, args.every))
    _save_png(out / "mapping_enlarging_crop.png", enlarging_strip(args.house, args.every))
    _save_png(out / "mapping_horizon_ring.png", horizon_strip(args.house, args.every))
    _save_png(out / "mapping_topdown.png", topdown_comparison(args.house))
    print(
        "wrote mapping_legend.png, mapping_strip.png, mapping_enlarging_crop.png, mapping_horizon_ring.png, "
        f"mapping_topdown.png to {out}"
    )


if __name__ == "__main__":
    main()
