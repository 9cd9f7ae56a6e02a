"""Descriptor matching: brute force 2-NN, ratio test, cross-check, backends, empty inputs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from snapnav.core.matching import Backend, MatchConfig, Matches, knn2, match_descriptors
from snapnav.errors import ConfigError, InputError

U8 = NDArray[np.uint8]


def _binary(n: int, seed: int = 0, width: int = 32) -> U8:
    return np.random.default_rng(seed).integers(0, 256, (n, width), dtype=np.uint8)


def _flip_bits(d: U8, n_bits: int, seed: int) -> U8:
    """Copies of descriptors with ``n_bits`` random bits flipped in each row."""
    rng = np.random.default_rng(seed)
    bits = np.unpackbits(d, axis=1)
    for row in bits:
        row[rng.choice(bits.shape[1], n_bits, replace=False)] ^= 1
    return np.packbits(bits, axis=1)


def _hamming_brute(a: U8, b: U8) -> NDArray[np.int64]:
    bits = np.unpackbits(a[:, None, :] ^ b[None, :, :], axis=2)
    return np.asarray(bits.sum(axis=2), dtype=np.int64)


@pytest.mark.parametrize("backend", ["opencv", "faiss"])
def test_noisy_copies_match_their_originals(backend: str) -> None:
    train = _binary(200)
    perm = np.random.default_rng(1).permutation(200)
    query = _flip_bits(train[perm], 10, seed=2)
    m = match_descriptors(query, train, MatchConfig(backend=backend))  # type: ignore[arg-type]
    assert len(m) == 200
    np.testing.assert_array_equal(m.train_idx, perm[m.query_idx])
    np.testing.assert_array_equal(m.distance, 10.0)
    assert np.all(m.ratio < 0.8)


@settings(max_examples=30, deadline=None)
@given(nq=st.integers(1, 40), nt=st.integers(2, 40), seed=st.integers(0, 10_000))
def test_backends_agree_with_brute_force_hamming(nq: int, nt: int, seed: int) -> None:
    q, t = _binary(nq, seed), _binary(nt, seed + 1)
    D = _hamming_brute(q, t)
    best = np.sort(D, axis=1)[:, :2]
    backends: tuple[Backend, ...] = ("opencv", "faiss")
    for backend in backends:
        dist, idx = knn2(q, t, 2, backend)
        np.testing.assert_array_equal(dist, best)
        np.testing.assert_array_equal(D[np.arange(nq), idx[:, 0]], best[:, 0])


def test_faiss_searches_on_one_thread_and_leaves_the_callers_setting() -> None:
    """The faiss backend runs on one OpenMP thread (its workers busy-wait on loaded cores) and
    restores the thread count the caller had, also when the caller set its own."""
    faiss = pytest.importorskip("faiss")
    q, t = _binary(30, 1), _binary(40, 2)
    before = faiss.omp_get_max_threads()
    try:
        faiss.omp_set_num_threads(2)
        for backend in ("auto", "faiss"):
            knn2(q, t, 2, backend)  # type: ignore[arg-type]
            assert faiss.omp_get_max_threads() == 2
    finally:
        faiss.omp_set_num_threads(before)


def test_auto_finds_the_same_neighbours_as_opencv() -> None:
    q, t = _binary(120, 3, width=64), _binary(150, 4, width=64)
    d_auto, _ = knn2(q, t, 2, "auto")
    d_cv, _ = knn2(q, t, 2, "opencv")
    np.testing.assert_array_equal(d_auto, d_cv)


def test_l2_for_float_descriptors() -> None:
    rng = np.random.default_rng(0)
    train = rng.random((50, 128), dtype=np.float32)
    query = train[::-1] + rng.normal(0, 0.01, (50, 128)).astype(np.float32)
    backends: tuple[Backend, ...] = ("opencv", "faiss")
    for backend in backends:
        m = match_descriptors(query, train, MatchConfig(backend=backend))
        assert len(m) == 50
        np.testing.assert_array_equal(m.train_idx, 49 - m.query_idx)
        expected = np.linalg.norm(query[m.query_idx] - train[m.train_idx], axis=1)
        np.testing.assert_allclose(m.distance, expected, rtol=1e-4)


def test_ratio_test_rejects_ambiguous_matches() -> None:
    train = _binary(10)
    train[5] = train[4]  # two identical candidates: d1 == d2
    query = train[[4, 6]].copy()
    m = match_descriptors(query, train)
    np.testing.assert_array_equal(m.query_idx, [1])
    np.testing.assert_array_equal(m.train_idx, [6])


def test_ratio_threshold_is_respected() -> None:
    q, t = _binary(300, 3), _binary(300, 4)  # random: many near-ties
    loose = match_descriptors(q, t, MatchConfig(ratio=1.0))
    strict = match_descriptors(q, t, MatchConfig(ratio=0.9))
    assert len(loose) == 300
    assert len(strict) < len(loose)
    assert np.all(strict.ratio < 0.9)


def test_cross_check_keeps_only_mutual_nearest_neighbours() -> None:
    train = _binary(60, 5)
    query = np.concatenate([_flip_bits(train[:30], 4, 6), _flip_bits(train[:30], 12, 7)])
    plain = match_descriptors(query, train, MatchConfig(ratio=1.0))
    mutual = match_descriptors(query, train, MatchConfig(ratio=1.0, cross_check=True))
    # both copies of train[i] match it, but only the closer copy is train[i]'s own best match
    assert len(plain) == 60
    np.testing.assert_array_equal(np.sort(mutual.query_idx), np.arange(30))
    assert len(np.unique(mutual.train_idx)) == len(mutual)


def test_max_distance() -> None:
    train = _binary(20, 8)
    query = np.concatenate([_flip_bits(train[:10], 3, 9), _flip_bits(train[10:], 40, 10)])
    m = match_descriptors(query, train, MatchConfig(ratio=1.0, max_distance=10))
    np.testing.assert_array_equal(m.query_idx, np.arange(10))


@pytest.mark.parametrize(("nq", "nt"), [(0, 5), (5, 0), (0, 0)])
def test_empty_inputs_give_empty_matches(nq: int, nt: int) -> None:
    m = match_descriptors(_binary(nq), _binary(nt))
    assert len(m) == 0
    assert m.query_idx.dtype == np.intp


def test_single_train_descriptor_has_no_ratio_test() -> None:
    train = _binary(1)
    m = match_descriptors(_binary(3, 9), train)
    assert len(m) == 3
    np.testing.assert_array_equal(m.train_idx, 0)


def test_incompatible_descriptors_raise() -> None:
    with pytest.raises(InputError, match="not comparable"):
        match_descriptors(_binary(5, width=32), _binary(5, width=64))
    with pytest.raises(InputError, match="not comparable"):
        match_descriptors(_binary(5), np.zeros((5, 32), np.float32))
    with pytest.raises(InputError, match="uint8"):
        match_descriptors(np.zeros((5, 32), np.int16), np.zeros((5, 32), np.int16))
    with pytest.raises(InputError, match="2-D"):
        match_descriptors(np.zeros(32, np.uint8), _binary(5))


def test_bad_config_raises() -> None:
    with pytest.raises(ConfigError):
        MatchConfig(ratio=0.0)
    with pytest.raises(ConfigError):
        MatchConfig(backend="flann")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        MatchConfig(max_distance=-1.0)


def test_subset() -> None:
    m = Matches(np.arange(4), np.arange(4)[::-1].copy(), np.ones(4), np.zeros(4))
    s = m.subset(np.array([True, False, True, False]))
    np.testing.assert_array_equal(s.train_idx, [3, 1])
    assert len(s) == 2
