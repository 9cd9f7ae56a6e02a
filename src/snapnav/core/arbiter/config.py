"""Configuration of the arbiter (thesis ch. 6): one frozen dataclass per stage.

Every constant of every stage lives here, validated on construction with a :class:`ConfigError`
that names the field and the constraint. Thesis values are the defaults where the thesis gives
them (k5 = 30, k6 = 0.45 of eq. 6.1); the other defaults are snapnav's and each says why.

>>> cfg = ArbiterConfig(limits=LimitsConfig(max_vx_mps=0.3))
>>> cfg.limits.max_vx_mps, cfg.theta_first.k5
(0.3, 30.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Literal

from snapnav.errors import ConfigError

DenseLaw = Literal["auto", "time_constant", "thesis", "boat"]


def _check(
    obj: object, *, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()
) -> None:
    """Raise :class:`ConfigError` unless the named float fields are finite and in range."""
    cls = type(obj).__name__
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if f.name not in positive and f.name not in non_negative:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{cls}.{f.name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{cls}.{f.name} must be finite, got {value!r}")
        if f.name in positive and not value > 0:
            raise ConfigError(f"{cls}.{f.name} must be > 0, got {value!r}")
        if f.name in non_negative and not value >= 0:
            raise ConfigError(f"{cls}.{f.name} must be >= 0, got {value!r}")
        object.__setattr__(obj, f.name, float(value))


@dataclass(frozen=True)
class SparseCorrectionConfig:
    """Sparse y-offset correction with its integral (thesis 6.1.1).

    ``cθ ← clip(cθ + ki·clip(vy, k1), k2)`` once per new successful homing result, then
    ``ωz ← ωz + cθ·clip(k3·vx, k4)`` on every tick. The thesis gives no values; snapnav's:

    Attributes:
        ki: ``ki = 0.1`` (rad/s)/(m/s) per homing result: at the thesis's ~10 Hz snapshot rate
            and vy ≥ k1 the correction grows by 0.2 rad/s per second, reaching k2 in 1.5 s —
            slow enough that the robot turns a few degrees before vy (which falls as it turns)
            is re-measured.
        k1: ``k1 = 0.2`` m/s: one homing result can push the integral by at most ki·k1, so a
            single outlier (homing twists spike when matches are wrong, 6.1.2) cannot swing the
            heading.
        k2: ``k2 = 0.3`` rad/s: below k6 = 0.45 of theta first, so the correction alone never
            stops the robot (cvx(0.3) = 0.989); turning towards the path must not halt driving
            along it.
        k3, k4: ``k3 = 2.0`` s/m, ``k4 = 1.0``: full correction at vx ≥ 0.5 m/s (the default
            speed limit), fading linearly to zero as vx → 0 near the snapshot, so visual homing
            can remove the θ error before arrival (the thesis's reason 2 for scaling by vx).
    """

    ki: float = 0.1
    k1: float = 0.2
    k2: float = 0.3
    k3: float = 2.0
    k4: float = 1.0

    def __post_init__(self) -> None:
        _check(self, positive=("k1", "k3", "k4"), non_negative=("ki", "k2"))


@dataclass(frozen=True)
class DenseCorrectionConfig:
    """Dense y-offset correction (thesis 6.2.2): ``cθ ← clip(k7·vx·vy, k8)``, ``ωz ← ωz + cθ``.

    Computed after the sum of recorded and homing twists (6.2.1). The thesis gives no values:

    Attributes:
        k7: ``k7 = 3.0`` rad·s/m²: at a typical 0.3 m/s with vy = 0.1 m/s (a homing gain of 1
            makes vy the y offset in metres per second) the robot turns towards the path at
            0.09 rad/s.
        k8: ``k8 = 0.3`` rad/s: below k6 = 0.45, for the same reason as the sparse k2.
    """

    k7: float = 3.0
    k8: float = 0.3

    def __post_init__(self) -> None:
        _check(self, non_negative=("k7", "k8"))


@dataclass(frozen=True)
class DenseControlConfig:
    """The dense/reverse tracking law (``docs/arbiter.md``, *Dense tracking*).

    ``law = "auto"`` (default) is ``"boat"`` for a boat (:class:`BoatStage`, whose thrust sets
    an acceleration and which drifts: :mod:`snapnav.core.arbiter.boat_tracking`, configured by
    :class:`BoatControlConfig`) and ``"time_constant"`` otherwise.
    ``law = "time_constant"`` tracks the path with gains derived from time constants
    scheduled on the loop's delay ``D = latency_s + motor_lag_s + Δt`` (Δt: the measured frame
    interval), :func:`snapnav.core.arbiter.tracking.loop_timing`::

        T_θ = max(margin·D, min_heading_time_s)      heading time constant
        T_y = 4·damping²·T_θ                          cross-track time constant (look-ahead v·T_y)
        T_x = max(margin·D, min_along_time_s)         along-track time constant

    The lateral error is then a second-order system with ζ = ``damping`` and ωn = 1/(2ζ·T_θ)
    (with ζ = 1 it halves every 3.36·T_θ, at any speed above ``min_lookahead_speed_mps``).
    ``law = "thesis"`` is the thesis's sum of recorded and homing twists with the k7/k8
    correction (6.2.1, 6.2.2; :class:`DenseCorrectionConfig`), whose gains are per unit speed and
    per homing rate and not scheduled on anything.

    Defaults are for a robot whose dynamics are not known:

    - ``latency_s = 0.1``: image capture to command on the wheels (exposure, transport, homing).
    - ``motor_lag_s = 0.15``: the time constant of the robot's speed response; a guess for
      small robots (0.05–0.3 s). Underestimating it by 2× still leaves 34° phase margin.
    - ``margin = 2.0``: T ≥ 2·D gives a phase margin of 47° for the lateral loop (61° for the
      along-track loop) and tolerates 2.6× the stated delay before it oscillates.
    - ``damping = 1.0``: critically damped lateral convergence, no overshoot of the path.
    - ``min_heading_time_s = min_along_time_s = 0.5``: never faster than that, whatever the
      frame rate, so that homing noise is not passed through with a high gain.
    - ``frame_interval_s = 0.1``: the frame interval assumed until two frames were measured.
    - ``min_lookahead_speed_mps = 0.1``: below it the cross-track term fades with the speed
      (a differential-drive robot cannot remove a lateral error standing still).
    - ``max_approach_rad = 0.3``: the heading towards the path never exceeds ~17°, about a
      quarter of a Kinect-like 60° field of view, so that the snapshot ahead stays mostly in
      view while the robot approaches the path (at 29° the matches to a feature-poor
      snapshot fell from 55 to 8 and homing was lost in the procedural halls).
    - ``max_turn_correction_radps = 0.4``: below theta-first's k6 = 0.45, so the correction
      alone never stops forward motion (as the thesis's k8).
    - ``max_along_correction_mps = 0.15``: the speed correction for being ahead of or behind the
      reference; larger lags are absorbed by the playback rate (``docs/supervisor.md``).
    """

    law: DenseLaw = "auto"
    latency_s: float = 0.1
    motor_lag_s: float = 0.15
    margin: float = 2.0
    damping: float = 1.0
    min_heading_time_s: float = 0.5
    min_along_time_s: float = 0.5
    frame_interval_s: float = 0.1
    min_lookahead_speed_mps: float = 0.1
    max_approach_rad: float = 0.3
    max_turn_correction_radps: float = 0.4
    max_along_correction_mps: float = 0.15

    def __post_init__(self) -> None:
        if self.law not in ("auto", "time_constant", "thesis", "boat"):
            raise ConfigError(
                "DenseControlConfig.law must be 'auto', 'time_constant', 'thesis' or 'boat', "
                f"got {self.law!r}"
            )
        _check(
            self,
            positive=(
                "damping", "min_heading_time_s", "min_along_time_s", "frame_interval_s",
                "min_lookahead_speed_mps", "max_approach_rad",
            ),
            non_negative=(
                "latency_s", "motor_lag_s", "max_turn_correction_radps",
                "max_along_correction_mps", "margin",
            ),
        )  # fmt: skip
        if not self.margin > 1.0:
            raise ConfigError(
                f"DenseControlConfig.margin must be > 1 (T ≥ margin·delay), got {self.margin!r}"
            )
        if not self.max_approach_rad < math.pi / 2:
            raise ConfigError(
                f"DenseControlConfig.max_approach_rad must be < π/2, got {self.max_approach_rad!r}"
            )


@dataclass(frozen=True)
class BoatControlConfig:
    """The dense/reverse law of a drifting, underactuated boat (``control.law = "boat"``,
    :mod:`snapnav.core.arbiter.boat_tracking`; ``docs/arbiter.md``, *Boat tracking*).

    The loop delay is ``D = latency_s + response_s + Δt`` and the time constants

        T_θ = max(margin·D, min_heading_time_s, 2Δt)    heading
        T_y = 4·T_θ                                      cross track (look-ahead v·T_y)
        T_I = 16·T_θ                                     drift estimate (crab angle)
        T_x = max(margin·D_x, min_along_time_s, 2Δt)     along track

    put the three lateral poles (heading, cross track, drift integral) on the real axis (no
    overshoot; the slowest, the drift being learnt, at ≈ −0.095/T_θ) and a constant drift
    leaves no lasting offset. With ``measure_response`` (the default) the arbiter measures how long
    the boat takes to follow its yaw-rate commands (:mod:`snapnav.core.arbiter.response_estimate`)
    and, for a boat that turns far slower than ``response_s``, speeds its yaw response up
    through the measured model and schedules the heading loop on what remains
    (``docs/boat.md``).

    Defaults, for a small catamaran that is not known better:

    - ``latency_s = 0.1``: image to thrust (as the ground robot's).
    - ``response_s = 0.5``: how long the boat takes at least to follow a speed or yaw-rate
      command (the :class:`~snapnav.core.arbiter.robots.BoatStage` inverts its model with a
      proportional boost). A slower boat: its measured value, or ``measure_response``.
    - ``measure_response = True``: identifies the boat's yaw-rate and surge response
      online (a bank of first-order models with fitted gain against the
      heading error homing measures,
      :class:`~snapnav.core.arbiter.response_estimate.ResponseEstimate`).
      A yaw response measured at τ̂ > 4·``response_s`` gets its command boosted by b =
      min(τ̂/``response_s``, ``max_response_boost`` = 4) through the model, ωz = r̂ + b·(u − r̂)
      (r̂: the yaw rate the model predicts now), the heading loop is scheduled on the τ̂/b
      that remains (at most ``max_response_s = 12.0``), and the drift estimate and the yaw
      bias are reset once (a loop far too fast for the boat learnt them). A response nearer
      ``response_s`` (a boat in gusts measures 1–2 s) is left to the loop's margin. A surge
      response measured at τ̂ > 4·``response_s`` takes the dense feed-forward's speed
      min(τ̂, ``max_response_s``) − ``response_s`` ahead on the path
      (:attr:`~snapnav.core.arbiter.arbiter.Arbiter.surge_lead_s`), so that the boat slows for
      the path's end in time. On by default: it changes nothing for a boat that responds
      as configured (the simulated catamaran's runs in ``harbor`` are the same to the
      millimetre with and without it, calm and 3 m/s, with and without a compass) and lets a
      boat far slower than its model hold its line (``docs/boat.md``). False: trust
      ``response_s``.
    - ``yaw_gain = "measured"``: the yaw-rate command is divided by the boat's measured yaw
      gain K̂ — the yaw rate it makes per unit commanded, with the wind's and the model's
      errors in it — ωz ← ωz/max(K̂, 1/``max_response_boost``), once the yaw response models
      rest on ``YAW_GAIN_MIN_DATA_S`` (4 s) of windows and while K̂ < ``YAW_GAIN_DEADBAND``
      (0.9). K̂ is the gain of the first-order model at ``response_s``
      (:meth:`~snapnav.core.arbiter.response_estimate.ResponseEstimate.gain_at`), fitted
      with an offset (a constant wind moment). Only while that model explains the heading
      about as well as the bank's best (``YAW_GAIN_FIT``) and the surge response is not
      measured clearly slower than ``response_s``: a slow boat's low gain at ``response_s``
      is its lag, which ``measure_response`` answers (boosting it as a gain drove the heavy
      boat off its line in wind, and LOST in calm water with the camera). Why: the default
      :class:`~snapnav.core.arbiter.robots.BoatModel` is a guess; the simulated catamaran
      turns at about a third of the rate the thrusts are computed for (its yaw drag is four
      times the model's), and in 3 m/s of wind the bow is held 20° off its wanted heading for
      10 s while the yaw bias learns it. ``"model"``: the model's gain is trusted (K̂ = 1).
      A dense repeat only (the sparse errors jump).
    - ``margin = 2.0``: T_θ ≥ 2·D (phase margin in ``docs/arbiter.md``).
    - ``min_heading_time_s = 1.0``, ``min_along_time_s = 1.0``: never faster than that.
    - ``max_approach_rad = 0.3``: the heading towards the path, as the ground robot's (the
      snapshot ahead stays in view).
    - ``max_crab_rad = 0.45``: the most the drift estimate may turn the bow into the wind
      (≈ 26°; the estimate is clipped there and stops integrating: anti-windup). Together with
      the approach angle the bow never turns more than 0.75 rad from the path.
    - ``max_turn_correction_radps = 0.3``, ``max_along_correction_mps = 0.15``.
    - ``min_steerage_mps = 0.12``: while the recorded command moves, the boat never goes slower
      than this (a drifting boat that stops cannot hold its line); never above the recorded
      speed's own magnitude when that is lower.
    - ``min_lookahead_speed_mps = 0.1``: below it the cross-track term and the drift estimate
      fade with the speed (at the end of the path the boat homes along and in heading only).
    - ``sparse = True``: a sparse repeat is followed by this law too, node by node: the
      node's recorded command is the feed-forward and the boat passes through the node instead
      of converging on it (no along-track correction; the supervisor's ``sparse.passing``
      counts a node reached once the boat is past it), except at the last node, whose
      feed-forward is zero and which the along-track loop homes on. False: the thesis's sparse
      homing (6.1), which reverses and drifts in wind (``docs/boat.md``).
    - ``drift_observer = "auto"``: ``"on"`` adds an observer of ḋ = u·sin ψ + w to the
      integral of the cross-track error (:class:`~snapnav.core.arbiter.boat_tracking.
      DriftEstimate`): it learns a gust in a few seconds where the integral takes tens.
      ``"auto"``: on in dense repeat while homing takes its heading from a compass / IMU
      (``HomingConfig.heading_sensor``), off otherwise: with the image's heading, which is
      several degrees off at a crab angle, u·sin ψ misjudges the drift, and a sparse boat's
      errors, to a node ahead, jump at every node (``docs/boat.md``).
    - ``crab_speed = "auto"``: ``"on"`` divides the surge command by cos ψ* (the heading the
      law asks for, turned from the path), so that the speed along the path stays the
      recorded one while the boat crabs; ``"off"``: the speed through the water is the
      recorded one. ``"auto"`` as for ``drift_observer``.
    - ``drift_start = "steady"``: how the observer starts a run. ``"steady"``: at its
      steady-state gain (double pole at T_o, 17 s by default), as if there were no drift until
      the measurements show one. ``"uncertain"``: as a Kalman filter whose drift is unknown at
      the start, which learns it as fast as the measurements allow (on the feed-forward's
      speed): in 3 m/s of wind the boat crabs within seconds of setting off (lateral RMS from
      the path 30 against 64 cm), but in calm water it takes the approach's errors from a start
      beside the path for a drift (final 0.24–0.62 m against 0.04–0.34 m; ``docs/boat.md``).
      Only with the observer on.
    - ``surge_lead = True``: the surge response is measured (as ``measure_response`` does,
      from the along-track error homing measures) and a response more than 4 × ``response_s``
      takes the dense feed-forward's speed τ̂ − ``response_s`` ahead on the taught path, so
      that a boat slower than its model brakes in time for the dock (``docs/boat.md``). Only
      the feed-forward's timing changes; the yaw compensation stays with ``measure_response``.
    - ``gyro = False``: True closes the robot stage's yaw-rate loop on a gyro's rate
      (``Frame.yaw_rate_radps``, an IMU's ``angular_velocity.z``;
      :meth:`~snapnav.core.arbiter.robots.BoatStage.observe_yaw_rate`), while teaching and
      repeating. Without a camera (the true pose, 1 cm of noise) it halves the simulated
      catamaran's lateral RMS in 3 m/s of cross wind; with the camera, in a harbour it was not
      built in, it made the heading loop oscillate (lateral RMS 23 → 85 cm in 1.5 m/s, the
      calm docks short by 0.2–0.6 m): off until that is understood (``docs/boat.md``, *A
      gyro*). Frames without a rate leave the stage on its model.
    - ``twist_output = "thrust"``: what ``ArbiterOutput.twist_robot`` (``cmd_vel``) carries for
      a boat: ``"thrust"`` the twist whose steady-state thrusts under ``BoatModel`` are the
      thrusts in ``actuators`` (:meth:`~snapnav.core.arbiter.robots.BoatStage.thrust_twist`),
      for a ``cmd_vel`` driver that makes thrusts by its boat's steady-state inverse: it then
      accelerates and brakes as the thrust path does; ``"setpoint"`` the speed and yaw rate the
      law wants (what the thrusts track), for a driver with its own speed loop. Both are equal
      once the boat runs at the wanted speed; ``ArbiterOutput.setpoint`` is always the latter.
    """

    latency_s: float = 0.1
    response_s: float = 0.5
    margin: float = 2.0
    min_heading_time_s: float = 1.0
    min_along_time_s: float = 1.0
    max_approach_rad: float = 0.3
    max_crab_rad: float = 0.45
    max_turn_correction_radps: float = 0.3
    max_along_correction_mps: float = 0.15
    min_steerage_mps: float = 0.12
    min_lookahead_speed_mps: float = 0.1
    measure_response: bool = True
    max_response_s: float = 12.0
    max_response_boost: float = 4.0
    sparse: bool = True
    drift_observer: Literal["auto", "on", "off"] = "auto"
    crab_speed: Literal["auto", "on", "off"] = "auto"
    twist_output: Literal["thrust", "setpoint"] = "thrust"
    surge_lead: bool = True
    drift_start: Literal["steady", "uncertain"] = "steady"
    yaw_gain: Literal["measured", "model"] = "model"
    gyro: bool = False

    def __post_init__(self) -> None:
        for flag in ("measure_response", "sparse", "surge_lead", "gyro"):
            if not isinstance(getattr(self, flag), bool):
                raise ConfigError(f"BoatControlConfig.{flag} must be true or false")
        if self.twist_output not in ("thrust", "setpoint"):
            raise ConfigError(
                "BoatControlConfig.twist_output must be 'thrust' or 'setpoint', "
                f"got {self.twist_output!r}"
            )
        if self.yaw_gain not in ("measured", "model"):
            raise ConfigError(
                f"BoatControlConfig.yaw_gain must be 'measured' or 'model', got {self.yaw_gain!r}"
            )
        if self.drift_start not in ("steady", "uncertain"):
            raise ConfigError(
                "BoatControlConfig.drift_start must be 'steady' or 'uncertain', "
                f"got {self.drift_start!r}"
            )
        for option in ("drift_observer", "crab_speed"):
            if getattr(self, option) not in ("auto", "on", "off"):
                raise ConfigError(
                    f"BoatControlConfig.{option} must be 'auto', 'on' or 'off', "
                    f"got {getattr(self, option)!r}"
                )
        _check(
            self,
            positive=(
                "min_heading_time_s", "min_along_time_s", "max_approach_rad",
                "min_lookahead_speed_mps", "max_response_s", "max_response_boost",
            ),
            non_negative=(
                "latency_s", "response_s", "max_crab_rad", "max_turn_correction_radps",
                "max_along_correction_mps", "min_steerage_mps",
            ),
        )  # fmt: skip
        if not self.margin > 1.0 or not math.isfinite(self.margin):
            raise ConfigError(f"BoatControlConfig.margin must be > 1, got {self.margin!r}")
        if not self.max_approach_rad + self.max_crab_rad < math.pi / 2:
            raise ConfigError(
                "BoatControlConfig.max_approach_rad + max_crab_rad must be < π/2, got "
                f"{self.max_approach_rad + self.max_crab_rad!r}"
            )


@dataclass(frozen=True)
class ThetaFirstConfig:
    """Correct theta first (thesis 6.1.3, eq. 6.1): ``vx ← vx·cvx(ωz)``,
    ``cvx(ωz) = 1 / (1 + exp(k5·(|ωz| − k6)))``; thesis values k5 = 30 s/rad, k6 = 0.45 rad/s."""

    k5: float = 30.0
    k6: float = 0.45

    def __post_init__(self) -> None:
        _check(self, positive=("k5",), non_negative=("k6",))


@dataclass(frozen=True)
class LimitsConfig:
    """Rate limits and absolute clipping (thesis 6.1.2) of the two controllable components.

    The thesis gives no values; the defaults suit a small indoor differential-drive robot:
    0.5 m/s and 1.0 rad/s top speeds, 0.5 m/s² (0 → top speed in 1 s) and 2.0 rad/s².
    ``max_dt_s`` caps the time step used for rate limiting (default 0.5 s): after a long gap
    between calls the command still changes gradually instead of jumping.
    """

    max_vx_mps: float = 0.5
    max_wz_radps: float = 1.0
    max_ax_mps2: float = 0.5
    max_alpha_radps2: float = 2.0
    max_dt_s: float = 0.5

    def __post_init__(self) -> None:
        _check(
            self,
            positive=("max_vx_mps", "max_wz_radps", "max_ax_mps2", "max_alpha_radps2", "max_dt_s"),
        )


@dataclass(frozen=True)
class SafetyConfig:
    """Operator dead-man, homing watchdog, dense blind driving and stop ramps (snapnav's).

    Attributes:
        operator_timeout_s: ``operator_timeout_s = 0.5``: an operator command counts for this
            long after it arrived (teleop nodes publish at 10–50 Hz; 0.5 s tolerates a few lost
            messages).
        watchdog_s, watchdog_ramp_s: ``watchdog_s = 1.0``, ``watchdog_ramp_s = 0.5``: without a
            successful homing result the sparse command (and the dense homing term) is scaled
            down linearly from ``watchdog_s − watchdog_ramp_s`` to exactly zero at
            ``watchdog_s`` after the last one — 10 snapshot periods at the thesis's ~10 Hz.
        dense_blind_s: ``dense_blind_s = 2.0``: dense/reverse keep driving on the recorded
            feed-forward alone for this long after the last successful homing, then ramp to zero
            over ``stop_ramp_s`` (at 0.3 m/s, 0.6 m driven blind).
        stop_ramp_s: ``stop_ramp_s = 0.5``: the ramp to zero of STOP mode, of a failed sparse
            homing, of TEACH without an operator and after dense blind driving.
        max_stalled_ticks: ``max_stalled_ticks = 20``: if the stamps do not advance for this
            many consecutive calls the arbiter cannot time anything, so the autonomous command
            is zeroed at once.
    """

    operator_timeout_s: float = 0.5
    watchdog_s: float = 1.0
    watchdog_ramp_s: float = 0.5
    dense_blind_s: float = 2.0
    stop_ramp_s: float = 0.5
    max_stalled_ticks: int = 20

    def __post_init__(self) -> None:
        _check(
            self,
            positive=("operator_timeout_s", "watchdog_s", "watchdog_ramp_s", "stop_ramp_s"),
            non_negative=("dense_blind_s",),
        )
        if self.watchdog_ramp_s > self.watchdog_s:
            raise ConfigError(
                f"SafetyConfig.watchdog_ramp_s ({self.watchdog_ramp_s}) must be <= watchdog_s "
                f"({self.watchdog_s}): the ramp ends at watchdog_s"
            )
        n = self.max_stalled_ticks
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"SafetyConfig.max_stalled_ticks must be an int >= 1, got {n!r}")


@dataclass(frozen=True)
class ObstacleConfig:
    """The obstacle stage: stop for what stands in the corridor the robot is about to sweep.

    The stage (:mod:`snapnav.core.arbiter.safety`, ``docs/arbiter.md``, *Obstacles*) looks at
    the depth image through the camera model, keeps the points inside the corridor along the
    commanded arc and bounds the forward speed so that the robot can always stop
    ``clearance_m`` before the nearest of them::

        s(v) = clearance + v·reaction_time + v² / (2·decel)             stopping distance
        v_allowed(d) = −a·T + √((a·T)² + 2a·(d − clearance))            its inverse (a = decel)

    Attributes:
        enabled: ``enabled = true``: the stage runs whenever depth images arrive; without any
            (a camera without depth, :class:`~snapnav.core.view.View` frames) it stays passive.
        require_depth: ``require_depth = false``; true: count "no depth image yet" as "cannot
            see" (stopped) instead of passive.
        robot_width_m: ``robot_width_m = 0.45``: the robot's width (the corridor is this plus
            ``side_margin_m`` on each side).
        side_margin_m: ``side_margin_m = 0.1``: free space wanted beside the robot.
        robot_height_m: ``robot_height_m = 0.5``: points higher than this above the floor are
            not in the way.
        front_m: ``front_m = 0.25``: from the robot origin (the axle centre) to its front;
            distances are measured from the front.
        floor_band_m: ``floor_band_m = 0.06``: points lower than this above the floor (after
            removing the floor with the camera's height and pitch) are floor; smaller objects
            are not seen.
        arc_min_speed_mps: ``arc_min_speed_mps = 0.25``: the corridor bends with
            κ = ωz / max(|vx|, arc_min_speed_mps): at a crawl, tracking's small heading
            corrections would otherwise bend it round by 90° and more from frame to frame.
        lookahead_s: ``lookahead_s = 3.0``: the corridor is ``lookahead_s × max_vx_mps`` long
            (1.5 m at 0.5 m/s), and at least 1.25 × the stopping distance at top speed.
        clearance_m: ``clearance_m = 0.4``: where the robot wants to be at rest before an
            obstacle, from its front (0.1 m more than the 0.3 m it must never come closer).
        decel_mps2: ``decel_mps2 = 0.5``: the deceleration the stop ramp and ``s(v)`` use
            (the arbiter's ``max_ax_mps2``: the ramp stays within the rate limits).
        reaction_time_s: ``reaction_time_s = 0.3``: frame age, latency and motor lag until
            braking begins (T above).
        stop_speed_mps: ``stop_speed_mps = 0.05``: when ``v_allowed`` falls below this the
            robot stops and the run pauses (no crawling up to the obstacle).
        resume_after_s: ``resume_after_s = 2.0``: the corridor must have been clear this long
            before a paused run drives on by itself.
        resume_margin_m: ``resume_margin_m = 0.3``: "clear" means nothing nearer than
            ``clearance_m + resume_margin_m`` and the floor ahead seen.
        min_cluster_area_m2: ``min_cluster_area_m2 = 0.004``: an obstacle is a cluster of
            points whose surface (each pixel covers Z²/(fx·fy)) adds up to this within
            ``cluster_depth_m`` (about 6 × 6 cm; a single pixel never stops the robot).
        cluster_depth_m: ``cluster_depth_m = 0.15``: the depth of such a cluster along the arc.
        blind_fraction: ``blind_fraction = 0.5``: when at least this share of the floor the
            camera should see inside the corridor has no valid depth, the camera cannot see the
            way (something closer than the sensor's minimum range, a covered lens): stop.
        depth_timeout_s: ``depth_timeout_s = 0.5``: once depth images have arrived, a depth
            image older than this counts as "cannot see".
        samples_across: ``samples_across = 160``: depth pixels are sampled on a grid this many
            columns wide (every 4th pixel at 640 × 480).
    """

    enabled: bool = True
    require_depth: bool = False
    robot_width_m: float = 0.45
    side_margin_m: float = 0.1
    robot_height_m: float = 0.5
    front_m: float = 0.25
    floor_band_m: float = 0.06
    arc_min_speed_mps: float = 0.25
    lookahead_s: float = 3.0
    clearance_m: float = 0.4
    decel_mps2: float = 0.5
    reaction_time_s: float = 0.3
    stop_speed_mps: float = 0.05
    resume_after_s: float = 2.0
    resume_margin_m: float = 0.3
    min_cluster_area_m2: float = 0.004
    cluster_depth_m: float = 0.15
    blind_fraction: float = 0.5
    depth_timeout_s: float = 0.5
    samples_across: int = 160

    def __post_init__(self) -> None:
        for name in ("enabled", "require_depth"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"ObstacleConfig.{name} must be true or false")
        _check(
            self,
            positive=(
                "robot_width_m", "robot_height_m", "floor_band_m", "lookahead_s", "clearance_m",
                "arc_min_speed_mps",
                "decel_mps2", "stop_speed_mps", "min_cluster_area_m2", "cluster_depth_m",
                "blind_fraction", "depth_timeout_s",
            ),
            non_negative=(
                "side_margin_m", "front_m", "reaction_time_s", "resume_after_s",
                "resume_margin_m",
            ),
        )  # fmt: skip
        if not self.blind_fraction <= 1.0:
            raise ConfigError(
                f"ObstacleConfig.blind_fraction must be <= 1, got {self.blind_fraction!r}"
            )
        if not self.floor_band_m < self.robot_height_m:
            raise ConfigError(
                f"ObstacleConfig.floor_band_m ({self.floor_band_m}) must be below "
                f"robot_height_m ({self.robot_height_m})"
            )
        n = self.samples_across
        if isinstance(n, bool) or not isinstance(n, int) or n < 8:
            raise ConfigError(f"ObstacleConfig.samples_across must be an int >= 8, got {n!r}")


@dataclass(frozen=True)
class ArbiterConfig:
    """All arbiter constants, one group per stage; change one with ``dataclasses.replace``."""

    sparse: SparseCorrectionConfig = field(default_factory=SparseCorrectionConfig)
    dense: DenseCorrectionConfig = field(default_factory=DenseCorrectionConfig)
    control: DenseControlConfig = field(default_factory=DenseControlConfig)
    boat: BoatControlConfig = field(default_factory=BoatControlConfig)
    theta_first: ThetaFirstConfig = field(default_factory=ThetaFirstConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    obstacle: ObstacleConfig = field(default_factory=ObstacleConfig)

    def __post_init__(self) -> None:
        expected = {
            "sparse": SparseCorrectionConfig,
            "dense": DenseCorrectionConfig,
            "control": DenseControlConfig,
            "boat": BoatControlConfig,
            "theta_first": ThetaFirstConfig,
            "limits": LimitsConfig,
            "safety": SafetyConfig,
            "obstacle": ObstacleConfig,
        }
        for name, cls in expected.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ConfigError(
                    f"ArbiterConfig.{name} must be a {cls.__name__}, got {type(value).__name__}"
                )
