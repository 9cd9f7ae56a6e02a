"""``Navigator``: the façade for one robot — homing, supervisor and arbiter wired for the loop.

One object per robot and camera. It holds no logic of its own beyond the wiring (the rules live
in :mod:`snapnav.core.supervisor` and :mod:`snapnav.core.arbiter`); per camera frame it describes
the image once, homes against what the supervisor asks for, steps the supervisor and the arbiter
and returns the command to send::

    nav = Navigator(camera, NavigatorConfig(variant="dense", robot="diff_drive"))
    nav.start_teach(path)                         # a TaughtPath, or a writable PathMap
    for frame, joystick in teach_drive:
        send(nav.teach_step(frame, joystick).command)
    nav.stop_teach()

    nav.start_repeat(path)                        # localizes on the first frame, then repeats
    while True:
        out = nav.step(frame)
        send(out.command)                         # ArbiterOutput: twist_robot and actuators
        if out.state in (SupervisorState.FINISHED, SupervisorState.LOST):
            break

A frame is a :class:`~snapnav.core.frame.Frame` (image, stamp, optional depth) or an already
described :class:`~snapnav.core.view.View` with its ``stamp`` set (from a describe pipeline or a
synthetic world).

Robustness at the boundary (never an exception for bad data in the loop):

- a frame whose stamp is not finite, repeats or goes back gets a **stop command** (zero twist and
  actuators, ``source == "stop"``) and a ``FRAME_REJECTED`` event; the supervisor and the arbiter
  do not see it, so their clocks stay monotonic;
- an image that ``describe`` rejects (:class:`~snapnav.errors.InputError`) becomes a failed homing
  this tick, with a ``DESCRIBE_FAILED`` event: the arbiter's safety stages decide the command
  (sparse: ramp to a stop; dense: feed-forward for a short while, then stop).

Obstacles: a :class:`~snapnav.core.frame.Frame`'s depth image goes to the arbiter's obstacle
stage (:mod:`snapnav.core.arbiter.safety`). While that stage holds a stop during a repeat the run
*pauses*: the supervisor is not stepped and its clock stands still (playback, lag, pause and
homing timeouts all wait), the arbiter ramps the command to zero, an operator command still
wins; ``NavigatorStep.obstacle_hold`` is True and ``OBSTACLE_STOP`` / ``OBSTACLE_CLEAR`` notes
mark the pause. When the corridor has been clear long enough the run resumes where it stopped.

Snapshot views come from the path map and are never recomputed; they are cached once read.

(Over 500 lines: the façade has four entry points — teach, localize, repeat, idle — each with its
boundary checks; the rules they call live in the supervisor, the arbiter and the localization
search.)
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from snapnav.core.arbiter import (
    Arbiter,
    ArbiterConfig,
    ArbiterInput,
    ArbiterMode,
    ArbiterOutput,
    RobotModel,
)
from snapnav.core.arbiter.robots import BoatParams, DiffDriveParams
from snapnav.core.arbiter.safety import ObstacleStatus, corridor_length
from snapnav.core.arbiter.tracking import path_error
from snapnav.core.camera import CameraModel
from snapnav.core.experiences import ExperienceConfig, Experiences
from snapnav.core.features import (
    detector_names,
    taught_downscale,
    thumbnail,
)
from snapnav.core.frame import Frame, as_rate
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.core.homing.result import FailureReason, HomingResult
from snapnav.core.localize import (
    LocalizationConfig,
    LocalizationResult,
    StartEvidence,
    filtered_scores,
    localize_places,
)
from snapnav.core.localize.place_index import PlaceIndex, PlaceIndexConfig
from snapnav.core.localize.search import (
    PLACE_INDEX_KEY,
    build_index,
    homing_curves,
    place_score,
    stored_index,
)
from snapnav.core.path import ROBOT_TYPES, VARIANTS, PathLike, RobotType, Variant
from snapnav.core.path_ahead import path_ahead
from snapnav.core.supervisor import (
    Drive,
    Event,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
    Target,
    TrackingRequest,
    Trigger,
)
from snapnav.core.taught_depth import (
    PathOdometry,
    TaughtDepthConfig,
    command_scale,
    triangulated_view,
)
from snapnav.core.view import View
from snapnav.errors import ConfigError, InputError, StateError

FloatArray = NDArray[np.float64]


class TeachStore(Protocol):
    """Where teaching writes nodes: a :class:`~snapnav.core.path.Path` or a writable ``PathMap``."""

    def append(
        self,
        view: View,
        stamp: float,
        command_twist: Any = ...,
        thumbnail: NDArray[np.uint8] | None = None,
    ) -> int: ...


@dataclass(frozen=True)
class NavigatorConfig:
    """Everything one :class:`Navigator` needs besides the camera.

    Attributes:
        variant: ``"dense"`` (every frame a node, recorded commands as feed-forward, thesis
            5.1.2/5.2.2) or ``"sparse"`` (few nodes, homing from node to node, 5.1.1/5.2.1).
        robot: ``"diff_drive"`` or ``"boat"``: the arbiter's last stage.
        homing: visual homing (:class:`snapnav.HomingConfig`).
        supervisor: thresholds of teach, repeat, localization and recovery.
        arbiter: the arbiter's stages.
        diff_drive, boat: the robot model's parameters (the one matching ``robot`` is used).
        thumbnail_px: (width, height) of the grey thumbnail stored with each taught node, for
            plots and for the place index's glance (None: none); the described view's own
            80×60 thumbnail when that is the size, else made from a :class:`Frame` image.
        localization: how the magnitude curve of a localization is computed: ``"exhaustive"``
            homes against every node in the range (thesis 5.3, the reference); ``"index"`` homes
            only against a shortlist from the bag-of-words
            :class:`~snapnav.core.localize.place_index.PlaceIndex` (the other nodes count as +∞);
            ``"auto"`` uses the index when the range has more than ``exhaustive_max_nodes`` nodes.
        place_index: the vocabulary, glance and shortlist options of the index.
        experiences: recording and homing to a path's experiences
            (:mod:`snapnav.core.experiences`).
        exhaustive_max_nodes: the ``"auto"`` switch-over (homing costs a few ms per node).
        max_stamp_jump_s: a frame more than this after the previous one is rejected as a clock
            jump (one stamp of 1e300, nanoseconds passed as seconds); if the next frame agrees
            with it (after it, within this horizon) the clock re-anchors there: the stamps the
            supervisor and arbiter see continue one frame interval after the last good one.
    """

    variant: Variant = "dense"
    robot: RobotType = "diff_drive"
    homing: HomingConfig = field(default_factory=HomingConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    arbiter: ArbiterConfig = field(default_factory=ArbiterConfig)
    diff_drive: DiffDriveParams = field(default_factory=DiffDriveParams)
    boat: BoatParams = field(default_factory=BoatParams)
    thumbnail_px: tuple[int, int] | None = (80, 60)
    localization: Literal["auto", "exhaustive", "index"] = "auto"
    place_index: PlaceIndexConfig = field(default_factory=PlaceIndexConfig)
    experiences: ExperienceConfig = field(default_factory=ExperienceConfig)
    exhaustive_max_nodes: int = 150
    max_stamp_jump_s: float = 3600.0
    taught_depth: TaughtDepthConfig = field(default_factory=TaughtDepthConfig)

    def __post_init__(self) -> None:
        if self.localization not in ("auto", "exhaustive", "index"):
            raise ConfigError(
                f"localization must be 'auto', 'exhaustive' or 'index', got {self.localization!r}"
            )
        if not self.max_stamp_jump_s > 0:
            raise ConfigError(f"max_stamp_jump_s must be > 0, got {self.max_stamp_jump_s}")
        if self.exhaustive_max_nodes < 0:
            raise ConfigError(f"exhaustive_max_nodes must be ≥ 0, got {self.exhaustive_max_nodes}")
        if self.variant not in VARIANTS:
            raise ConfigError(f"variant must be 'dense' or 'sparse', got {self.variant!r}")
        if self.robot not in ROBOT_TYPES:
            raise ConfigError(f"robot must be 'diff_drive' or 'boat', got {self.robot!r}")
        if self.thumbnail_px is not None:
            w, h = self.thumbnail_px
            if w < 1 or h < 1:
                raise ConfigError(f"thumbnail_px must be positive, got {self.thumbnail_px}")


@dataclass(frozen=True, eq=False)
class NavigatorStep:
    """What one frame produced.

    ``command`` is the :class:`~snapnav.core.arbiter.ArbiterOutput` to send (``twist_robot`` and
    ``actuators``). ``state`` and ``node_index`` are the supervisor's after this frame
    (``from_map`` False: an index into the recovery recording while reversing). ``homing`` is the
    homing result of this frame to its target (None if none was computed). ``events`` are the
    supervisor events of this frame (transitions and notes). ``localization`` is set on the frame
    a localization ran. ``stored_node`` (teach) is the index of the node stored at this frame.
    ``obstacle_hold``: the run is paused for an obstacle (the supervisor was not stepped).
    """

    stamp: float
    command: ArbiterOutput
    state: SupervisorState
    node_index: int | None
    homing: HomingResult | None
    events: tuple[Event, ...]
    drive: Drive = Drive.STOP
    from_map: bool = True
    localization: LocalizationResult | None = None
    stored_node: int | None = None
    obstacle_hold: bool = False

    @property
    def obstacle(self) -> ObstacleStatus | None:
        """The arbiter's obstacle status after this frame (None for a rejected frame)."""
        return self.command.obstacle


def _supervisor_config(config: NavigatorConfig) -> SupervisorConfig:
    """The supervisor's config with ``dense.playback = "auto"`` resolved: a ground robot gets
    the playback rate; so does a boat, with the rate bounded below by :data:`BOAT_MIN_RATE`
    (a drifting boat must not stop to wait for the reference: lag changes its speed, not
    whether it moves). A boat on the thesis's dense law (``arbiter.control.law = "thesis"``)
    keeps the thesis's hold-and-resume playback. ``sparse.passing = "auto"`` is resolved too:
    on for a boat on the boat law with ``arbiter.boat.sparse``, which then drives through the
    sparse nodes, off otherwise; and ``dense.align = "auto"``: on for a ground robot, off for a
    boat (its along-track translation is barely observed on open water)."""
    sup = config.supervisor
    if sup.dense.align == "auto":
        align: Literal["on", "off"] = "off" if config.robot == "boat" else "on"
        sup = dataclasses.replace(sup, dense=dataclasses.replace(sup.dense, align=align))
    boat_law = config.robot == "boat" and config.arbiter.control.law in ("auto", "boat")
    if sup.sparse.passing == "auto":
        on = boat_law and config.arbiter.boat.sparse
        sparse = dataclasses.replace(sup.sparse, passing="on" if on else "off")
        sup = dataclasses.replace(sup, sparse=sparse)
    if sup.dense.playback != "auto":
        return sup
    if config.robot != "boat":
        return dataclasses.replace(sup, dense=dataclasses.replace(sup.dense, playback="rate"))
    if config.arbiter.control.law == "thesis":
        return dataclasses.replace(sup, dense=dataclasses.replace(sup.dense, playback="pause"))
    dense = dataclasses.replace(
        sup.dense, playback="rate", min_rate=max(sup.dense.min_rate, BOAT_MIN_RATE)
    )
    return dataclasses.replace(sup, dense=dense)


def _gyro_rate(frame: Frame | View, given: Any, what: str) -> float | None:
    """The gyro's yaw rate of a step: ``given`` (checked, :func:`~snapnav.core.frame.as_rate`)
    or else the frame's own (``Frame.yaw_rate_radps``; a :class:`View` has none)."""
    rate = as_rate(given, what)
    if rate is None and isinstance(frame, Frame):
        rate = frame.yaw_rate_radps
    return rate


def _homing_config(config: NavigatorConfig) -> HomingConfig:
    """The homing config with its per-robot ``"auto"`` options resolved
    (:meth:`HomingConfig.for_robot`: CLAHE and the vote checking weak twists for a ground
    robot, neither for a boat)."""
    return config.homing.for_robot(config.robot)


#: The lowest playback rate of a boat's dense repeat (``dense.playback = "auto"``).
BOAT_MIN_RATE = 0.3


def _make_robot(config: NavigatorConfig) -> RobotModel:
    return config.boat.stage() if config.robot == "boat" else config.diff_drive.stage()


def _node_thumbnail(
    frame: Frame | View, view: View, size: tuple[int, int]
) -> NDArray[np.uint8] | None:
    """The thumbnail a taught node keeps: the view's own when it has this size (what the
    glance of a repeat frame is made from, so both are made alike), else one of the frame."""
    t = view.thumbnail
    if t is not None and t.shape == (size[1], size[0]):
        return t
    return thumbnail(frame.image, size) if isinstance(frame, Frame) else None


def _view_fault(view: View) -> str:
    """Why a View passed as a frame cannot be homed ("" if it can): homing needs finite keypoint
    positions and finite, positive depths (``describe`` never makes others)."""
    if not np.all(np.isfinite(view.uv)):
        return "View.uv holds keypoint positions that are not finite"
    depth = view.depth_m
    if not np.all(np.isfinite(depth) & (depth > 0.0)):
        return "View.depth_m holds depths that are not finite and positive"
    return ""


#: where a map stores its experiences' index (:meth:`Navigator.place_index`)
EXPERIENCE_INDEX_KEY = PLACE_INDEX_KEY + "/experiences"


def _experience_stamp(path: PathLike, index: PlaceIndex) -> bytes | None:
    """What a stored index of ``path``'s experiences must have been made from: the
    experiences' content (``experience_signature``, a ``PathMap``'s) and the place index's
    vocabulary; None where the path cannot say (then nothing is stored or read)."""
    signature = getattr(path, "experience_signature", None)
    if not callable(signature) or not callable(getattr(path, "read_derived", None)):
        return None
    sig = signature()
    if sig is None:
        return None
    return f"{sig}|{index.vocabulary_fingerprint()}".encode() + b"\0"


def _load_experiences(path: PathLike, index: PlaceIndex, stamp: bytes) -> bool:
    data = path.read_derived(EXPERIENCE_INDEX_KEY)  # type: ignore[attr-defined]
    if not isinstance(data, bytes) or not data.startswith(stamp):
        return False
    try:
        index.load_experiences(data[len(stamp) :])
    except InputError:
        return False  # damaged or foreign: made afresh from the views
    return True


def _store_experiences(path: PathLike, index: PlaceIndex, stamp: bytes) -> None:
    blob = index.experiences_bytes()
    store = getattr(path, "store_derived", None)
    if blob is None or not getattr(path, "writable", False) or not callable(store):
        return
    store(EXPERIENCE_INDEX_KEY, stamp + blob)


class _Observation(NamedTuple):
    """An observation of the belief spread over frames (:meth:`Navigator._track_step`)."""

    wanted: list[int]
    done: dict[int, HomingResult]
    view: View
    node: int


class Navigator:
    """Visual teach and repeat for one robot (DESIGN.md ``snapnav.Navigator``).

    ``camera`` is the camera model; ``config`` a :class:`NavigatorConfig`; ``robot_model``
    overrides the robot model that ``config.robot`` would choose (any
    :class:`~snapnav.core.arbiter.RobotModel`).
    """

    def __init__(
        self,
        camera: CameraModel,
        config: NavigatorConfig | None = None,
        *,
        robot_model: RobotModel | None = None,
    ) -> None:
        self.camera = camera
        self.config = config if config is not None else NavigatorConfig()
        self.homing = VisualHoming(camera, _homing_config(self.config))
        #: ``config.taught_depth`` with its per-robot defaults resolved, once
        self._depth_config = self.config.taught_depth.resolved(self.config.robot, camera.width)
        self.supervisor = Supervisor(self.config.variant, _supervisor_config(self.config))
        self.robot = robot_model if robot_model is not None else _make_robot(self.config)
        self.arbiter = Arbiter(self.config.arbiter, self.robot, camera)
        self._store: TeachStore | None = None
        self._path: PathLike | None = None
        self._views: dict[int, View] = {}
        self._target_views: dict[int, View] = {}  # snapshots with triangulated far depths
        self._odometry: PathOdometry | None = None  # the repeated path dead-reckoned
        #: an observation of the belief under way (nodes still to home, homings done, the view
        #: they are homed from and the played-back node when it was taken)
        self._tracking: _Observation | None = None
        self._experiences = Experiences(None)  # of the repeated path (none until a repeat)
        self._features_checked = False
        self._last_stamp = -math.inf
        self._offset = 0.0  # caller's stamp − internal stamp (changes when the clock re-anchors)
        self._jump_from: float | None = None  # the caller's stamp of a rejected jump
        self._last_dt = 0.1  # the last frame interval (for re-anchoring)
        self._clock_events: list[Event] = []
        self._pending: tuple[str, dict[str, Any]] | None = None  # a start waiting for a stamp
        self._thumbs: dict[float, NDArray[np.uint8]] = {}
        self._n_stored = 0
        self._index: PlaceIndex | None = None
        self._bare_config: tuple[PathLike, LocalizationConfig] | None = None
        self._drive = Drive.STOP  # what the supervisor asked for at the last frame
        self._sup_shift = 0.0  # internal stamp − the supervisor's (grows while paused)
        self._node: int | None = None  # the supervisor's node at the last frame
        self._held = False  # paused for an obstacle at the last frame
        self._held_since: float | None = None  # … since this stamp
        #: the robot's pose relative to a node (index, along, cross, stamp) from its last homing
        #: that showed it on its path (:meth:`_on_path`)
        self._node_error: tuple[int, float, float, float] | None = None

    # -- properties ----------------------------------------------------------------------------
    @property
    def state(self) -> SupervisorState:
        return self.supervisor.state

    @property
    def path(self) -> PathLike | None:
        """The path being repeated (None before :meth:`start_repeat`)."""
        return self._path

    @property
    def variant(self) -> Variant:
        return self.config.variant

    @property
    def recording_experience(self) -> str | None:
        """The experience this repeat records (``start_repeat(experience=…)``, or the automatic
        ``auto-N`` of ``config.experiences.auto`` on a writable path); None: none."""
        return self._experiences.recording

    # -- the boundary --------------------------------------------------------------------------
    def _stamp_of(self, frame: Frame | View) -> float:
        stamp = frame.stamp
        if stamp is None:
            raise InputError("a View passed as a frame must have its stamp set")
        return float(stamp)

    def _bad_stamp(self, stamp: float) -> str:
        if not math.isfinite(stamp):
            return f"stamp {stamp} is not finite"
        if stamp == self._last_stamp:
            return f"stamp {stamp} repeats the previous frame's"
        if stamp < self._last_stamp:
            return f"stamp {stamp} is {self._last_stamp - stamp:.3g} s before the previous frame's"
        return ""

    def _accept(self, raw: float) -> tuple[float, str]:
        """The internal stamp of a caller's stamp and why it is rejected ("" if it is not).

        Accepting moves the clock on. A stamp more than ``max_stamp_jump_s`` after the last one
        is rejected as a jump; when the next one agrees with it the clock re-anchors (see
        :class:`NavigatorConfig`) and a ``CLOCK_REANCHORED`` event says so.
        """
        stamp = raw - self._offset
        bad = self._bad_stamp(stamp)
        horizon = self.config.max_stamp_jump_s
        if bad == "" and math.isfinite(self._last_stamp) and stamp - self._last_stamp > horizon:
            jump = stamp - self._last_stamp
            if self._jump_from is not None and 0.0 < raw - self._jump_from <= horizon:
                self._offset += jump - self._last_dt
                stamp = raw - self._offset
                self._clock_events.append(
                    self.supervisor.note(
                        self._last_stamp, Trigger.CLOCK_REANCHORED,
                        f"the clock jumped {jump:.6g} s and stayed there: stamps continue "
                        f"{self._last_dt:.3g} s after the last good frame",
                    )
                )  # fmt: skip
            else:
                self._jump_from = raw
                return stamp, (
                    f"stamp {raw} is {jump:.6g} s after the previous frame's, more than "
                    f"max_stamp_jump_s = {horizon:g}: rejected as a clock jump (the clock "
                    "re-anchors if the next frame agrees with it)"
                )
        if bad == "":
            self._jump_from = None
            if math.isfinite(self._last_stamp):
                self._last_dt = min(max(stamp - self._last_stamp, 1e-3), 1.0)
            self._last_stamp = stamp
        return stamp, bad

    def _take_clock_events(self) -> list[Event]:
        events, self._clock_events = self._clock_events, []
        return events

    def _stop_output(self, reason: str) -> ArbiterOutput:
        n = len(self.robot.actuator_names)
        twist, act = np.zeros(6), np.zeros(n)
        twist.setflags(write=False)
        act.setflags(write=False)
        return ArbiterOutput(twist, act, "stop", (("navigator", reason),))

    def _rejected(self, stamp: float, reason: str) -> NavigatorStep:
        note_stamp = self._last_stamp if math.isfinite(self._last_stamp) else 0.0
        event = self.supervisor.note(note_stamp, Trigger.FRAME_REJECTED, reason)
        return NavigatorStep(
            stamp=stamp,
            command=self._stop_output(f"frame rejected: {reason}"),
            state=self.state,
            node_index=None,
            homing=None,
            events=(event,),
        )

    def _describe(self, frame: Frame | View, stamp: float) -> tuple[View | None, str]:
        if isinstance(frame, View):
            return (frame, "") if (why := _view_fault(frame)) == "" else (None, why)
        if self._path is not None and not self._features_checked:
            self._check_features(self._path)
        try:
            return self.homing.describe(frame.image, frame.depth, stamp, frame.heading_rad), ""
        except InputError as exc:
            return None, str(exc)

    def _begin_pending(self, stamp: float) -> tuple[Event, ...]:
        if self._pending is None:
            return ()
        kind, kw = self._pending
        self._pending = None
        if kind == "teach":
            return self.supervisor.start_teach(stamp)
        return self.supervisor.start_repeat(stamp, **kw)

    # -- teach (thesis 5.1) --------------------------------------------------------------------
    def start_teach(self, store: TeachStore, stamp: float | None = None) -> tuple[Event, ...]:
        """Teach into ``store`` (a :class:`~snapnav.core.path.Path` or a writable ``PathMap``).

        The supervisor starts at ``stamp`` or, if None, at the first frame's stamp.
        """
        if not callable(getattr(store, "append", None)):
            raise InputError("the teach store must have append(view, stamp, command_twist, …)")
        if self._pending is not None:
            raise StateError(f"start_{self._pending[0]}() was already called; call stop() first")
        self.arbiter.reset()
        self._store, self._path, self._views, self._thumbs, self._n_stored = store, None, {}, {}, 0
        self._target_views = {}
        self._last_stamp = -math.inf
        self._offset, self._jump_from = 0.0, None
        if stamp is None:
            if self.state not in (SupervisorState.IDLE, SupervisorState.FINISHED,
                                  SupervisorState.LOST):  # fmt: skip
                raise StateError(f"start_teach() is not allowed in state {self.state.name}")
            self._pending = ("teach", {})
            return ()
        return self.supervisor.start_teach(stamp)

    def teach_step(
        self, frame: Frame | View, operator_twist: Any, yaw_rate_radps: float | None = None
    ) -> NavigatorStep:
        """One teach frame: the operator's command goes through the arbiter (TEACH mode) and the
        frame is stored as a node when the teach rule says so, with the command sent. A gyro's
        yaw rate (``Frame.yaw_rate_radps``, or ``yaw_rate_radps`` for a :class:`View`) closes
        a boat's yaw-rate loop while teaching too, so that the recorded commands are the rates
        the boat turned at (:class:`~snapnav.core.arbiter.robots.BoatStage`)."""
        stamp, bad = self._accept(self._stamp_of(frame))
        if bad != "":
            return self._rejected(stamp, bad)
        events = [*self._take_clock_events(), *self._begin_pending(stamp)]
        if self.state is not SupervisorState.TEACHING or self._store is None:
            raise StateError(f"teach_step() needs start_teach() first (state {self.state.name})")
        depth = frame.depth if isinstance(frame, Frame) else None
        rate = _gyro_rate(frame, yaw_rate_radps, "Navigator.teach_step yaw_rate_radps")
        command = self.arbiter.step(
            ArbiterInput(
                stamp,
                ArbiterMode.TEACH,
                operator_twist=operator_twist,
                depth_m=depth,
                yaw_rate_radps=rate,
            )
        )  # ArbiterInput checks the shape; NaN/inf values are data the arbiter ignores
        view, why = self._describe(frame, stamp)
        homing: HomingResult | None = None
        stored: int | None = None
        if view is None:
            events.append(self.supervisor.note(stamp, Trigger.DESCRIBE_FAILED, why))
        else:
            if self.config.thumbnail_px is not None:
                thumb = _node_thumbnail(frame, view, self.config.thumbnail_px)
                if thumb is not None:
                    self._thumbs = {t: v for t, v in self._thumbs.items() if t >= stamp - 1.0}
                    self._thumbs[stamp] = thumb
            ref = self.supervisor.teach_reference
            if ref is not None:
                homing = self.homing.home(view, ref)
            ts = self.supervisor.teach(stamp, view, command.wanted, homing)
            events.extend(ts.events)
            if ts.store is not None:
                stored = self._append(ts.store.view, ts.store.stamp, ts.store.command_twist)
        return NavigatorStep(
            stamp=stamp,
            command=command,
            state=self.state,
            node_index=stored,
            homing=homing,
            events=tuple(events),
            drive=Drive.TEACH,
            stored_node=stored,
        )

    def _store_index(self, store: Any) -> None:
        """Store the place index in a map that can keep it (a ``PathMap``), when localization
        on a map this large would use it: the map then opens ready to localize."""
        keep = getattr(store, "store_derived", None)
        n = len(store) if hasattr(store, "__len__") else 0
        if not callable(keep) or self.config.localization == "exhaustive" or n == 0:
            return
        if self.config.localization == "auto" and n <= self.config.exhaustive_max_nodes:
            return
        try:
            index = build_index(store, self.config.place_index)
        except InputError:
            return  # no features anywhere: nothing to index
        keep(PLACE_INDEX_KEY, index.to_bytes())

    def _append(self, view: View, stamp: float, command: FloatArray) -> int:
        assert self._store is not None
        index = self._store.append(view, stamp, command, self._thumbs.get(stamp))
        self._n_stored += 1
        return int(index)

    def stop_teach(self, stamp: float | None = None) -> int:
        """End teaching (sparse may store a final node); returns the number of nodes stored."""
        if self._pending is not None and self._pending[0] == "teach":
            self._pending = None
            return 0
        at = stamp if stamp is not None else self._last_stamp
        ts = self.supervisor.stop_teach(at if math.isfinite(at) else 0.0)
        if ts.store is not None:
            self._append(ts.store.view, ts.store.stamp, ts.store.command_twist)
        n = self._n_stored
        self._store_index(self._store)
        self._store, self._thumbs = None, {}
        return n

    def _adopt_features(self, path: PathLike) -> None:
        """Describe the repeat's frames with the detector the path was taught with.

        Only descriptors of the same detector can match the snapshots', so a path taught with
        another registered detector than this navigator's (an older map taught with ``brisk``
        before the default became ``fast_brisk``, or a map from another configuration) is
        repeated with the path's detector and its parameters from the map's metadata; a
        :class:`UserWarning` says so. A detector not registered here is left to
        :meth:`_check_features`.
        """
        taught = self._node_view(0).feature_type
        mine = self.homing.config.features
        if taught == mine.type or taught not in detector_names():
            return
        meta: Any = getattr(path, "metadata", None)
        same = meta is not None and getattr(meta, "feature_type", None) == taught
        params = dict(meta.feature_params) if same else {}
        features = dataclasses.replace(mine, type=taught, params=params)
        self.homing = VisualHoming(
            self.camera, dataclasses.replace(self.homing.config, features=features)
        )
        warnings.warn(
            f"the path was taught with {taught!r} features; repeating it with {taught!r} "
            f"(params {params}) instead of the configured {mine.type!r}",
            stacklevel=3,
        )

    def _check_features(self, path: PathLike) -> None:
        """Frames described here must match the path's snapshots: the same detector (a path
        of views from a detector not registered here was described elsewhere: not checked)."""
        taught = self._node_view(0).feature_type
        mine = self.homing.config.features.type
        self._features_checked = True
        if taught != mine and taught in detector_names():
            raise ConfigError(
                f"the path was taught with {taught!r} features but this navigator describes "
                f"frames with {mine!r}; set homing.features.type to {taught!r} to repeat it, "
                f"or teach it again"
            )
        taught_d = taught_downscale(self._node_view(0), self.homing.detector)
        mine_d = getattr(self.homing.detector, "downscale", 1)
        if taught_d is not None and taught_d != mine_d:
            warnings.warn(
                f"the path's snapshots were described on the image reduced by {taught_d} "
                f"(their keypoint sizes say so), this navigator's frames are reduced by "
                f"{mine_d}: fewer features will match; set the feature param downscale to "
                f"{taught_d}",
                stacklevel=3,
            )

    # -- localize (thesis 5.3) -----------------------------------------------------------------
    def _node_view(self, index: int) -> View:
        view = self._views.get(index)
        if view is None:
            assert self._path is not None
            view = self._path.view(index)
            self._views[index] = view
        return view

    def _ahead(
        self, drive: Drive, node: int | None, homing: HomingResult | None = None
    ) -> FloatArray | None:
        """The taught path ahead of ``node`` (:mod:`snapnav.core.path_ahead`) in the robot's
        frame while the playback drives the dense path forward, for the obstacle stage's
        corridor; None otherwise (the corridor then follows the command sent).

        The path is dead-reckoned in the node's frame; a good ``homing`` to the node places the
        node in the robot's frame — to first order its pose there is the homing velocity over
        the gain, (vx, vy, ωz)/λ (eq. 4.6: ν = λ·e), clipped to ± 0.5 m and ± 0.5 rad — and the
        corridor runs from the robot to the node and on along the path. A robot that has
        drifted off the path towards a wall then sees the wall beside its corridor, not across
        it, as the teacher did.
        """
        if drive is not Drive.DENSE or node is None or not self.arbiter.config.obstacle.enabled:
            return None
        poses = self._path_odometry().poses
        cfg = self.arbiter.config
        length = cfg.obstacle.front_m + corridor_length(cfg.obstacle, cfg.limits) + 0.5
        if not 0 <= node < poses.shape[0]:
            return None
        ahead = path_ahead(poses, node, length)
        if ahead is None or homing is None or not homing.ok or not homing.gain > 0:
            return ahead
        q = np.asarray(homing.twist_robot, dtype=np.float64) / homing.gain
        dx, dy = (float(np.clip(v, -0.5, 0.5)) for v in q[:2])
        dth = float(np.clip(q[5], -0.5, 0.5))
        if not all(math.isfinite(v) for v in (dx, dy, dth)):
            return ahead
        c, s = math.cos(dth), math.sin(dth)
        moved = ahead @ np.array([[c, s], [-s, c]]) + (dx, dy)
        return np.vstack(([0.0, 0.0], moved)) if math.hypot(dx, dy) > 1e-3 else moved

    def _target_view(self, index: int) -> View:
        """Node ``index``'s view with depths triangulated for its unmeasured keypoints
        (:mod:`snapnav.core.taught_depth`), computed once per node; the plain view when the
        option is off, for a boat unless ``taught_depth.boat`` and for a sparse path unless
        ``taught_depth.sparse``."""
        view = self._target_views.get(index)
        if view is None:
            cfg = self._depth_config
            if (
                not cfg.enabled
                or (self.config.robot == "boat" and not cfg.boat)
                or (self.config.variant == "sparse" and not cfg.sparse)
            ):
                return self._node_view(index)
            assert self._path is not None
            odometry = self._path_odometry()
            view = triangulated_view(
                self.camera, self._path, index, self._node_view, cfg, odometry
            ).view
            self._target_views[index] = view
        return view

    def _path_odometry(self) -> PathOdometry:
        """The repeated path's nodes dead-reckoned from the recorded commands, once per
        repeat (:class:`~snapnav.core.taught_depth.PathOdometry`)."""
        if self._odometry is None:
            odometry = PathOdometry.of(*self.supervisor.taught_motion)
            cfg = self._depth_config
            if cfg.calibrate_scale:
                odometry = odometry.scaled(
                    command_scale(self.camera, odometry, self._node_view, cfg)
                )
            self._odometry = odometry
        return self._odometry

    def place_index(self, path: PathLike | None = None) -> PlaceIndex:
        """The bag-of-words index of ``path`` (default: the current one), built on first use.

        A map that stores its index (written by :meth:`stop_teach` into a ``PathMap``) loads it
        in well under a second; otherwise building reads every node's view once (seconds on a
        10,000-node map): call this before driving to keep that time out of the first
        localization. While repeating a path with experiences, their views rank their nodes in
        the shortlist as well (read once per repeat).
        """
        if path is not None and path is not self._path:
            self._path, self._views, self._index = path, {}, None
            self._target_views = {}
        if self._path is None:
            raise StateError("place_index() needs a path: pass one or call start_repeat() first")
        if self._index is None:
            self._index = stored_index(self._path, self.config.place_index)
        if self._index is None:
            self._index = build_index(self._path, self.config.place_index)
        exp = self._experiences
        key = exp.key if exp.path is self._path else None
        if self._index.experience_key != key:
            # the repeated path's experiences rank their nodes too: their index stored in the
            # map when it is there and current, else made from the views (read once) and stored
            # where the map is writable
            stamp = _experience_stamp(self._path, self._index) if key is not None else None
            if not (stamp is not None and _load_experiences(self._path, self._index, stamp)):
                nodes, views = exp.all_views(len(self._path)) if key is not None else ([], [])
                self._index.attach_experiences(views, nodes)
                if stamp is not None:
                    _store_experiences(self._path, self._index, stamp)
            self._index.experience_key = key
        return self._index

    def _uses_index(self, n: int) -> bool:
        mode = self.config.localization
        return mode == "index" or (mode == "auto" and n > self.config.exhaustive_max_nodes)

    def _curves(
        self,
        view: View,
        first: int,
        stop: int,
        config: LocalizationConfig,
        include: Sequence[int] = (),
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Homing magnitudes, place scores and forward components (vₓ of each homing's twist,
        NaN where none) of ``view`` to nodes ``first..stop-1``
        (:func:`~snapnav.core.localize.search.homing_curves`), ``include`` homed in any case."""
        index = self.place_index if self._uses_index(stop - first) else None
        alternatives = self._experiences.views if self._experiences.localizing else None
        results: dict[int, HomingResult] = {}
        mags, scores = homing_curves(
            self.homing, view, self._node_view, first, stop, config, index, results,
            include=include, alternatives=alternatives,
        )  # fmt: skip
        forward = np.full(stop - first, math.nan)
        for i, r in results.items():
            if r.ok:
                forward[i - first] = float(r.twist_robot[0])
        return mags, scores, forward

    def _bare_localization_config(self, path: PathLike) -> LocalizationConfig:
        """The supervisor's localization options for ``path`` (its node spacing read once per
        path)."""
        if self._bare_config is None or self._bare_config[0] is not path:
            self._bare_config = (path, self.supervisor.localization_config_for(path))
        return self._bare_config[1]

    def localize(self, frame: Frame | View, path: PathLike | None = None) -> LocalizationResult:
        """Where on ``path`` (default: the path being repeated) the frame was taken, from this
        one frame: homing to every node, places ranked by verified inliers and aligned by the
        magnitude (:func:`~snapnav.core.localize.curve.localize_places`, thesis 5.3, 8.1), with
        the ``confidence`` and ``posterior`` of a belief without prior. Changes no state. An
        image that cannot be described gives a failed localization."""
        if path is not None and path is not self._path:
            self._path, self._views, self._index = path, {}, None
            self._target_views = {}
        if self._path is None:
            raise StateError("localize() needs a path: pass one or call start_repeat() first")
        stamp = self._stamp_of(frame)
        view, why = self._describe(frame, stamp)
        cfg = self._bare_localization_config(self._path)
        n = len(self._path)
        if view is None:
            nothing = np.full(n, math.inf)
            result = localize_places(nothing, np.full(n, math.nan), cfg)
            return dataclasses.replace(result, ok=False, best=None, reason=f"bad image: {why}")
        mags, scores, forward = self._curves(view, 0, n, cfg)
        result = localize_places(mags, scores, cfg, forward=forward)
        if not result.ok:
            return result
        evidence = StartEvidence(n, self.supervisor.belief_config)
        evidence.add(filtered_scores(result, cfg), result.filtered)
        belief = evidence.belief()
        return dataclasses.replace(result, confidence=belief.confidence, posterior=belief.p)

    def _track_step(
        self, view: View, stamp: float, dt: float, target: Target | None, homing: HomingResult
    ) -> None:
        """The belief's observation (:meth:`Supervisor.tracking_request`), spread over frames:
        this frame homes at most max(1, min(``track_homings_per_frame``,
        ⌊``track_homings_per_s``·Δt⌋)) of the observation's nodes. Every homing of one
        observation is from the view of the frame that began it, so its scores and magnitudes
        compare one moment; they go to :meth:`Supervisor.observe` once all are done (at the
        frame that finishes them), moved on by the playback's progress since that view."""
        sup = self.supervisor
        if sup.state not in (SupervisorState.REPEATING, SupervisorState.PAUSED):
            self._tracking = None
            return
        if self._tracking is None:
            request = sup.tracking_request(stamp)
            if request is None:
                return
            wanted0, done0 = self._track_plan(view, request, target, homing)
            self._tracking = _Observation(wanted0, done0, view, request.node)
        wanted, done, seen, seen_at = self._tracking
        bc = sup.belief_config
        cap = bc.track_homings_per_frame
        if math.isfinite(dt) and dt > 0:
            budget = max(1, min(cap, int(bc.track_homings_per_s * dt + 1e-9)))
        else:
            budget = cap
        for i in wanted[:budget]:
            done[i] = self.homing.home(seen, self._node_view(i))
        del wanted[:budget]
        if wanted:
            return
        self._tracking = None
        sup.observe(
            stamp, list(done), [place_score(h) for h in done.values()],
            [h.magnitude for h in done.values()], seen_at=seen_at,
        )  # fmt: skip

    def _track_plan(
        self, view: View, request: TrackingRequest, target: Target | None, homing: HomingResult
    ) -> tuple[list[int], dict[int, HomingResult]]:
        """The nodes an observation homes to (the tracked nodes and, when the index is in use,
        the best few of its shortlist) and the homings already done (the target's)."""
        assert self._path is not None
        done: dict[int, HomingResult] = {}
        if target is not None and target.from_map:
            done[target.index] = homing
        wanted = [int(i) for i in request.nodes]
        n = len(self._path)
        if request.shortlist > 0 and self._uses_index(n) and view.n:
            wanted += self.place_index().shortlist(view, request.shortlist).nodes.tolist()
        return [i for i in dict.fromkeys(wanted) if i not in done], done

    # -- repeat (thesis 5.2) -------------------------------------------------------------------
    def start_repeat(
        self,
        path: PathLike,
        localize: bool = True,
        *,
        stamp: float | None = None,
        start_index: int = 0,
        experience: str | None = None,
    ) -> tuple[Event, ...]:
        """Repeat ``path``: localize on the first frame (``localize``) or start at
        ``start_index``. The supervisor starts at ``stamp`` or, if None, at the first frame.

        A path with experiences (:mod:`snapnav.core.experiences`) is homed to whichever of a
        node's views matches best. ``experience`` (a name) records this run as that
        experience of the path: the frame closest to each node is added to it (the path must
        be writable: a ``TaughtPath`` or a ``PathMap`` opened with ``resume``). Without a name,
        ``config.experiences.auto`` records the nodes the map serves only weakly as a new
        experience ``auto-N`` when the path is writable (:attr:`recording_experience`)."""
        if len(path) == 0:
            raise InputError("cannot repeat a path with no nodes")
        experiences = Experiences(
            path, experience, self.config.experiences, self.homing.config.magnitude_length_m
        )
        if self._pending is not None:
            raise StateError(f"start_{self._pending[0]}() was already called; call stop() first")
        if self.state not in (SupervisorState.IDLE, SupervisorState.FINISHED,
                              SupervisorState.LOST):  # fmt: skip
            raise StateError(f"start_repeat() is not allowed in state {self.state.name}")
        if path is not self._path:
            self._views, self._index, self._target_views = {}, None, {}
        self._odometry = None
        self._experiences.flush()
        self._path, self._store = path, None
        self._experiences = experiences
        self._features_checked = False
        self._tracking = None
        self._adopt_features(path)
        self.arbiter.reset()
        self._last_stamp = -math.inf
        self._offset, self._jump_from = 0.0, None
        self._sup_shift, self._held, self._held_since = 0.0, False, None
        self._node_error = None
        kw = {"path": path, "localize": localize, "start_index": start_index}
        if stamp is None:
            self._pending = ("repeat", kw)
            return ()
        self._pending = None
        return self.supervisor.start_repeat(stamp, path, localize=localize, start_index=start_index)

    def step(
        self,
        frame: Frame | View,
        operator_twist: Any | None = None,
        yaw_rate_radps: float | None = None,
    ) -> NavigatorStep:
        """One repeat frame in, the command to send out (see the module docstring).
        ``yaw_rate_radps``: a gyro's yaw rate at the frame (rad/s) when ``frame`` is a
        :class:`View` (a :class:`Frame` carries its own, ``Frame.yaw_rate_radps``); a boat
        closes its yaw-rate loop on it (:class:`~snapnav.core.arbiter.robots.BoatStage`)."""
        previous = self._last_stamp
        stamp, bad = self._accept(self._stamp_of(frame))
        if bad != "":
            return self._rejected(stamp, bad)
        events = [*self._take_clock_events(), *self._begin_pending(stamp)]
        sup = self.supervisor
        if sup.state is SupervisorState.TEACHING:
            raise StateError("step() is for repeat; use teach_step() while teaching")
        depth = frame.depth if isinstance(frame, Frame) else None
        rate = _gyro_rate(frame, yaw_rate_radps, "Navigator.step yaw_rate_radps")  # for a boat
        if sup.state.moving and self.arbiter.obstacle.status.stopped:
            if math.isfinite(previous):
                self._sup_shift += stamp - previous  # the supervisor's clock stands still
            self._end_if_blocked(stamp, events)
            return self._obstacle_step(stamp, depth, operator_twist, events, rate)
        sstamp = stamp - self._sup_shift  # the supervisor's clock
        view, why = self._describe(frame, stamp)
        if view is None:
            events.append(sup.note(sstamp, Trigger.DESCRIBE_FAILED, why))
        homing: HomingResult | None = None
        localization: LocalizationResult | None = None
        request = sup.localization_request(sstamp)
        if request is not None and view is not None:
            self._tracking = None  # a localization supersedes an observation under way
            mags, scores, forward = self._curves(
                view, request.first, request.stop, request.config, request.include
            )
            localization = localize_places(
                mags, scores, request.config, first_index=request.first, forward=forward
            )
            sstep = sup.feed_localization(sstamp, localization)
            localization = sstep.localization
        else:
            target = sup.target(sstamp)
            if target is not None:
                if view is None:
                    homing = HomingResult.failure(
                        FailureReason.TOO_FEW_FEATURES, f"image not usable: {why}"
                    )
                else:
                    tview = (
                        target.view if target.view is not None else self._target_view(target.index)
                    )
                    homing = self.homing.home(view, tview)
                    if target.view is None:
                        homing = self._experiences.best(
                            lambda v: self.homing.home(view, v), target.index, homing
                        )
                    self._track_step(view, sstamp, stamp - previous, target, homing)
                    if self._on_path(homing) and target.from_map:
                        e = path_error(*homing.pose_error())
                        self._node_error = (target.index, e.along_m, e.cross_m, stamp)
            record_ref = sup.record_reference
            record_homing = (
                self.homing.home(view, record_ref)
                if (record_ref is not None and view is not None)
                else None
            )
            sstep = sup.update(sstamp, homing, view, record_homing)
            self._experiences.observe(
                sup.state is SupervisorState.REPEATING and target is not None,
                None if target is None else target.index, view, homing,
            )  # fmt: skip
        events.extend(sstep.events)
        command = self.arbiter.step(
            ArbiterInput(
                stamp,
                ArbiterMode[sstep.drive.name],
                homing=homing,
                recorded_twist=sstep.recorded_twist,
                operator_twist=operator_twist,  # shape checked there; NaN/inf ignored
                node_changed=sstep.node_changed,
                reference_lead_m=sstep.reference_lead_m,
                depth_m=depth,
                path_ahead=self._ahead(sstep.drive, sstep.node_index, homing),
                yaw_rate_radps=rate,
            )
        )
        events.extend(sup.commanded(sstamp, command.wanted))
        sup.set_surge_lead(self.arbiter.surge_lead_s)  # 0 unless a slow boat was measured
        if self._sup_shift:
            events = [dataclasses.replace(e, stamp=e.stamp + self._sup_shift) for e in events]
        self._drive, self._node = sstep.drive, sstep.node_index
        events.extend(self._obstacle_events(stamp, command))
        return NavigatorStep(
            stamp=stamp,
            command=command,
            state=sup.state,
            node_index=sstep.node_index,
            homing=homing,
            events=tuple(events),
            drive=sstep.drive,
            from_map=sstep.from_map,
            localization=localization,
            obstacle_hold=self._held,
        )

    def _on_path(self, homing: HomingResult) -> bool:
        """Whether a homing shows the robot on its path: it recognises its place (place score
        ≥ ``belief.check_min_score``; a person filling the view makes one that does not) and
        puts the robot near its node (magnitude ≤ ``dense.pause_magnitude``, below which the
        playback does not wait for the robot)."""
        sup = self.supervisor
        return bool(
            homing.ok
            and place_score(homing) >= sup.belief_config.check_min_score
            and homing.magnitude <= sup.config.dense.pause_magnitude
        )

    def _remaining_m(self, held_since: float) -> float:
        """How far the robot is from the end of a dense path (m); +inf when not known.

        From the robot's pose relative to node j of its last homing that showed it on its path
        (:meth:`_on_path`; along a, cross d: :func:`~snapnav.core.arbiter.tracking.path_error`),
        no older than ``lost_after_s`` when the hold began: the straight distance to the end as
        if the path ran on straight from j, √(max(0, L_j − a)² + d²), L_j = arc_end − arc_j of
        the recorded driving (``PathOdometry.arc``). Without such a homing the robot's place is
        not known well enough to end its run (+inf): measured from the played-back node, a boat
        lagging 1.7 m behind its playback was taken to be at the end."""
        path, e = self._path, self._node_error
        if self._drive is not Drive.DENSE or path is None or e is None:
            return math.inf
        j, along, cross, seen = e
        arc = self._path_odometry().arc
        if not 0 <= j < arc.shape[0] or held_since - seen > self.supervisor.config.lost_after_s:
            return math.inf
        return float(math.hypot(max(0.0, float(arc[-1] - arc[j]) - along), cross))

    def _end_if_blocked(self, stamp: float, events: list[Event]) -> None:
        """End a dense repeat held for an obstacle *beyond the end* of the path — no nearer than
        the robot is from the end (:meth:`_remaining_m`) — once the hold has lasted
        ``dense.pause_timeout_s`` (:meth:`Supervisor.end_run`: FINISHED where the robot
        stands). A person who steps away within that time lets the run resume and finish on the
        last node; a wall just beyond the end of a path taught up to it, inside the stopping
        corridor that runs on past the last node, never does, and held the run REPEATING until
        its time ran out (``bench/generalize.py``, a corridor taught at 0.8 m/s: 3 of 5
        repeats)."""
        sup, status = self.supervisor, self.arbiter.obstacle.status
        since = self._held_since
        if since is None or sup.state is not SupervisorState.REPEATING:
            return
        held_s = stamp - since
        if status.zone != "stop" or not math.isfinite(status.distance_m):
            return  # blind, or a stop for no obstacle seen: wait as before
        if held_s < sup.config.dense.pause_timeout_s:
            return
        left = self._remaining_m(since)
        if not status.distance_m >= left:
            return
        reason = (
            f"held {held_s:.1f} s for an obstacle {status.distance_m:.2f} m ahead, beyond the "
            f"path's end (the end {left:.2f} m away): ending the repeat here"
        )
        ended = sup.end_run(stamp - self._sup_shift, reason)
        events.extend(dataclasses.replace(e, stamp=stamp) for e in ended)

    def _obstacle_step(
        self,
        stamp: float,
        depth: Any,
        operator_twist: Any,
        events: list[Event],
        yaw_rate: float | None = None,
    ) -> NavigatorStep:
        """A frame of a run paused for an obstacle: the arbiter alone, in the last frame's mode,
        without homing (the command ramps to zero); the supervisor waits."""
        command = self.arbiter.step(
            ArbiterInput(
                stamp, ArbiterMode[self._drive.name], operator_twist=operator_twist,
                depth_m=depth, path_ahead=self._ahead(self._drive, self._node),
                yaw_rate_radps=yaw_rate,
            )
        )  # fmt: skip
        events.extend(self._obstacle_events(stamp, command))
        return NavigatorStep(
            stamp=stamp, command=command, state=self.state, node_index=self._node, homing=None,
            events=tuple(events), drive=self._drive, obstacle_hold=self._held,
        )  # fmt: skip

    def _obstacle_events(self, stamp: float, command: ArbiterOutput) -> list[Event]:
        """``OBSTACLE_STOP`` / ``OBSTACLE_CLEAR`` notes when the pause begins or ends."""
        status = command.obstacle
        held = status is not None and status.stopped and self.supervisor.state.moving
        if held == self._held:
            return []
        if not self.supervisor.state.moving:  # the run ended while held: nothing resumes
            self._held, self._held_since = False, None
            return []
        self._held = held
        self._held_since = stamp if held else None
        sstamp = stamp - self._sup_shift
        if held:
            assert status is not None
            note = self.supervisor.note(sstamp, Trigger.OBSTACLE_STOP, status.reason, self._node)
        else:
            note = self.supervisor.note(
                sstamp, Trigger.OBSTACLE_CLEAR, "the corridor ahead is clear: resuming", self._node
            )
        return [dataclasses.replace(note, stamp=stamp)]

    def idle(self, stamp: float, operator_twist: Any | None = None) -> NavigatorStep:
        """A control tick without a new camera frame (the camera stalled or its driver died).

        The arbiter runs in the mode of the last frame with no new homing result, so its
        watchdog does what it is for: sparse ramps to zero within ``watchdog_s`` of the last
        successful homing, dense keeps the recorded feed-forward for ``dense_blind_s`` and
        then ramps to zero; an operator command still wins at once. The supervisor is not
        stepped (it has nothing to see). A stamp that is not after the last one gets a stop.
        """
        stamp, bad = self._accept(float(stamp))
        if bad != "":
            return self._rejected(stamp, bad)
        clock_events = tuple(self._take_clock_events())
        operator = None
        if operator_twist is not None:
            op = np.asarray(operator_twist, dtype=np.float64)
            operator = op if op.shape == (6,) and np.all(np.isfinite(op)) else None
        teaching = self.state is SupervisorState.TEACHING
        mode = ArbiterMode.TEACH if teaching else ArbiterMode[self._drive.name]
        command = self.arbiter.step(ArbiterInput(stamp, mode, operator_twist=operator))
        return NavigatorStep(
            stamp=stamp,
            command=command,
            state=self.state,
            node_index=None,
            homing=None,
            events=clock_events,
            drive=Drive.TEACH if teaching else self._drive,
        )

    def stop(self, reason: str = "stopped by the caller") -> tuple[Event, ...]:
        """Abandon teaching or repeating: back to IDLE (the next command should be a stop).
        An experience being recorded keeps what it recorded so far."""
        self._experiences.flush()
        self._pending = None
        self._store = None
        at = self._last_stamp if math.isfinite(self._last_stamp) else 0.0
        return self.supervisor.reset(at, reason)
