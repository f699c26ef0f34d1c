"""Validate a stage dataset and summarise it: readable parquet files, meta/info.json against their
columns, features and dtypes, action ids, finite values, per-episode z-scored rewards, text present
and equal to its token ids, episode metadata.

Reads the parquet files directly (images are only spot-checked), so it stays fast on big datasets.
Every violation names the episode and the column; a file that cannot be read at all is an error
naming the file (nothing else can be checked then).
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_muvla.constants import ACTION_NAMES, NUM_ACTIONS
from lerobot_muvla.data import features as F
from lerobot_muvla.data.preflight import info_vs_data, parquet_files, read_footers
from lerobot_muvla.data.rewards import rtg
from lerobot_muvla.data.writer import BUILD_INFO

ZSCORE_TOL = 1e-3
MAX_REPORTED = 50


@dataclass(frozen=True)
class Violation:
    episode: int | None
    column: str
    message: str

    def __str__(self) -> str:
        where = f"episode {self.episode}" if self.episode is not None else "dataset"
        return f"{where}, column {self.column}: {self.message}"


def _stage_of(features: dict, build: dict) -> str:
    if build.get("stage") in F.STAGES:
        return build["stage"]
    if F.REWARD in features:
        return "stage3"
    return "stage1" if F.FACTS_TEXT in features else "stage2"


def check_features(features: dict, stage: str, build: dict) -> list[Violation]:
    out = []
    img = build.get("map", {}).get("image_size")
    rgb = build.get("map", {}).get("sensor_width")
    required = F.stage_features(
        stage,
        img or features.get(F.MAP, {}).get("shape", [128])[0],
        rgb or features.get(F.RGB, {}).get("shape", [128])[0],
        features.get(F.DESCRIPTION_IDS, {}).get("shape", [1])[0],
        features.get(F.COT_IDS, {}).get("shape", [1])[0],
        with_description=build.get("ablation", {}).get("description", True),
        with_cot=build.get("ablation", {}).get("cot", True),
    )
    for key, spec in required.items():
        if key not in features:
            out.append(Violation(None, key, "missing feature"))
            continue
        got = features[key]
        if got["dtype"] != spec["dtype"]:
            out.append(Violation(None, key, f"dtype {got['dtype']!r}, expected {spec['dtype']!r}"))
        if tuple(got["shape"]) != tuple(spec["shape"]):
            out.append(Violation(None, key, f"shape {tuple(got['shape'])}, expected {tuple(spec['shape'])}"))
    for key, spec in features.items():
        if key.startswith("observation.") and spec["dtype"] == "string":
            out.append(
                Violation(None, key, "string feature under observation.* breaks collation with delta indices")
            )
    if any(k.startswith("observation.") and "distance" in k for k in features):
        out.append(Violation(None, F.DISTANCE, "the privileged distance must not be an observation.* key"))
    return out


def _read_frames(root: Path, features: dict, present: set[str] | None = None) -> dict[str, np.ndarray]:
    """Every non-image feature's column; those missing from the files (present) are left out."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((root / "data").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root}: no data/*/*.parquet files")
    cols = [
        k
        for k, s in features.items()
        if s["dtype"] not in ("image", "video") and (present is None or k in present)
    ]
    table = pa.concat_tables([pq.read_table(f, columns=cols) for f in files])
    out = {}
    for k in cols:
        col = table.column(k).combine_chunks()
        if pa.types.is_fixed_size_list(col.type):
            out[k] = col.flatten().to_numpy(zero_copy_only=False).reshape(len(col), col.type.list_size)
        elif pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
            rows = col.to_pylist()
            if len({len(r) for r in rows}) > 1:
                raise ValueError(f"{root}: column {k} holds lists of different lengths")
            out[k] = np.asarray(rows)
        elif pa.types.is_string(col.type) or pa.types.is_large_string(col.type):
            out[k] = np.asarray(col.to_pylist(), dtype=object)
        else:
            out[k] = col.to_numpy(zero_copy_only=False)
    return out


def _spot_check_images(root: Path, features: dict) -> list[Violation]:
    import io

    import pyarrow.parquet as pq
    from PIL import Image

    out = []
    first = sorted((root / "data").rglob("*.parquet"))[0]
    names = set(pq.ParquetFile(first).schema_arrow.names)
    for key, spec in features.items():
        if spec["dtype"] != "image" or key not in names:
            continue
        cell = pq.ParquetFile(first).read_row_group(0, columns=[key]).column(key)[0].as_py()
        try:
            im = Image.open(io.BytesIO(cell["bytes"]))
            arr = np.asarray(im)
        except Exception as e:  # noqa: BLE001 - any decoding failure is a violation
            out.append(Violation(0, key, f"first image does not decode: {e}"))
            continue
        if arr.shape != tuple(spec["shape"]) or arr.dtype != np.uint8:
            out.append(
                Violation(0, key, f"image {arr.shape} {arr.dtype}, expected {tuple(spec['shape'])} uint8")
            )
    return out


def _episode_checks(ep: int, rows: np.ndarray, data: dict, meta: dict, build: dict, tok) -> list[Violation]:
    out: list[Violation] = []
    fi = data["frame_index"][rows]
    if not np.array_equal(fi, np.arange(len(rows))):
        out.append(Violation(ep, "frame_index", "frames are not 0..n-1 in order"))
    for key, values in data.items():
        v = values[rows]
        if v.dtype.kind == "f":
            bad = ~np.isfinite(v)
            if bad.any():
                frames = np.flatnonzero(bad.reshape(len(rows), -1).any(1))
                out.append(
                    Violation(
                        ep, key, f"{int(bad.sum())} non-finite value(s), first at frame {int(frames[0])}"
                    )
                )
    a = data[F.ACTION][rows]
    finite = np.isfinite(a)
    bad = finite & ((a != np.round(a)) | (a < 0) | (a >= NUM_ACTIONS))
    if bad.any():
        f0 = int(np.flatnonzero(bad)[0])
        out.append(Violation(ep, F.ACTION, f"action id {a[f0]:g} at frame {f0} outside 0..{NUM_ACTIONS - 1}"))
    if F.DONE in data and not bool(data[F.DONE][rows][-1]):
        out.append(Violation(ep, F.DONE, "last frame is not done"))
    augmented = bool(meta.get("muvla/augmented", False))
    if F.HISTORY_ONLY in data:
        h = np.asarray(data[F.HISTORY_ONLY][rows]).reshape(-1).astype(bool)
        n_h = int(h.sum())
        if n_h and not augmented:
            out.append(Violation(ep, F.HISTORY_ONLY, f"{n_h} history-only frame(s) in a real episode"))
        elif n_h and (n_h == len(h) or not h[:n_h].all()):
            out.append(
                Violation(ep, F.HISTORY_ONLY, "history-only frames must be the clip's first frames, not all")
            )
    reward_cols = [F.REWARD, *F.REWARD_COLUMNS.values()]
    if not augmented:
        for key in (k for k in reward_cols if k in data):
            r = data[key][rows].astype(np.float64)
            if not np.all(np.isfinite(r)):
                continue
            mu, sd = float(r.mean()), float(r.std())
            zero = bool(np.all(np.abs(r) < 1e-6))
            if not zero and (abs(mu) > ZSCORE_TOL or abs(sd - 1.0) > ZSCORE_TOL):
                out.append(Violation(ep, key, f"not z-scored per episode: mean {mu:.4g}, std {sd:.4g}"))
        if F.RTG in data and F.REWARD in data and np.all(np.isfinite(data[F.REWARD][rows])):
            rb = build.get("reward", {})
            want = rtg(data[F.REWARD][rows], rb.get("rtg_horizon", 4), rb.get("rtg_gamma", 0.9))
            if not np.allclose(want, data[F.RTG][rows], atol=1e-4):
                out.append(Violation(ep, F.RTG, "does not equal the RTG of next.reward"))
    if F.DISTANCE in data:
        d = data[F.DISTANCE][rows]
        if np.any(d[np.isfinite(d)] < 0):
            out.append(Violation(ep, F.DISTANCE, "negative distance"))
    for ids_key, text_key in ((F.DESCRIPTION_IDS, F.DESCRIPTION_TEXT), (F.COT_IDS, F.COT_TEXT)):
        if text_key in data:
            texts = data[text_key][rows]
            empty = [i for i, s in enumerate(texts) if not isinstance(s, str) or not s.strip()]
            if empty:
                out.append(Violation(ep, text_key, f"{len(empty)} empty text(s), first at frame {empty[0]}"))
        if ids_key in data:
            ids = data[ids_key][rows]
            pad = tok.pad_token_id if tok is not None else 0
            if ids.min() < 0 or (tok is not None and ids.max() >= len(tok)):
                out.append(
                    Violation(
                        ep, ids_key, f"token ids outside the tokenizer's range: {ids.min()}..{ids.max()}"
                    )
                )
            no_text = np.flatnonzero((ids != pad).sum(1) == 0)
            if len(no_text):
                out.append(
                    Violation(
                        ep, ids_key, f"{len(no_text)} frame(s) with no token, first at {int(no_text[0])}"
                    )
                )
            if tok is not None and text_key in data and not empty:
                enc = _encoded(tok, list(data[text_key][rows]))
                length = ids.shape[1]
                for i, e in enumerate(enc):
                    e = e[:length]
                    if not (np.array_equal(ids[i, : len(e)], e) and np.all(ids[i, len(e) :] == pad)):
                        out.append(Violation(ep, ids_key, f"ids at frame {i} do not encode {text_key}"))
                        break
    return out


def _encoded(tok, texts: list[str]) -> list[list[int]]:
    """Token ids of each text, each distinct text tokenised once (stop clips repeat their texts)."""
    distinct = list(dict.fromkeys(texts))
    ids = dict(zip(distinct, tok(distinct, add_special_tokens=False)["input_ids"], strict=True))
    return [ids[t] for t in texts]


def check_dataset(root: str | Path, tokenizer=None) -> tuple[list[Violation], dict]:
    """(violations, summary) of the dataset at root."""
    import pandas as pd

    root = Path(root)
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise FileNotFoundError(f"{info_path} not found: {root} is not a LeRobotDataset root")
    info = json.loads(info_path.read_text())
    features = info["features"]
    build = json.loads((root / BUILD_INFO).read_text()) if (root / BUILD_INFO).is_file() else {}
    stage = _stage_of(features, build)
    # Footers first: a truncated file is a ValueError naming it, not pyarrow's error mid-read.
    columns = read_footers(parquet_files(root, ("data", "meta")))
    data_columns = {p: c for p, c in columns.items() if p.is_relative_to(root / "data")}
    violations = check_features(features, stage, build)
    violations += [
        Violation(None, "meta/info.json", p) for p in info_vs_data(root, features, data_columns)[0]
    ]
    present = set().union(*data_columns.values()) if data_columns else None
    data = _read_frames(root, features, present)
    violations += _spot_check_images(root, features)
    ep_files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    episodes = (
        pd.concat([pd.read_parquet(p) for p in ep_files]).set_index("episode_index") if ep_files else None
    )
    if tokenizer is None and any(k in features for k in F.TEXT_ID_KEYS):
        from lerobot_muvla.data.text import shipped_tokenizer

        tokenizer = shipped_tokenizer()
    by_ep: dict[int, list[int]] = defaultdict(list)
    for row, ep in enumerate(data["episode_index"]):
        by_ep[int(ep)].append(row)
    for ep, rows in sorted(by_ep.items()):
        meta = {}
        if episodes is None or ep not in episodes.index:
            violations.append(Violation(ep, "meta/episodes", "episode missing from meta/episodes"))
        else:
            meta = episodes.loc[ep].to_dict()
            missing = [c for c in F.EPISODE_COLUMNS if c not in meta]
            if missing:
                violations.append(Violation(ep, missing[0], f"episode metadata lacks {missing}"))
        violations += _episode_checks(ep, np.asarray(rows), data, meta, build, tokenizer)
    summary = summarize(data, episodes, features, stage, build, info)
    return violations, summary


def summarize(data: dict, episodes, features: dict, stage: str, build: dict, info: dict) -> dict:
    a = data[F.ACTION]
    a_int = np.where(np.isfinite(a), np.round(a), -1).astype(np.int64).reshape(-1)
    hist = Counter(a_int.tolist())
    n = len(a)
    trained = np.ones(n, bool)  # frames with an action loss: history-only clip frames have none
    if F.HISTORY_ONLY in data:
        trained = ~np.asarray(data[F.HISTORY_ONLY]).reshape(-1).astype(bool)
    n_trained = int(trained.sum())
    per_source: dict[str, dict] = {}
    n_aug = 0
    if episodes is not None and "muvla/source" in episodes:
        real = episodes[~episodes["muvla/augmented"].astype(bool)]
        n_aug = int(len(episodes) - len(real))
        for name, g in real.groupby("muvla/source"):
            per_source[str(name)] = {
                "episodes": int(len(g)),
                "frames": int(g["length"].sum()),
                "success": round(float(g["muvla/success"].astype(float).mean()), 3),
                "spl": round(float(g["muvla/spl"].astype(float).mean()), 3),
            }
    return {
        "stage": stage,
        "episodes": int(info.get("total_episodes", len(set(data["episode_index"].tolist())))),
        "augmented_episodes": n_aug,
        "frames": int(n),
        "action_histogram": {
            (ACTION_NAMES[k] if 0 <= k < NUM_ACTIONS else f"invalid({k})"): int(v)
            for k, v in sorted(hist.items())
        },
        "history_only_frames": int(n - n_trained),
        "stop_share": round(int((a_int[trained] == 0).sum()) / max(n_trained, 1), 4),
        "per_source": per_source,
        "success": round(
            sum(s["success"] * s["episodes"] for s in per_source.values())
            / max(sum(s["episodes"] for s in per_source.values()), 1),
            3,
        ),
        "text_lengths": build.get("text_lengths"),
        "stop_augmentation": build.get("stop_augmentation"),
        "reward": build.get("reward"),
        "features": {k: {"dtype": v["dtype"], "shape": list(v["shape"])} for k, v in features.items()},
    }


def format_report(summary: dict, violations: list[Violation]) -> str:
    lines = [
        f"{summary['stage']}: {summary['episodes']} episodes ({summary['augmented_episodes']} stop-augmentation "
        f"clips), {summary['frames']} frames ({summary['history_only_frames']} history-only), "
        f"stop share {summary['stop_share']:.3f} of the trained frames",
        "actions: " + ", ".join(f"{k} {v}" for k, v in summary["action_histogram"].items()),
        f"{'source agent':<24} {'episodes':>8} {'frames':>8} {'success':>8} {'spl':>6}",
    ]
    for name, s in summary["per_source"].items():
        lines.append(f"{name:<24} {s['episodes']:>8} {s['frames']:>8} {s['success']:>8.3f} {s['spl']:>6.3f}")
    if violations:
        lines.append(f"{len(violations)} violation(s):")
        lines += [f"  {v}" for v in violations[:MAX_REPORTED]]
        if len(violations) > MAX_REPORTED:
            lines.append(f"  ... and {len(violations) - MAX_REPORTED} more")
    else:
        lines.append("OK: no violations")
    return "\n".join(lines)
