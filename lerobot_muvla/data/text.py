"""Text -> fixed-length token ids of the shipped tokenizer, the form in which text reaches forward.

Ids carry no special tokens (the network adds <bos>/<eos> itself) and are right-padded with the
tokenizer's pad id, so a policy recovers the mask as ``ids != pad_id``. LeRobot features have fixed
shapes: the length is the longest text of the build rounded up to a multiple of 32, or a given
value (needed when shards built apart are merged: their features must match); longer texts are
truncated and counted.
"""

from __future__ import annotations

import numpy as np

ROUND_TO = 32


def shipped_tokenizer():
    from lerobot_muvla.model.tokenizer import load_tokenizer

    return load_tokenizer()


def token_lists(tokenizer, texts: list[str]) -> list[list[int]]:
    if not texts:
        return []
    return tokenizer(list(texts), add_special_tokens=False)["input_ids"]


def rounded_length(max_tokens: int) -> int:
    return max(ROUND_TO, -(-int(max_tokens) // ROUND_TO) * ROUND_TO)


def pad_ids(lists: list[list[int]], length: int, pad_id: int) -> tuple[np.ndarray, int]:
    """(N, length) int64 ids, right-padded; and how many lists were truncated."""
    out = np.full((len(lists), length), pad_id, np.int64)
    truncated = 0
    for i, ids in enumerate(lists):
        if len(ids) > length:
            truncated += 1
            ids = ids[:length]
        out[i, : len(ids)] = ids
    return out, truncated
