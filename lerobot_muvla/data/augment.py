"""Stop-action augmentation for behaviour cloning (paper: "explicit data augmentation, with a
particular focus on increasing the frequency of stop actions").

Method: a correct STOP is the last frame of a successful episode. Each is copied k times as a short
extra episode holding its last ``clip_frames`` frames, so a clip adds 1 STOP and clip_frames - 1
other frames. The default, 7 = chunk_size + n_history, is the shortest clip in which every sample
whose action chunk (t..t+3) reaches the STOP also has its real history t-3..t-1: a clip starts a
LeRobot episode, so its first 3 samples get padded history, and with a 4-frame clip the first
sample was an "episode start" whose chunk ends in STOP — a policy trained on it learnt to stop 4
steps into every episode (measured: 34 of 50 val episodes stopped, most at step 4). k is the smallest integer with
(S + k C) / (N + k W) >= target, S the STOP frames, C the correct STOPs, N the frames, W the frames
all clips of one round add; when even k -> infinity cannot reach the target (C / W < target), k is
capped at max_copies and the achieved share is reported.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class StopAugmentation:
    copies: int
    clip_frames: int
    target_share: float
    frames_before: int
    stop_frames_before: int
    correct_stops: int
    frames_after: int
    stop_frames_after: int
    reachable: bool

    @property
    def share_before(self) -> float:
        return self.stop_frames_before / max(self.frames_before, 1)

    @property
    def share_after(self) -> float:
        return self.stop_frames_after / max(self.frames_after, 1)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["share_before"] = round(self.share_before, 4)
        d["share_after"] = round(self.share_after, 4)
        return d


def plan_stop_augmentation(
    episode_lengths: list[int],
    called_stop: list[bool],
    success: list[bool],
    target_share: float = 0.10,
    clip_frames: int = 7,
    max_copies: int = 50,
) -> StopAugmentation:
    """How many copies of each correct STOP clip reach target_share of STOP frames."""
    if not 0.0 <= target_share < 1.0:
        raise ValueError(f"stop share target must lie in [0, 1), got {target_share}")
    if clip_frames < 1 or max_copies < 0:
        raise ValueError(f"need clip_frames >= 1 and max_copies >= 0, got {clip_frames}, {max_copies}")
    if not len(episode_lengths) == len(called_stop) == len(success):
        raise ValueError("episode_lengths, called_stop and success must have one entry per episode")
    n = int(sum(episode_lengths))
    s = int(sum(bool(c) for c in called_stop))
    correct = [length for length, ok in zip(episode_lengths, success, strict=True) if ok]
    c = len(correct)
    w = int(sum(min(clip_frames, length) for length in correct))
    need = target_share * n - s
    reachable = True
    if need <= 0 or target_share == 0.0:
        k = 0
    elif c == 0 or c - target_share * w <= 0:
        k, reachable = (max_copies if c else 0), False
    else:
        k = min(max_copies, math.ceil(need / (c - target_share * w) - 1e-12))
        reachable = (s + k * c) / (n + k * w) >= target_share
    return StopAugmentation(
        copies=k,
        clip_frames=clip_frames,
        target_share=target_share,
        frames_before=n,
        stop_frames_before=s,
        correct_stops=c,
        frames_after=n + k * w,
        stop_frames_after=s + k * c,
        reachable=reachable,
    )
