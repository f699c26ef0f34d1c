"""The shipped word-level tokenizer: builds it from the map-text vocabulary and loads it offline.

The map descriptions, CoT and instructions come from a closed grammar (lerobot_muvla.mapping.vocabulary),
so a word-level vocabulary covers every generated text with no unknown token and keeps sequences short.
The split is the vocabulary module's own: words (hyphenated directions such as "ahead-left" stay one
token), integers and single punctuation characters. Case is kept, because the fact parser of the
mapping package reads the generated text back case-sensitively ("Objects: ..."); every word is also
present in lower case, so a lower-cased instruction still tokenizes without unknowns.

Rebuild the shipped files after the vocabulary changes:  python -m lerobot_muvla.model.tokenizer
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from collections.abc import Iterable
from pathlib import Path

from tokenizers import Regex, Tokenizer, models, pre_tokenizers
from transformers import PreTrainedTokenizerFast

from lerobot_muvla.constants import ACTION_NAMES, CATEGORIES, task_description

SHIPPED_TOKENIZER_DIR = Path(__file__).resolve().parent.parent / "assets" / "tokenizer"

PAD, UNK, BOS, EOS, SEP = "<pad>", "<unk>", "<bos>", "<eos>", "<sep>"
# One token per Habitat action id, in id order (0 stop, 1 move_forward, 2 turn_left, 3 turn_right).
ACTION_TOKENS: tuple[str, ...] = ("<stop>", "<forward>", "<left>", "<right>")
# Fixed order, so the special ids never move when the word list changes: pad 0, unk 1, bos 2, ...
SPECIAL_TOKENS: tuple[str, ...] = (PAD, UNK, BOS, EOS, SEP, *ACTION_TOKENS)

# The same split as lerobot_muvla.mapping.vocabulary.tokenize (tests hold the two together).
WORD_PATTERN = r"[A-Za-z]+(?:-[A-Za-z]+)*|\d+|[^\sA-Za-z\d]"
_NO_SPACE_BEFORE = re.compile(r" ([.,;:)\]!?])")
_NO_SPACE_AFTER = re.compile(r"([(\[]) ")


def always_included_words() -> list[str]:
    """Words the model needs whatever the map-text vocabulary says: instructions and action names."""
    texts = [task_description(c) for c in CATEGORIES] + [name.replace("_", " ") for name in ACTION_NAMES]
    return [w for text in texts for w in re.findall(WORD_PATTERN, text)]


def default_vocabulary() -> tuple[str, ...]:
    """The map-text vocabulary of the mapping package (the source of truth for the shipped files)."""
    from lerobot_muvla.mapping.vocabulary import VOCABULARY

    return tuple(VOCABULARY)


def vocabulary_tokens(vocabulary: Iterable[str]) -> list[str]:
    """Ordered, de-duplicated word list: specials, then the vocabulary, then lower-case variants."""
    words = list(vocabulary) + always_included_words()
    for word in words:
        if not isinstance(word, str) or not word or re.fullmatch(WORD_PATTERN, word) is None:
            raise ValueError(f"vocabulary entry {word!r} is not one token under the split {WORD_PATTERN!r}")
    ordered: dict[str, None] = dict.fromkeys(SPECIAL_TOKENS)
    ordered.update(dict.fromkeys(words))
    ordered.update(dict.fromkeys(w.lower() for w in words))
    return list(ordered)


def build_tokenizer(vocabulary: Iterable[str], out_dir: str | Path) -> PreTrainedTokenizerFast:
    """Write a word-level tokenizer for ``vocabulary`` to ``out_dir`` (atomically) and return it loaded."""
    tokens = vocabulary_tokens(vocabulary)
    backend = Tokenizer(models.WordLevel(vocab={t: i for i, t in enumerate(tokens)}, unk_token=UNK))
    backend.pre_tokenizer = pre_tokenizers.Sequence(
        [pre_tokenizers.WhitespaceSplit(), pre_tokenizers.Split(Regex(WORD_PATTERN), behavior="isolated")]
    )
    backend.add_special_tokens(list(SPECIAL_TOKENS))
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=backend,
        pad_token=PAD,
        unk_token=UNK,
        bos_token=BOS,
        eos_token=EOS,
        sep_token=SEP,
        additional_special_tokens=list(ACTION_TOKENS),
        clean_up_tokenization_spaces=False,
        model_max_length=4096,
    )
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir.parent, prefix=f".{out_dir.name}.") as tmp:
        tokenizer.save_pretrained(tmp)
        out_dir.mkdir(exist_ok=True)
        for item in Path(tmp).iterdir():
            os.replace(item, out_dir / item.name)
    return load_tokenizer(out_dir)


def load_tokenizer(path: str | Path | None = None) -> PreTrainedTokenizerFast:
    """Load the shipped tokenizer (or one written by build_tokenizer at ``path``) with no network access."""
    path = Path(path) if path is not None else SHIPPED_TOKENIZER_DIR
    if not (path / "tokenizer.json").is_file():
        raise FileNotFoundError(
            f"no tokenizer.json in {path}; build it with `python -m lerobot_muvla.model.tokenizer`"
        )
    return PreTrainedTokenizerFast.from_pretrained(str(path), local_files_only=True)


def action_token_ids(tokenizer: PreTrainedTokenizerFast) -> list[int]:
    """Token ids of <stop> <forward> <left> <right>, indexed by Habitat action id."""
    return tokenizer.convert_tokens_to_ids(list(ACTION_TOKENS))


def detokenize(text: str) -> str:
    """Undo the spaces that word-level decoding puts around punctuation ("a , b ." -> "a, b.")."""
    return _NO_SPACE_AFTER.sub(r"\1", _NO_SPACE_BEFORE.sub(r"\1", text))


def decode_text(tokenizer: PreTrainedTokenizerFast, ids) -> str:
    """Token ids (one sequence) back to the generated text's spelling, special tokens dropped."""
    if hasattr(ids, "tolist"):
        ids = ids.tolist()
    return detokenize(tokenizer.decode(ids, skip_special_tokens=True, clean_up_tokenization_spaces=False))


def main() -> None:
    tokenizer = build_tokenizer(default_vocabulary(), SHIPPED_TOKENIZER_DIR)
    print(
        json.dumps(
            {
                "out_dir": str(SHIPPED_TOKENIZER_DIR),
                "vocab_size": len(tokenizer),
                "source": "mapping.vocabulary",
            }
        )
    )


if __name__ == "__main__":
    main()
