"""The bag-of-words place index: vocabulary, TF-IDF scoring, shortlists."""

from __future__ import annotations

import numpy as np
import pytest

from snapnav.core.localize.place_index import PlaceIndex, PlaceIndexConfig, Vocabulary
from snapnav.core.view import View
from snapnav.errors import ConfigError, InputError


def _view(desc: np.ndarray) -> View:
    n = len(desc)
    z = np.zeros(n, np.float32)
    return View(
        np.zeros((n, 2)), z, z, z, np.zeros(n, np.int32), desc, np.ones(n), np.ones(n, bool),
        "brisk", 640, 480,
    )  # fmt: skip


def _path_of_places(n_places: int, rng: np.random.Generator, per: int = 150) -> list[np.ndarray]:
    """Descriptor sets of ``n_places`` distinct places: each a fixed random code book."""
    return [rng.integers(0, 256, (per, 64), dtype=np.uint8) for _ in range(n_places)]


def _noisy(desc: np.ndarray, rng: np.random.Generator, flips: int, keep: float) -> np.ndarray:
    """The same place seen again: some features lost, each kept one with ``flips`` bits flipped."""
    kept = desc[rng.random(len(desc)) < keep].copy()
    bits = np.unpackbits(kept, axis=1)
    for row in bits:
        row[rng.choice(512, flips, replace=False)] ^= 1
    return np.packbits(bits, axis=1)


def test_vocabulary_words_in_range_and_deterministic() -> None:
    rng = np.random.default_rng(0)
    d = rng.integers(0, 256, (5000, 64), dtype=np.uint8)
    cfg = PlaceIndexConfig(branching=8, depth=2)
    w1 = Vocabulary.train(d, cfg).words(d)
    w2 = Vocabulary.train(d, cfg).words(d)
    assert w1.shape == (5000,)
    assert w1.min() >= 0
    assert w1.max() < 64
    np.testing.assert_array_equal(w1, w2)
    assert len(np.unique(w1)) > 40  # the words are used, not collapsed onto a few


def test_similar_descriptors_share_words() -> None:
    rng = np.random.default_rng(1)
    d = rng.integers(0, 256, (4000, 64), dtype=np.uint8)
    vocab = Vocabulary.train(d, PlaceIndexConfig(branching=16, depth=2))
    same = np.mean(vocab.words(d[:500]) == vocab.words(_noisy(d[:500], rng, flips=20, keep=1.0)))
    assert same > 0.5  # far above chance (1/256)


def test_shortlist_finds_revisited_places() -> None:
    rng = np.random.default_rng(2)
    places = _path_of_places(200, rng)
    index = PlaceIndex.build([_view(p) for p in places], PlaceIndexConfig(branching=16, depth=2))
    hits = 0
    for i in range(0, 200, 5):
        query = _view(_noisy(places[i], rng, flips=25, keep=0.7))
        sl = index.shortlist(query)
        hits += int(i in sl.verify)
        assert np.all(np.diff(sl.scores) <= 0)  # best first
    assert hits >= 39  # of 40 queries


def test_shortlist_widens_by_neighbourhood_and_clips_at_ends() -> None:
    rng = np.random.default_rng(3)
    places = _path_of_places(30, rng)
    index = PlaceIndex.build(
        [_view(p) for p in places],
        PlaceIndexConfig(branching=8, depth=2, shortlist=1, neighbourhood=2),
    )
    sl = index.shortlist(_view(places[0]))
    assert sl.nodes.tolist() == [0]
    assert sl.verify.tolist() == [0, 1, 2]


def test_empty_query_scores_zero_and_bad_inputs_raise() -> None:
    rng = np.random.default_rng(4)
    index = PlaceIndex.build(
        [_view(p) for p in _path_of_places(10, rng)], PlaceIndexConfig(branching=4)
    )
    empty = _view(np.zeros((0, 64), np.uint8))
    assert not index.scores(empty).any()
    with pytest.raises(InputError):
        PlaceIndex.build([])
    with pytest.raises(InputError):
        PlaceIndex.build([empty, empty])
    with pytest.raises(InputError, match="kind"):
        index.scores(_view(np.zeros((5, 64), np.float32)))


@pytest.mark.parametrize(
    "kwargs",
    [{"branching": 1}, {"depth": 0}, {"depth": 4}, {"shortlist": 0}, {"neighbourhood": -1}],
)
def test_invalid_config(kwargs: dict[str, int]) -> None:
    with pytest.raises(ConfigError):
        PlaceIndexConfig(**kwargs)


def test_numpy_and_faiss_assignment_agree() -> None:
    from snapnav.core.localize.place_index import _Level

    rng = np.random.default_rng(5)
    centroids = rng.integers(0, 256, (32, 64), dtype=np.uint8)
    level = _Level(centroids, binary=True)
    small = rng.integers(0, 256, (300, 64), dtype=np.uint8)  # the NumPy popcount path
    _, ref = level.index.search(small, 1)
    np.testing.assert_array_equal(level.assign(small), ref[:, 0])
    big = rng.integers(0, 256, (_Level.SMALL // 32 + 10, 64), dtype=np.uint8)  # the faiss path
    d = np.unpackbits(big[:, None, :] ^ centroids[None, :, :], axis=2).sum(axis=2)
    np.testing.assert_array_equal(d[np.arange(len(big)), level.assign(big)], d.min(axis=1))


def test_shortlist_keeps_a_look_alike_second_place() -> None:
    """Twin stretches (thesis fig. 5.2): the shortlist must hold both, not six neighbours of one."""
    rng = np.random.default_rng(6)
    book = rng.integers(0, 256, (1400, 64), dtype=np.uint8)
    book[800:1100] = _noisy(book[100:400], rng, flips=40, keep=1.0)  # stretch B looks like A
    # a dense path: node i sees codes 2·i … 2·i + 150, so neighbours share almost everything
    views = [_view(book[2 * i : 2 * i + 150]) for i in range(625)]
    query = _view(_noisy(book[200:350], rng, flips=10, keep=0.9))  # node 100; its twin is 450
    cfg = PlaceIndexConfig(branching=16, depth=2)
    crowded = PlaceIndex.build(views, PlaceIndexConfig(branching=16, depth=2, separation=0))
    assert np.ptp(crowded.shortlist(query, k=6).nodes) <= 6  # plain top-k: one stretch only
    distinct = PlaceIndex.build(views, cfg).shortlist(query, k=6)
    assert int(distinct.nodes[0]) == 100
    assert any(abs(int(n) - 450) <= 2 for n in distinct.nodes)
    assert np.diff(np.sort(distinct.nodes)).min() > cfg.separation
