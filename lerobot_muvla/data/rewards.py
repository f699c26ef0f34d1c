"""Stage-3 rewards from the privileged geodesic distances d_0..d_T of one episode (T actions).

Paper: R_t = ((d_t - d_{t+4}) - mu_ep) / sigma_ep and RTG_t = sum_{k<K} gamma^k R_{t+k}.
Conventions (docs/datasets.md):
- the last steps: d_{t+h} with t + h > T is d_T, the distance where the episode ended (after STOP
  or truncation the agent stays put), so the window shrinks to the steps that remain;
- mu_ep, sigma_ep are the mean and population std (ddof 0) of the raw values of that episode;
  sigma_ep < 1e-6 (one frame, or no progress at all) gives R_t = 0 for every frame;
- RTG sums only the rewards that exist: terms past the episode end are 0.
Variants for the ablations: instant (h = 1) and turning (the 4-step progress minus
TURN_PENALTY_M per turn action among a_t..a_{t+3}: turning is paid for like a wasted forward step).
"""

from __future__ import annotations

import numpy as np

from lerobot_muvla.constants import ACTION_TURN_LEFT, ACTION_TURN_RIGHT, FORWARD_STEP

HORIZON = 4
TURN_PENALTY_M = FORWARD_STEP
SIGMA_EPS = 1e-6
REWARD_TYPES = ("progress4", "instant", "turning")


def _check_distances(distances: np.ndarray) -> np.ndarray:
    d = np.asarray(distances, np.float64).reshape(-1)
    if d.size < 2:
        raise ValueError(f"need d_0..d_T with T >= 1 actions, got {d.size} distance(s)")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"distances must be finite, got {d[~np.isfinite(d)][:3]}")
    return d


def progress(distances: np.ndarray, horizon: int = HORIZON) -> np.ndarray:
    """Raw d_t - d_{min(t+h, T)} for t = 0..T-1 (metres of geodesic progress)."""
    d = _check_distances(distances)
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    t_count = d.size - 1
    ahead = np.minimum(np.arange(t_count) + horizon, t_count)
    return d[:t_count] - d[ahead]


def turn_counts(actions: np.ndarray, horizon: int = HORIZON) -> np.ndarray:
    """Number of turn actions among a_t..a_{t+h-1} (clipped at the episode end)."""
    a = np.asarray(actions).reshape(-1)
    turns = np.isin(a, (ACTION_TURN_LEFT, ACTION_TURN_RIGHT)).astype(np.float64)
    c = np.concatenate([[0.0], np.cumsum(turns)])
    end = np.minimum(np.arange(a.size) + horizon, a.size)
    return c[end] - c[: a.size]


def zscore(raw: np.ndarray) -> np.ndarray:
    """Per-episode z-score; all zeros when the episode's std is below SIGMA_EPS."""
    raw = np.asarray(raw, np.float64)
    mu, sigma = raw.mean(), raw.std()
    if sigma < SIGMA_EPS:
        return np.zeros_like(raw)
    return (raw - mu) / sigma


def raw_reward(kind: str, distances: np.ndarray, actions: np.ndarray) -> np.ndarray:
    d = _check_distances(distances)
    if len(actions) != d.size - 1:
        raise ValueError(
            f"{len(actions)} actions for {d.size} distances; expected T actions and T + 1 distances"
        )
    if kind == "progress4":
        return progress(d, HORIZON)
    if kind == "instant":
        return progress(d, 1)
    if kind == "turning":
        return progress(d, HORIZON) - TURN_PENALTY_M * turn_counts(actions, HORIZON)
    raise ValueError(f"unknown reward type {kind!r}; expected one of {REWARD_TYPES}")


def episode_rewards(distances: np.ndarray, actions: np.ndarray) -> dict[str, np.ndarray]:
    """{reward type: z-scored R_t (T,) float32} for one episode."""
    return {k: zscore(raw_reward(k, distances, actions)).astype(np.float32) for k in REWARD_TYPES}


def rtg(rewards: np.ndarray, horizon: int = HORIZON, gamma: float = 0.9) -> np.ndarray:
    """RTG_t = sum_{k < K, t + k < T} gamma^k R_{t+k}."""
    r = np.asarray(rewards, np.float64).reshape(-1)
    if horizon < 1 or not 0.0 <= gamma <= 1.0:
        raise ValueError(f"need horizon >= 1 and gamma in [0, 1], got {horizon}, {gamma}")
    out = np.zeros_like(r)
    for k in range(min(horizon, r.size)):
        out[: r.size - k] += gamma**k * r[k:]
    return out.astype(np.float32)
