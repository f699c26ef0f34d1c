"""Text -> fixed-length token ids of the shipped tokenizer, the form in which text reaches forward.

Ids carry no special tokens (the network adds <bos>/<eos> itself) and are right-padded with the
tokenizer's pad id, so a policy recovers the mask as ``ids != pad_id``. LeRobot features have fixed
shapes: the length is the longest text of the build rounded up to a multiple of 32, or a given
value (needed when shards built apart are merged: their features must match); longer texts are
truncated and counted.

The dataset builder and check.py read the shipped ``tokenizer.json`` with the ``tokenizers``
library directly (``ShippedTokenizer``): importing transformers for ``PreTrainedTokenizerFast``
cost ~5 s per process, half of what a stage-2 build of 30 episodes now takes. Both are the same
backend and give the same ids (tests/test_data_fast_writer.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROUND_TO = 32
TOKENIZER_FILE = Path(__file__).resolve().parent.parent / "assets" / "tokenizer" / "tokenizer.json"
PAD_TOKEN = "<pad>"


class ShippedTokenizer:
    """The shipped tokenizer without transformers: the calls the data code makes of
    ``PreTrainedTokenizerFast`` (``tok(texts, add_special_tokens=False)["input_ids"]``,
    ``pad_token_id``, ``len(tok)``), answered by the same ``tokenizers`` backend that
    ``PreTrainedTokenizerFast`` wraps, read from the same ``tokenizer.json``."""

    def __init__(self, path: str | Path = TOKENIZER_FILE):
        from tokenizers import Tokenizer

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"{path} not found; build it with `python -m lerobot_muvla.model.tokenizer`"
            )
        self._backend = Tokenizer.from_file(str(path))
        self._backend.no_truncation()
        self._backend.no_padding()
        pad = self._backend.token_to_id(PAD_TOKEN)
        if pad is None:
            raise ValueError(f"{path} has no {PAD_TOKEN} token")
        self.pad_token_id = int(pad)

    def __len__(self) -> int:
        return self._backend.get_vocab_size(with_added_tokens=True)

    def __call__(self, texts: list[str], add_special_tokens: bool = True) -> dict[str, list[list[int]]]:
        return {"input_ids": [e.ids for e in self._backend.encode_batch(list(texts), add_special_tokens)]}


def shipped_tokenizer() -> ShippedTokenizer:
    return ShippedTokenizer()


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
