"""Stop-action augmentation for behaviour cloning (paper: "explicit data augmentation, with a
particular focus on increasing the frequency of stop actions").

Method: a correct STOP is the last frame of a successful episode. Each is copied k times as a short
extra episode holding its last ``clip_frames`` frames. Only the clip's last ``TRAINED_CLIP_FRAMES``
(= the chunk, 4) frames are trained on: they are the samples whose action chunk t..t+3 reaches the
STOP. The frames before them are there only to be those samples' history t-3..t-1, and are marked
``augment.history_only`` (no action loss): a clip starts a LeRobot episode, so their own samples
have padded history, like an episode start, and chunks of moves towards a goal. Trained on, they
taught "an episode starts a few steps before a STOP" — measured: with 4-frame clips (no history)
34 of 50 val episodes stopped, most at step 4; with 7-frame clips all trained, a stage-2
checkpoint called STOP as its 5th action in 4 of 4 val episodes. The default, 7 = chunk_size + n_history, is
the shortest clip that gives every trained sample its real history. The share counts trained
frames: k is the smallest integer with (S + k C) / (N + k W) >= target, S the STOP frames, C the
correct STOPs, N the frames, W the trained frames all clips of one round add; when even
k -> infinity cannot reach the target (C / W < target), k is capped at max_copies and the achieved
share is reported.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

TRAINED_CLIP_FRAMES = 4  # the policy's action chunk: the samples whose chunk reaches the STOP


def history_only_frames(clip_len: int) -> int:
    """How many leading frames of a clip of ``clip_len`` frames are history only."""
    return max(0, clip_len - TRAINED_CLIP_FRAMES)


@dataclass(frozen=True)
class StopAugmentation:
    copies: int
    clip_frames: int
    target_share: float
    frames_before: int
    stop_frames_before: int
    correct_stops: int
    frames_after: int  # written, history-only frames included
    stop_frames_after: int
    reachable: bool
    trained_frames_after: int  # frames_after minus the history-only frames

    @property
    def history_only_frames(self) -> int:
        return self.frames_after - self.trained_frames_after

    @property
    def share_before(self) -> float:
        return self.stop_frames_before / max(self.frames_before, 1)

    @property
    def share_after(self) -> float:
        """STOP share of the frames trained on (history-only frames carry no action loss)."""
        return self.stop_frames_after / max(self.trained_frames_after, 1)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["share_before"] = round(self.share_before, 4)
        d["share_after"] = round(self.share_after, 4)
        d["history_only_frames"] = self.history_only_frames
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
    written = int(sum(min(clip_frames, length) for length in correct))
    w = int(sum(min(clip_frames, length) - history_only_frames(min(clip_frames, length)) for length in correct))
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
        frames_after=n + k * written,
        stop_frames_after=s + k * c,
        reachable=reachable,
        trained_frames_after=n + k * w,
    )
