"""The shipped word-level tokenizer: offline loading, coverage of the generated text, round trip."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lerobot_muvla.constants import CATEGORIES, CATEGORY_INDEX, task_description
from lerobot_muvla.mapping import (
    CH_CATEGORY0,
    CH_EXPLORED,
    CH_OBSTACLE,
    NUM_CHANNELS,
    VOCABULARY,
    extract_facts,
    generate_cot,
    map_description,
    parse_object_facts,
    tokenize,
)
from lerobot_muvla.model.tokenizer import (
    ACTION_TOKENS,
    SHIPPED_TOKENIZER_DIR,
    SPECIAL_TOKENS,
    action_token_ids,
    build_tokenizer,
    decode_text,
    default_vocabulary,
    load_tokenizer,
)


@pytest.fixture(scope="module")
def tokenizer():
    return load_tokenizer()


def _generated_texts() -> list[str]:
    """A real D_t and template CoT from the mapping package's own generators."""
    semantic_map = np.zeros((NUM_CHANNELS, 200, 200), np.float32)
    semantic_map[CH_EXPLORED, 60:140, 60:160] = 1
    semantic_map[CH_OBSTACLE, 60:140, 150:152] = 1
    semantic_map[CH_CATEGORY0 + CATEGORY_INDEX["chair"], 95:100, 130:135] = 1
    semantic_map[CH_CATEGORY0 + CATEGORY_INDEX["tv_monitor"], 70:75, 90:95] = 1
    trajectory = np.array([[0, 0, 0], [0.25, 0, 0], [0.5, 0, 0], [0.5, 0, 0.5]])
    facts = extract_facts(semantic_map, trajectory[-1], trajectory, goal="chair")
    description = map_description(facts, [1, 1, 2, 1])
    return [description, generate_cot(facts, description)]


def test_special_tokens_have_fixed_ids(tokenizer):
    assert tokenizer.convert_tokens_to_ids(list(SPECIAL_TOKENS)) == list(range(len(SPECIAL_TOKENS)))
    assert (
        tokenizer.pad_token_id,
        tokenizer.unk_token_id,
        tokenizer.bos_token_id,
        tokenizer.eos_token_id,
    ) == (0, 1, 2, 3)
    assert tokenizer.sep_token_id == 4 and action_token_ids(tokenizer) == [5, 6, 7, 8]
    assert tokenizer.convert_ids_to_tokens(tokenizer("<forward> <left>")["input_ids"]) == [
        "<forward>",
        "<left>",
    ]


def test_generated_text_round_trips_without_unknowns(tokenizer):
    for text in _generated_texts() + [task_description(c) for c in CATEGORIES]:
        ids = tokenizer(text)["input_ids"]
        assert tokenizer.unk_token_id not in ids, text
        assert tokenizer.convert_ids_to_tokens(ids) == tokenize(text)  # the mapping package's split
        assert decode_text(tokenizer, ids) == text
    assert parse_object_facts(decode_text(tokenizer, tokenizer(_generated_texts()[0])["input_ids"]))


def test_every_vocabulary_word_and_its_lower_case_is_one_token(tokenizer):
    words = list(VOCABULARY) + [w.lower() for w in VOCABULARY]
    ids = tokenizer(" ".join(words))["input_ids"]
    assert len(ids) == len(words) and tokenizer.unk_token_id not in ids
    assert tokenizer("find a chair .")["input_ids"] != tokenizer("Find a chair.")["input_ids"]
    assert tokenizer.unk_token_id not in tokenizer("find a chair .")["input_ids"]
    assert tokenizer("a zebra")["input_ids"] == [tokenizer.convert_tokens_to_ids("a"), tokenizer.unk_token_id]
    assert tokenizer("Find a chair.", add_special_tokens=True)["input_ids"][0] != tokenizer.bos_token_id


def test_shipped_files_match_a_fresh_build(tmp_path):
    fresh = build_tokenizer(default_vocabulary(), tmp_path / "tok")
    shipped = json.loads((SHIPPED_TOKENIZER_DIR / "tokenizer.json").read_text())
    rebuilt = json.loads((tmp_path / "tok" / "tokenizer.json").read_text())
    assert shipped == rebuilt, "stale shipped tokenizer: run `python -m lerobot_muvla.model.tokenizer`"
    assert len(fresh) == len(load_tokenizer())
    with pytest.raises(ValueError, match="not one token"):
        build_tokenizer(["two words"], tmp_path / "bad")


def test_loads_offline_in_a_fresh_process():
    code = (
        "from transformers import PreTrainedTokenizerFast as T; import json, sys; "
        f"t = T.from_pretrained({str(SHIPPED_TOKENIZER_DIR)!r}); "
        "print(json.dumps([len(t), t('Find a bed.')['input_ids']]))"
    )
    env = dict(os.environ, HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1", HF_HOME="/nonexistent-hf-home")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    size, ids = json.loads(out.stdout.strip().splitlines()[-1])
    expected = load_tokenizer()
    assert size == len(expected) and ids == expected("Find a bed.")["input_ids"]
    assert len(ACTION_TOKENS) == 4
