"""LeRobot 0.6.1's per-episode statistics and their running aggregation, without LeRobot.

The fast writer (data/v3_writer.py) must store the numbers ``LeRobotDataset.save_episode`` stores
(``compute_episode_stats``, then ``aggregate_stats`` of the running total and each new episode),
but importing ``lerobot.datasets`` costs ~7 s (it pulls in torch and transformers) and LeRobot's
image statistics reduce a float32 (pixels, 3) array along axis 0 with numpy: ~6 reductions of a
3-wide inner loop over every sampled pixel, most of a stage's build time.

The numbers are LeRobot's, bit for bit (tests/test_data_fast_writer.py holds them together):
- numeric features go through the same numpy calls on the same arrays (``_running_stats`` is
  ``RunningQuantileStats.update`` + ``get_statistics`` for the one batch an episode is);
- images: numpy reduces that array along axis 0 as a sequential float32 sum per channel, which
  ``_pixel_moments`` repeats in one numba pass over the uint8 pixels; min, max and the 5000-bin
  histograms come from the 256 pixel levels weighted by their counts (every pixel of a level lands
  in that level's bin), not from every pixel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(q * 100):02d}" for q in QUANTILES)
NUM_BINS = 5000
IMAGE_DTYPES = ("image", "video")
NO_STATS_DTYPES = ("string", "language")
LEVELS = np.arange(256, dtype=np.float32)


# ------------------------------------------------------------------------------ sampling
def estimate_num_samples(
    n: int, min_samples: int = 100, max_samples: int = 10_000, power: float = 0.75
) -> int:
    """How many frames of an n-frame episode LeRobot reads for image statistics."""
    if n < min_samples:
        min_samples = n
    return max(min_samples, min(int(n**power), max_samples))


def sample_indices(n: int) -> list[int]:
    return np.round(np.linspace(0, n - 1, estimate_num_samples(n))).astype(int).tolist()


def downsampled(frames: np.ndarray, target: int = 150, threshold: int = 300) -> np.ndarray:
    """LeRobot's ``auto_downsample_height_width`` on (N, H, W, C) frames."""
    h, w = frames.shape[1:3]
    if max(w, h) < threshold:
        return frames
    step = int(w / target) if w > h else int(h / target)
    return frames[:, ::step, ::step]


# ------------------------------------------------------------------------------ running stats
def _histograms(values: np.ndarray, edges: list[np.ndarray], weights: np.ndarray | None) -> list[np.ndarray]:
    out = []
    for i, e in enumerate(edges):
        if weights is None:
            hist, _ = np.histogram(values[:, i], bins=e)
        else:
            keep = weights[:, i] > 0
            hist, _ = np.histogram(values[keep, i], bins=e, weights=weights[keep, i])
        h = np.zeros(NUM_BINS)
        h += hist
        out.append(h)
    return out


def _single_quantile(cumsum: np.ndarray, edges: np.ndarray, target: float):
    idx = np.searchsorted(cumsum, target)
    if idx == 0:
        return edges[0]
    if idx >= len(cumsum):
        return edges[-1]
    before = cumsum[idx - 1]
    in_bin = cumsum[idx] - before
    if in_bin == 0:
        return edges[idx]
    return edges[idx] + (target - before) / in_bin * (edges[idx + 1] - edges[idx])


def _statistics(mean, mean_sq, vmin, vmax, count: int, hists: list[np.ndarray], edges) -> dict:
    """RunningQuantileStats.get_statistics of one batch's moments and histograms."""
    variance = mean_sq - mean**2
    stats = {
        "min": vmin.copy(),
        "max": vmax.copy(),
        "mean": mean.copy(),
        "std": np.sqrt(np.maximum(0, variance)),
        "count": np.array([count]),
    }
    cumsums = [np.cumsum(h) for h in hists]
    for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
        target = q * count
        stats[key] = np.array([_single_quantile(c, e, target) for c, e in zip(cumsums, edges, strict=True)])
    return stats


def _first_batch_update(mean, mean_sq, batch_mean, batch_mean_sq, n: int) -> None:
    """The in-place no-op update RunningQuantileStats makes after its first batch (kept: it turns a
    mean of -0.0 into 0.0)."""
    mean += (batch_mean - mean) * (n / n)
    mean_sq += (batch_mean_sq - mean_sq) * (n / n)


def _edges(vmin: np.ndarray, vmax: np.ndarray) -> list[np.ndarray]:
    return [np.linspace(vmin[i] - 1e-10, vmax[i] + 1e-10, NUM_BINS + 1) for i in range(vmin.size)]


def _running_stats(batch: np.ndarray) -> dict:
    """RunningQuantileStats().update(batch).get_statistics() for a (N, D) batch with N >= 2."""
    batch = batch.reshape(-1, batch.shape[-1])
    batch = batch.astype(np.result_type(batch.dtype, np.float32), copy=False)
    mean, mean_sq = np.mean(batch, axis=0), np.mean(batch**2, axis=0)
    vmin, vmax = np.min(batch, axis=0), np.max(batch, axis=0)
    edges = _edges(vmin, vmax)
    _first_batch_update(mean, mean_sq, mean.copy(), mean_sq.copy(), len(batch))
    return _statistics(mean, mean_sq, vmin, vmax, len(batch), _histograms(batch, edges, None), edges)


def _basic_stats(array: np.ndarray, count: int) -> dict:
    """LeRobot's ``_compute_basic_stats`` (fewer than 2 rows: quantiles are the mean)."""
    stats = {
        "min": np.min(array, axis=0),
        "max": np.max(array, axis=0),
        "mean": np.mean(array, axis=0),
        "std": np.std(array, axis=0),
        "count": np.array([count]),
    }
    for key in QUANTILE_KEYS:
        stats[key] = stats["mean"].copy()
    return stats


# ------------------------------------------------------------------------------ features
def numeric_stats(data: np.ndarray) -> dict:
    """``get_feature_stats(data, axis=0, keepdims=data.ndim == 1)``."""
    reshaped = data.reshape(-1, 1) if data.ndim == 1 else data
    if reshaped.shape[0] < 2:
        stats = _basic_stats(reshaped, data.shape[0])
    else:
        stats = _running_stats(reshaped)
        stats["count"] = np.array([data.shape[0]])
    if data.ndim == 1:
        stats = {k: v if k == "count" or v.ndim == 0 else v.reshape(1) for k, v in stats.items()}
    return stats


@njit(cache=True, nogil=True)
def _pixel_moments(frames):
    """Per channel: the float32 sums of values and squares in pixel order (numpy's axis-0 reduction
    order) and the count of each level. frames: (N, H, W, C) uint8, any strides."""
    n, h, w, c = frames.shape
    total = np.zeros(c, np.float32)
    total_sq = np.zeros(c, np.float32)
    counts = np.zeros((256, c), np.int64)
    for i in range(n):
        for y in range(h):
            for x in range(w):
                for k in range(c):
                    v = frames[i, y, x, k]
                    f = np.float32(v)
                    total[k] += f
                    total_sq[k] += f * f
                    counts[v, k] += 1
    return total, total_sq, counts


def image_stats(frames: np.ndarray) -> dict:
    """LeRobot's statistics of one episode's image feature from its (T, H, W, C) uint8 frames:
    the sampled frames, per channel, divided by 255, shaped (C, 1, 1); count = frames sampled."""
    if frames.dtype != np.uint8 or frames.ndim != 4:
        raise ValueError(
            f"image statistics need (T, H, W, C) uint8 frames, got {frames.dtype} {frames.shape}"
        )
    sampled = downsampled(frames[sample_indices(len(frames))])
    if len(sampled) == 1:
        stats = _single_frame_stats(sampled[0])
    else:
        stats = _pixel_stats(sampled)
    stats["count"] = np.array([len(sampled)])
    return {
        k: v if k == "count" else np.squeeze(v.reshape(1, -1, 1, 1) / 255.0, axis=0) for k, v in stats.items()
    }


def _single_frame_stats(frame: np.ndarray) -> dict:
    """One sampled frame: LeRobot's (pixels, channels) array is then a view with each channel's
    pixels contiguous (no copy is needed to merge the frame axis away), so numpy sums them pairwise,
    not in sequence; the same numpy calls on the same view give the same numbers."""
    chw = np.ascontiguousarray(frame.transpose(2, 0, 1))[None]
    return _running_stats(chw.transpose(0, 2, 3, 1).reshape(-1, chw.shape[1]))


def _pixel_stats(sampled: np.ndarray) -> dict:
    """Two or more sampled frames: LeRobot's (pixels, channels) array is a C-ordered copy, reduced
    along axis 0 as one float32 running sum per channel, in pixel order."""
    n_pixels = int(np.prod(sampled.shape[:3]))
    total, total_sq, counts = _pixel_moments(sampled)
    mean = np.true_divide(total, np.intp(n_pixels), out=total, casting="unsafe")
    mean_sq = np.true_divide(total_sq, np.intp(n_pixels), out=total_sq, casting="unsafe")
    present = counts > 0
    vmin = np.array([LEVELS[np.argmax(present[:, k])] for k in range(counts.shape[1])])
    vmax = np.array([LEVELS[255 - np.argmax(present[::-1, k])] for k in range(counts.shape[1])])
    edges = _edges(vmin, vmax)
    _first_batch_update(mean, mean_sq, mean.copy(), mean_sq.copy(), n_pixels)
    levels = np.broadcast_to(LEVELS[:, None], counts.shape)
    hists = _histograms(levels, edges, counts.astype(np.float64))
    return _statistics(mean, mean_sq, vmin, vmax, n_pixels, hists, edges)


def episode_stats(columns: dict[str, np.ndarray], features: dict, skip: tuple[str, ...] = ()) -> dict:
    """``compute_episode_stats`` of one episode: columns in LeRobot's episode-buffer form (images
    as (T, H, W, C) uint8, shape-(1,) features flat (T,)), in feature order, strings and ``skip``
    left out."""
    out = {}
    for key, data in columns.items():
        dtype = features[key]["dtype"]
        if dtype in NO_STATS_DTYPES or key in skip:
            continue
        out[key] = image_stats(data) if dtype in IMAGE_DTYPES else numeric_stats(data)
    return out


# ------------------------------------------------------------------------------ aggregation
def aggregate_feature(stats: list[dict]) -> dict:
    """LeRobot's ``aggregate_feature_stats`` (count-weighted means, variances and quantiles)."""
    means = np.stack([s["mean"] for s in stats])
    variances = np.stack([s["std"] ** 2 for s in stats])
    counts = np.stack([s["count"] for s in stats])
    total_count = counts.sum(axis=0)
    while counts.ndim < means.ndim:
        counts = np.expand_dims(counts, axis=-1)
    total_mean = (means * counts).sum(axis=0) / total_count
    delta = means - total_mean
    total_variance = ((variances + delta**2) * counts).sum(axis=0) / total_count
    out = {
        "min": np.min(np.stack([s["min"] for s in stats]), axis=0),
        "max": np.max(np.stack([s["max"] for s in stats]), axis=0),
        "mean": total_mean,
        "std": np.sqrt(total_variance),
        "count": total_count,
    }
    for key in (k for k in stats[0] if k.startswith("q") and k[1:].isdigit()):
        if all(key in s for s in stats):
            out[key] = (np.stack([s[key] for s in stats]) * counts).sum(axis=0) / total_count
    return out


def aggregate(total: dict | None, episode: dict) -> dict:
    """The dataset statistics after one more episode, as ``LeRobotDatasetMetadata.save_episode``
    updates them (``aggregate_stats([total, episode])``), with keys in first-seen order (LeRobot's
    order comes from a set, so it varies from run to run)."""
    if total is None:
        return episode
    keys = list(dict.fromkeys([*total, *episode]))
    return {k: aggregate_feature([s[k] for s in (total, episode) if k in s]) for k in keys}
