"""One collected episode, stored as one file named by its episode index.

A file is written to a temporary name in the same folder and renamed into place, so after a crash
(even ``kill -9``) an episode either exists complete or not at all; resuming skips the indices whose
file exists. Layout: ``<dir>/episodes/episode_0000042.npz`` holding the arrays below plus ``meta``
and ``texts`` (UTF-8 JSON as uint8 arrays).
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

EPISODES_DIR = "episodes"
FILE_PATTERN = "episode_{:07d}.npz"
ARRAY_KEYS = ("rgb", "map", "state", "action", "distance", "collided")
TEXT_KEYS = ("description", "cot", "facts")
DEFAULT_LEVEL = 1  # zlib level of compressed episode files (numpy's savez_compressed uses 6)


@dataclass
class Trajectory:
    """Frames 0..T-1 (observation at t, action a_t) and distance d_0..d_T (d_T after the last action)."""

    index: int
    meta: dict
    rgb: np.ndarray  # (T, H, W, 3) uint8
    map: np.ndarray  # (T, S, S, 3) uint8
    state: np.ndarray  # (T, 3) float32 GPS+compass [x, y, yaw]
    action: np.ndarray  # (T,) int64 Habitat ids
    distance: np.ndarray  # (T + 1,) float32 geodesic distance to the goal's view points
    collided: np.ndarray  # (T,) bool: a_t was a blocked move
    description: list[str]  # D_t per frame
    cot: list[str]
    facts: list[str]  # MapFacts JSON per frame

    def __len__(self) -> int:
        return int(self.action.shape[0])

    def tail(self, frames: int) -> Trajectory:
        """The last ``frames`` frames (and their closing distance d_T), as a trajectory of its own."""
        if not 1 <= frames <= len(self):
            raise ValueError(f"tail of {frames} frames from a {len(self)}-frame trajectory")
        cut = {k: getattr(self, k)[-frames:] for k in (*ARRAY_KEYS, *TEXT_KEYS) if k != "distance"}
        return Trajectory(index=self.index, meta=self.meta, distance=self.distance[-(frames + 1) :], **cut)

    def validate(self, where: str = "") -> None:
        where = where or f"trajectory {self.index}"
        t = len(self)
        if t < 1:
            raise ValueError(f"{where}: no frames")
        expect = {
            "rgb": (t, None, None, 3),
            "map": (t, None, None, 3),
            "state": (t, 3),
            "distance": (t + 1,),
            "collided": (t,),
        }
        for key, shape in expect.items():
            arr = getattr(self, key)
            if arr.ndim != len(shape) or any(
                s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
            ):
                raise ValueError(f"{where}: {key} has shape {arr.shape}, expected {shape} for {t} frames")
        for key in TEXT_KEYS:
            if len(getattr(self, key)) != t:
                raise ValueError(f"{where}: {key} has {len(getattr(self, key))} entries for {t} frames")
        if self.action.min() < 0 or self.action.max() > 3:
            raise ValueError(f"{where}: action ids outside 0..3: {sorted(set(self.action.tolist()))}")


def episode_path(root: str | os.PathLike, index: int) -> Path:
    return Path(root) / EPISODES_DIR / FILE_PATTERN.format(index)


def _json_bytes(obj) -> np.ndarray:
    return np.frombuffer(json.dumps(obj, separators=(",", ":")).encode(), np.uint8)


def _write_npz(f, arrays: dict[str, np.ndarray], level: int | None) -> None:
    """np.savez (level None) or np.savez_compressed at a chosen zlib level: the same members
    ("<key>.npy") that np.load reads back. Level 1 deflates the flat-shaded frames about 2x faster
    than numpy's fixed level 6, for files ~1.5x larger."""
    method = zipfile.ZIP_STORED if level is None else zipfile.ZIP_DEFLATED
    with zipfile.ZipFile(f, mode="w", compression=method, compresslevel=level, allowZip64=True) as zf:
        for key, arr in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(arr), allow_pickle=False)


def save_trajectory(
    root: str | os.PathLike, traj: Trajectory, compress: bool = False, level: int = DEFAULT_LEVEL
) -> Path:
    """Atomically write ``traj`` as episode_<index>.npz under root/episodes (zlib ``level`` 1..9
    when ``compress``)."""
    if not 1 <= level <= 9:
        raise ValueError(f"zlib compression level must lie in 1..9, got {level}")
    traj.validate()
    path = episode_path(root, traj.index)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: getattr(traj, k) for k in ARRAY_KEYS}
    arrays["meta"] = _json_bytes(traj.meta)
    arrays["texts"] = _json_bytes({k: getattr(traj, k) for k in TEXT_KEYS})
    # The writer's pid in the name: a resume removes only temporaries whose writer is gone.
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.{os.getpid()}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            _write_npz(f, arrays, level if compress else None)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _open(path: Path):
    if not path.is_file():
        raise FileNotFoundError(f"trajectory file not found: {path}")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise ValueError(f"trajectory file {path} is not a readable .npz: {e}") from e


def load_meta(path: str | os.PathLike) -> dict:
    """Only the metadata of a trajectory file (cheap: one small member of the zip)."""
    path = Path(path)
    with _open(path) as z:
        if "meta" not in z.files:
            raise ValueError(f"trajectory file {path} has no 'meta' entry")
        return json.loads(z["meta"].tobytes())


def load_trajectory(path: str | os.PathLike) -> Trajectory:
    path = Path(path)
    with _open(path) as z:
        missing = [k for k in (*ARRAY_KEYS, "meta", "texts") if k not in z.files]
        if missing:
            raise ValueError(f"trajectory file {path} lacks {missing}")
        meta = json.loads(z["meta"].tobytes())
        texts = json.loads(z["texts"].tobytes())
        arrays = {k: z[k] for k in ARRAY_KEYS}
    for k in TEXT_KEYS:
        if k not in texts:
            raise ValueError(f"trajectory file {path}: texts lack {k!r}")
    traj = Trajectory(index=int(meta["index"]), meta=meta, **arrays, **{k: texts[k] for k in TEXT_KEYS})
    traj.validate(str(path))
    return traj


def list_trajectories(root: str | os.PathLike) -> dict[int, Path]:
    """{episode index: file} of the complete episode files under root/episodes."""
    d = Path(root) / EPISODES_DIR
    if not d.is_dir():
        return {}
    out = {}
    for p in d.glob("episode_*.npz"):
        try:
            out[int(p.stem.split("_")[1])] = p
        except (IndexError, ValueError):
            continue
    return dict(sorted(out.items()))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(root: str | os.PathLike) -> int:
    """Delete the .tmp files that interrupted writers left behind (writer pid no longer running on
    this machine; shards sharing a folder keep their in-flight files); returns how many."""
    d = Path(root) / EPISODES_DIR
    removed = 0
    for p in d.glob("*.tmp") if d.is_dir() else []:
        parts = p.name.split(".")
        pid = int(parts[2]) if len(parts) > 3 and parts[2].isdigit() else None
        if pid is None or pid == os.getpid() or not _pid_alive(pid):
            p.unlink(missing_ok=True)
            removed += 1
    return removed


def load_texts(path: str | os.PathLike) -> dict[str, list[str]]:
    """Only the per-frame texts of a trajectory file (skips the images)."""
    path = Path(path)
    with _open(path) as z:
        if "texts" not in z.files:
            raise ValueError(f"trajectory file {path} has no 'texts' entry")
        return json.loads(z["texts"].tobytes())
