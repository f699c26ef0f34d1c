"""Checks of a training dataset against a MUVLA config, run before LeRobot reads its data files.

LeRobot's own failures on these datasets are hard to read: a ``meta/info.json`` that does not list
every column of the parquet files ends in ``datasets``' ``CastError`` (both schemas printed, no
name), a truncated parquet file in ``DatasetGenerationError`` (the file named only in a log line
far above), and a stage-3 run on a stage-2 dataset in an ``AttributeError`` at step 0 (LeRobot's
processor puts ``next.reward = 0.0`` into a batch without rewards). These checks name the file and
the feature and say what to do. They read parquet footers, not data.
"""

from __future__ import annotations

from pathlib import Path

from lerobot_muvla.data.features import COT_IDS, DESCRIPTION_IDS, MAP, REWARD

BUILD = "dataset_scripts/build_stages.py"
NOT_IN_PARQUET = ("video",)  # LeRobot stores videos as mp4 files beside the parquet files
BOOKKEEPING = ("timestamp", "frame_index", "episode_index", "index", "task_index")  # every dataset's


def parquet_files(root: str | Path, folders: tuple[str, ...] = ("data",)) -> list[Path]:
    root = Path(root)
    return sorted(p for folder in folders for p in (root / folder).rglob("*.parquet"))


def read_footers(files: list[Path]) -> dict[Path, list[str]]:
    """{file: its column names}, from the footers only; a ValueError naming every unreadable file."""
    import pyarrow.parquet as pq

    columns, bad = {}, []
    for path in files:
        try:
            columns[path] = pq.ParquetFile(path).schema_arrow.names
        except (OSError, ValueError) as e:  # pyarrow's ArrowInvalid is a ValueError
            bad.append(f"{path} ({_first_sentence(e)})")
    if bad:
        raise ValueError(
            f"{len(bad)} parquet file(s) cannot be read (truncated, or not parquet): "
            + "; ".join(bad)
            + f". Rebuild the dataset ({BUILD}), or copy or download it again."
        )
    return columns


def _first_sentence(e: Exception) -> str:
    lines = str(e).strip().splitlines()
    return lines[0].split(". ")[0] if lines else type(e).__name__


def info_vs_data(root: str | Path, features: dict, columns: dict[Path, list[str]]) -> tuple[list[str], set]:
    """(problems, columns info.json does not list) where meta/info.json and the data files disagree."""
    info = Path(root) / "meta" / "info.json"
    listed = {k for k, spec in features.items() if _dtype(spec) not in NOT_IN_PARQUET}
    for path, names in columns.items():
        unlisted = [n for n in names if n not in listed]
        absent = sorted(listed - set(names))
        problems = []
        if unlisted:
            problems.append(
                f"{info} does not list the feature(s) {', '.join(map(repr, unlisted))} that {path} holds "
                f"(LeRobot fails to load it with a CastError): restore meta/info.json or rebuild the dataset ({BUILD})"
            )
        if absent:
            problems.append(
                f"{path} lacks the feature(s) {', '.join(map(repr, absent))} that {info} lists: "
                f"rebuild the dataset ({BUILD})"
            )
        if problems:
            return problems, set(unlisted)  # one file says it; the others are usually the same
    return [], set()


def _dtype(spec) -> str | None:
    return spec.get("dtype") if isinstance(spec, dict) else getattr(spec, "dtype", None)


def stage_needs(config) -> dict[str, tuple[str, str]]:
    """{feature: (who needs it, where it comes from)} beyond RGB and action (validate_features)."""
    needs = {}
    if config.use_map:
        needs[MAP] = ("MUVLA (use_map=True)", f"built by {BUILD}; --policy.use_map=false trains without it")
    if config.stage == "reward_amplification":
        needs[REWARD] = ("stage reward_amplification", f"built by {BUILD} as stage3")
    if config.stage == "map_understanding":
        for key, switch, enabled in (
            (DESCRIPTION_IDS, "use_description", config.use_description),
            (COT_IDS, "use_cot", config.use_cot),
        ):
            if enabled:
                needs[key] = (
                    "stage map_understanding",
                    f"built by {BUILD} as stage1; --policy.{switch}=false trains without it",
                )
    return needs


def check_training_dataset(config, dataset_meta) -> None:
    """A ValueError naming the feature and the file if this dataset cannot train this config.

    ``dataset_meta``: LeRobot's ``LeRobotDatasetMetadata`` (``root``, ``repo_id``, ``features``);
    what it lacks goes unchecked, and so do data files not on disk yet (a hub dataset before its
    download).
    """
    root = getattr(dataset_meta, "root", None)
    features = getattr(dataset_meta, "features", None)
    features = features if isinstance(features, dict) else None
    problems, unlisted = [], set()
    if root is not None and Path(root).is_dir():
        columns = read_footers(parquet_files(root))
        if features is not None:
            problems, unlisted = info_vs_data(root, features, columns)
    if features is not None:
        repo_id = getattr(dataset_meta, "repo_id", None)
        where = f"{root}/meta/info.json" if root is not None else "the dataset"
        where = f"{repo_id} ({where})" if repo_id else where
        has = ", ".join(k for k in features if k not in BOOKKEEPING)
        for key, (who, source) in stage_needs(config).items():
            if key not in features and key not in unlisted:
                problems.append(f"{who} needs the dataset feature {key!r} ({source}); {where} has: {has}")
    if problems:
        raise ValueError("\n".join(problems))
