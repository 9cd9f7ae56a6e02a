"""A bag-of-words place index over a taught path: a shortlist of nodes for fast localization.

Localization (thesis 5.3) homes the current view against every snapshot in turn, which grows
linearly with the map: ~3 ms per homing makes 30 s for 10,000 nodes. The index ranks nodes by
appearance first, so that full homing runs only on a short list of candidates.

Method (a vocabulary tree with TF-IDF scoring, after Nistér & Stewénius 2006 and DBoW):

1. **Vocabulary**: hierarchical k-means of the map's own descriptors, ``branching`` centroids per
   level, ``depth`` levels (32² = 1024 words by default). Binary descriptors are clustered as bit
   vectors in float space and the centroids binarised by majority (Hamming space); float ones
   (SIFT) in L2. Training uses a fixed-size random sample and a fixed seed: deterministic.
2. **Weights**: node n's vector has components w_{n,t} = tf_{n,t}·idf_t with
   tf_{n,t} = (count of word t in n)/(words in n) and idf_t = ln(N / N_t), N nodes, N_t nodes that
   contain t; vectors are L2-normalised, so the score of a query q against node n is the cosine
   s_n = Σ_t q_t·w_{n,t}, computed over an inverted file (only the query's words are visited).
3. **Glance** (optional, default on): each node's thumbnail as a whole-image code
   (:mod:`snapnav.core.localize.glance`), compared with the query's by normalised cross
   correlation c_n. The ranking score is r_n = max(z(s)_n, z(c)_n) with
   z(x) = (x − median x) / (p₉₉(x) − median x): a place ranks high when its local features or
   its whole picture match. Under another light the words move and the glance holds (on the
   10,000-node map of ``bench/localize_map.py`` at +1.5 EV the true place was among the
   shortlist for 37 % of queries by words alone, 100 % with the glance).
4. **Shortlist**: the ``shortlist`` best-ranking *distinct places* — a node is taken only if no
   better one lies within ±``separation`` nodes (non-maximum suppression along the path), so that
   one look-alike stretch cannot fill the whole list and hide the second candidate that the
   double check needs (thesis 5.3, fig. 5.2) — each widened by ±``neighbourhood`` nodes (on a
   dense path, neighbours look alike and the homing minimum may sit beside the BoW peak).

Nearest-centroid search uses faiss (``IndexBinaryFlat`` / ``IndexFlatL2``), which is computation,
not I/O, so this module belongs to the pure core.
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import json
import math
import zipfile
import zlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.localize.glance import (
    GlanceConfig,
    fused_scores,
    node_code,
    query_codes,
    reblocked,
    robust_z,
    similarities,
)
from snapnav.core.view import View
from snapnav.errors import ConfigError, InputError, import_extra

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


def _faiss() -> Any:
    """faiss, the index's nearest-centroid search (the ``index`` extra)."""
    return import_extra("faiss", "index")


@dataclass(frozen=True)
class PlaceIndexConfig:
    """Options of the vocabulary and the shortlist (defaults measured in ``bench/localize.py``).

    ``neighbourhood`` widens each shortlisted node by ± that many nodes before homing: 2 by
    default, half the localization's median window, so that every shortlisted place gets a
    filtered cost (a window more than half unhomed filters to +∞, and such a place could never
    win); the search then grows the homed stretch around its best two candidates until each lies
    the median window plus the refinement radius inside it
    (:func:`~snapnav.core.localize.search.homing_curves`), so around the best node the filtered
    curve is the one exhaustive homing gives. On the 10,000-node map of
    ``bench/localize_map.py`` a widening of 6 homed 88 nodes a query, 2 homed 57 and 0 (only
    the peaks) 40, at the same accuracy over eight lights (1,607, 1,606 and 1,606 of 1,624
    queries), and ±2 and 0 gave the same evaluation worlds (``bench/generalize.py``).
    ``threads`` caps faiss's OpenMP threads while the index trains and searches: on two cores
    shared with OpenCV, more threads spin against each other and were seen to make a query 10×
    slower.
    ``glance`` ranks by the nodes' thumbnails too (step 3 of the module docstring) with a
    :class:`~snapnav.core.localize.glance.GlanceConfig` of ``glance_width`` × ``glance_height``
    pixels, window ``glance_window``, shift ``glance_shift``, ``glance_rows`` ×
    ``glance_cols`` blocks of which the best share ``glance_keep`` count (an index stored
    before blocks existed is read as one block, all kept — the code it was made with — and its
    codes cut into the blocks asked for: :func:`~snapnav.core.localize.glance.reblocked`).
    ``second_look`` more distinct places (their peak nodes only) are homed to when the
    shortlist's best verified place score stays below ``second_look_below`` — a weak look,
    typically another light or season, where the true place can rank beyond the shortlist
    (:func:`~snapnav.core.localize.search.homing_curves`); 0 turns it off. They are taken in
    turn from the fused ranking and from the glance's own (:meth:`PlaceIndex.shortlist`).
    """

    branching: int = 32
    depth: int = 2
    train_sample: int = 60_000
    kmeans_iterations: int = 10
    seed: int = 0
    shortlist: int = 6
    neighbourhood: int = 2
    separation: int = 12
    threads: int = 1
    glance: bool = True
    glance_width: int = 32
    glance_height: int = 24
    glance_window: int = 5
    glance_shift: int = 2
    glance_rows: int = 3
    glance_cols: int = 4
    glance_keep: float = 0.75
    second_look: int = 42
    second_look_below: float = 0.05

    def __post_init__(self) -> None:
        self.glance_config()  # raises ConfigError for bad glance options
        if not 2 <= self.branching <= 4096:
            raise ConfigError(f"place index branching must be in 2..4096, got {self.branching}")
        if not 1 <= self.depth <= 3:
            raise ConfigError(f"place index depth must be 1, 2 or 3, got {self.depth}")
        if self.train_sample < self.branching:
            raise ConfigError("place index train_sample must be at least branching")
        if self.kmeans_iterations < 1 or self.shortlist < 1 or self.neighbourhood < 0:
            raise ConfigError("kmeans_iterations and shortlist must be ≥ 1, neighbourhood ≥ 0")
        if self.separation < 0:
            raise ConfigError(f"place index separation must be ≥ 0, got {self.separation}")
        if self.second_look < 0 or not 0.0 <= self.second_look_below <= 1.0:
            raise ConfigError("place index second_look must be ≥ 0, second_look_below in [0, 1]")
        if self.threads < 1:
            raise ConfigError(f"place index threads must be ≥ 1, got {self.threads}")

    @property
    def n_words(self) -> int:
        return int(self.branching**self.depth)

    def glance_config(self) -> GlanceConfig | None:
        """The glance options, None when ``glance`` is off."""
        g = GlanceConfig(self.glance_width, self.glance_height, self.glance_window,
                         self.glance_shift, self.glance_rows, self.glance_cols,
                         self.glance_keep)  # fmt: skip
        return g if self.glance else None


@contextmanager
def _faiss_threads(n: int) -> Iterator[None]:
    """Run faiss with at most ``n`` OpenMP threads, restoring the previous setting after."""
    before = _faiss().omp_get_max_threads()
    _faiss().omp_set_num_threads(n)
    try:
        yield
    finally:
        _faiss().omp_set_num_threads(before)


def _as_float(desc: NDArray[Any], binary: bool) -> NDArray[np.float32]:
    return np.unpackbits(desc, axis=1).astype(np.float32) if binary else desc.astype(np.float32)


class _Level:
    """One node of the vocabulary tree: its centroids and a faiss index over them."""

    #: Below this many descriptor-centroid pairs NumPy's popcount beats a faiss call.
    SMALL = 200_000

    def __init__(self, centroids: NDArray[np.generic], binary: bool) -> None:
        self.centroids = centroids
        self.binary = binary
        self._c64 = (
            np.ascontiguousarray(centroids).view(np.uint64)
            if binary and centroids.shape[1] % 8 == 0
            else None
        )
        if binary:
            self.index: Any = _faiss().IndexBinaryFlat(centroids.shape[1] * 8)
        else:
            self.index = _faiss().IndexFlatL2(centroids.shape[1])
        self.index.add(np.ascontiguousarray(centroids))

    def assign(self, desc: NDArray[np.generic]) -> IntArray:
        if self._c64 is not None and desc.shape[0] * self._c64.shape[0] <= self.SMALL:
            d64 = np.ascontiguousarray(desc).view(np.uint64)
            dist = np.bitwise_count(d64[:, None, :] ^ self._c64[None, :, :]).sum(axis=2)
            return np.asarray(dist.argmin(axis=1), dtype=np.int64)
        _, idx = self.index.search(np.ascontiguousarray(desc), 1)
        return np.asarray(idx[:, 0], dtype=np.int64)


class Vocabulary:
    """A vocabulary tree of ``branching**depth`` visual words (see the module docstring)."""

    def __init__(
        self, levels: dict[tuple[int, ...], _Level], config: PlaceIndexConfig, binary: bool
    ):
        self._levels = levels
        self.config = config
        self.binary = binary

    @property
    def n_words(self) -> int:
        return self.config.n_words

    @property
    def descriptor_width(self) -> int:
        """Bytes (binary) or floats per descriptor that the centroids were trained on."""
        return int(next(iter(self._levels.values())).centroids.shape[1])

    @classmethod
    def train(cls, descriptors: NDArray[np.generic], config: PlaceIndexConfig) -> Vocabulary:
        """Hierarchical k-means of M×D descriptors (uint8 binary or float32)."""
        if descriptors.ndim != 2 or descriptors.shape[0] == 0:
            raise InputError(f"vocabulary needs M×D descriptors, got shape {descriptors.shape}")
        binary = descriptors.dtype == np.uint8
        rng = np.random.default_rng(config.seed)
        if descriptors.shape[0] > config.train_sample:
            pick = rng.choice(descriptors.shape[0], config.train_sample, replace=False)
            descriptors = descriptors[np.sort(pick)]
        levels: dict[tuple[int, ...], _Level] = {}
        with _faiss_threads(config.threads):
            cls._split((), descriptors, config, binary, levels, rng)
        return cls(levels, config, binary)

    @classmethod
    def _split(
        cls,
        key: tuple[int, ...],
        desc: NDArray[np.generic],
        config: PlaceIndexConfig,
        binary: bool,
        levels: dict[tuple[int, ...], _Level],
        rng: np.random.Generator,
    ) -> None:
        k = config.branching
        if desc.shape[0] == 0:  # an empty branch: any centroids will do, nothing lands here
            desc = np.zeros((1, desc.shape[1]), desc.dtype)
        x = _as_float(desc, binary)
        if x.shape[0] >= k:
            km = _faiss().Kmeans(
                x.shape[1], k, niter=config.kmeans_iterations, seed=int(rng.integers(1 << 30)),
                min_points_per_centroid=1,  # small branches are expected: no warning for them
            )  # fmt: skip
            km.train(x)
            cf = np.asarray(km.centroids, dtype=np.float32)
        else:  # fewer points than words: repeat them (duplicates simply never win ties)
            cf = x[np.arange(k) % x.shape[0]]
        centroids = np.packbits(cf > 0.5, axis=1) if binary else cf.astype(np.float32)
        level = _Level(centroids, binary)
        levels[key] = level
        if len(key) + 1 < config.depth:
            assign = level.assign(desc)
            for child in range(k):
                cls._split((*key, child), desc[assign == child], config, binary, levels, rng)

    def words(self, descriptors: NDArray[np.generic]) -> IntArray:
        """Word id (M,) in ``[0, n_words)`` of each of M descriptors."""
        if descriptors.shape[0] == 0:
            return np.zeros(0, np.int64)
        if (descriptors.dtype == np.uint8) != self.binary:
            raise InputError("descriptors' kind (binary/float) differs from the vocabulary's")
        with _faiss_threads(self.config.threads):
            return self._words(descriptors)

    def _words(self, descriptors: NDArray[np.generic]) -> IntArray:
        k = self.config.branching
        word = np.zeros(descriptors.shape[0], np.int64)
        groups: list[tuple[tuple[int, ...], NDArray[np.intp]]] = [
            ((), np.arange(descriptors.shape[0]))
        ]
        for _ in range(self.config.depth):
            nxt: list[tuple[tuple[int, ...], NDArray[np.intp]]] = []
            for key, rows in groups:
                a = self._levels[key].assign(descriptors[rows])
                word[rows] = word[rows] * k + a
                if len(key) + 1 < self.config.depth:
                    order = np.argsort(a, kind="stable")
                    bounds = np.searchsorted(a[order], np.arange(k + 1))
                    for child in range(k):
                        sel = rows[order[bounds[child] : bounds[child + 1]]]
                        if sel.size:
                            nxt.append(((*key, child), sel))
            groups = nxt
        return word


@dataclass(frozen=True)
class Shortlist:
    """Ranked candidates of one query: ``nodes`` (K,) best first, their ``scores`` (K,), the
    widened, sorted set ``verify`` of node indices to home against, and ``more`` (M,): the
    next distinct places' peak nodes, best first, for a second look."""

    nodes: IntArray
    scores: NDArray[np.float64]
    verify: IntArray
    more: IntArray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))


def _vocabulary_fields(c: PlaceIndexConfig) -> tuple[int, int, int, int, int]:
    return (c.branching, c.depth, c.train_sample, c.kmeans_iterations, c.seed)


def _check_tree(keys: list[tuple[int, ...]], config: PlaceIndexConfig) -> None:
    """The level keys of a stored vocabulary must be exactly the nodes of its tree: every path
    of fewer than ``depth`` branch numbers, each below ``branching`` (so no lookup can miss)."""
    b, d = config.branching, config.depth
    expected = sum(b**k for k in range(d))
    valid = all(len(k) < d and all(0 <= c < b for c in k) for k in keys)
    if len(keys) != expected or len(set(keys)) != expected or not valid:
        raise InputError(
            f"the stored place index has {len(keys)} vocabulary levels, not the {expected} of "
            f"a tree of branching {b} and depth {d}"
        )


def _check_arrays(
    words: NDArray[Any], counts: NDArray[Any], centroids: list[NDArray[Any]],
    config: PlaceIndexConfig, binary: bool,
) -> None:  # fmt: skip
    """Shapes and dtypes of a stored index, checked before faiss sees any of them."""
    if words.ndim != 1 or counts.ndim != 1 or words.dtype.kind not in "iu":
        raise InputError("the stored place index has damaged word or count arrays")
    if counts.dtype.kind not in "iu" or (counts.size and int(counts.min()) < 0):
        raise InputError("the stored place index has damaged per-node counts")
    if words.size and int(words.min()) < 0:
        raise InputError("the stored place index has negative word ids")
    dtype = np.dtype(np.uint8) if binary else np.dtype(np.float32)
    widths = {c.shape[1] if c.ndim == 2 else -1 for c in centroids}
    shapes_ok = all(c.ndim == 2 and c.shape[0] == config.branching for c in centroids)
    if not shapes_ok or len(widths) != 1 or min(widths) < 1:
        raise InputError(
            f"the stored place index has centroids of shapes "
            f"{sorted({c.shape for c in centroids})}; one {config.branching}×D shape is needed"
        )
    if any(c.dtype != dtype for c in centroids):
        raise InputError(f"the stored place index's centroids are not {dtype}")
    if not binary and not all(np.isfinite(c).all() for c in centroids):
        raise InputError("the stored place index's centroids are not finite")


def _distinct_peaks(scores: NDArray[np.float64], k: int, separation: int) -> IntArray:
    """Up to ``k`` node indices, best score first, no two within ``separation`` nodes."""
    order = np.argsort(-scores, kind="stable")
    if separation == 0:
        return order[:k].astype(np.int64)
    taken = np.zeros(scores.shape[0], bool)
    picked: list[int] = []
    for i in order[: max(k * (2 * separation + 1), k)]:  # enough to find k distinct places
        if taken[i]:
            continue
        picked.append(int(i))
        taken[max(0, i - separation) : i + separation + 1] = True
        if len(picked) == k:
            break
    return np.asarray(picked, dtype=np.int64)


def _alternated(
    taken: IntArray, first: IntArray, second: IntArray, k: int, separation: int
) -> IntArray:
    """Up to ``k`` nodes taken from ``first`` and ``second`` in turn (each best first), none
    within ``separation`` nodes of one already taken or of ``taken``.

    >>> _alternated(np.array([50]), np.array([10, 30, 70]), np.array([52, 90, 11]), 4, 3).tolist()
    [10, 30, 90, 70]
    """
    picked: list[int] = []
    near = [int(t) for t in taken]
    for pair in itertools.zip_longest(first.tolist(), second.tolist()):
        for c in pair:
            if c is None or any(abs(c - t) <= separation for t in near):
                continue
            picked.append(int(c))
            near.append(int(c))
            if len(picked) == k:
                return np.asarray(picked, dtype=np.int64)
    return np.asarray(picked, dtype=np.int64)


#: Largest node × word table the inverted file is counted in directly (8 bytes a cell).
_COUNTED_PAIRS = 1 << 25
#: The stored inverted file's arrays (:meth:`PlaceIndex.to_bytes`).

#: The glance block options of an index stored before they existed: one block, all kept.
_BEFORE_BLOCKS: dict[str, Any] = {"glance_rows": 1, "glance_cols": 1, "glance_keep": 1.0}
#: The first bytes of an index stored by :func:`_pack_arrays` (older maps store a ``.npz``).
_PACK_MAGIC = b"SNAPIDX1"


def _pack_arrays(arrays: dict[str, NDArray[Any]]) -> bytes:
    """Arrays as one buffer: ``_PACK_MAGIC``, the header's length (8 bytes, little endian), a
    JSON header (per array its name, dtype, shape and offset) and the arrays' bytes, each at an
    offset that is a multiple of 16 (so that :func:`_unpack_arrays` can view them in place)."""
    header: list[dict[str, Any]] = []
    blobs: list[bytes] = []
    offset = 0
    for name, a in arrays.items():
        a = np.asarray(a)  # (ascontiguousarray would make a 0-d array 1-d)
        if a.dtype.hasobject:
            raise InputError(f"array {name!r} holds Python objects")
        raw = a.tobytes(order="C")
        header.append({"name": name, "dtype": a.dtype.str, "shape": list(a.shape),
                       "offset": offset})  # fmt: skip
        pad = -len(raw) % 16
        blobs.append(raw + b"\0" * pad)
        offset += len(raw) + pad
    head = json.dumps(header).encode()
    head += b" " * (-(len(_PACK_MAGIC) + 8 + len(head)) % 16)
    return b"".join([_PACK_MAGIC, len(head).to_bytes(8, "little"), head, *blobs])


def _unpack_arrays(data: bytes) -> dict[str, NDArray[Any]]:
    """The arrays of :func:`_pack_arrays`, as read-only views into ``data`` (no copy); raises
    ValueError for a buffer that is not one (a bad header, an array beyond the end)."""
    start = len(_PACK_MAGIC) + 8
    n = int.from_bytes(data[len(_PACK_MAGIC) : start], "little")
    if n <= 0 or start + n > len(data):
        raise ValueError("bad header length")
    header = json.loads(bytes(data[start : start + n]))
    base, out = start + n, {}
    for h in header:
        dtype = np.dtype(str(h["dtype"]))
        if dtype.hasobject:
            raise ValueError(f"array {h['name']!r} would hold Python objects")
        shape = tuple(int(d) for d in h["shape"])
        if any(d < 0 for d in shape):
            raise ValueError(f"array {h['name']!r} has a negative dimension")
        count = math.prod(shape)
        at = base + int(h["offset"])
        if at < base or at + count * dtype.itemsize > len(data):
            raise ValueError(f"array {h['name']!r} lies beyond the data")
        out[str(h["name"])] = np.frombuffer(data, dtype, count, at).reshape(shape)
    return out


@contextmanager
def _arrays_of(data: bytes) -> Iterator[Any]:
    """A name → array mapping with ``files`` of a stored index, packed or ``.npz``."""
    if data[: len(_PACK_MAGIC)] != _PACK_MAGIC:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            yield z
        return
    yield _PackedArrays(_unpack_arrays(data))


class _PackedArrays(dict[str, NDArray[Any]]):
    """The arrays of :func:`_unpack_arrays` with ``files`` like ``np.load``'s ``NpzFile``."""

    @property
    def files(self) -> list[str]:
        return list(self)


_INVERTED = ("ptr", "entry_node", "entry_weight", "idf")


def _checked_inverted(
    arrays: tuple[NDArray[Any], ...], n_words: int, n_nodes: int
) -> tuple[IntArray, NDArray[Any], NDArray[Any], NDArray[np.float64]]:
    """A stored inverted file, checked: word pointers (n_words + 1,) rising from 0 to the number
    of entries, every entry's node in range, finite weights and idf (n_words,)."""
    ptr, node, weight, idf = arrays
    ok = (
        ptr.dtype.kind in "iu" and node.dtype.kind in "iu"
        and weight.dtype.kind == "f" and idf.dtype.kind == "f"
        and ptr.shape == (n_words + 1,) and idf.shape == (n_words,)
        and node.ndim == 1 and weight.shape == node.shape
    )  # fmt: skip
    if ok:
        ptr = ptr.astype(np.int64)
        ok = (
            int(ptr[0]) == 0 and int(ptr[-1]) == node.shape[0] and bool(np.all(np.diff(ptr) >= 0))
            and (node.size == 0 or (int(node.min()) >= 0 and int(node.max()) < n_nodes))
            and bool(np.all(np.isfinite(weight))) and bool(np.all(np.isfinite(idf)))
        )  # fmt: skip
    if not ok:
        raise InputError("the stored place index's inverted file is inconsistent")
    # entries stay as stored (nodes uint16 or int32, weights float32 or float64): no copy
    if weight.dtype not in (np.float32, np.float64):
        weight = weight.astype(np.float64)
    return ptr, node, weight, idf.astype(np.float64, copy=False)


def glance_bytes(codes: NDArray[np.float32]) -> tuple[NDArray[np.int8], NDArray[np.float32]]:
    """Glance codes (N×C) as stored: int8 q = round(127·x/s) with s = max|x| of each node
    (N,) — a quarter of float32, and converted back in a few milliseconds on 10,000 nodes
    (float16 took a third of a second).

    >>> q, s = glance_bytes(np.array([[0.5, -0.25], [0.0, 0.0]], np.float32))
    >>> q.tolist(), s.tolist()
    ([[127, -64], [0, 0]], [0.5, 0.0])
    """
    scale = np.max(np.abs(codes), axis=1).astype(np.float32) if codes.size else np.zeros(0)
    safe = np.where(scale > 0, scale, 1.0)[:, None]
    q = np.rint(codes / safe * 127.0).astype(np.int8)
    return q, np.asarray(scale, dtype=np.float32)


def _checked_glances(
    glances: NDArray[Any] | None,
    scale: NDArray[Any] | None,
    stored: PlaceIndexConfig,
    use: PlaceIndexConfig,
    n_nodes: int,
) -> NDArray[np.float32] | None:
    """The stored glance codes as float32 (made one block and asked for in blocks: cut into
    them, :func:`~snapnav.core.localize.glance.reblocked`), or None when there are none or they
    were made with other glance options than ``use`` asks for (the caller codes the thumbnails
    afresh);
    raises :class:`InputError` when they do not fit the stored options. Codes are int8 with a
    scale per node (:func:`glance_bytes`), or float16 in an index stored before."""
    if glances is None:
        return None
    g = stored.glance_config()
    legacy = glances.dtype == np.float16 and scale is None
    packed = (
        glances.dtype == np.int8
        and scale is not None
        and scale.dtype == np.float32
        and scale.shape == (n_nodes,)
    )
    if g is None or not (legacy or packed) or glances.shape != (n_nodes, g.code_size):
        raise InputError("the stored place index has damaged glance codes")
    wanted = use.glance_config()
    if wanted is None:
        return None
    if legacy:
        out = np.asarray(glances, dtype=np.float32)
        if not np.isfinite(out).all():
            raise InputError("the stored place index has non-finite glance codes")
    else:
        assert scale is not None
        if not (np.isfinite(scale).all() and (scale >= 0).all()):
            raise InputError("the stored place index has non-finite glance codes")
        out = glances.astype(np.float32)
        out *= (scale / np.float32(127.0))[:, None]
    return out if wanted == g else reblocked(out, g, wanted)


class PlaceIndex:
    """TF-IDF inverted file over the nodes of a path (see the module docstring).

    >>> import numpy as np
    >>> from snapnav.core.view import View
    >>> rng = np.random.default_rng(1)
    >>> def view(d):
    ...     n = len(d)
    ...     return View(np.zeros((n, 2)), np.zeros(n, np.float32), np.zeros(n, np.float32),
    ...                 np.zeros(n, np.float32), np.zeros(n, np.int32), d, np.ones(n),
    ...                 np.ones(n, bool), "brisk", 640, 480)
    >>> views = [view(rng.integers(0, 256, (200, 64), dtype=np.uint8)) for _ in range(30)]
    >>> index = PlaceIndex.build(views, PlaceIndexConfig(branching=8, depth=2))
    >>> int(index.shortlist(views[17]).nodes[0])
    17
    """

    def __init__(
        self,
        vocabulary: Vocabulary,
        word_ptr: IntArray,
        entry_node: NDArray[Any],
        entry_weight: NDArray[Any],
        idf: NDArray[np.float64],
        n_nodes: int,
    ) -> None:
        self.vocabulary = vocabulary
        self.config = vocabulary.config
        self._ptr = word_ptr
        self._node = entry_node
        self._weight = entry_weight
        self._idf = idf
        self.n_nodes = n_nodes
        self._words: IntArray = np.zeros(0, np.int64)
        self._counts: IntArray = np.zeros(0, np.int64)
        self._glances: NDArray[np.float32] | None = None
        self._experience_index: PlaceIndex | None = None
        self._experience_node: IntArray = np.zeros(0, np.int64)
        #: what the attached experiences are (set by their owner, None: none attached)
        self.experience_key: Any = None

    @property
    def has_experiences(self) -> bool:
        """Whether experience views rank their nodes too (:meth:`attach_experiences`)."""
        return self._experience_index is not None

    def attach_experiences(self, views: Sequence[View], nodes: Sequence[int]) -> None:
        """Let the views of a path's experiences (:mod:`snapnav.core.experiences`; view j
        shows node ``nodes[j]``) rank their nodes as well: each is a document of a second
        inverted file over the same vocabulary (and glance, where it has a thumbnail), and a
        node's ranking score is the best of its taught view's and its experiences'
        (:meth:`shortlist`). Not stored with the index: made when a repeat with experiences
        loads it (the words of every experience view, about 0.1 ms a view). No views: none."""
        node = np.asarray(nodes, dtype=np.int64).reshape(-1)
        if len(views) != node.shape[0]:
            raise InputError(f"{len(views)} experience views for {node.shape[0]} nodes")
        if node.size and (node.min() < 0 or node.max() >= self.n_nodes):
            raise InputError(f"experience nodes must lie in 0..{self.n_nodes - 1}")
        keep = [j for j, v in enumerate(views) if v.n > 0]
        if not keep:
            self._experience_index, self._experience_node = None, np.zeros(0, np.int64)
            return
        views = [views[j] for j in keep]
        counts = np.array([v.n for v in views], np.int64)
        words = self.vocabulary.words(np.concatenate([v.descriptors for v in views], axis=0))
        exp = PlaceIndex._from_words(self.vocabulary, words, counts, idf=self._idf)
        thumbs = [v.thumbnail for v in views]
        if self._glances is not None and any(t is not None for t in thumbs):
            exp.attach_glances(thumbs)
        self._experience_index, self._experience_node = exp, node[keep]

    def vocabulary_fingerprint(self) -> str:
        """A CRC-32 of the vocabulary's centroids (hex): two indexes with the same fingerprint
        map descriptors to the same words."""
        crc = 0
        for key in sorted(self.vocabulary._levels):
            crc = zlib.crc32(
                np.ascontiguousarray(self.vocabulary._levels[key].centroids).tobytes(), crc
            )
        return f"{crc:08x}"

    def experiences_bytes(self) -> bytes | None:
        """The attached experiences' index as bytes (its inverted file by :meth:`to_bytes` and
        each document's node), for a map to store beside its own index; None when none is
        attached."""
        if self._experience_index is None:
            return None
        blob = np.frombuffer(self._experience_index.to_bytes(), dtype=np.uint8)
        return _pack_arrays({"index": blob, "node": self._experience_node.astype(np.int64)})

    def load_experiences(self, data: bytes) -> None:
        """Attach experiences stored by :meth:`experiences_bytes` instead of computing them from
        the views (:meth:`attach_experiences`); raises :class:`InputError` when ``data`` is not
        such an index, or not one over this index's vocabulary and nodes."""
        try:
            with _arrays_of(data) as z:
                blob, node = bytes(np.asarray(z["index"])), np.array(z["node"], dtype=np.int64)
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
            raise InputError(f"not a stored experience index: {exc}") from exc
        exp = PlaceIndex.from_bytes(blob, self.config)
        if exp.vocabulary.n_words != self.vocabulary.n_words or node.shape != (exp.n_nodes,):
            raise InputError("the stored experience index does not fit this place index")
        if node.size and (node.min() < 0 or node.max() >= self.n_nodes):
            raise InputError(f"stored experience nodes must lie in 0..{self.n_nodes - 1}")
        if self._glances is None:
            exp._glances = None
        self._experience_index, self._experience_node = exp, node

    @property
    def has_glance(self) -> bool:
        """Whether the index compares whole images too (its nodes' thumbnails are coded)."""
        return self._glances is not None

    def attach_glances(self, thumbnails: Sequence[NDArray[np.uint8] | None]) -> None:
        """Code the nodes' thumbnails (one per node, None where a node has none) for the glance
        ranking; does nothing when ``glance`` is off or no node has a thumbnail."""
        g = self.config.glance_config()
        if g is None or not any(t is not None for t in thumbnails):
            self._glances = None
            return
        if len(thumbnails) != self.n_nodes:
            raise InputError(f"{len(thumbnails)} thumbnails for {self.n_nodes} nodes")
        self._glances = np.stack([node_code(t, g) for t in thumbnails])

    def glance_scores(self, view: View) -> NDArray[np.float64] | None:
        """The glance similarity (N,) of the query view's thumbnail to every node; None when
        the index or the view has none."""
        g = self.config.glance_config()
        if self._glances is None or g is None or view.thumbnail is None:
            return None
        q = query_codes(view.thumbnail, g)
        return None if q is None else similarities(self._glances, q, g)

    @classmethod
    def build(
        cls,
        views: Sequence[View],
        config: PlaceIndexConfig | None = None,
        vocabulary: Vocabulary | None = None,
        thumbnails: Sequence[NDArray[np.uint8] | None] | None = None,
    ) -> PlaceIndex:
        """Index the views of a path (node i = views[i]); trains a vocabulary if none is given.
        ``thumbnails`` (one per node, or None) are coded for the glance
        (:meth:`attach_glances`)."""
        config = config or PlaceIndexConfig()
        if len(views) == 0:
            raise InputError("cannot index a path with no nodes")
        counts = np.array([v.n for v in views], np.int64)
        nonempty = [v.descriptors for v in views if v.n]
        if not nonempty:
            raise InputError("cannot index a path whose nodes have no features")
        all_desc = np.concatenate(nonempty, axis=0)
        vocab = vocabulary or Vocabulary.train(all_desc, config)
        index = cls._from_words(vocab, vocab.words(all_desc), counts)
        if thumbnails is not None:
            index.attach_glances(thumbnails)
        return index

    @classmethod
    def _from_words(
        cls, vocab: Vocabulary, words: IntArray, counts: IntArray, idf: FloatArray | None = None
    ) -> PlaceIndex:
        """The TF-IDF inverted file from every descriptor's word (M,) and the per-node counts;
        ``idf`` (n_words,), if given, instead of the documents' own (an experience's views are
        weighted as the taught nodes are)."""
        n_nodes = int(counts.shape[0])
        node_of = np.repeat(np.arange(n_nodes, dtype=np.int64), counts)
        n_words = vocab.n_words
        # unique (node, word) pairs with their counts, in (node, word) order: one counting
        # pass when the table of all pairs is small (10,000 nodes × 1,024 words: 10⁷), else a sort
        key = node_of * n_words + words
        if n_nodes * n_words <= _COUNTED_PAIRS:
            pair_counts = np.bincount(key, minlength=n_nodes * n_words)
            ukey = np.flatnonzero(pair_counts)
            cnt = pair_counts[ukey]
        else:
            ukey, cnt = np.unique(key, return_counts=True)
        u_node, u_word = ukey // n_words, ukey % n_words
        df = np.bincount(u_word, minlength=n_words).astype(np.float64)
        if idf is None:
            idf = np.where(df > 0, np.log(n_nodes / np.maximum(df, 1.0)), 0.0)
        tf = cnt / np.maximum(counts[u_node], 1)
        w = tf * idf[u_word]
        norm = np.sqrt(np.bincount(u_node, weights=w * w, minlength=n_nodes))
        w = w / np.where(norm > 0, norm, 1.0)[u_node]
        # stable: within a word the nodes stay in order; 16-bit keys sort by radix
        sort_key = u_word.astype(np.uint16) if n_words <= 1 << 16 else u_word
        order = np.argsort(sort_key, kind="stable")
        ptr = np.searchsorted(u_word[order], np.arange(n_words + 1)).astype(np.int64)
        # the entries as stored and scored: nodes in 16 bits where they fit, weights float32
        # (a third of the bytes a map reads before its first localization)
        node_dtype = np.uint16 if n_nodes <= 1 << 16 else np.int32
        entry_node = u_node[order].astype(node_dtype)
        index = cls(vocab, ptr, entry_node, w[order].astype(np.float32), idf, n_nodes)
        index._words, index._counts = words, counts
        return index

    # -- persistence ---------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """The index as bytes (:func:`_pack_arrays`: raw arrays behind a JSON header, read back
        without a copy; older maps store a NumPy ``.npz``, still read): the vocabulary's
        centroids, every
        descriptor's word (uint16) and the per-node feature counts — about 1 KB per node with
        500 features — and the inverted file itself (word pointers, entries' nodes as uint16 —
        int32 beyond 65,536 nodes — and weights as float32: about 2.2 KB per node more; indexes
        stored before kept int32 and float64, still read), so that loading it takes no rebuild
        (0.4 s on a 10,000-node map); :meth:`from_bytes` rebuilds it from the words when the
        inverted file is absent."""
        arrays: dict[str, NDArray[Any]] = {
            "config": np.array(json.dumps(dataclasses.asdict(self.config))),
            "binary": np.array(self.vocabulary.binary),
            "words": self._words.astype(
                np.uint16 if self.vocabulary.n_words <= 65536 else np.int64
            ),
            "counts": self._counts.astype(np.int32),
            "ptr": self._ptr.astype(np.int64),
            "entry_node": self._node,
            "entry_weight": self._weight,
            "idf": self._idf.astype(np.float64),
        }
        for key, level in self.vocabulary._levels.items():
            arrays["level:" + ".".join(map(str, key))] = level.centroids
        if self._glances is not None:
            arrays["glance"], arrays["glance_scale"] = glance_bytes(self._glances)
        return _pack_arrays(arrays)

    @classmethod
    def from_bytes(cls, data: bytes, config: PlaceIndexConfig | None = None) -> PlaceIndex:
        """Inverse of :meth:`to_bytes`; raises :class:`InputError` if ``data`` is not an index
        or was built with another vocabulary configuration than ``config`` (default: any)."""
        try:
            with _arrays_of(data) as z:
                fields = json.loads(str(z["config"]))
                for key, before in _BEFORE_BLOCKS.items():  # stored before glance blocks
                    fields.setdefault(key, before)
                stored = PlaceIndexConfig(**fields)
                if config is not None and _vocabulary_fields(config) != _vocabulary_fields(stored):
                    raise InputError("the stored place index was built with another vocabulary")
                binary = bool(z["binary"])
                words, counts = z["words"], z["counts"]
                names = [name for name in z.files if name.startswith("level:")]
                keys = [tuple(int(k) for k in name[6:].split(".") if k) for name in names]
                _check_tree(keys, stored)
                centroids = [z[name] for name in names]
                inverted = (
                    tuple(z[k] for k in _INVERTED) if all(k in z.files for k in _INVERTED) else None
                )
                glances = z["glance"] if "glance" in z.files else None
                glance_scale = z["glance_scale"] if "glance_scale" in z.files else None
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"not a stored place index: {exc}") from exc
        _check_arrays(words, counts, centroids, stored, binary)
        counts = counts.astype(np.int64)  # words stay as stored (uint16): only re-stored
        if int(counts.sum()) != words.shape[0] or (words.size and words.max() >= stored.n_words):
            raise InputError("the stored place index is inconsistent")
        levels = {key: _Level(c, binary) for key, c in zip(keys, centroids, strict=True)}
        use = config if config is not None else stored
        vocab = Vocabulary(levels, use, binary)
        if inverted is None:
            index = cls._from_words(vocab, words, counts)
        else:
            ptr, node, weight, idf = _checked_inverted(inverted, stored.n_words, counts.shape[0])
            index = cls(vocab, ptr, node, weight, idf, int(counts.shape[0]))
            index._words, index._counts = words, counts
        index._glances = _checked_glances(glances, glance_scale, stored, use, index.n_nodes)
        return index

    def _query_vector(self, view: View) -> tuple[IntArray, NDArray[np.float64]]:
        words = self.vocabulary.words(view.descriptors)
        uw, cnt = np.unique(words, return_counts=True)
        q = cnt / max(view.n, 1) * self._idf[uw]
        norm = math.sqrt(float(np.dot(q, q)))
        return uw, (q / norm if norm > 0 else q)

    def scores(self, view: View) -> NDArray[np.float64]:
        """Cosine similarity (N,) of the query view to every node; zeros for an empty view."""
        if view.n == 0:
            return np.zeros(self.n_nodes)
        uw, q = self._query_vector(view)
        start, stop = self._ptr[uw], self._ptr[uw + 1]
        lengths = stop - start
        total = int(lengths.sum())
        if total == 0:
            return np.zeros(self.n_nodes)
        offsets = np.repeat(start - np.cumsum(lengths) + lengths, lengths) + np.arange(total)
        contrib = self._weight[offsets] * np.repeat(q, lengths)
        return np.bincount(self._node[offsets], weights=contrib, minlength=self.n_nodes).astype(
            np.float64
        )

    def shortlist(self, view: View, k: int | None = None, more: int = 0) -> Shortlist:
        """The ``k`` best nodes (default ``config.shortlist``) by the ranking score (the
        bag-of-words score fused with the glance where both the index and the view have one),
        the widened set to verify, and the peaks of the ``more`` distinct places after them."""
        k = min(k or self.config.shortlist, self.n_nodes)
        words, glance = self.scores(view), self.glance_scores(view)
        s = fused_scores(words, glance)
        exp = self._experience_index
        if exp is not None:
            # the experience views' scores on the taught nodes' robust z scale (fused_scores is
            # on it when there is a glance): a node ranks by its best view
            s = s if glance is not None else robust_z(words)
            e = robust_z(exp.scores(view), words)
            exp_glance = exp.glance_scores(view)
            if glance is not None and exp_glance is not None:
                e = np.maximum(e, robust_z(exp_glance, glance))
            best_e = np.full(self.n_nodes, -np.inf)
            np.maximum.at(best_e, self._experience_node, e)
            s = np.maximum(s, best_e)
        sep = self.config.separation
        ranked = _distinct_peaks(s, k + max(more, 0), sep)
        top, rest = ranked[:k], ranked[k:]
        if more > 0 and glance is not None:
            # the second look takes the glance's own best places in turn with the fused ranking:
            # under a season the words' long tail of high z scores outranks, in the fused
            # maximum, a true place that the glance alone ranks first
            rest = _alternated(top, rest, _distinct_peaks(glance, more + k, sep), more, sep)
        h = self.config.neighbourhood
        widened = (top[:, None] + np.arange(-h, h + 1)[None, :]).ravel()
        verify = np.unique(widened[(widened >= 0) & (widened < self.n_nodes)])
        return Shortlist(nodes=top, scores=s[top], verify=verify.astype(np.int64), more=rest)
