"""Does a stage-1 model read the map? Facts it states about held-out maps, scored against the truth.

For frames of a stage-1 dataset the model was not trained on, the policy's LLM writes the map
description D_t from the map image (greedy, prompt = the instruction, as in training); the
"Objects: ..." sentence is parsed back into (category, direction, distance bucket) facts
(``mapping.describe.parse_object_facts``) and compared with the frame's ground-truth MapFacts
(``text.facts``). Two controls separate map reading from a learnt text prior: the same model given
the map of another frame (``shuffled``), and given an empty map image (``blank``). Two more use no
model at all: every frame gets the same n most frequent true facts of the scored frames, n = the
model's own facts per frame on the true map (``prior_matched``: the same budget) or n of the best F1
(``prior_best``, which states many facts). Both are optimistic no-map predictors (they know the
scored frames' fact frequencies). A model that reads the map scores far higher on the true map than
on every control; ``difference`` gives the true map's fact F1 minus each control's, with a 95 %
bootstrap interval over frames.

    python -m lerobot_muvla.eval.map_understanding --checkpoint CKPT --dataset DATA/stage1 --frames 200 --json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

CONDITIONS = ("map", "shuffled", "blank")

Fact = tuple[str, str, str]


def truth_facts(facts_json: str) -> set[Fact]:
    """(category, direction, distance bucket) of every object group in a text.facts JSON."""
    return {(o["category"], o["direction"], o["distance"]) for o in json.loads(facts_json)["objects"]}


def close_objects_sentence(text: str) -> str:
    """A generation cut off inside its "Objects: ...;" sentence, closed after its last complete item
    (so a long list is scored on what was said, not dropped for lack of the final full stop)."""
    start = text.find("Objects: ")
    if start < 0 or ". " in text[start:] or text.rstrip().endswith("."):
        return text
    body = text[start:]
    cut = body.rfind("; ")
    return text[:start] + (body[:cut] if cut >= 0 else body) + "."


def stated_facts(text: str) -> set[Fact]:
    from lerobot_muvla.mapping.describe import parse_object_facts

    return {(c, d, b) for c, d, b, _ in parse_object_facts(close_objects_sentence(text))}


def score(stated: list[set[Fact]], truth: list[set[Fact]]) -> dict[str, float]:
    """Micro precision / recall / F1 over facts, and the same on categories alone."""
    if len(stated) != len(truth):
        raise ValueError(f"{len(stated)} stated fact sets for {len(truth)} truths")

    counts = _frame_counts(stated, truth)
    tp, n_s, n_t = counts.sum(axis=0)
    p = float(tp / n_s) if n_s else 0.0
    r = float(tp / n_t) if n_t else 0.0
    f = float(_micro_f1(counts))
    fc = float(_micro_f1(_frame_counts([{c for c, _, _ in x} for x in stated], [{c for c, _, _ in x} for x in truth])))
    return {
        "fact_precision": round(p, 4),
        "fact_recall": round(r, 4),
        "fact_f1": round(f, 4),
        "category_f1": round(fc, 4),
        "facts_stated_per_frame": round(sum(map(len, stated)) / max(len(stated), 1), 3),
    }


def _frame_counts(stated: list[set[Fact]], truth: list[set[Fact]]) -> np.ndarray:
    """(n_frames, 3): true positives, facts stated, true facts per frame (micro F1's ingredients)."""
    return np.array([(len(s & t), len(s), len(t)) for s, t in zip(stated, truth, strict=True)], dtype=float)


def _micro_f1(counts: np.ndarray) -> np.ndarray:
    """Micro F1 of (..., n_frames, 3) counts -> (...)."""
    tp, n_s, n_t = np.moveaxis(counts.sum(axis=-2), -1, 0)
    return np.where(n_s + n_t > 0, 2 * tp / np.maximum(n_s + n_t, 1), 0.0)


def f1_difference(a: np.ndarray, b: np.ndarray, n_boot: int = 2000, seed: int = 0) -> dict[str, float]:
    """Fact F1 of condition a minus condition b on the same frames, with a 95 % paired bootstrap
    interval (frames resampled with replacement)."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(a), size=(n_boot, len(a)))
    diffs = _micro_f1(a[idx]) - _micro_f1(b[idx])
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return {
        "fact_f1_difference": round(float(_micro_f1(a) - _micro_f1(b)), 4),
        "ci95_low": round(float(lo), 4),
        "ci95_high": round(float(hi), 4),
    }


def prior_facts(truth: list[set[Fact]], n: int | None = None, max_n: int = 100) -> tuple[set[Fact], int]:
    """The no-map control: the n most frequent facts of ``truth`` stated for every frame; with
    ``n`` None, the n (1..max_n) of best micro F1."""
    from collections import Counter

    ranked = [f for f, _ in Counter(f for t in truth for f in t).most_common(max_n if n is None else n)]
    if not ranked:
        return set(), 0
    if n is not None:
        return set(ranked), len(ranked)
    best = max(
        range(1, len(ranked) + 1),
        key=lambda k: float(_micro_f1(_frame_counts([set(ranked[:k])] * len(truth), truth))),
    )
    return set(ranked[:best]), best


def _frames(dataset, n: int, seed: int) -> list[int]:
    """n frame indices with at least one mapped object (spread over the dataset), sorted."""
    facts = dataset.hf_dataset["text.facts"]
    candidates = [i for i, f in enumerate(facts) if json.loads(f)["objects"]]
    if not candidates:
        raise ValueError("no frame of this dataset has a mapped object: nothing to score")
    rng = np.random.default_rng(seed)
    return sorted(rng.choice(candidates, size=min(n, len(candidates)), replace=False).tolist())


def evaluate(
    policy,
    dataset,
    n_frames: int = 200,
    seed: int = 0,
    batch_size: int = 16,
    max_new_tokens: int = 96,
    progress: bool = True,
) -> dict:
    """Score the policy's descriptions in the three conditions (see the module docstring)."""
    import torch
    from tqdm import tqdm

    from lerobot_muvla.configuration_muvla import MAP_KEY
    from lerobot_muvla.model.tokenizer import decode_text, load_tokenizer

    if not policy.config.use_map:
        raise ValueError("this checkpoint was trained without the map (use_map=False): nothing to read")
    tokenizer = load_tokenizer(policy.config.tokenizer_name_or_path)
    indices = _frames(dataset, n_frames, seed)
    rng = np.random.default_rng(seed + 1)
    # A derangement: every frame gets another frame's map.
    perm = np.roll(np.arange(len(indices)), 1 + int(rng.integers(max(len(indices) - 1, 1))))
    stated = {c: [] for c in CONDITIONS}
    truth, examples = [], []
    policy.eval()
    items = [dataset[i] for i in tqdm(indices, desc="frames", disable=not progress, file=sys.stderr)]
    maps = torch.stack([policy._frames_tensor(it[MAP_KEY], policy.config.map_image_size) for it in items])
    for start in tqdm(
        range(0, len(items), batch_size), desc="generate", disable=not progress, file=sys.stderr
    ):
        chunk = items[start : start + batch_size]
        sl = slice(start, start + len(chunk))
        ids, mask = policy._instruction({"task": [it["task"] for it in chunk]})
        inputs = {"map": maps[sl], "shuffled": maps[perm[sl]], "blank": torch.zeros_like(maps[sl])}
        for cond, map_image in inputs.items():
            with torch.inference_mode():
                out = policy.model.generate_text(map_image, ids, mask, max_new_tokens=max_new_tokens)
            stated[cond] += [stated_facts(decode_text(tokenizer, row)) for row in out]
            if cond == "map" and len(examples) < 3:
                examples.append(
                    {"truth": chunk[0]["text.description"], "generated": decode_text(tokenizer, out[0])}
                )
        truth += [truth_facts(it["text.facts"]) for it in chunk]
    budget = max(1, round(sum(map(len, stated["map"])) / max(len(truth), 1)))
    n_prior = {}
    for name, n in (("prior_matched", budget), ("prior_best", None)):
        prior, n_prior[name] = prior_facts(truth, n)
        stated[name] = [prior] * len(truth)
    counts = {c: _frame_counts(stated[c], truth) for c in stated}
    return {
        "n_frames": len(indices),
        "conditions": {c: score(stated[c], truth) for c in stated},
        "prior_n_facts": n_prior,
        "difference": {
            f"map - {c}": f1_difference(counts["map"], counts[c], seed=seed) for c in stated if c != "map"
        },
        "examples": examples,
    }


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m lerobot_muvla.eval.map_understanding", description=__doc__.splitlines()[0]
    )
    p.add_argument("--checkpoint", required=True, help="a MUVLA checkpoint (pretrained_model folder)")
    p.add_argument("--dataset", required=True, help="a stage-1 dataset root held out from training")
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--max-new-tokens", type=int, default=96, help="generation length (the Objects sentence comes first)"
    )
    p.add_argument("--out", default=None, help="write the JSON result to this file too")
    p.add_argument("--json", action="store_true", help="print only the JSON result")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    import lerobot_muvla.lerobot_plugin  # noqa: F401
    from lerobot_muvla.atomic_write import write_text_atomic
    from lerobot_muvla.eval.run import missing_input
    from lerobot_muvla.modeling_muvla import MUVLAPolicy

    if missing_input("map_understanding", args.checkpoint, args.dataset):
        return 2
    policy = MUVLAPolicy.from_pretrained(args.checkpoint)
    dataset = LeRobotDataset(f"local/{Path(args.dataset).name}", root=args.dataset)
    if "text.facts" not in dataset.features:
        print(
            f"map_understanding: {args.dataset} has no text.facts column (not a stage-1 dataset)",
            file=sys.stderr,
        )
        return 2
    result = evaluate(
        policy, dataset, args.frames, args.seed, max_new_tokens=args.max_new_tokens, progress=not args.json
    )
    result["checkpoint"], result["dataset"] = str(args.checkpoint), str(args.dataset)
    if args.out:
        write_text_atomic(args.out, json.dumps(result, indent=2) + "\n")
    if not args.json:
        for cond, s in result["conditions"].items():
            print(f"{cond:9s} " + "  ".join(f"{k} {v}" for k, v in s.items()))
        for name, d in result["difference"].items():
            print(f"{name:16s} fact F1 {d['fact_f1_difference']:+.4f} (95 % CI {d['ci95_low']:+.4f} .. {d['ci95_high']:+.4f})")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
