"""The arbiter (thesis ch. 6): from homing, recorded and operator commands to a safe robot command.

:class:`Arbiter` runs the chain of small stages of :mod:`snapnav.core.arbiter.stages` once per
:meth:`Arbiter.step`, with time passed in as ``ArbiterInput.stamp`` (the core reads no clock):

1. input safety: NaN/inf twists or homing results count as no input (a note); stamps that are
   not finite, repeat or go backwards give dt = 0 (a note), never a negative dt;
2. planar reduction (6.1.1);
3. SPARSE: y-offset correction with its integral (6.1.1);
   DENSE/REVERSE: the recorded feed-forward plus along-track, cross-track and heading terms with
   time constants scheduled on the loop delay (:mod:`snapnav.core.arbiter.tracking`; replaces the
   sum of 6.2.1 and the correction of 6.2.2, still available as ``control.law = "thesis"``);
   a boat: the same loops plus a crab angle from an online drift estimate and a yaw-rate bias
   (:mod:`snapnav.core.arbiter.boat_tracking`, ``control.law = "boat"``), and with
   ``boat.measure_response`` a yaw response measured far slower than configured compensated
   through its model (:mod:`snapnav.core.arbiter.response_estimate`) and a slow surge given a
   feed-forward lead (:attr:`Arbiter.surge_lead_s`);
4. theta first (6.1.3, eq. 6.1); a boat keeps its steerage speed through it;
5. rate limiting and clipping (6.1.2);
6. stop envelope: watchdog (no successful homing), failed homing, dense blind driving,
   STOP mode, TEACH without operator — each a bound on |vx|, |ωz| falling linearly from the
   limits to exactly zero on time;
6b. obstacles (:mod:`snapnav.core.arbiter.safety`): from the depth image, a braking-curve bound
   on the forward speed and a latched stop while something stands in the corridor ahead;
7. operator priority with a dead-man timeout;
8. the robot model (diff drive wheel speeds, boat thrusts), then a final finiteness/limits check.

>>> import numpy as np
>>> from snapnav.core.homing.result import HomingResult
>>> arb = Arbiter()
>>> out = arb.step(ArbiterInput(stamp=0.0, mode=ArbiterMode.SPARSE))
>>> out.source, out.twist_robot.tolist()
('stop', [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
>>> out = arb.step(ArbiterInput(stamp=0.1, mode=ArbiterMode.SPARSE, operator_twist=np.zeros(6)))
>>> out.source
'operator'
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.arbiter.boat_tracking import (
    DriftEstimate,
    YawBias,
    boat_timing,
    boat_track,
    heading_aided,
    heading_reference,
    steerage,
)
from snapnav.core.arbiter.config import ArbiterConfig, BoatControlConfig
from snapnav.core.arbiter.response_estimate import CANDIDATES_S, ResponseEstimate
from snapnav.core.arbiter.robots import BoatStage, RobotModel, Unicycle
from snapnav.core.arbiter.safety import ObstacleStage, ObstacleStatus
from snapnav.core.arbiter.stages import (
    Planar,
    SparseCorrection,
    clip,
    clip_limits,
    dense_correction,
    fuse,
    planar_reduction,
    ramp_down,
    rate_limit,
    stop_envelope,
    theta_first,
)
from snapnav.core.arbiter.tracking import FrameInterval, PathError, loop_timing, path_error, track
from snapnav.core.camera import CameraModel
from snapnav.core.frame import as_rate
from snapnav.core.homing.result import HomingResult
from snapnav.errors import ConfigError, InputError

FloatArray = NDArray[np.float64]

#: Records (stage name, reason) when the reason is not empty.
Note = Callable[[str, str], None]


class ArbiterMode(Enum):
    """What the supervisor asks the arbiter to do this tick."""

    TEACH = "teach"  # the operator drives; without a fresh operator command: ramp to zero
    SPARSE = "sparse"  # drive on homing alone (thesis 6.1)
    DENSE = "dense"  # recorded feed-forward plus homing (thesis 6.2)
    REVERSE = "reverse"  # recovery (thesis 5.3): negated recorded command plus homing, as DENSE
    STOP = "stop"  # ramp to zero


def _frozen_twist(value: Any, name: str) -> FloatArray | None:
    """A read-only (6,) float64 copy, or None; raises InputError on a wrong shape (NaN allowed)."""
    if value is None:
        return None
    try:
        t = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"ArbiterInput.{name} must be a (6,) array of numbers: {exc}") from exc
    if t.shape != (6,):
        raise InputError(
            f"ArbiterInput.{name} must have shape (6,) (vx, vy, vz, wx, wy, wz), got {t.shape}"
        )
    t.setflags(write=False)
    return t


@dataclass(frozen=True, eq=False)
class ArbiterInput:
    """One tick of input to :meth:`Arbiter.step`.

    ``stamp`` (s) is the time of this tick, passed in. ``homing`` is a *new* homing result this
    tick (or None); ``recorded_twist`` (6,) the dense feed-forward in the robot frame, held until
    the next one or a mode change; ``operator_twist`` (6,) the operator's command this tick;
    ``node_changed`` resets the sparse integral. ``reference_lead_m`` is how far (m, signed like
    the recorded vx) the dense playback reference has moved past the node homed to this tick
    (the recorded speed × the playback time since the node became current); the along-track
    error is measured from there. ``depth_m`` is this tick's depth image (H×W, float metres or
    integers in the camera's depth units; None: no new one) for the obstacle stage; it is not
    checked here: one that cannot be used means "cannot see" (a stop), never an exception.
    ``path_ahead`` (K×2, robot frame, from the origin; None: unknown) is the path the robot is
    about to follow — in a dense repeat the recorded commands ahead — along which the obstacle
    stage lays its corridor instead of along the arc of the command sent; one that is not
    finite or has fewer than two points counts as unknown. ``yaw_rate_radps`` (rad/s; None: no
    gyro) is the robot's yaw rate measured at this tick, for a boat's yaw-rate loop
    (:meth:`BoatStage.observe_yaw_rate`); a non-finite one counts as none. Wrong shapes or types
    of the other fields raise :class:`InputError` here (a programming error); NaN/inf *values*
    are accepted and handled by the arbiter.
    """

    stamp: float
    mode: ArbiterMode
    homing: HomingResult | None = None
    recorded_twist: FloatArray | None = None
    operator_twist: FloatArray | None = None
    node_changed: bool = False
    reference_lead_m: float = 0.0
    depth_m: Any = None
    path_ahead: FloatArray | None = None
    yaw_rate_radps: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "yaw_rate_radps", as_rate(self.yaw_rate_radps, "ArbiterInput.yaw_rate_radps")
        )
        try:
            stamp = float(self.stamp)
        except (TypeError, ValueError) as exc:
            raise InputError(f"ArbiterInput.stamp must be a number, got {self.stamp!r}") from exc
        object.__setattr__(self, "stamp", stamp)
        if not isinstance(self.mode, ArbiterMode):
            raise InputError(f"ArbiterInput.mode must be an ArbiterMode, got {self.mode!r}")
        if self.homing is not None and not isinstance(self.homing, HomingResult):
            raise InputError(
                f"ArbiterInput.homing must be a HomingResult or None, got {type(self.homing)}"
            )
        for name in ("recorded_twist", "operator_twist"):
            object.__setattr__(self, name, _frozen_twist(getattr(self, name), name))
        object.__setattr__(self, "node_changed", bool(self.node_changed))
        try:
            lead = float(self.reference_lead_m)
        except (TypeError, ValueError) as exc:
            raise InputError(
                f"ArbiterInput.reference_lead_m must be a number, got {self.reference_lead_m!r}"
            ) from exc
        object.__setattr__(self, "reference_lead_m", lead if math.isfinite(lead) else 0.0)
        if self.path_ahead is not None:
            pa = np.asarray(self.path_ahead, dtype=np.float64)
            if pa.ndim != 2 or pa.shape[1] != 2:
                raise InputError(f"ArbiterInput.path_ahead must be K×2, got shape {pa.shape}")
            usable = pa.shape[0] >= 2 and bool(np.all(np.isfinite(pa)))
            object.__setattr__(self, "path_ahead", pa if usable else None)


@dataclass(frozen=True, eq=False)
class ArbiterOutput:
    """The command of one tick.

    ``twist_robot`` (6,) is the command actually sent, (vx, 0, 0, 0, 0, ωz): finite and within
    the configured limits. ``actuators`` are what the robot model makes of it (diff drive:
    wheel speeds (v_left_mps, v_right_mps); boat: (thrust_left_N, thrust_right_N); no model:
    (v_mps, w_radps)). ``source`` is ``"operator"``, ``"autonomy"`` or ``"stop"`` (a stop
    condition is ramping the command to zero). ``notes`` holds (stage name, reason) for each
    stage that changed the command. ``obstacle`` is the obstacle stage's status after this tick
    (None where no arbiter ran, e.g. a rejected frame). ``setpoint`` (6,) is the twist the
    control law wants the robot to have; it is ``twist_robot`` except for a boat with
    ``BoatControlConfig.twist_output = "thrust"``, whose ``twist_robot`` is the twist that a
    steady-state-inverse ``cmd_vel`` driver turns into the thrusts in ``actuators``
    (:meth:`~snapnav.core.arbiter.robots.BoatStage.thrust_twist`). What a taught path records
    and the way back replays is the setpoint (:attr:`wanted`).
    """

    twist_robot: FloatArray
    actuators: FloatArray
    source: str
    notes: tuple[tuple[str, str], ...]
    obstacle: ObstacleStatus | None = None
    setpoint: FloatArray | None = None

    @property
    def wanted(self) -> FloatArray:
        """The twist the law wants (``setpoint``, or ``twist_robot`` where none is given)."""
        return self.twist_robot if self.setpoint is None else self.setpoint


def _finite_twist(value: FloatArray | None, name: str) -> tuple[FloatArray | None, str]:
    """The twist if every component is finite, else None and a reason."""
    if value is None:
        return None, ""
    if not np.all(np.isfinite(value)):
        return None, f"{name} not finite: ignored"
    return value, ""


class StampClock:
    """Time steps from passed-in stamps: dt ≥ 0 always.

    A non-finite stamp gives dt = 0 and is forgotten; a repeated stamp gives dt = 0; a stamp
    going backwards gives dt = 0 and becomes the new reference (a clock reset must not freeze
    the arbiter until the old time comes round again). ``stalled`` counts consecutive calls in
    which time did not advance.

    >>> c = StampClock()
    >>> c.advance(1.0), c.advance(1.5), c.advance(1.25), c.advance(1.75)
    ((0.0, ''), (0.5, ''), (0.0, 'stamp went back 0.25 s: dt = 0'), (0.5, ''))
    """

    def __init__(self) -> None:
        self._last: float | None = None
        self.stalled = 0

    def advance(self, stamp: float) -> tuple[float, str]:
        if not math.isfinite(stamp):
            self.stalled += 1
            return 0.0, f"stamp {stamp} not finite: dt = 0"
        last, self._last = self._last, stamp
        if last is None:
            return 0.0, ""
        if stamp > last:
            self.stalled = 0
            return stamp - last, ""  # may overflow to inf for absurd stamps; ages tolerate inf
        self.stalled += 1
        if stamp == last:
            return 0.0, "stamp repeated: dt = 0"
        return 0.0, f"stamp went back {last - stamp:.3g} s: dt = 0"


_DEFAULT_CONFIG = ArbiterConfig()
#: A yaw response measured this many times slower than ``response_s`` is compensated (and
#: resets the boat law's integrals once: they were learnt by a loop far too fast for this
#: boat); a nearer one is left to the loop's margin (a boat in gusts measures 1–2 s).
SLOW_RATIO = 4.0
#: A yaw response is believed at most this many times slower than the surge response measured
#: beside it. What makes a boat slow — its mass, a thrust lag, a cmd_vel driver of its own —
#: slows both channels alike (the simulated boat with 2× mass, ½ drag and 1 s lag: yaw 5–10 s,
#: surge 7–11 s); a yaw that alone looks 20× slower than the surge (15.8 s against 0.8 s, the
#: nominal boat in 3 m/s gusts) is the wind turning the bow, not the boat's response.
YAW_PER_SURGE = 2.0
#: The yaw gain (``BoatControlConfig.yaw_gain = "measured"``) is used once the yaw response
#: models rest on this many seconds of windows, and only while it is below the dead band: a
#: boat that turns nearly as commanded is left to the yaw bias.
YAW_GAIN_MIN_DATA_S = 4.0
YAW_GAIN_DEADBAND = 0.9
#: ... and only while the model at ``response_s`` explains the heading about as well as the
#: best model of the bank (residual variance at most this many times the smallest): a boat
#: slower than ``response_s`` also shows a low gain there, which is its lag (the heavy boat in
#: ``harbor``: 9–36 times the variance of its best model at 4–16 s; the nominal boat in 3 m/s
#: of wind 1.0–1.15 times).
YAW_GAIN_FIT = 1.5
_AUTONOMOUS = (ArbiterMode.SPARSE, ArbiterMode.DENSE, ArbiterMode.REVERSE)


def _clearly_slower(tau: float, cfg: BoatControlConfig) -> bool:
    """Whether a measured response τ̂ (s; NaN: none) is more than ``SLOW_RATIO`` times the
    configured ``response_s``: the one test for compensating the yaw and leading the surge."""
    return math.isfinite(tau) and tau > SLOW_RATIO * max(cfg.response_s, 1e-3)


class Arbiter:
    """The arbiter of thesis ch. 6 as a chain of small stages (see the module docstring).

    ``robot`` is the last stage (:class:`~snapnav.core.arbiter.robots.DiffDriveStage`,
    :class:`~snapnav.core.arbiter.robots.BoatStage`); None passes (v, ω) through
    (:class:`Unicycle`). ``camera`` lets the obstacle stage read depth images (None: it stays
    passive).
    """

    def __init__(
        self,
        config: ArbiterConfig = _DEFAULT_CONFIG,
        robot: RobotModel | None = None,
        camera: CameraModel | None = None,
    ):
        if not isinstance(config, ArbiterConfig):
            raise ConfigError(f"config must be an ArbiterConfig, got {type(config).__name__}")
        if robot is not None and not isinstance(robot, RobotModel):
            raise ConfigError(f"robot must implement RobotModel, got {type(robot).__name__}")
        self.config = config
        self.robot: RobotModel = robot if robot is not None else Unicycle()
        self._sparse = SparseCorrection(config.sparse)
        self._drift = DriftEstimate()
        self._yaw_bias = YawBias()
        self._yaw_response = ResponseEstimate(wrap=True)
        self._surge_response = ResponseEstimate(wrap=False)
        self._frames = FrameInterval(config.control.frame_interval_s)
        self.obstacle = ObstacleStage(config.obstacle, config.limits, camera)
        law = config.control.law
        if law == "auto":
            law = "boat" if isinstance(self.robot, BoatStage) else "time_constant"
        self.dense_law = law  # the dense/reverse law in use
        self.reset()

    def reset(self) -> None:
        """Forget all state: time, held inputs, the sparse integral, the robot model."""
        self._clock = StampClock()
        self._sparse.reset()
        self._drift.reset()
        self._yaw_bias.reset()
        self._yaw_response.reset()
        self._surge_response.reset()
        self._boosted = False
        self._dt = 0.0  # this tick's time step (s)
        self._mode: ArbiterMode | None = None
        self._from_mode: ArbiterMode | None = None  # the mode before the current one
        self._mode_age = 0.0
        self._homing: Planar | None = None  # the last successful homing, planar
        self._error: PathError | None = None  # … as the robot's pose relative to its node
        self._lead = 0.0  # … and the playback reference's lead past that node (m)
        self._frames.reset()
        self._homing_age = math.inf  # since the last successful homing
        self._aided = False  # the last successful homing's heading came from a heading sensor
        self._failure_age = math.inf  # since a failed homing newer than the last success
        self._operator: Planar | None = None
        self._operator_age = math.inf
        self._recorded: Planar | None = None
        self._sent = Planar.zero()
        self.obstacle.reset()
        self.robot.reset()

    @property
    def frame_interval_s(self) -> float:
        """The measured frame interval Δt the dense time constants are scheduled on (s)."""
        return self._frames.value

    @property
    def drift_mps(self) -> float:
        """The boat law's drift estimate ŵ (m/s, > 0 pushes the boat left), for plots and logs."""
        return self._drift.value

    @property
    def response_s(self) -> tuple[float, float]:
        """The boat's measured (yaw, surge) response times τ̂ in s (NaN: not measured yet;
        :mod:`snapnav.core.arbiter.response_estimate`), for plots and logs."""
        return self._yaw_response.value, self._surge_response.value

    @property
    def yaw_gain(self) -> float:
        """The yaw gain the boat law divides its yaw-rate command by
        (``BoatControlConfig.yaw_gain = "measured"``): K̂, the yaw rate the boat makes per unit
        commanded at ``response_s`` (:meth:`ResponseEstimate.gain_at`), floored at
        1/``max_response_boost``, once ``YAW_GAIN_MIN_DATA_S`` of windows are in, while K̂ <
        ``YAW_GAIN_DEADBAND``, the model at ``response_s`` fits within ``YAW_GAIN_FIT`` of the
        bank's best and the surge response is not measured clearly slower than
        ``response_s``; else 1 (also for ``"model"``, a ground robot, a K̂ ≤ 0, and with a
        slow yaw response compensated by ``measure_response``)."""
        cfg = self.config.boat
        est = self._yaw_response
        if not (
            self.dense_law == "boat"
            and cfg.yaw_gain == "measured"
            and est.informed_s >= YAW_GAIN_MIN_DATA_S
        ):
            return 1.0
        if _clearly_slower(self._surge_response.value, cfg):
            return 1.0  # a slow boat: its low gain at response_s is its lag
        if cfg.measure_response and self._boost(self._yaw_tau(), cfg) > 1.0:
            return 1.0
        tau = max(cfg.response_s, float(CANDIDATES_S[0]))
        if not est.fit_ratio(tau) <= YAW_GAIN_FIT:
            return 1.0  # a slower model explains the heading better: lag, not gain
        k = est.gain_at(tau)
        if not (math.isfinite(k) and 0.0 < k < YAW_GAIN_DEADBAND):
            return 1.0  # turns as commanded, or the fit says nothing of a response
        return max(k, 1.0 / max(cfg.max_response_boost, 1.0))

    @property
    def surge_lead_s(self) -> float:
        """How far ahead on the taught path the dense feed-forward's speed is to be taken for
        this boat (s; :meth:`Supervisor.set_surge_lead`): τ̂ − ``response_s`` for a surge
        response τ̂ measured more than ``SLOW_RATIO`` times slower than ``response_s`` (τ̂ at
        most ``max_response_s``), else 0 — also with ``BoatControlConfig.surge_lead`` off, for
        a ground robot and before anything is measured. A boat whose speed lags the command by
        τ̂ then gets each recorded speed change about τ̂ early."""
        cfg = self.config.boat
        tau = self._surge_response.value
        if not (self.dense_law == "boat" and cfg.surge_lead and _clearly_slower(tau, cfg)):
            return 0.0
        return max(min(tau, cfg.max_response_s) - cfg.response_s, 0.0)

    @property
    def c_theta(self) -> float:
        """The sparse y-offset integral cθ (rad/s), for plots and logs."""
        return self._sparse.c_theta

    # -- the chain ------------------------------------------------------------------------------

    def step(self, inp: ArbiterInput) -> ArbiterOutput:
        """Run one tick of the chain and return the command to send."""
        notes: list[tuple[str, str]] = []

        def note(stage: str, reason: str) -> None:
            if reason:
                notes.append((stage, reason))

        lim = self.config.limits
        dt, reason = self._clock.advance(inp.stamp)
        note("clock", reason)
        dt_int = min(dt, lim.max_dt_s)
        self._dt = dt_int
        if dt > lim.max_dt_s:
            note("clock", f"time step {dt:.3g} s capped to {lim.max_dt_s:g} s for rate limits")
        stalled = self._clock.stalled >= self.config.safety.max_stalled_ticks

        self._advance(inp, dt, note)
        if isinstance(self.robot, BoatStage):  # the gyro's rate loop only when asked for
            self.robot.observe_yaw_rate(inp.yaw_rate_radps if self.config.boat.gyro else None)
        operator_now = self._receive(inp, note)
        boat = self.config.boat
        if self.dense_law == "boat" and (
            boat.measure_response or boat.surge_lead or boat.yaw_gain == "measured"
        ):
            self._measure_response(inp)
        target, factor, stop_stage, stop_reason = self._autonomy(inp.mode, stalled, note)

        cmd, reason = rate_limit(target, self._sent, dt_int, lim)
        note("rate_limit", reason)
        cmd, reason = clip_limits(cmd, lim)
        note("clip", reason)
        source = "autonomy"
        if stop_stage:
            cmd, reason = stop_envelope(cmd, factor, lim)
            note(stop_stage, f"{stop_reason}: {reason or f'bound {factor:.3g} × the limits'}")
            source = "stop"
        status = self.obstacle.update(
            dt, inp.depth_m, self._sent, inp.depth_m is not None, inp.path_ahead
        )
        cmd, reason = self.obstacle.apply(cmd, self._sent, dt_int)
        note("obstacle", reason)
        if status.stopped and inp.mode in _AUTONOMOUS:
            source = "stop"

        op_fresh = operator_now or (
            not stalled
            and self._operator is not None
            and self._operator_age <= self.config.safety.operator_timeout_s
        )
        if op_fresh and self._operator is not None:
            cmd, reason = clip_limits(self._operator, lim)
            note("operator", "operator command overrides autonomy")
            note("clip", reason)
            source = "operator"

        return self._send(cmd, dt_int, source, note, notes, status)

    def _advance(self, inp: ArbiterInput, dt: float, note: Note) -> None:
        """Age every held input by dt; handle mode and node changes."""
        if inp.mode is not self._mode:
            if self._sparse.c_theta != 0.0:
                note("sparse_correction", "integral reset: mode changed")
            self._from_mode, self._mode = self._mode, inp.mode
            self._mode_age = 0.0
            self._sparse.reset()
            self._drift.reset()
            self._yaw_bias.reset()
            self._yaw_response.restart_window()
            self._surge_response.restart_window()
            self._recorded = None
        else:
            self._mode_age += dt
        if inp.node_changed:
            if self._sparse.c_theta != 0.0:
                note("sparse_correction", "integral reset: node changed")
            self._sparse.reset()
        self._homing_age += dt
        self._failure_age += dt
        self._operator_age += dt

    def _receive(self, inp: ArbiterInput, note: Note) -> bool:
        """Take this tick's inputs; returns whether a valid operator command arrived."""
        h = inp.homing
        if h is not None:
            self._frames.update(inp.stamp)
            if not h.ok:
                if self._failure_age >= self._homing_age:  # the first failure since a success
                    self._failure_age = 0.0  # (later ones must not restart the stop ramp)
                note("watchdog", f"homing failed ({h.detail or h.reason}): not driven on")
            else:
                twist, reason = _finite_twist(np.asarray(h.twist_robot, dtype=np.float64), "homing")
                if twist is None or twist.shape != (6,) or math.isnan(h.magnitude):
                    note("input", reason or "homing twist unusable: ignored")
                else:
                    planar, reason = planar_reduction(twist)
                    note("planar", reason)
                    self._homing, self._homing_age, self._failure_age = planar, 0.0, math.inf
                    error = path_error(*h.pose_error())
                    self._error = error if all(map(math.isfinite, error)) else None
                    # the homing's heading came from a compass / IMU (HomingConfig.heading_sensor)
                    self._aided = math.isfinite(getattr(h, "sensor_yaw_rad", math.nan))
                    self._lead = inp.reference_lead_m
                    if inp.mode is ArbiterMode.SPARSE:
                        self._sparse.update(planar.vy)
        recorded, reason = _finite_twist(inp.recorded_twist, "recorded_twist")
        note("input", reason)
        if recorded is not None:
            self._recorded, reason = planar_reduction(recorded)
            note("planar", reason)
        operator, reason = _finite_twist(inp.operator_twist, "operator_twist")
        note("input", reason)
        if operator is None:
            return False
        planar, reason = planar_reduction(operator)
        note("planar", reason)
        self._operator, self._operator_age = planar._replace(vy=0.0), 0.0
        return True

    def _watchdog_factor(self) -> float:
        s = self.config.safety
        return ramp_down(self._homing_age, s.watchdog_s - s.watchdog_ramp_s, s.watchdog_ramp_s)

    def _carried_factor(self) -> float:
        """The stop bound the autonomous mode before STOP would impose now: entering STOP never
        loosens a bound already falling (dense blind driving, a failed sparse homing)."""
        s = self.config.safety
        if self._from_mode in (ArbiterMode.DENSE, ArbiterMode.REVERSE):
            return ramp_down(self._homing_age, s.dense_blind_s, s.stop_ramp_s)
        if self._from_mode is ArbiterMode.SPARSE:
            w = self._watchdog_factor()
            if self._failure_age < self._homing_age:
                return min(ramp_down(self._failure_age, 0.0, s.stop_ramp_s), w)
            return w
        return 1.0

    def _autonomy(
        self, mode: ArbiterMode, stalled: bool, note: Note
    ) -> tuple[Planar, float, str, str]:
        """The autonomous target and its stop envelope: (target, factor, stage, reason)."""
        s = self.config.safety
        zero = Planar.zero()
        if stalled:
            return zero, 0.0, "clock", f"stamps stalled for {self._clock.stalled} calls: stop"
        if mode is ArbiterMode.STOP:
            f = min(ramp_down(self._mode_age, 0.0, s.stop_ramp_s), self._carried_factor())
            return zero, f, "stop", "stop mode"
        if mode is ArbiterMode.TEACH:
            f = ramp_down(self._operator_age, s.operator_timeout_s, s.stop_ramp_s)
            return zero, f, "teach", "teach: no fresh operator command"
        failed = self._failure_age < self._homing_age
        w = self._watchdog_factor()
        if mode is ArbiterMode.SPARSE and self.dense_law == "boat" and self.config.boat.sparse:
            # node by node with the boat law: through a node the teacher drove through (the
            # along error is not corrected: lead = a), onto one the teacher stopped at
            recorded = self._recorded if self._recorded is not None else zero
            e = self._error
            lead = e.along_m if e is not None and recorded.vx != 0.0 else 0.0
            return self._boat(recorded, failed, w, note, lead)
        if mode is ArbiterMode.SPARSE:
            if failed:
                f = min(ramp_down(self._failure_age, 0.0, s.stop_ramp_s), w)
                return zero, f, "watchdog", "homing failed: stopping"
            if self._homing is None or w == 0.0:
                return zero, 0.0, "watchdog", "no successful homing within watchdog_s"
            cmd, reason = self._sparse.apply(self._homing)
            note("sparse_correction", reason)
            cmd, reason = theta_first(cmd, self.config.theta_first)
            note("theta_first", reason)
            if self._homing_age > 0.0:
                # no new homing this tick: never faster than the command sent last, even while
                # the rate limit was still accelerating towards the last homing's target; once
                # frames stop the command is only ever slower (docs/reliability.md, guarantee 4)
                sent = self._sent
                cmd = cmd._replace(vx=clip(cmd.vx, abs(sent.vx)), wz=clip(cmd.wz, abs(sent.wz)))
            if w < 1.0:
                return cmd, w, "watchdog", f"no successful homing for {self._homing_age:.3g} s"
            return cmd, 1.0, "", ""
        # DENSE and REVERSE: the supervisor already negated the recorded command for REVERSE.
        recorded = self._recorded if self._recorded is not None else zero
        if self.dense_law == "time_constant":
            usable = self._error is not None and not failed and w > 0.0
            if self._error is not None and not usable:
                note("watchdog", "homing term dropped: failed or stale, feed-forward only")
            elif usable and w < 1.0:
                note("watchdog", f"homing term × {w:.3g}: no successful homing recently")
            timing = loop_timing(self._frames.value, self.config.control)
            cmd, reason = track(
                recorded, self._error if usable else None, self._lead, timing,
                self.config.control, w,
            )  # fmt: skip
            note("tracking", reason)
            return self._dense_tail(cmd, note)
        if self.dense_law == "boat":
            return self._boat(recorded, failed, w, note)
        homing = zero
        if self._homing is not None and not failed and w > 0.0:
            homing = self._homing.scaled(w)
            if w < 1.0:
                note("watchdog", f"homing term × {w:.3g}: no successful homing recently")
        elif self._homing is not None:
            note("watchdog", "homing term dropped: failed or stale, feed-forward only")
        cmd, reason = fuse(recorded, homing)
        note("fuse", reason)
        cmd, reason = dense_correction(cmd, self.config.dense)
        note("dense_correction", reason)
        return self._dense_tail(cmd, note)

    def _boat(
        self, recorded: Planar, failed: bool, w: float, note: Note, lead_m: float | None = None
    ) -> tuple[Planar, float, str, str]:
        """The boat law (:mod:`snapnav.core.arbiter.boat_tracking`): drift estimate, then track;
        ``lead_m`` (None: the playback's) is where along the node the boat should be."""
        lead = self._lead if lead_m is None else lead_m
        cfg = self.config.boat
        usable = self._error is not None and not failed and w > 0.0
        if self._error is not None and not usable:
            note("watchdog", "homing term dropped: failed or stale, feed-forward only")
        elif usable and w < 1.0:
            note("watchdog", f"homing term × {w:.3g}: no successful homing recently")
        yaw_s, boost, yaw_tau = math.nan, 1.0, math.nan
        if cfg.measure_response:
            yaw_tau = self._yaw_tau()  # once a tick: the boost, the schedule and the model
            boost = self._boost(yaw_tau, cfg)
            if boost > 1.0 and not self._boosted:
                # the integrals were learnt by a loop now known to be too fast for this boat
                self._boosted = True
                self._drift.reset()
                self._yaw_bias.reset()
                note("response", "slow response measured: drift estimate and yaw bias reset")
            if boost > 1.0:  # else: as configured (NaN: response_s)
                yaw_s = yaw_tau / boost
        timing = boat_timing(self._frames.value, cfg, self.config.control.frame_interval_s, yaw_s)
        # a sparse boat's errors are to a node ahead and jump at each node: the integral only
        cfg = heading_aided(cfg, self._aided and self._mode is ArbiterMode.DENSE)
        if usable and w == 1.0 and self._error is not None:
            speed = self._speed_through_water()
            note(
                "drift", self._drift.update(self._error, recorded.vx, self._dt, timing, cfg, speed)
            )
            psi_ref = heading_reference(self._error, recorded.vx, self._drift.value, timing, cfg)
            self._yaw_bias.update(self._error.heading_rad - psi_ref, self._dt, timing, cfg)
        cmd, reason = boat_track(
            recorded, self._error if usable else None, lead, self._drift.value, timing,
            cfg, w, self._yaw_bias.value,
        )  # fmt: skip
        note("tracking", reason)
        if boost > 1.0:
            cmd, reason = self._compensate(cmd, boost, yaw_tau)
            note("response", reason)
        else:
            gain = self.yaw_gain
            if gain < 1.0:
                wz = cmd.wz / gain
                note("yaw_gain", f"yaw gain {gain:.2f} measured: ωz {cmd.wz:+.3g} → {wz:+.3g}")
                cmd = cmd._replace(wz=wz)
        out, f, stage, why = self._dense_tail(cmd, note)
        if f == 1.0:
            # theta first must not take the steerage away: a boat that stops to turn drifts,
            # and one that turns slowly would never get under way
            vx = steerage(out.vx, recorded.vx, cfg)
            if vx != out.vx:
                out = out._replace(vx=vx)
                note("steerage", f"theta first slowed vx below the steerage: held at {vx:.3g}")
        return out, f, stage, why

    def _speed_through_water(self) -> float:
        """The boat's surge speed for the drift observer: the robot stage's model estimate
        where it has one (``BoatStage.estimate``), else the last speed sent."""
        estimate = getattr(self.robot, "estimate", None)
        if isinstance(estimate, tuple) and len(estimate) == 2:
            u = float(estimate[0])
            if math.isfinite(u):
                return u
        return self._sent.vx

    def _yaw_tau(self) -> float:
        """The measured yaw response τ̂ (s), at most ``YAW_PER_SURGE`` times the surge response
        measured beside it; NaN until both are measured."""
        tau, surge = self._yaw_response.value, self._surge_response.value
        if math.isfinite(tau) and math.isfinite(surge):
            return min(tau, YAW_PER_SURGE * surge)
        return math.nan

    @staticmethod
    def _boost(tau: float, cfg: BoatControlConfig) -> float:
        """b = min(τ̂/response_s, max_response_boost) for a yaw response τ̂ (:meth:`_yaw_tau`)
        measured clearly slower than configured (τ̂ > SLOW_RATIO·response_s), else 1."""
        if not _clearly_slower(tau, cfg):
            return 1.0
        return min(tau / max(cfg.response_s, 1e-3), cfg.max_response_boost)

    def _compensate(self, cmd: Planar, boost: float, tau: float) -> tuple[Planar, str]:
        """Speed up a slow yaw response τ (s) by its measured model: ωz = r̂ + b·(u − r̂) (u the law's
        yaw rate, r̂ the one the model predicts now for the commands sent): a first-order boat,
        ṙ = (ωz − r)/τ, then follows u as ṙ = b·(u − r)/τ, its time constant divided by b (while
        r̂ = r; the visual loop closes around the difference). The surge speed is not boosted:
        the along-track error homing measures on open water is too weak to close a faster speed
        loop (``docs/boat.md``)."""
        r_hat, _ = self._yaw_response.predicted(tau)
        wz = r_hat + boost * (cmd.wz - r_hat)
        if not math.isfinite(wz):
            return cmd, ""
        return cmd._replace(wz=wz), f"yaw response boost ×{boost:.2g}: ωz {cmd.wz:+.3g} → {wz:+.3g}"

    def _measure_response(self, inp: ArbiterInput) -> None:
        """Advance the boat's response models by this tick with the command sent over it and,
        after a fresh homing of the dense playback, learn from its heading and along-track
        errors (:mod:`snapnav.core.arbiter.response_estimate`)."""
        recorded = self._recorded if self._recorded is not None else Planar.zero()
        fresh = (
            inp.mode is ArbiterMode.DENSE
            and self._homing_age == 0.0
            and self._failure_age >= self._homing_age
        )
        error = self._error if fresh else None
        self._yaw_response.update(
            self._sent.wz, recorded.wz, self._dt, None if error is None else error.heading_rad,
            inp.stamp,
        )  # fmt: skip
        self._surge_response.update(
            self._sent.vx, recorded.vx, self._dt, None if error is None else error.along_m,
            inp.stamp,
        )  # fmt: skip

    def _dense_tail(self, cmd: Planar, note: Note) -> tuple[Planar, float, str, str]:
        """Theta first and the dense blind-driving bound, common to both dense laws."""
        s = self.config.safety
        cmd, reason = theta_first(cmd, self.config.theta_first)
        note("theta_first", reason)
        f = ramp_down(self._homing_age, s.dense_blind_s, s.stop_ramp_s)
        if f < 1.0:
            # stopping blind: never faster than the command sent last (the recorded command of
            # the next node may be a little faster; the ramp must only slow the robot down)
            sent = self._sent
            cmd = cmd._replace(vx=clip(cmd.vx, abs(sent.vx)), wz=clip(cmd.wz, abs(sent.wz)))
            return cmd, f, "dense_blind", f"no successful homing for {self._homing_age:.3g} s"
        return cmd, 1.0, "", ""

    def _send(
        self,
        cmd: Planar,
        dt_s: float,
        source: str,
        note: Note,
        notes: list[tuple[str, str]],
        obstacle: ObstacleStatus | None = None,
    ) -> ArbiterOutput:
        """The robot stage and the final safety check of values and limits."""
        lim = self.config.limits
        if not cmd.is_finite():  # cannot happen by construction; never send it if it does
            note("safety", "command not finite: zero")
            cmd, source = Planar.zero(), "stop"
        rc = self.robot.command(cmd.vx, cmd.wz, dt_s)
        note("robot", rc.reason)
        actuators = np.asarray(rc.actuators, dtype=np.float64).copy()
        vx, wz = float(rc.vx_mps), float(rc.wz_radps)
        if not (np.all(np.isfinite(actuators)) and math.isfinite(vx) and math.isfinite(wz)):
            note("safety", "robot model returned non-finite values: zero, model reset")
            self.robot.reset()
            actuators = np.zeros_like(actuators)
            vx, wz, source = 0.0, 0.0, "stop"
        vx_c, wz_c = clip(vx, lim.max_vx_mps), clip(wz, lim.max_wz_radps)
        if abs(vx_c - vx) > 1e-9 or abs(wz_c - wz) > 1e-9:
            note("safety", "robot model exceeded the limits: clipped")
        self._sent = Planar(vx_c + 0.0, 0.0, wz_c + 0.0)  # + 0.0 turns -0.0 into 0.0
        actuators = actuators + 0.0
        actuators.setflags(write=False)
        wanted = self._sent.to_twist()
        wanted.setflags(write=False)
        twist = wanted
        if isinstance(self.robot, BoatStage) and self.config.boat.twist_output == "thrust":
            tv, tw = self.robot.thrust_twist()
            if math.isfinite(tv) and math.isfinite(tw):
                twist = Planar(clip(tv, lim.max_vx_mps) + 0.0, 0.0,
                               clip(tw, lim.max_wz_radps) + 0.0).to_twist()  # fmt: skip
                twist.setflags(write=False)
        return ArbiterOutput(twist, actuators, source, tuple(notes), obstacle, wanted)
