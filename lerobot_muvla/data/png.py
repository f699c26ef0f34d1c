"""PNG bytes and statistics of an episode's image frames, optionally in worker processes.

``LeRobotDataset.add_frame`` writes each image feature's frame with ``PIL.Image.fromarray(frame)
.save(path, compress_level=6)`` and later embeds the file's bytes in the parquet file; saving to
memory with the same settings gives the same bytes (tests/test_data_fast_writer.py compares them).
Pillow holds the GIL while it deflates into a Python buffer, so threads would not encode in
parallel: ``ImagePool`` uses processes, each encoding a whole frame stack and computing its
statistics (data/episode_stats.py) while the writer prepares the next episodes.
"""

from __future__ import annotations

import io
from concurrent.futures import Future, ProcessPoolExecutor

import numpy as np

COMPRESS_LEVEL = 6  # DatasetWriter.add_frame: 6 for "image" features (1 only for video staging frames)


def encode_png(frame: np.ndarray) -> bytes:
    """One (H, W, 3) uint8 frame as LeRobot's image writer stores it."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="PNG", compress_level=COMPRESS_LEVEL)
    return buf.getvalue()


def encode_and_measure(frames: np.ndarray) -> tuple[list[bytes], dict]:
    """(PNG bytes of each frame, LeRobot's per-episode statistics of the stack)."""
    from lerobot_muvla.data.episode_stats import image_stats

    return [encode_png(f) for f in frames], image_stats(frames)


class ImagePool:
    """``encode_and_measure`` in ``workers`` spawned processes (0: at once, in this process).

    ``submit`` returns a handle at once; ``result`` waits for that stack's (bytes, statistics)."""

    def __init__(self, workers: int = 0):
        self.workers = int(workers)
        self._pool: ProcessPoolExecutor | None = None
        if self.workers > 0:
            import multiprocessing as mp

            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"))

    def submit(self, frames: np.ndarray) -> Future | tuple[list[bytes], dict]:
        if self._pool is None:
            return encode_and_measure(frames)
        return self._pool.submit(encode_and_measure, np.ascontiguousarray(frames))

    @staticmethod
    def result(handle: Future | tuple[list[bytes], dict]) -> tuple[list[bytes], dict]:
        return handle.result() if isinstance(handle, Future) else handle

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
