"""Options of a localization (thesis 5.3, 8.1): the median filter, the candidates, the limits."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import ConfigError


def check_positive(name: str, value: float) -> None:
    """A ConfigError naming ``name`` unless ``value`` is positive and finite."""
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")


def check_non_negative(name: str, value: float) -> None:
    """A ConfigError naming ``name`` unless ``value`` is non-negative and finite."""
    if not (math.isfinite(value) and value >= 0.0):
        raise ConfigError(f"{name} must be a non-negative finite number, got {value!r}")


@dataclass(frozen=True)
class LocalizationConfig:
    """How the curve of magnitudes to every node is read (thesis 5.3, 8.1).

    Attributes:
        median_window: width (odd, ≥ 1; 1 disables) of the median filter run over the curve
            before taking minima, so that a few spurious low magnitudes (thesis fig. 8.1) do not
            win. Failed homings are +∞ and stay +∞ unless most of a window is finite.
        min_separation_nodes: the second candidate must be at least this many nodes from the
            best (0 disables the test).
        ridge_ratio: the filtered curve between the two candidates must rise to at least
            ``ridge_ratio ×`` the larger of their filtered magnitudes: a separate valley, not the
            slope of the best one (1.0 disables the test).
        refine_radius: after the filtered minimum is found, the raw minimum within ± this many
            nodes is reported (None: half the median window).
        align_radius: with the homings' forward components given (``localize_places(…,
            forward=…)``), the node reported is where the line fitted to the forward components
            of the homings within ± this many nodes of the best place crosses zero
            (:func:`~snapnav.core.localize.curve.along_path_node`); 0 (the default) uses the raw
            magnitude minimum (``refine_radius``) instead. A dense navigator sets it from the
            path's node spacing (``DenseConfig.align_m``).
        max_magnitude: a best candidate whose filtered magnitude exceeds this is no localization
            (``inf`` accepts any finite one).
    """

    median_window: int = 5
    min_separation_nodes: int = 20
    ridge_ratio: float = 1.5
    refine_radius: int | None = None
    align_radius: int = 0
    max_magnitude: float = math.inf

    def __post_init__(self) -> None:
        if self.median_window < 1 or self.median_window % 2 == 0:
            raise ConfigError(f"median_window must be odd and ≥ 1, got {self.median_window}")
        if self.min_separation_nodes < 0:
            raise ConfigError(f"min_separation_nodes must be ≥ 0, got {self.min_separation_nodes}")
        if not (math.isfinite(self.ridge_ratio) and self.ridge_ratio >= 1.0):
            raise ConfigError(f"ridge_ratio must be finite and ≥ 1.0, got {self.ridge_ratio}")
        if self.refine_radius is not None and self.refine_radius < 0:
            raise ConfigError(f"refine_radius must be ≥ 0 or None, got {self.refine_radius}")
        if self.align_radius < 0:
            raise ConfigError(f"align_radius must be ≥ 0, got {self.align_radius}")
        if not self.max_magnitude > 0.0:
            raise ConfigError(f"max_magnitude must be positive, got {self.max_magnitude}")

    @property
    def radius(self) -> int:
        """The refinement radius in nodes."""
        return self.median_window // 2 if self.refine_radius is None else self.refine_radius


@dataclass(frozen=True)
class BeliefConfig:
    """The discrete Bayes filter over the nodes (:mod:`snapnav.core.localize.belief`; extends
    thesis 5.3 and 8.1 with a sequence of frames).

    Attributes:
        score_floor: s₀ of the likelihood ℓ(s) = (1 + s/s₀)^γ, in units of the place score
            (fraction of verified inliers): about what a wrong place reaches by chance.
        sharpness: γ of the likelihood: how decisively one frame tells places apart.
        magnitude_sigma: σ_m of the within-place term −½((m − m̲)/σ_m)² (metres-equivalent, the
            magnitude's unit): how sharply the magnitude picks the node within a place.
        spread_nodes, spread_per_node: σ = σ₀ + σ₁·|Δ| (nodes) of the motion model's Gaussian
            around the recorded progress Δ since the last frame.
        jump: ε, the probability per update that the robot is anywhere (uniform), so that no
            node's belief ever reaches zero.
        confidence_radius: the confidence is the posterior mass within ± this many nodes of the
            most likely node.
        confident: the start hands over to the repeat once the confidence reaches this …
        start_max_frames: … or after this many start frames (then the ``localized_unsure``
            note says so).
        track_period_s: while repeating, the belief is observed at most this often (the
            motion model carries it in between) …
        track_offsets: … by homing the frame also to these offsets around each of the
            ``track_modes`` most likely separated places (bounded cost per frame).
        track_modes: how many separated modes of the belief are tracked.
        track_shortlist: with a place index, this many of its shortlist's best nodes are scored
            as well each frame (0: none).
        track_homings_per_s, track_homings_per_frame: the homings of one observation are
            spread over frames so that a frame does at most
            max(1, min(track_homings_per_frame, ⌊track_homings_per_s · Δt⌋)) of them (Δt: the
            time since the previous frame): at 30 Hz two a frame, at 10 Hz three (an
            observation of up to 8 takes three frames, 0.3 s: the ``track_period_s``); the
            belief is updated when all are done. A step that observes then fits a 30 Hz
            camera's period whatever the camera's rate (``bench/frame_rate.py``: at 10 Hz six
            a frame made every fifth step 46 ms).
        diverge_confidence: while the first double check is pending, a belief this confident on
            a node more than the double check's tolerance away from the played-back node brings
            the double check forward.
        check_mass: the double check passes when the posterior mass within the tolerance of the
            expected node is at least this …
        check_min_score: … and the expected place is recognised: some node within the tolerance
            has at least this place score, or (under another light or season, where every
            score is lower) at least ``check_distinct_score`` and ``check_distinct_ratio`` times
            the best score more than twice the tolerance away (:func:`recognised`).
        check_distinct_score, check_distinct_ratio: see ``check_min_score``.
        relocate_confidence: a double check that does not pass re-anchors the playback at the
            posterior's most likely node instead of reversing (``relocalized``) when the
            posterior is at least this confident there …
        relocate_prior_mass: … and the belief before the check (the sequence so far) already
            held at least this mass within the tolerance of that node: the sequence and the
            fresh look agree, only the playback was off. Otherwise the thesis's recovery runs
            (reverse to the start, then the second candidate).
        check_defer_max: a check that neither passes nor re-anchors, whose fresh look
            recognises no place clearly (every place score below ``check_min_score``) while
            the posterior's most likely node lies within the tolerance of the expected one, is
            deferred by another N nodes (``double_check_deferred``) instead of failing, at most
            this many times per start (0: never; then it fails as before).
    """

    score_floor: float = 0.05
    sharpness: float = 2.0
    magnitude_sigma: float = 0.1
    spread_nodes: float = 1.0
    spread_per_node: float = 0.25
    jump: float = 1e-3
    confidence_radius: int = 10
    confident: float = 0.6
    start_max_frames: int = 3
    track_period_s: float = 0.3
    track_offsets: tuple[int, ...] = (-3, 0, 3)
    track_modes: int = 2
    track_shortlist: int = 2
    track_homings_per_s: float = 60.0
    track_homings_per_frame: int = 3
    diverge_confidence: float = 0.8
    check_mass: float = 0.5
    check_min_score: float = 0.1
    check_distinct_score: float = 0.03
    check_distinct_ratio: float = 1.25
    relocate_confidence: float = 0.8
    relocate_prior_mass: float = 0.2
    check_defer_max: int = 2

    def __post_init__(self) -> None:
        check_positive("belief.score_floor", self.score_floor)
        check_positive("belief.sharpness", self.sharpness)
        check_positive("belief.magnitude_sigma", self.magnitude_sigma)
        check_non_negative("belief.spread_nodes", self.spread_nodes)
        check_non_negative("belief.spread_per_node", self.spread_per_node)
        check_non_negative("belief.check_min_score", self.check_min_score)
        check_non_negative("belief.check_distinct_score", self.check_distinct_score)
        check_positive("belief.check_distinct_ratio", self.check_distinct_ratio)
        check_non_negative("belief.track_period_s", self.track_period_s)
        check_positive("belief.track_homings_per_s", self.track_homings_per_s)
        for name in (
            "jump",
            "confident",
            "diverge_confidence",
            "check_mass",
            "relocate_confidence",
            "relocate_prior_mass",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ConfigError(f"belief.{name} must lie in [0, 1], got {v!r}")
        if self.jump >= 1.0:
            raise ConfigError("belief.jump must be below 1")
        if self.confidence_radius < 0 or self.start_max_frames < 1:
            raise ConfigError("belief needs confidence_radius ≥ 0 and start_max_frames ≥ 1")
        if isinstance(self.check_defer_max, bool) or not isinstance(
            self.check_defer_max, int
        ) or self.check_defer_max < 0:  # fmt: skip
            raise ConfigError(
                f"belief.check_defer_max must be an integer ≥ 0, got {self.check_defer_max!r}"
            )
        if self.track_modes < 0 or self.track_shortlist < 0:
            raise ConfigError("belief.track_modes and track_shortlist must be ≥ 0")
        if isinstance(self.track_homings_per_frame, bool) or not isinstance(
            self.track_homings_per_frame, int
        ) or self.track_homings_per_frame < 1:  # fmt: skip
            raise ConfigError(
                f"belief.track_homings_per_frame must be an integer ≥ 1, "
                f"got {self.track_homings_per_frame!r}"
            )


def recognised(
    scores: NDArray[np.float64] | None, first: int, node: int, tol: int, config: BeliefConfig
) -> tuple[bool, float, float]:
    """Whether a localization's place scores (``scores[j]`` for node ``first + j``; NaN where
    a node was not homed to) recognise the place around ``node`` (± ``tol``): with
    s_near = max s_i over |i − node| ≤ tol and s_far = max s_i over |i − node| > 2·tol,

        s_near ≥ check_min_score   ∨   (s_near ≥ check_distinct_score ∧ s_near ≥ r·s_far)

    with r = ``check_distinct_ratio``: the fresh look alone must prefer the expected place to
    every place well away from it. The second clause keeps a place recognised when a change of
    light lowers every score (+1.5 EV in the office, 0.5 m beside the path: 0.08 at the right
    place, 0.05 at the best look-alike) but not when the scene repeats exactly (look-alikes
    score alike: the first clause alone decides). s ≥ 0.03 is a real homing (about 15 of 500
    features verified). Returns the verdict, s_near and s_far (0 where nothing was homed).

    >>> cfg = BeliefConfig()
    >>> s = np.full(100, 0.01); s[40:45] = 0.08
    >>> recognised(s, 0, 42, 10, cfg)[0], recognised(s, 0, 80, 10, cfg)[0]
    (True, False)
    >>> s[90] = 0.07                                   # a look-alike far away: not distinct
    >>> recognised(s, 0, 42, 10, cfg)[0]
    False
    """
    if scores is None:
        return False, 0.0, 0.0
    s = np.asarray(scores, dtype=np.float64)
    idx = np.arange(first, first + s.shape[0])
    gap = np.abs(idx - node)

    def best(sel: NDArray[np.bool_]) -> float:
        v = s[sel & np.isfinite(s)]
        return float(v.max()) if v.size else 0.0

    near, far = best(gap <= tol), best(gap > 2 * tol)
    ok = near >= config.check_min_score or (
        near >= config.check_distinct_score and near >= config.check_distinct_ratio * far
    )
    return ok, near, far
