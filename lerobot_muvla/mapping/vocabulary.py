"""The closed vocabulary of the generated text (I_t, D_t, template CoT) plus the instructions.

A small shipped word-level tokenizer can cover every generated sequence without unknown tokens.
Tokens are case-sensitive; ``tokenize`` defines the split: words (hyphenated directions such as
"ahead-left" stay one token), integers, and single punctuation characters.
"""

from __future__ import annotations

import re

from lerobot_muvla.constants import CATEGORIES, task_description
from lerobot_muvla.mapping.cot import HEADING_PHRASES, TEMPLATE_LABEL
from lerobot_muvla.mapping.cot import TEMPLATES as COT_TEMPLATES
from lerobot_muvla.mapping.describe import ACTION_WORDS, MAX_NUMBER, NOUNS, number
from lerobot_muvla.mapping.describe import TEMPLATES as DESCRIBE_TEMPLATES
from lerobot_muvla.mapping.facts import DIRECTIONS, DISTANCE_BUCKETS, UNEXPLORED_LEVELS

_TOKEN_RE = re.compile(r"[A-Za-z]+(?:-[A-Za-z]+)*|\d+|[^\sA-Za-z\d]")
_PLACEHOLDER_RE = re.compile(r"\{[^}]*\}")


def tokenize(text: str) -> list[str]:
    """Split text into vocabulary tokens."""
    return _TOKEN_RE.findall(text)


def _build() -> tuple[str, ...]:
    pieces: list[str] = []
    pieces += [_PLACEHOLDER_RE.sub(" ", t) for t in DESCRIBE_TEMPLATES + COT_TEMPLATES]
    pieces += list(DIRECTIONS) + [p for _, p in DISTANCE_BUCKETS] + [p for _, p in UNEXPLORED_LEVELS]
    pieces += ["blocked", "more than 6 m", TEMPLATE_LABEL]
    pieces += [n for pair in NOUNS.values() for n in pair]
    pieces += list(HEADING_PHRASES.values()) + list(ACTION_WORDS.values())
    pieces += [number(MAX_NUMBER + 1)]
    pieces += [task_description(c) for c in CATEGORIES] + [c.replace("_", " ") for c in CATEGORIES]
    seen: dict[str, None] = {}
    for piece in pieces:
        for tok in tokenize(piece):
            seen.setdefault(tok, None)
    for n in range(MAX_NUMBER + 1):
        seen.setdefault(str(n), None)
    return tuple(seen)


VOCABULARY: tuple[str, ...] = _build()
_VOCAB_SET = frozenset(VOCABULARY)


def out_of_vocabulary(text: str) -> list[str]:
    """Tokens of ``text`` that are not in VOCABULARY (empty for any generated text)."""
    return [t for t in tokenize(text) if t not in _VOCAB_SET]
