"""The L3MVN-style language prior: the packaged MiniLM loads offline, ranks rooms sensibly, caches."""

import socket

import numpy as np
import pytest

from lerobot_muvla.agents import language
from lerobot_muvla.agents.frontier import nearby_categories


@pytest.fixture(scope="module")
def prior(monkeypatch_module):
    # Any network use while loading the model fails the test: the model must come from site-packages.
    def refuse(*args, **kwargs):
        raise AssertionError("the language model tried to open a network connection")

    monkeypatch_module.setattr(socket.socket, "connect", refuse)
    monkeypatch_module.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch_module.setenv("TRANSFORMERS_OFFLINE", "1")
    return language.LanguagePrior()


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_sentences():
    assert language.phrase("chest_of_drawers") == "a chest of drawers"
    assert language.phrase("appliances") == "appliances"
    assert language.room_sentence(["towel", "sink", "bed"]) == "a room with a bed, a towel and a sink"
    assert language.room_sentence([]) == "a room"


def test_model_loads_offline_and_embeds_unit_vectors(prior):
    vec = prior.embed(["a bed", "a room with a bed"])
    assert vec.shape == (2, 384)
    assert np.allclose(np.linalg.norm(vec, axis=1), 1.0, atol=1e-5)
    assert vec[0] @ vec[1] > 0.5


def test_ranks_the_goal_room_above_unrelated_rooms(prior):
    assert prior.similarity("bed", ["bed"]) > prior.similarity("bed", ["toilet"]) + 0.1
    assert prior.similarity("bed", ["bed", "chest_of_drawers"]) > prior.similarity(
        "bed", ["sofa", "tv_monitor"]
    )
    # Without the goal itself in view: bathroom fixtures point to the toilet, a living room does not.
    assert prior.relevance("toilet", ["sink", "towel"]) > 1.0
    assert prior.relevance("toilet", ["sofa", "tv_monitor"]) < 0.0
    assert prior.relevance("chair", ["table"]) > prior.relevance("chair", ["bathtub"])
    assert prior.relevance("bed", []) == 0.0


def test_each_sentence_is_embedded_once(prior):
    calls = []
    real = prior.model

    class Counting:
        def encode(self, sentences, **kw):
            calls.append(list(sentences))
            return real.encode(sentences, **kw)

    counting = language.LanguagePrior(model=Counting())
    first = counting.relevance("plant", ["sofa", "chair"])
    n = len(calls)
    assert counting.relevance("plant", ["chair", "sofa"]) == first  # same set, any order
    assert len(calls) == n
    assert sum(len(c) for c in calls) == len(set(s for c in calls for s in c))


def test_nearby_categories_by_distance_and_radius():
    maps = np.zeros((15, 60, 60), np.uint8)
    maps[3, 10, 10] = 1  # bed, 2 cells from the frontier
    maps[12, 10, 30] = 1  # chest of drawers, ~18 cells away
    maps[4, 50, 50] = 1  # toilet, far
    frontier = np.array([[10, 12], [11, 12]])
    near = nearby_categories(maps, [frontier], radius_cells=20, max_objects=4)
    assert near == [("bed", "chest_of_drawers")]
    assert nearby_categories(maps, [frontier], radius_cells=20, max_objects=1) == [("bed",)]
    assert nearby_categories(maps, [frontier], radius_cells=8, max_objects=4) == [("bed",)]


def test_category_distances_match_the_reshape_pooling():
    """The strided max pool over mapped categories only gives the distances the pooling of every
    category by reshape + max gave (odd window sizes included)."""
    import cv2

    from lerobot_muvla.agents.frontier import _POOL, category_distances

    rng = np.random.default_rng(1)
    for h, w in [(37, 53), (40, 44), (5, 9)]:
        maps = (rng.random((15, h, w)) < 0.004).astype(np.uint8)
        maps[rng.integers(0, 15, 5)] = 0  # some categories absent
        cells = [np.stack([rng.integers(0, h, 6), rng.integers(0, w, 6)], 1) for _ in range(4)]
        hh, ww = -(-h // _POOL), -(-w // _POOL)
        pooled = np.zeros((15, hh * _POOL, ww * _POOL), np.uint8)
        pooled[:, :h, :w] = maps > 0
        pooled = pooled.reshape(15, hh, _POOL, ww, _POOL).max(axis=(2, 4))
        expected = np.full((len(cells), 15), np.inf)
        for k in (k for k in range(15) if pooled[k].any()):
            dt = cv2.distanceTransform((pooled[k] == 0).astype(np.uint8), cv2.DIST_L2, 3)
            for i, fc in enumerate(cells):
                expected[i, k] = float(dt[fc[:, 0] // _POOL, fc[:, 1] // _POOL].min()) * _POOL
        assert np.array_equal(category_distances(maps, cells), expected)


def test_feed_forward_head_learns_room_priors_from_train_houses(prior):
    from lerobot_muvla.agents.language_head import FeedForwardPrior, fit_logistic, train_room_sets

    rooms = train_room_sets(1000, 1015)
    assert len(rooms) > 60 and all(isinstance(r, frozenset) for r in rooms)
    head = FeedForwardPrior(lm=prior, rooms=rooms, goals=["toilet", "bed"])
    assert head.relevance("toilet", ["sink", "towel"]) > 1.0  # log-odds ratio, nats
    assert head.relevance("toilet", ["sofa", "tv_monitor"]) < -1.0
    assert head.relevance("bed", ["chest_of_drawers"]) > head.relevance("bed", ["appliances", "sink"])
    assert head.relevance("bed", []) == 0.0
    # The logistic fit itself: separable 1-d data gets a positive slope, balanced intercept ~0.
    w, b = fit_logistic(np.array([[-2.0], [-1.0], [1.0], [2.0]]), np.array([0.0, 0.0, 1.0, 1.0]))
    assert w[0] > 0.5 and abs(b) < 1e-6


def test_roc_auc_counts_ties_as_half():
    from lerobot_muvla.agents.prior_eval import roc_auc

    assert roc_auc(np.array([0, 0, 1, 1]), np.array([0.1, 0.2, 0.8, 0.9])) == 1.0
    assert roc_auc(np.array([0, 1, 0, 1]), np.array([0.1, 0.9, 0.8, 0.2])) == 0.75  # 3 of 4 pairs
    assert roc_auc(np.array([0, 1]), np.array([0.5, 0.5])) == 0.5


def test_frontier_head_learns_from_frontier_labels(prior):
    from lerobot_muvla.agents.language_head import FrontierHeadPrior

    # Synthetic frontier samples: next to a sink the toilet is close, next to a sofa far away.
    sets = [("sink",), ("sink", "towel"), ("sofa",), ("sofa", "tv_monitor"), (), ()] * 20
    geo = [1.0, 2.0, 8.0, 9.0, 2.5, 3.5] * 20
    head = FrontierHeadPrior(lm=prior, samples={"toilet": (sets, geo)})
    assert head.relevance("toilet", ["sink"]) > 0.5 and head.relevance("toilet", ["sofa"]) < -0.5
    assert head.relevance("toilet", []) == 0.0  # relative to a frontier with nothing near it
    assert head.relevance("toilet", ["toilet"]) == 0.0  # the goal itself is never a cue
    with pytest.raises(ValueError, match="all one label"):
        FrontierHeadPrior(lm=prior, samples={"toilet": (sets, [9.0] * len(sets))})


def test_frontier_samples_are_labelled_at_fbe_frontiers():
    from lerobot_muvla.agents.language_head import frontier_samples
    from lerobot_muvla.constants import CATEGORIES, GOAL_CATEGORIES

    samples = frontier_samples(1000, 1001, episodes_per_house=1)
    assert set(samples) == set(GOAL_CATEGORIES)
    assert sum(len(s) for s, _ in samples.values()) > 0
    for goal, (sets, geo) in samples.items():
        assert len(sets) == len(geo)
        assert all(np.isfinite(d) and d >= 0 for d in geo)
        assert all(goal not in s and len(s) <= 4 and set(s) <= set(CATEGORIES) for s in sets)
    assert frontier_samples(1000, 1001, episodes_per_house=1) == samples  # deterministic
