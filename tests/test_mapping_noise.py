"""Detector-like semantic noise: rates, granularity, determinism per seed."""

import numpy as np
import pytest

from lerobot_muvla.mapping import SemanticMapper, SemanticNoise
from lerobot_muvla.mapping.noise import label_segments


def blocks_image(n_side=8, size=128, seed=0):
    """An image tiled with n_side^2 square objects of random categories (ids 1..15)."""
    rng = np.random.default_rng(seed)
    ids = rng.integers(1, 16, (n_side, n_side)).astype(np.uint8)
    img = np.kron(ids, np.ones((size // n_side, size // n_side), np.uint8))
    img[:: size // n_side, :] = 0  # separate neighbouring tiles so each is its own segment
    img[:, :: size // n_side] = 0
    return img


def test_label_segments_counts_tiles():
    seg, values = label_segments(blocks_image())
    assert seg.max() == 64 and len(values) == 65 and values[0] == 0


def test_pixel_noise_rates():
    img = blocks_image()
    noise = SemanticNoise(drop_prob=0.2, flip_prob=0.1, mode="pixel", seed=3)
    labelled = img > 0
    dropped = flipped = kept = 0
    for _ in range(20):
        out = noise.apply(img)
        assert not np.any(out[~labelled])  # never invents labels on background
        dropped += np.count_nonzero(labelled & (out == 0))
        flipped += np.count_nonzero(labelled & (out > 0) & (out != img))
        kept += np.count_nonzero(labelled & (out == img))
    total = dropped + flipped + kept
    assert dropped / total == pytest.approx(0.2, abs=0.01)
    assert flipped / (flipped + kept) == pytest.approx(0.1, abs=0.01)


def test_instance_noise_acts_per_segment():
    img = blocks_image()
    seg, _ = label_segments(img)
    noise = SemanticNoise(drop_prob=0.3, flip_prob=0.2, mode="instance", seed=1)
    dropped = flipped = segments = 0
    for _ in range(50):
        out = noise.apply(img)
        for s in range(1, seg.max() + 1):
            vals = np.unique(out[seg == s])
            assert len(vals) == 1  # a whole object keeps, loses or changes its label together
            orig = img[seg == s][0]
            segments += 1
            dropped += vals[0] == 0
            flipped += 0 < vals[0] != orig
    assert dropped / segments == pytest.approx(0.3, abs=0.03)
    assert flipped / (segments - dropped) == pytest.approx(0.2, abs=0.03)


def test_noise_is_deterministic_per_seed_and_env():
    img = blocks_image()
    a = [SemanticNoise(0.2, 0.2, "instance", seed=7).apply(img, env_id=e) for e in (0, 1)]
    b = [SemanticNoise(0.2, 0.2, "instance", seed=7).apply(img, env_id=e) for e in (0, 1)]
    c = SemanticNoise(0.2, 0.2, "instance", seed=8).apply(img, env_id=0)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], a[1]) and not np.array_equal(a[0], c)


def test_mapper_noise_deterministic_and_changes_map():
    depth = np.full((128, 128), 2.02, np.float32)
    img = blocks_image()
    maps = []
    for seed in (0, 0, 1):
        m = SemanticMapper(1, semantic_drop_prob=0.3, semantic_flip_prob=0.3, seed=seed)
        m.update(depth, img, (0, 0, 0))
        maps.append(m.map[0].copy())
    clean = SemanticMapper(1)
    clean.update(depth, img, (0, 0, 0))
    assert np.array_equal(maps[0], maps[1]) and not np.array_equal(maps[0], maps[2])
    assert not np.array_equal(maps[0][2:], clean.map[0][2:])
    assert np.array_equal(maps[0][:2], clean.map[0][:2])  # geometry is untouched by label noise


def test_bad_noise_settings():
    with pytest.raises(ValueError, match="semantic_drop_prob must lie in"):
        SemanticNoise(drop_prob=1.5)
    with pytest.raises(ValueError, match="semantic noise mode"):
        SemanticMapper(1, semantic_noise="frame")
