"""Descriptor matching: brute force, k = 2, Lowe's ratio test, optional cross-check (thesis 4.2.2).

Every descriptor of the *query* set (the current view) is compared with every descriptor of the
*train* set (the snapshot): Hamming distance for binary descriptors (BRISK, ORB, AKAZE), Euclidean
for float ones (SIFT). Of its two nearest neighbours the nearest is kept only if

    d₁ < ratio · d₂                                                   (Lowe 2004, §7.1)

and, with ``cross_check``, only if the query descriptor is in turn the train descriptor's nearest
neighbour. The result is a :class:`Matches` of index arrays; no per-match Python objects are made.

Two exact brute-force backends give the same neighbours (ties aside):

- ``"faiss"``: ``faiss.IndexBinaryFlat`` / ``IndexFlatL2``, run on **one OpenMP thread** (set
  for the calling thread around each search and restored after). On the rendered benchmark
  frames (``bench/homing.py``, 500 features a frame) a 2-NN search took 0.61 ms for BRISK and
  0.37 ms for ORB where ``cv2.batchDistance`` took 1.20 and 1.31 ms; with the two cores loaded
  (load average 11) its 99th percentile stayed at 0.7 ms (OpenCV: 3.0–3.2 ms). faiss with its
  default of one thread per core is a different matter: its OpenMP workers busy-wait, and on
  cores that other processes load a search was seen to take over 1.5 s instead of 3 ms — hence
  the single thread.
- ``"opencv"``: ``cv2.batchDistance`` with K = 2, which returns distance and index arrays
  directly (``BFMatcher.knnMatch`` computes the same but returns a list of ``DMatch`` objects
  that must be converted in Python: slower).

``"auto"`` (the default) is faiss when it can be imported, else OpenCV.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.errors import ConfigError, InputError

__all__ = ["DEFAULT_RATIO", "MatchConfig", "Matches", "knn2", "match_descriptors"]

#: Lowe's ratio; 0.8 is his recommendation (it rejects 90 % of false matches, 5 % of correct ones).
DEFAULT_RATIO = 0.8

Backend = Literal["auto", "opencv", "faiss"]

_faiss: Any = None
_faiss_checked = False


def _get_faiss() -> Any:
    """The faiss module, or None if it cannot be imported (imported once, lazily)."""
    global _faiss, _faiss_checked
    if not _faiss_checked:
        _faiss_checked = True
        try:
            _faiss = importlib.import_module("faiss")
        except ImportError:  # pragma: no cover - faiss is a declared dependency
            _faiss = None
    return _faiss


@dataclass(frozen=True)
class MatchConfig:
    """Options of :func:`match_descriptors`.

    Attributes:
        ratio: Lowe's ratio test threshold in (0, 1]; 1.0 disables the test.
        cross_check: also require mutual nearest neighbours (costs a second search).
        max_distance: reject matches whose distance exceeds this (Hamming bits or L2); None: off.
        backend: ``"auto"``, ``"opencv"`` or ``"faiss"`` (see the module docstring).
    """

    ratio: float = DEFAULT_RATIO
    cross_check: bool = False
    max_distance: float | None = None
    backend: Backend = "auto"

    def __post_init__(self) -> None:
        if not 0.0 < self.ratio <= 1.0:
            raise ConfigError(f"MatchConfig.ratio must be in (0, 1], got {self.ratio}")
        if self.max_distance is not None and not self.max_distance >= 0.0:
            raise ConfigError(
                f"MatchConfig.max_distance must be >= 0 or None, got {self.max_distance}"
            )
        if self.backend not in ("auto", "opencv", "faiss"):
            raise ConfigError(
                f"MatchConfig.backend must be 'auto', 'opencv' or 'faiss', got {self.backend!r}"
            )


@dataclass(frozen=True, eq=False)
class Matches:
    """K matches between a query set and a train set of descriptors.

    ``query_idx`` and ``train_idx`` (K, intp) index the two sets; ``distance`` (K, float64) is the
    Hamming distance in bits or the Euclidean distance; ``ratio`` (K, float64) is d₁/d₂ (0 when
    there was no second neighbour).
    """

    query_idx: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    train_idx: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    distance: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ratio: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return int(self.query_idx.shape[0])

    def subset(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> Matches:
        """The matches selected by an index array or boolean mask."""
        return Matches(
            self.query_idx[index], self.train_idx[index], self.distance[index], self.ratio[index]
        )


def _check_descriptors(query: NDArray[Any], train: NDArray[Any]) -> bool:
    """Check two descriptor arrays against each other; True if they are binary (uint8)."""
    for name, d in (("query", query), ("train", train)):
        if not isinstance(d, np.ndarray) or d.ndim != 2:
            raise InputError(f"{name} descriptors must be a 2-D N×D array, got {np.shape(d)}")
        if d.dtype not in (np.uint8, np.float32):
            raise InputError(
                f"{name} descriptors must be uint8 (binary) or float32, got dtype {d.dtype}"
            )
    if query.dtype != train.dtype or query.shape[1] != train.shape[1]:
        raise InputError(
            f"descriptors are not comparable: query {query.shape[1]}×{query.dtype}, "
            f"train {train.shape[1]}×{train.dtype} (different feature types or parameters?)"
        )
    return bool(query.dtype == np.uint8)


def _knn_opencv(
    query: NDArray[Any], train: NDArray[Any], k: int, binary: bool
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    norm = cv2.NORM_HAMMING if binary else cv2.NORM_L2
    dist, idx = cv2.batchDistance(query, train, -1, normType=norm, K=k, update=0, crosscheck=False)
    return np.asarray(dist, dtype=np.float64), np.asarray(idx, dtype=np.intp)


def _knn_faiss(
    faiss: Any, query: NDArray[Any], train: NDArray[Any], k: int, binary: bool
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    if binary:
        index = faiss.IndexBinaryFlat(train.shape[1] * 8)
    else:
        index = faiss.IndexFlatL2(train.shape[1])
    before = faiss.omp_get_max_threads()
    faiss.omp_set_num_threads(1)  # this thread's setting only (an OpenMP ICV per thread)
    try:
        index.add(np.ascontiguousarray(train))
        dist, idx = index.search(np.ascontiguousarray(query), k)
    finally:
        faiss.omp_set_num_threads(before)
    dist = np.asarray(dist, dtype=np.float64)
    if not binary:
        dist = np.sqrt(np.maximum(dist, 0.0))  # IndexFlatL2 returns squared distances
    return dist, np.asarray(idx, dtype=np.intp)


def knn2(
    query: NDArray[Any], train: NDArray[Any], k: int = 2, backend: Backend = "auto"
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The ``k`` nearest train descriptors of every query descriptor, by brute force.

    Args:
        query: Nq×D descriptors (uint8 binary → Hamming, float32 → L2).
        train: Nt×D descriptors of the same kind, Nt ≥ k.
        k: neighbours per query (1 or 2).
        backend: ``"auto"`` (faiss if importable, else OpenCV), ``"opencv"`` or ``"faiss"``.

    Returns:
        ``(distance, index)``, both Nq×k, sorted nearest first.
    """
    binary = _check_descriptors(query, train)
    if backend != "opencv":
        faiss = _get_faiss()
        if faiss is not None:
            return _knn_faiss(faiss, query, train, k, binary)
        if backend == "faiss":
            raise ConfigError("matching backend 'faiss' requested but faiss cannot be imported")
    return _knn_opencv(query, train, k, binary)


def match_descriptors(
    query: NDArray[Any], train: NDArray[Any], config: MatchConfig | None = None
) -> Matches:
    """Match query descriptors (current view) to train descriptors (snapshot).

    Brute-force 2-NN with the ratio test d₁ < ratio·d₂, then optional ``max_distance`` and
    cross-check (mutual nearest neighbours). With a single train descriptor there is no second
    neighbour and the ratio test cannot reject anything.

    Args:
        query: Nq×D, uint8 (binary, Hamming) or float32 (SIFT, L2).
        train: Nt×D of the same dtype and D.
        config: ratio, cross-check, distance cap and backend.

    Returns:
        :class:`Matches` with K ≤ Nq entries, in query order. Empty inputs give empty matches.

    Raises:
        InputError: descriptors of different dtype or width (views from different detectors).
    """
    cfg = config if config is not None else MatchConfig()
    _check_descriptors(query, train)
    nq, nt = query.shape[0], train.shape[0]
    if nq == 0 or nt == 0:
        return Matches()
    k = 2 if nt >= 2 else 1
    dist, idx = knn2(query, train, k, cfg.backend)
    d1, best = dist[:, 0], idx[:, 0]
    if k == 2:
        d2 = dist[:, 1]
        keep = d1 < cfg.ratio * d2 if cfg.ratio < 1.0 else d1 <= d2
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(d2 > 0, d1 / d2, 1.0)
    else:
        keep = np.ones(nq, dtype=bool)
        ratio = np.zeros(nq)
    keep &= best >= 0
    if cfg.max_distance is not None:
        keep &= d1 <= cfg.max_distance
    if cfg.cross_check:
        _, back = knn2(train, query, 1, cfg.backend)
        mutual = np.zeros(nq, dtype=bool)
        ok = best >= 0
        mutual[ok] = back[best[ok], 0] == np.flatnonzero(ok)
        keep &= mutual
    q = np.flatnonzero(keep).astype(np.intp)
    return Matches(q, best[q].astype(np.intp), d1[q], ratio[q])
