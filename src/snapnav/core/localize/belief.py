"""A belief over the nodes of the path: a discrete Bayes filter (HMM) along the taught sequence.

Thesis 5.3 localizes from one frame: the minimum of the homing-magnitude curve (median filtered,
8.1), then a double check after some nodes against a fresh global minimum. On a path whose
appearance repeats (two identical walls, thesis fig. 7.5; photographs papering a corridor) one
frame cannot tell the repetitions apart, and a fresh global minimum at the double check can pick
another repetition although the robot is where it should be. The path is a *sequence*, and the
robot knows how far it has played it back; this module keeps the probability b(i) that the robot
is at node i and updates it per frame.

**Place score.** s_i = n_in / √(n_c · n_t) ∈ [0, 1], the RANSAC-verified inlier matches of the
homing from the frame to node i relative to the features of both views
(:func:`~snapnav.core.localize.search.place_score`; 0 when the homing failed). It measures
"same place" — how much of both views was recognised under one consistent motion — where the
homing magnitude is a control error: small for a far place whose few matches happen to agree on
a small motion. The magnitude stays the control target and aligns within a place.

**Likelihood** (per observed node i):

    ℓ_i = (1 + s_i / s₀)^γ,          log ℓ_i = γ · log(1 + s_i/s₀)

s₀ (``score_floor``) is about what a wrong place reaches by chance, γ (``sharpness``) how much
one frame counts. Within one place the score is flat (neighbouring nodes of a dense path show
the same scene) while the homing magnitude m is a good pose error, so the magnitude's excess over
its minimum nearby sharpens the likelihood within a place without ranking places:

    log ℓ_i = max(γ · log(1 + s_i/s₀) − ½ · ((m_i − m̲_i) / σ_m)², 0),   m̲_i = min_{|j − i| ≤ R} m_j

over the observed nodes j, R = ``confidence_radius``, σ_m = ``magnitude_sigma`` (a failed homing
has s = 0 and no magnitude term). A far look-alike has its own valley floor, m̲ = m there, and
is judged by its score alone. The bound at 0, log ℓ of a failed homing, keeps the term from
ranking places: a node the frame was homed to, with verified inliers, never counts less than one
it could not be homed to at all. Without it, under another light (+1.5 EV in the office, where
the right place scores only 0.02–0.05 and its magnitudes scatter by 0.3) every recognised node
but the valley floor fell below the failed ones, and the start's belief settled on a stretch of
the path the frame had not been homed to. Nodes not observed in a frame get the smallest observed
log-likelihood of that frame (no evidence for them), so that scoring only a window never
favours the rest.

**Motion model** (the robot advanced Δ nodes of the recording since the last frame: the dense
playback's clock, or the sparse follower's arrivals):

    b⁻(j) = (1 − ε) · Σ_i b(i) · N(j − i − Δ; 0, σ²) + ε / N,     σ = σ₀ + σ₁·|Δ|

a Gaussian of the recorded progress (clipped at both ends of the path, renormalised) mixed
with a uniform jump ε, so that no node's probability ever reaches zero.

**Posterior**: b(i) ∝ b⁻(i) · ℓ_i^w, with w = 1 for a new frame. Frames taken while the robot
stands still (the start) are not independent evidence: :class:`StartEvidence` averages their
log-likelihoods (w = 1/k after k frames) instead of adding them, which removes noise without
making the belief more confident than one frame is.

**Confidence**: c = Σ_{|i − î| ≤ r} b(i), the posterior mass within ± r (``confidence_radius``)
of the most likely node î. Two look-alike places give c ≈ ½; one place, c → 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike, NDArray

from snapnav.core.localize.config import BeliefConfig
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]


def log_likelihood(scores: ArrayLike, config: BeliefConfig) -> FloatArray:
    """log ℓ = γ·log(1 + s/s₀) of place scores (any shape); NaN stays NaN (not observed).

    >>> log_likelihood([0.0, 0.05], BeliefConfig()).round(3).tolist()
    [0.0, 1.386]
    """
    s = np.asarray(scores, dtype=np.float64)
    return np.asarray(
        config.sharpness * np.log1p(np.maximum(s, 0.0) / config.score_floor), dtype=np.float64
    )


def magnitude_penalty(
    nodes: ArrayLike, magnitudes: ArrayLike, radius: int, sigma: float
) -> FloatArray:
    """½·((m_i − m̲_i)/σ)² (K,) for K observed ``nodes`` with homing ``magnitudes``, m̲_i the
    smallest finite magnitude among the observed nodes within ± ``radius`` of node i; 0 where
    m_i is not finite (the score already says the homing failed).

    >>> magnitude_penalty([0, 1, 2, 9], [0.3, 0.1, 0.2, 0.5], 2, 0.1).round(2).tolist()
    [2.0, 0.0, 0.5, 0.0]
    """
    idx = np.asarray(nodes, dtype=np.int64).reshape(-1)
    m = np.asarray(magnitudes, dtype=np.float64).reshape(-1)
    if idx.shape != m.shape:
        raise InputError(f"{idx.shape[0]} nodes but {m.shape[0]} magnitudes")
    finite = np.isfinite(m)
    out = np.zeros(idx.shape[0])
    if not finite.any():
        return out
    # m̲ by a sliding minimum over the node axis: the observed magnitudes scattered onto
    # nodes first−r … last+r (inf where none was observed), windows of 2r + 1 nodes
    r = max(int(radius), 0)
    first = int(idx.min())
    dense = np.full(int(idx.max()) - first + 1 + 2 * r, np.inf)
    np.minimum.at(dense, idx - first + r, np.where(finite, m, np.inf))
    floor = sliding_window_view(dense, 2 * r + 1).min(axis=1)[idx - first]
    with np.errstate(invalid="ignore"):
        out = np.where(finite, 0.5 * ((m - floor) / sigma) ** 2, 0.0)
    return np.asarray(out, dtype=np.float64)


def _within_place(score_term: FloatArray, penalty: FloatArray) -> FloatArray:
    """max(score term − magnitude penalty, 0): the within-place term sharpens a place but never
    takes a recognised node below a failed homing's log ℓ = 0 (module docstring).

    >>> _within_place(np.array([1.4, 1.4, 0.0]), np.array([0.0, 2.0, 0.0])).tolist()
    [1.4, 0.0, 0.0]
    """
    return np.asarray(np.maximum(score_term - penalty, 0.0), dtype=np.float64)


def _gaussian_kernel(sigma: float) -> FloatArray:
    if sigma <= 1e-6:
        return np.ones(1)
    h = math.ceil(3.0 * sigma)
    x = np.arange(-h, h + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return np.asarray(k / k.sum(), dtype=np.float64)


class NodeBelief:
    """b(i) over the ``n`` nodes of a path (see the module docstring for the equations).

    >>> cfg = BeliefConfig(confidence_radius=1, score_floor=6.0)   # scores in inliers here
    >>> b = NodeBelief.uniform(10, cfg)
    >>> b.update(np.arange(10), [0, 0, 90, 0, 0, 0, 0, 90, 0, 0])   # two look-alike places
    >>> round(b.confidence, 2), sorted(b.modes(2, 3))
    (0.5, [2, 7])
    >>> b.predict(1)                                            # one node on, only the …
    >>> b.update([2, 3, 4, 7, 8, 9], [40, 90, 40, 5, 10, 5])    # … first place still matches
    >>> b.map_index, round(b.confidence, 2)
    (3, 0.96)
    """

    def __init__(self, probabilities: ArrayLike, config: BeliefConfig) -> None:
        p = np.array(probabilities, dtype=np.float64).reshape(-1)
        if p.size == 0 or not np.all(np.isfinite(p)) or np.any(p < 0.0) or p.sum() <= 0.0:
            raise InputError("a belief needs finite, non-negative probabilities of positive sum")
        self.config = config
        self.p: FloatArray = p / p.sum()

    @classmethod
    def uniform(cls, n: int, config: BeliefConfig) -> NodeBelief:
        """Every node equally likely (no prior)."""
        if n < 1:
            raise InputError("a belief needs at least one node")
        return cls(np.full(n, 1.0 / n), config)

    def copy(self) -> NodeBelief:
        return NodeBelief(self.p.copy(), self.config)

    @property
    def n(self) -> int:
        return int(self.p.shape[0])

    # -- the filter ----------------------------------------------------------------------------
    def predict(self, delta: int) -> None:
        """The motion model: advance by ``delta`` nodes ± σ, mix in the uniform jump."""
        cfg = self.config
        sigma = cfg.spread_nodes + cfg.spread_per_node * abs(delta)
        k = _gaussian_kernel(sigma)
        h = k.shape[0] // 2
        n = self.n
        # shift by delta with the mass beyond either end kept on the end node (clipped)
        shifted = np.zeros(n)
        idx = np.clip(np.arange(n) + int(delta), 0, n - 1)
        np.add.at(shifted, idx, self.p)
        spread = np.convolve(shifted, k, mode="full")[h : h + n]  # mass off either end is lost
        total = float(spread.sum())
        spread = spread / total if total > 0 else np.full(n, 1.0 / n)
        self.p = (1.0 - cfg.jump) * spread + cfg.jump / n

    def update(
        self,
        nodes: Sequence[int] | ArrayLike,
        scores: ArrayLike,
        weight: float = 1.0,
        magnitudes: ArrayLike | None = None,
    ) -> None:
        """The observation: b(i) ∝ b(i)·ℓ_i^weight for the scored ``nodes`` (with their homing
        ``magnitudes``, if given, for the within-place term); the others get the smallest
        observed log-likelihood. NaN scores count as not observed."""
        self.p = self.posterior(nodes, scores, weight, magnitudes)

    def posterior(
        self,
        nodes: Sequence[int] | ArrayLike,
        scores: ArrayLike,
        weight: float = 1.0,
        magnitudes: ArrayLike | None = None,
    ) -> FloatArray:
        """What :meth:`update` would make b, without changing it."""
        logl = self.frame_log_likelihood(nodes, scores, magnitudes)
        if logl is None:
            return self.p.copy()
        logp = np.log(np.maximum(self.p, 1e-300)) + weight * logl
        q = np.exp(logp - logp.max())
        return np.asarray(q / q.sum(), dtype=np.float64)

    def frame_log_likelihood(
        self,
        nodes: Sequence[int] | ArrayLike,
        scores: ArrayLike,
        magnitudes: ArrayLike | None = None,
    ) -> FloatArray | None:
        """log ℓ (n,) of one frame's scores (and magnitudes) at ``nodes``; unobserved nodes get
        the smallest observed value; None when nothing was observed."""
        idx = np.asarray(nodes, dtype=np.intp).reshape(-1)
        s = np.asarray(scores, dtype=np.float64).reshape(-1)
        if idx.shape != s.shape:
            raise InputError(f"{idx.shape[0]} nodes but {s.shape[0]} scores")
        if idx.size and (idx.min() < 0 or idx.max() >= self.n):
            raise InputError(f"node indices must lie in 0..{self.n - 1}")
        seen = np.isfinite(s)
        if not seen.any():
            return None
        ll = log_likelihood(s[seen], self.config)
        if magnitudes is not None:
            m = np.asarray(magnitudes, dtype=np.float64).reshape(-1)
            if m.shape != s.shape:
                raise InputError(f"{s.shape[0]} scores but {m.shape[0]} magnitudes")
            cfg = self.config
            ll = _within_place(
                ll,
                magnitude_penalty(idx[seen], m[seen], cfg.confidence_radius, cfg.magnitude_sigma),
            )
        out = np.full(self.n, float(ll.min()))
        np.maximum.at(out, idx[seen], ll)  # a node listed twice keeps its best score
        return out

    # -- reading it ----------------------------------------------------------------------------
    @property
    def map_index(self) -> int:
        """î, the node with the most mass within ± confidence_radius (ties: the larger b(i))."""
        return int(self._order()[0])

    def _order(self) -> NDArray[np.intp]:
        return np.asarray(np.lexsort((-self.p, -self._window_mass())), dtype=np.intp)

    def _window_mass(self) -> FloatArray:
        r = self.config.confidence_radius
        if r == 0:
            return self.p
        c = np.concatenate(([0.0], np.cumsum(self.p)))
        i = np.arange(self.n)
        return np.asarray(c[np.minimum(i + r + 1, self.n)] - c[np.maximum(i - r, 0)])

    def mass_near(self, index: int, radius: int) -> float:
        """Σ b(i) over |i − index| ≤ radius."""
        lo, hi = max(0, index - radius), min(self.n, index + radius + 1)
        return float(self.p[lo:hi].sum())

    @property
    def confidence(self) -> float:
        """c = the mass within ± confidence_radius of the most likely node."""
        return self.mass_near(self.map_index, self.config.confidence_radius)

    def modes(self, k: int, separation: int) -> list[int]:
        """Up to ``k`` most likely nodes (by the mass within ± confidence_radius), no two within
        ``separation`` nodes: the separated places worth observing."""
        picked: list[int] = []
        for i in self._order():
            if len(picked) == k:
                break
            if all(abs(int(i) - j) > separation for j in picked):
                picked.append(int(i))
        return picked

    def excluding(self, index: int, radius: int) -> NodeBelief:
        """The belief given that the robot is *not* within ± radius of ``index`` (a failed
        double check's candidate); uniform if nothing else was believed."""
        q = self.p.copy()
        q[max(0, index - radius) : index + radius + 1] = 0.0
        if q.sum() <= 1e-12:
            return NodeBelief.uniform(self.n, self.config)
        return NodeBelief(q, self.config)


class StartEvidence:
    """Start frames, taken standing still: b(i) ∝ exp(mean over the k frames of log ℓ_i), so
    repeated views denoise the belief without counting k times (module docstring).

    >>> ev = StartEvidence(4, BeliefConfig(confidence_radius=0, score_floor=6.0))
    >>> ev.add([90.0, 0.0, 85.0, 0.0]); ev.add([88.0, 0.0, 86.0, 0.0])
    >>> ev.frames, round(ev.belief().confidence, 2)
    (2, 0.52)
    """

    def __init__(self, n: int, config: BeliefConfig) -> None:
        self.config = config
        self._sum = np.zeros(n)
        self.frames = 0

    def add(self, scores: ArrayLike, magnitudes: ArrayLike | None = None) -> None:
        """One frame's scores (n,) for every node (NaN: not evaluated, counts as no match) and,
        if given, their magnitudes (n,) for the within-place term."""
        s = np.nan_to_num(np.asarray(scores, dtype=np.float64).reshape(-1), nan=0.0)
        if s.shape != self._sum.shape:
            raise InputError(f"start evidence needs {self._sum.shape[0]} scores, got {s.shape[0]}")
        ll = log_likelihood(s, self.config)
        if magnitudes is not None:
            cfg = self.config
            ll = _within_place(
                ll,
                magnitude_penalty(
                    np.arange(s.shape[0]), magnitudes, cfg.confidence_radius, cfg.magnitude_sigma
                ),
            )
        self._sum += ll
        self.frames += 1

    def belief(self) -> NodeBelief:
        """The belief from the frames so far (uniform before any)."""
        n = self._sum.shape[0]
        if self.frames == 0:
            return NodeBelief.uniform(n, self.config)
        logp = self._sum / self.frames
        q = np.exp(logp - logp.max())
        return NodeBelief(q, self.config)
