"""Which episode, house and demonstrator an episode index gets: a pure function of (index, seed,
mix, episodes_per_house, first_house), so runs, resumes and shards agree without coordination.

Index i plays slot i % E of train house first_house + i // E (E = episodes_per_house). A source is
picked by a golden-ratio sequence, u_i = frac(i / phi + s(seed)), against the mix's cumulative
weights: every prefix of the index range holds the mix's shares to within a few episodes, and the
source of an index never depends on how many episodes are requested. Shards split by house, so a
house's world is built once per shard.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_muvla.data.sources import Source
from lerobot_muvla.sim.episodes import SPLIT_STYLES, Episode, sample_house_episodes, split_seed

SPLIT = "train"  # demonstrations only ever come from train houses
FALLBACK_HOUSE_OFFSET = 50_000  # a house that cannot offer enough episodes borrows from this one
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def source_for(index: int, seed: int, mix: list[tuple[Source, float]]) -> Source:
    u = (index * _INV_PHI + (seed * 0.7548776662466927) % 1.0) % 1.0
    acc = 0.0
    for source, weight in mix:
        acc += weight
        if u < acc:
            return source
    return mix[-1][0]


def house_index(index: int, episodes_per_house: int) -> int:
    return index // episodes_per_house


def shard_indices(n_episodes: int, shard: int, num_shards: int, episodes_per_house: int) -> list[int]:
    """Indices 0..n-1 whose house number is congruent to shard modulo num_shards."""
    if num_shards < 1 or not 0 <= shard < num_shards:
        raise ValueError(f"shard {shard}/{num_shards}: need 0 <= i < N")
    return [i for i in range(n_episodes) if house_index(i, episodes_per_house) % num_shards == shard]


def parse_shard(text: str) -> tuple[int, int]:
    """'2/4' -> (2, 4) (0-based shard index)."""
    try:
        a, b = (int(v) for v in text.split("/"))
    except ValueError:
        raise ValueError(f"--shard {text!r}: expected i/N, e.g. 0/4") from None
    if b < 1 or not 0 <= a < b:
        raise ValueError(f"--shard {text!r}: need 0 <= i < N")
    return a, b


def house_episodes(house: int, seed: int, episodes_per_house: int, first_house: int = 0) -> list[Episode]:
    """Exactly episodes_per_house episodes of train house first_house + house (deterministic)."""
    style = SPLIT_STYLES[SPLIT]
    seeds = [
        split_seed(SPLIT, first_house + house),
        split_seed(SPLIT, FALLBACK_HOUSE_OFFSET + first_house + house),
    ]
    out: list[Episode] = []
    for house_seed in seeds:
        rng = np.random.default_rng([seed, house_seed])
        out += sample_house_episodes(
            house_seed, style, episodes_per_house - len(out), rng, id_prefix=f"{SPLIT}_"
        )
        if len(out) == episodes_per_house:
            return out
    raise RuntimeError(f"houses {seeds} offer only {len(out)} of {episodes_per_house} episodes")
