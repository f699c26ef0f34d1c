"""Read a training sample's delta-index window once, for the MUVLA stage datasets.

LeRobot 0.6.1's ``DatasetReader._query_hf_dataset`` reads the window's rows once per delta key
(``hf_dataset[key][rows]``); with its custom formatting transform every such read decodes every
column of those rows. A stage-2 sample has five keys with delta indices (RGB, map, state, D_t ids,
action), so it decodes 42 PNG images where its 7 rows hold 14, and a sample costs ~30 ms on one core,
about as much CPU as the model step spends on it (docs/policy.md, "Where the training time goes"). This
reader makes one ``hf_dataset[rows]`` call for the union of the window's rows and slices every key
from it: the same tensors, 16 decodes instead of 42 and two formatting passes instead of six.

It is put in place on each reader of a dataset built by lerobot_muvla (its ``meta/muvla.json``, no
video keys) when the reader is made, as an attribute of that reader, so it travels with the dataset
into DataLoader workers (lerobot-train spawns them) and every other dataset keeps LeRobot's own
method, untouched. The plugin installs it on import (``lerobot_muvla.lerobot_plugin``);
``MUVLA_WINDOW_READER=0`` in the environment leaves LeRobot's reader as it is (the benchmark's
plain arm).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

from lerobot_muvla.data.writer import BUILD_INFO

SWITCH = "MUVLA_WINDOW_READER"

_lerobot_init = None  # LeRobot's own DatasetReader.__init__


def is_muvla_dataset(reader) -> bool:
    return (Path(reader.root) / BUILD_INFO).is_file() and not reader._meta.video_keys


def query_window(reader, query_indices: dict[str, list[int]]) -> dict:
    """{key: stacked rows} for every key of query_indices, from one read of the rows they name."""
    import torch

    to_relative = reader._absolute_to_relative_idx
    relative = {
        key: q if to_relative is None else [to_relative[i] for i in q] for key, q in query_indices.items()
    }
    rows = sorted({i for q in relative.values() for i in q})
    window = reader.hf_dataset[rows]
    position = {row: n for n, row in enumerate(rows)}
    return {key: torch.stack([window[key][position[i]] for i in q]) for key, q in relative.items()}


def _init(self, *args, **kwargs) -> None:
    _lerobot_init(self, *args, **kwargs)
    if is_muvla_dataset(self):
        self._query_hf_dataset = functools.partial(query_window, self)


def install() -> bool:
    """Make new readers of our datasets read windows once (idempotent); False where switched off or
    where LeRobot's reader is not the one this was written against (then nothing changes)."""
    global _lerobot_init
    if os.environ.get(SWITCH, "1") == "0":
        return False
    from lerobot.datasets.dataset_reader import DatasetReader

    if not callable(getattr(DatasetReader, "_query_hf_dataset", None)):
        return False
    if DatasetReader.__init__ is not _init:
        _lerobot_init = DatasetReader.__init__
        DatasetReader.__init__ = _init
    return True
