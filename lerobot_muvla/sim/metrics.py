"""ObjectNav metrics, after habitat-lab's nav.py: success, SPL, SoftSPL, distance to goal.

This is the one implementation: the gym env fills ``info`` with it at every step and every
evaluation (agents, MUVLA checkpoints, lerobot-eval) aggregates the same per-episode rows.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from lerobot_muvla.constants import SUCCESS_DISTANCE

METRIC_KEYS = ("success", "spl", "soft_spl", "distance_to_goal")


def is_success(
    called_stop: bool, distance_to_goal: float, success_distance: float = SUCCESS_DISTANCE
) -> bool:
    """Success needs the agent to call STOP within success_distance (geodesic) of a view point.

    habitat-lab tests ``distance < success_distance``; this tests ``<=`` on purpose. Habitat's
    distances are continuous, so its boundary holds no position; ours are read at 5 cm cell centres,
    and cells exactly 0.10 m from a view-point cell are real floor (tests/test_metrics.py finds them
    in a val house). With ``<`` a STOP there would fail, a distinction Habitat's continuous
    distances never make."""
    return bool(called_stop) and bool(distance_to_goal <= success_distance)


def spl(success: bool, start_distance: float, path_length: float) -> float:
    """Success weighted by (normalised inverse) path length: S * l / max(p, l)."""
    if not success:
        return 0.0
    return float(start_distance / max(path_length, start_distance))


def soft_spl(distance_to_goal: float, start_distance: float, path_length: float) -> float:
    """habitat-lab's SoftSPL: progress (1 - d_T / d_0, floored at 0) times the path efficiency."""
    if start_distance <= 0:
        return 1.0 if distance_to_goal <= 0 else 0.0
    progress = max(0.0, 1.0 - distance_to_goal / start_distance)
    return float(progress * (start_distance / max(path_length, start_distance)))


def aggregate(rows: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Means of the metric keys over per-episode rows, plus n_episodes."""
    rows = list(rows)
    out: dict[str, float] = {
        k: float(np.mean([r[k] for r in rows])) if rows else float("nan") for k in METRIC_KEYS
    }
    out["n_episodes"] = len(rows)
    return out
