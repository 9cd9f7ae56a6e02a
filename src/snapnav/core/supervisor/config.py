"""Every constant of the supervisor, in frozen and validated dataclasses with documented defaults.

All magnitude thresholds are in the units of :func:`snapnav.core.homing.result.homing_magnitude`
(m = ‖(v_x, v_y, ℓ·ω_z)‖/λ, a pose error in metres-equivalent): one definition, used for node
creation, arrival, the lag test, localization and the double check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from snapnav.core.homing.result import DEFAULT_MAGNITUDE_LENGTH_M
from snapnav.core.localize.config import (
    BeliefConfig,
    LocalizationConfig,
    check_non_negative,
    check_positive,
)
from snapnav.errors import ConfigError

ArrivalMethod = Literal["threshold", "flattening"]


@dataclass(frozen=True)
class SparseConfig:
    """The sparse variant: few nodes, each inside the catchment area of the one before (5.1.1,
    5.2.1).

    Attributes:
        new_node_magnitude: teach stores a new node when the magnitude to the last node exceeds
            this (and the sparse recording on the way out during a double-checked repeat does).
        min_node_features: a view with fewer keypoints is never stored as a node (a black frame
            would break the chain).
        arrival: ``"threshold"`` (thesis 5.2.1, Vardy item 3: magnitude below
            ``arrival_magnitude``) or ``"flattening"`` (Vardy item 4: the time derivative of the
            triangle-filtered sum of magnitudes below ``flatten_rate``).
        arrival_magnitude: the threshold method's arrival threshold.
        flatten_rate: the flattening method's threshold on d/dt of the filtered ∫m dt, which has
            the units of a magnitude.
        stall_s: besides either method, a node counts as reached when the robot has stalled
            near it: over the last ``stall_s`` seconds the magnitude fell by less than
            ``stall_progress`` and it is below ``stall_magnitude``. A differential-drive robot
            beside a node cannot remove a pure lateral offset by homing on that node (thesis
            7.1.1); the next node, ahead, gives it a forward component to steer with. None
            disables the rule.
        stall_progress: see ``stall_s`` (magnitude units).
        stall_magnitude: see ``stall_s``; from this close to node k, node k+1 lies within about
            ``new_node_magnitude + stall_magnitude``.
        double_check_after_nodes: nodes advanced from the localized start before the double check.
        double_check_tolerance_nodes: the double check accepts a localization this close to the
            expected node.
        localization: how the magnitude curve is read; sparse neighbours differ a lot, so the
            median window is short and the separation small; the node within a place is the
            magnitude's minimum (a line through the homings to nodes metres apart is not one
            stretch of path, ``DenseConfig.align_m``).
        belief: the filter over the nodes; sparse nodes are far apart, so the confidence radius
            and the tracked offsets are one node.
        passing: ``"on"``: a node other than the last also counts as reached once the robot is
            past it — its position along the node, a = −x·cos θ − y·sin θ from the homing's
            snapshot pose (x, y, θ) in the robot frame (``path_error`` of the arbiter's
            tracking), is ≥ 0 — and the node's recorded command goes to the arbiter as the
            feed-forward (zero at the last node), so that a robot that cannot stop at every node
            drives through them (a boat: stopped, it drifts). ``"auto"``: on for a boat whose
            arbiter follows sparse nodes with the boat law (``arbiter.boat.sparse``), off
            otherwise (the thesis's chain: converge on every node, 5.2.1).
    """

    new_node_magnitude: float = 0.35
    min_node_features: int = 10
    arrival: ArrivalMethod = "flattening"
    arrival_magnitude: float = 0.08
    flatten_rate: float = 0.08
    stall_s: float | None = 2.0
    stall_progress: float = 0.02
    stall_magnitude: float = 0.25
    double_check_after_nodes: int = 3
    double_check_tolerance_nodes: int = 1
    passing: Literal["auto", "on", "off"] = "auto"
    localization: LocalizationConfig = field(
        default_factory=lambda: LocalizationConfig(
            median_window=3, min_separation_nodes=2, ridge_ratio=1.25
        )
    )
    belief: BeliefConfig = field(
        default_factory=lambda: BeliefConfig(
            spread_nodes=0.5, confidence_radius=1, track_offsets=(-1, 0, 1)
        )
    )

    def __post_init__(self) -> None:
        check_positive("sparse.new_node_magnitude", self.new_node_magnitude)
        check_positive("sparse.arrival_magnitude", self.arrival_magnitude)
        check_positive("sparse.flatten_rate", self.flatten_rate)
        if self.arrival not in ("threshold", "flattening"):
            raise ConfigError(
                f"sparse.arrival must be 'threshold' or 'flattening', got {self.arrival!r}"
            )
        if self.arrival_magnitude >= self.new_node_magnitude:
            raise ConfigError(
                "sparse.arrival_magnitude must be below sparse.new_node_magnitude "
                f"({self.arrival_magnitude} ≥ {self.new_node_magnitude}): a node must be "
                "reachable from where the previous one was stored"
            )
        if self.stall_s is not None:
            check_positive("sparse.stall_s", self.stall_s)
        check_positive("sparse.stall_progress", self.stall_progress)
        check_positive("sparse.stall_magnitude", self.stall_magnitude)
        if self.min_node_features < 0:
            raise ConfigError(f"sparse.min_node_features must be ≥ 0, got {self.min_node_features}")
        if self.double_check_after_nodes < 1 or self.double_check_tolerance_nodes < 0:
            raise ConfigError("sparse double check needs after_nodes ≥ 1 and tolerance ≥ 0")
        if self.passing not in ("auto", "on", "off"):
            raise ConfigError(f"sparse.passing must be 'auto', 'on' or 'off', got {self.passing!r}")


@dataclass(frozen=True)
class DenseConfig:
    """The dense variant: every frame a node, played back like a video (5.1.2, 5.2.2).

    Attributes:
        pause_magnitude: playback pauses when the magnitude exceeds this **and** the homing
            vector points the way of the recorded command (the robot lags behind).
        resume_magnitude: a paused playback resumes when the magnitude falls below this
            (≤ ``pause_magnitude``: the gap is hysteresis against chattering).
        lag_measure: what the two thresholds compare: ``"along_command"`` (default) the
            magnitude's component along the recorded command, so that a robot beside the path
            is not taken for one behind it; ``"magnitude"`` the thesis's magnitude-and-direction
            rule (see :mod:`snapnav.core.supervisor.repeat`).
        pause_timeout_s: a pause longer than this stops the run in LOST (the robot cannot catch
            up).
        finish_magnitude: after the last node's time the feed-forward ends and the robot homes
            on the last node until the magnitude falls below this …
        finish_timeout_s: … or this much time has passed; then FINISHED (or, at the end of a
            reversal, the restart).
        finish_hold_s: the magnitude must stay below ``finish_magnitude`` on every frame for
            this long before FINISHED (0: the first frame below it, thesis 5.2): a robot
            that passes its last node moving — a boat coasting — is below it only for the
            moment it passes.
        double_check_after_nodes: nodes advanced from the localized start before the double
            check (thesis: 20) — at least; see ``double_check_after_m``.
        double_check_tolerance_nodes: the double check accepts a localization this close to the
            expected node — at least; see ``double_check_tolerance_m``.
        double_check_after_m, double_check_tolerance_m: the same two in metres of the taught
            path, turned into nodes with the path's median node spacing (recorded speed × node
            interval) when the repeat starts; the larger of the two counts is used. A dense
            path taught with a 30 Hz camera at 0.2 m/s has a node every 7 mm, where 10 nodes
            are 7 cm; the check needs about ± 30 cm (what 10 nodes are at 10 Hz and 0.3 m/s:
            a start 0.3 m beside the path localizes within about that), so the metres only
            count on paths with nodes closer than 3 cm.
        playback: how the playback copes with a robot behind or ahead of it: ``"auto"``
            (default) is ``"rate"``; the :class:`~snapnav.Navigator` of a boat bounds its rate
            below (a drifting boat must not stop to wait) and gives a boat on the thesis's
            dense law ``"pause"``; ``"rate"`` changes the
            playback speed smoothly with the along-track lag measured by homing
            (:func:`~snapnav.core.supervisor.repeat.playback_rate`), entering PAUSED only once
            the rate has come down to zero; ``"pause"`` holds and resumes the playback on the
            magnitude thresholds above (thesis 5.2.2).
        rate_band_m: ``"rate"``: a lag (or lead) up to this is left to the arbiter's speed
            correction; the playback rate changes only beyond it.
        rate_time_s: ``"rate"``: beyond the band, the rate changes by 1 per v·rate_time_s metres
            of lag; kept ≥ 2× the arbiter's along-track time constant (0.7 s at 10 Hz) so that
            the two loops on the same error do not add up to a fast one.
        min_rate, max_rate: ``"rate"``: bounds of the playback rate (0: it may stop).
        rate_change_per_s: ``"rate"``: the largest change of the rate per second (0.5: from full
            speed to a stop in 2 s, no step in the feed-forward).
        belief: the filter over the nodes (:class:`~snapnav.core.localize.config.BeliefConfig`).
        align_m: a localization places the frame within its place from the homings to the
            nodes within this many metres of the taught path either side of the best place
            (``localization.align_radius`` ≥ ⌊``align_m`` / node spacing⌋ nodes, when that is
            at least 2: :func:`align_nodes`); 0, an unknown node spacing (no recorded forward
            speed) or nodes too far apart keep the magnitude's minimum.
        align: ``"on"``: the alignment over ``align_m``; ``"off"``: the magnitude's minimum
            within the place. ``"auto"`` (resolved by the navigator): on for a ground robot,
            off for a boat — on open water most features lie beyond the depth range and the
            along-track translation homing measures is metres off (``docs/boat.md``), so a
            line through the homings' forward components misplaces the frame (traced:
            ``harbor``, 3 m/s of wind, compass, 1 m left of the path: localized at node 0
            for about 15, the double check failed, LOST at 4 %; docked with ``"off"``). A
            supervisor made without a navigator reads ``"auto"`` as ``"on"``.
    """

    pause_magnitude: float = 0.25
    resume_magnitude: float = 0.15
    lag_measure: Literal["along_command", "magnitude"] = "along_command"
    pause_timeout_s: float = 10.0
    finish_magnitude: float = 0.05
    finish_timeout_s: float = 3.0
    finish_hold_s: float = 0.0
    double_check_after_nodes: int = 20
    double_check_tolerance_nodes: int = 10
    double_check_after_m: float = 0.6
    double_check_tolerance_m: float = 0.3
    align_m: float = 0.3
    align: Literal["auto", "on", "off"] = "auto"
    localization: LocalizationConfig = field(default_factory=LocalizationConfig)
    playback: Literal["auto", "rate", "pause"] = "auto"
    rate_band_m: float = 0.1
    rate_time_s: float = 3.0
    min_rate: float = 0.0
    max_rate: float = 1.25
    rate_change_per_s: float = 0.5
    belief: BeliefConfig = field(default_factory=BeliefConfig)

    def __post_init__(self) -> None:
        if self.playback not in ("auto", "rate", "pause"):
            raise ConfigError(
                f"dense.playback must be 'auto', 'rate' or 'pause', got {self.playback!r}"
            )
        check_non_negative("dense.rate_band_m", self.rate_band_m)
        check_positive("dense.rate_time_s", self.rate_time_s)
        check_non_negative("dense.min_rate", self.min_rate)
        check_positive("dense.rate_change_per_s", self.rate_change_per_s)
        if not (self.min_rate <= 1.0 <= self.max_rate) or not math.isfinite(self.max_rate):
            raise ConfigError(
                f"dense rates need min_rate ≤ 1 ≤ max_rate, got {self.min_rate}, {self.max_rate}"
            )
        check_positive("dense.pause_magnitude", self.pause_magnitude)
        check_positive("dense.resume_magnitude", self.resume_magnitude)
        check_positive("dense.pause_timeout_s", self.pause_timeout_s)
        check_positive("dense.finish_magnitude", self.finish_magnitude)
        check_non_negative("dense.finish_timeout_s", self.finish_timeout_s)
        check_non_negative("dense.finish_hold_s", self.finish_hold_s)
        if self.lag_measure not in ("along_command", "magnitude"):
            raise ConfigError(
                f"dense.lag_measure must be 'along_command' or 'magnitude', "
                f"got {self.lag_measure!r}"
            )
        if self.resume_magnitude > self.pause_magnitude:
            raise ConfigError(
                "dense.resume_magnitude must not exceed dense.pause_magnitude "
                f"({self.resume_magnitude} > {self.pause_magnitude})"
            )
        if self.double_check_after_nodes < 1 or self.double_check_tolerance_nodes < 0:
            raise ConfigError("dense double check needs after_nodes ≥ 1 and tolerance ≥ 0")
        check_non_negative("dense.double_check_after_m", self.double_check_after_m)
        check_non_negative("dense.double_check_tolerance_m", self.double_check_tolerance_m)
        check_non_negative("dense.align_m", self.align_m)
        if self.align not in ("auto", "on", "off"):
            raise ConfigError(f"dense.align must be 'auto', 'on' or 'off', got {self.align!r}")


@dataclass(frozen=True)
class SupervisorConfig:
    """The supervisor's options (thesis ch. 5). Variant-specific ones sit in ``sparse``/``dense``.

    Attributes:
        double_check: localize again after N nodes of a localized start and recover if wrong
            (thesis 5.3); a repeat started without localization is never double-checked.
        double_check_window_nodes: the double check compares against the nodes within ± this
            many of the expected one (None: the whole map, as the thesis does).
        double_check_settle_s: time the robot is held stopped before the double check's frame.
        lost_after_s: homing failing without interruption for this long stops the run in LOST.
        direction_length_m: ℓ weighing ω_z in the lag test's dot product of the planar parts
            (v_x, v_y, ℓ·ω_z) of the homing vector and the recorded command; the magnitude's ℓ.
        event_log_size: the bounded event log keeps this many events.
    """

    sparse: SparseConfig = field(default_factory=SparseConfig)
    dense: DenseConfig = field(default_factory=DenseConfig)
    double_check: bool = True
    double_check_window_nodes: int | None = None
    double_check_settle_s: float = 0.3
    lost_after_s: float = 2.0
    direction_length_m: float = DEFAULT_MAGNITUDE_LENGTH_M
    event_log_size: int = 256

    def __post_init__(self) -> None:
        if not isinstance(self.sparse, SparseConfig) or not isinstance(self.dense, DenseConfig):
            raise ConfigError("SupervisorConfig.sparse/.dense must be SparseConfig/DenseConfig")
        if self.double_check_window_nodes is not None and self.double_check_window_nodes < 0:
            raise ConfigError(
                "double_check_window_nodes must be ≥ 0 or None, "
                f"got {self.double_check_window_nodes}"
            )
        check_non_negative("double_check_settle_s", self.double_check_settle_s)
        check_positive("lost_after_s", self.lost_after_s)
        check_non_negative("direction_length_m", self.direction_length_m)
        if self.event_log_size < 1:
            raise ConfigError(f"event_log_size must be ≥ 1, got {self.event_log_size}")


def align_nodes(align_m: float, spacing_m: float, at_least: int = 0) -> int:
    """The nodes either side of a place whose homings place a frame along the path
    (``LocalizationConfig.align_radius``): at least ``at_least``, and ⌊``align_m`` /
    ``spacing_m``⌋ when that is 2 or more (5 nodes for a line); 0 added for an unknown spacing
    (≤ 0) or nodes too far apart.

    >>> align_nodes(0.3, 0.035), align_nodes(0.3, 0.2), align_nodes(0.3, 0.0)
    (8, 0, 0)
    """
    if not (spacing_m > 0.0 and math.isfinite(spacing_m)):
        return at_least
    nodes = math.floor(align_m / spacing_m + 1e-9)
    return max(at_least, nodes if nodes >= 2 else 0)
