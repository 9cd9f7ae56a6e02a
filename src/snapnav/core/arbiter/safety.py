"""The obstacle stage: stop for what stands in the way, seen by the depth camera (pure).

Two halves, both without I/O or clocks (time steps are passed in):

1. **Perception** — :class:`DepthScanner` turns one depth image into a :class:`DepthScan`: the
   nearest cluster of points inside the corridor the robot is about to sweep, and whether the
   camera can see that corridor at all.
2. **Control** — :class:`ObstacleStage` turns the scans into a speed bound on the autonomous
   command, latches a stop (the run pauses) and releases it when the corridor has been clear for
   a while.

Frames (docs/conventions.md): robot R is x forward, y left, z up, its origin on the floor at the
axle centre; a depth pixel (u, v) with depth Z is the camera point
``p_C = Z·((u − cx)/fx, (v − cy)/fy, 1)`` and the robot point ``p_R = A_RC·p_C + r_RC``. The floor
is z_R = 0, so the camera's height and pitch (both in ``T_robot_camera``) remove it: points with
``z_R < floor_band_m`` are floor, points with ``z_R > robot_height_m`` pass overhead.

**The corridor** follows the arc of the command sent last, curvature κ = ωz/vx. For κ = 0 a
point's arc length is ``s = x`` and its lateral offset ``e = y``; otherwise, with the centre of
the turn at (0, R), R = 1/κ::

    r = √(x² + (y − R)²)      e = sgn(R)·(|R| − r)      φ = atan2(x, −sgn(R)·(y − R)) mod 2π
    s = |R|·φ

**Along the taught path.** Where the caller knows the path the robot is about to follow (a
dense repeat: the recorded commands ahead, dead-reckoned from the current node into the robot
frame, a polyline from the origin), ``s`` and ``e`` are measured along that polyline instead
(:func:`along_path`): a wall the teacher drove towards and turned away from in front of is not
in the corridor, as it would be on the arc of the command sent (which points at it until the
turn begins).

A point is in the corridor when ``|e| ≤ width/2 + side_margin``, ``0 ≤ s ≤ front + length``
and ``floor_band < z_R < robot_height``; its free distance is ``d = max(0, s − front)``.

**A cluster, not a pixel**: a pixel at depth Z covers about ``Z²/(fx·fy)`` m² (times the
sampling stride squared). With the in-corridor points sorted by d, the obstacle distance is the
smallest d_i whose window ``[d_i, d_i + cluster_depth]`` holds at least ``min_cluster_area_m2``.

**Cannot see**: a ray that descends (z_R of its direction < 0) should meet the floor at
``t = −z_cam / dir_z``; where that floor point lies in the corridor and within the sensor's
range, the pixel *must* return a valid depth (the floor or something in front of it). If at
least ``blind_fraction`` of those pixels have none, something is closer than the sensor's
minimum range (or the lens is covered): the scan is *blind*. A depth image that is missing,
empty, of the wrong shape or type, or all NaN is blind too.

**Speed bound** (a braking curve, see :class:`~snapnav.core.arbiter.config.ObstacleConfig`)::

    s(v) = c + v·T + v²/(2a)                                 stopping distance (from the front)
    v_allowed(d) = −a·T + √((a·T)² + 2a·max(0, d − c))       the largest v with s(v) ≤ d

>>> round(stopping_distance(0.5, ObstacleConfig()), 3)   # 0.4 + 0.5·0.3 + 0.25
0.8
>>> round(allowed_speed(0.8, ObstacleConfig()), 3)
0.5
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from snapnav.core.arbiter.config import LimitsConfig, ObstacleConfig
from snapnav.core.arbiter.stages import Planar, StageOut, clip
from snapnav.core.camera import CameraModel

FloatArray = NDArray[np.float64]

#: Curvatures below this (1/m) are straight lines.
_STRAIGHT = 1e-6
#: Fewer expected floor samples than this: the camera does not see the corridor's floor, and
#: blindness is judged from the valid depth alone.
_MIN_FLOOR_SAMPLES = 20
#: At most this many of the floor rays judge blindness (evenly thinned: at 160×120 samples
#: about 9,000 rays meet the floor; 2,000 give the share without depth to about 1 %).
_FLOOR_SAMPLES = 2000


def stopping_distance(speed_mps: float, config: ObstacleConfig) -> float:
    """s(v) = c + v·T + v²/(2a): how far ahead of the front an obstacle must be for the robot,
    braking at ``decel_mps2`` after ``reaction_time_s``, to stop ``clearance_m`` before it."""
    v = max(0.0, speed_mps)
    return config.clearance_m + v * config.reaction_time_s + v * v / (2.0 * config.decel_mps2)


def allowed_speed(distance_m: float, config: ObstacleConfig) -> float:
    """v_allowed(d) = −a·T + √((a·T)² + 2a·max(0, d − c)), the inverse of
    :func:`stopping_distance` (0 at and inside the clearance, +inf for d = +inf).

    >>> allowed_speed(0.3, ObstacleConfig()), allowed_speed(math.inf, ObstacleConfig())
    (0.0, inf)
    """
    if math.isnan(distance_m):
        return 0.0
    if math.isinf(distance_m):
        return math.inf if distance_m > 0 else 0.0
    a, t = config.decel_mps2, config.reaction_time_s
    free = max(0.0, distance_m - config.clearance_m)
    return max(0.0, -a * t + math.sqrt((a * t) ** 2 + 2.0 * a * free))


class Corridor(NamedTuple):
    """The swept corridor: half width (m), length beyond the front (m), curvature κ (1/m)."""

    half_width_m: float
    length_m: float
    curvature_1pm: float


def corridor_length(config: ObstacleConfig, limits: LimitsConfig) -> float:
    """``max(lookahead_s·max_vx, 1.25·s(max_vx))`` metres beyond the front."""
    v = limits.max_vx_mps
    return max(config.lookahead_s * v, 1.25 * stopping_distance(v, config))


def corridor_for(sent: Planar, config: ObstacleConfig, limits: LimitsConfig) -> Corridor:
    """The corridor along the arc of the command ``sent``: κ = ωz / max(|vx|, v_arc) with
    v_arc = ``arc_min_speed_mps`` (near standstill a twitch of the turn rate must not swing the
    corridor round), straight when standing, and at most the curvature of a turn of radius
    half the corridor width."""
    half = 0.5 * config.robot_width_m + config.side_margin_m
    vx, wz = sent.vx, sent.wz
    kappa = 0.0
    if abs(vx) > 1e-3 and math.isfinite(vx) and math.isfinite(wz):
        kappa = wz / max(abs(vx), config.arc_min_speed_mps) * math.copysign(1.0, vx)
    kappa = clip(kappa, 1.0 / half)
    return Corridor(half, corridor_length(config, limits), kappa)


def along_arc(x: FloatArray, y: FloatArray, curvature: float) -> tuple[FloatArray, FloatArray]:
    """(s, e): arc length and signed lateral offset (left positive) of planar robot-frame points
    relative to the arc of curvature κ from the origin along +x (module docstring).

    >>> s, e = along_arc(np.array([1.0]), np.array([0.2]), 0.0)
    >>> float(s[0]), float(e[0])
    (1.0, 0.2)
    >>> s, e = along_arc(np.array([1.0]), np.array([1.0]), 1.0)   # a quarter turn of radius 1
    >>> round(float(s[0]), 4), round(float(e[0]), 4)
    (1.5708, 0.0)
    """
    if abs(curvature) < _STRAIGHT:
        return x, y
    radius = 1.0 / curvature
    sign = 1.0 if radius > 0 else -1.0
    dy = y - radius
    r = np.hypot(x, dy)
    e = sign * (abs(radius) - r)
    phi = np.mod(np.arctan2(x, -sign * dy), 2.0 * math.pi)
    return abs(radius) * phi, e


def along_path(x: FloatArray, y: FloatArray, path_xy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(s, e): arc length along the polyline ``path_xy`` (K×2, K ≥ 2, from the origin) of each
    point's nearest point on it, and the signed lateral offset (left positive). The first
    segment extends backwards and the last one forwards, so a point behind the robot has s < 0
    and one beyond the end s > the polyline's length.

    >>> s, e = along_path(np.array([0.5, 2.5]), np.array([0.2, 0.9]),
    ...                   np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))
    >>> [round(float(v), 3) for v in s], [round(float(v), 3) for v in e]
    ([0.5, 1.9], [0.2, -1.5])
    """
    a, b = path_xy[:-1], path_xy[1:]
    d = b - a
    seg = np.hypot(d[:, 0], d[:, 1])
    keep = seg > 1e-9
    a, d, seg = a[keep], d[keep], seg[keep]
    if seg.size == 0:
        return x, y
    start = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    qx = x[:, None] - a[None, :, 0]
    qy = y[:, None] - a[None, :, 1]
    t = (qx * d[None, :, 0] + qy * d[None, :, 1]) / (seg * seg)[None, :]
    lo = np.zeros(seg.size)
    hi = np.ones(seg.size)
    lo[0], hi[-1] = -np.inf, np.inf
    t = np.clip(t, lo[None, :], hi[None, :])
    rx = qx - t * d[None, :, 0]
    ry = qy - t * d[None, :, 1]
    nearest = np.argmin(rx * rx + ry * ry, axis=1)
    rows = np.arange(x.size)
    tn = t[rows, nearest]
    s_out = start[nearest] + tn * seg[nearest]
    cross = d[nearest, 0] * qy[rows, nearest] - d[nearest, 1] * qx[rows, nearest]
    return s_out, cross / seg[nearest]


def _corridor_coordinates(
    x: FloatArray, y: FloatArray, corridor: Corridor, path_xy: FloatArray | None, s_max: float
) -> tuple[FloatArray, FloatArray]:
    """(s, e) of the points along the corridor (:func:`along_path` or :func:`along_arc`).

    Along a polyline only the points inside its bounding box grown by the corridor's half
    width (with the last segment extended to ``s_max``) are measured; the others, which cannot
    lie in the corridor, get s = +∞ and e = +∞. A depth image has thousands of points and the
    polyline tens of segments: the box keeps the point-to-segment table small.
    """
    if path_xy is None:
        return along_arc(x, y, corridor.curvature_1pm)
    box = path_xy
    d = path_xy[-1] - path_xy[-2]
    seg = math.hypot(float(d[0]), float(d[1]))
    beyond = s_max - float(np.sum(np.hypot(*np.diff(path_xy, axis=0).T)))
    if beyond > 0.0 and seg > 1e-9:
        box = np.vstack((path_xy, path_xy[-1] + d * (beyond / seg)))
    lo = box.min(axis=0) - corridor.half_width_m
    hi = box.max(axis=0) + corridor.half_width_m
    near = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
    s_out = np.full(x.shape, math.inf)
    e_out = np.full(x.shape, math.inf)
    if np.any(near):
        s_out[near], e_out[near] = along_path(x[near], y[near], path_xy)
    return s_out, e_out


class DepthScan(NamedTuple):
    """What one depth image showed in the corridor.

    ``distance_m``: free distance from the robot's front to the nearest cluster (+inf: none);
    ``area_m2``: the surface of the points inside the corridor; ``blind``: the camera cannot see
    the corridor (``reason`` says why); ``unseen_fraction``: share of the expected floor samples
    without valid depth (NaN when there are too few to judge).
    """

    distance_m: float
    area_m2: float
    blind: bool
    unseen_fraction: float
    reason: str = ""

    @classmethod
    def cannot_see(cls, reason: str) -> DepthScan:
        return cls(math.nan, 0.0, True, math.nan, reason)


def _depth_metres(
    depth: Any, camera: CameraModel, rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> tuple[FloatArray | None, str]:
    """The depth image's samples at (``rows``, ``cols``) as float metres, or None and why it
    cannot be used (the types ``describe`` takes: float metres, or uint16 times
    ``camera.depth.scale``). Only the samples are converted, not the whole image."""
    if depth is None:
        return None, "no depth image"
    arr = np.asarray(depth) if isinstance(depth, np.ndarray) else None
    if arr is None:
        return None, f"depth image is a {type(depth).__name__}, not an array"
    if arr.size == 0:
        return None, "depth image is empty"
    if arr.dtype not in (np.float16, np.float32, np.float64, np.uint16):
        return None, f"depth image has dtype {arr.dtype}, not float metres or uint16"
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    shape = (camera.height, camera.width)
    if arr.shape != shape:
        return None, f"depth image has shape {arr.shape}, the camera {shape}"
    d = arr[rows, cols].astype(np.float64)
    if arr.dtype == np.uint16:
        d *= camera.depth.scale
    return d, ""


def arms(depth: Any, camera: CameraModel | None) -> bool:
    """Whether a depth image shows that this camera's depth sensor is delivering: an array of a
    depth type (float, uint16) that is empty or of the camera's size. Such an image arms the
    stage; a malformed one before that is ignored (``describe`` rejects its frame anyway, and
    homing fails), after that it means "cannot see"."""
    if camera is None or not isinstance(depth, np.ndarray):
        return False
    if depth.dtype not in (np.float16, np.float32, np.float64, np.uint16):
        return False
    shape = depth.shape[:2] if depth.ndim == 3 and depth.shape[2] == 1 else depth.shape
    return depth.size == 0 or shape == (camera.height, camera.width)


class DepthScanner:
    """Precomputed rays of a sampled pixel grid; :meth:`scan` is one depth image → one scan.

    The grid has ``samples_across`` columns (stride ``k = max(1, width // samples_across)``
    pixels, rows alike). Per sample: the ray direction in R scaled to unit camera depth
    (``p_R = r_RC + Z·ray``), the area factor ``k²/(fx·fy)`` and, for rays that descend, the
    depth at which they meet the floor.
    """

    def __init__(self, camera: CameraModel, config: ObstacleConfig, limits: LimitsConfig) -> None:
        self.camera, self.config, self.limits = camera, config, limits
        k = max(1, camera.width // config.samples_across)
        self.stride_px = k
        vs, us = np.mgrid[0 : camera.height : k, 0 : camera.width : k]
        self._rows, self._cols = vs.ravel(), us.ravel()
        rays_c = np.stack(
            [(us.ravel() - camera.cx) / camera.fx, (vs.ravel() - camera.cy) / camera.fy,
             np.ones(us.size)], axis=1,
        )  # fmt: skip
        self._rays = rays_c @ camera.A_RC.T  # (N, 3) in R per metre of camera depth
        self._origin = camera.r_RC
        self._area = k * k / (camera.fx * camera.fy)
        dz = self._rays[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z_floor = np.where(dz < -1e-9, -self._origin[2] / dz, np.inf)
        self._z_floor = z_floor  # camera depth at which each ray meets the floor (inf: never)
        # the rays that meet the floor within the sensor's range, thinned evenly to at most
        # _FLOOR_SAMPLES (the share of them without depth is what blindness is judged by)
        d = camera.depth
        expect = np.flatnonzero(np.isfinite(z_floor) & (z_floor >= d.min_m) & (z_floor <= d.max_m))
        self._floor_idx = expect[:: max(1, -(-expect.size // _FLOOR_SAMPLES))]
        self._floor_xy = (
            self._origin[None, :2]
            + z_floor[self._floor_idx, None] * self._rays[self._floor_idx, :2]
        )

    def scan(self, depth: Any, sent: Planar, path_xy: FloatArray | None = None) -> DepthScan:
        """The :class:`DepthScan` of one depth image for the corridor along ``sent``'s arc, or
        along the polyline ``path_xy`` (K×2 robot-frame points from the origin, the path about
        to be followed) when given. Never raises for bad data: an unusable image is a blind
        scan with the reason."""
        z, why = _depth_metres(depth, self.camera, self._rows, self._cols)
        if z is None:
            return DepthScan.cannot_see(why)
        cfg, cam = self.config, self.camera
        corridor = corridor_for(sent, cfg, self.limits)
        valid = cam.depth.valid(z)
        if not np.any(valid):
            return DepthScan.cannot_see("no valid depth in the image")
        # expected floor samples inside the corridor, within the sensor's range
        unseen = math.nan
        if self._floor_idx.size > 0:
            pf = self._floor_xy
            s_max = cfg.front_m + corridor.length_m
            sf, ef = _corridor_coordinates(pf[:, 0], pf[:, 1], corridor, path_xy, s_max)
            inside = (
                (np.abs(ef) <= corridor.half_width_m)
                & (sf >= cfg.front_m)
                & (sf <= cfg.front_m + corridor.length_m)
            )
            n_expected = int(np.count_nonzero(inside))
            if n_expected >= _MIN_FLOOR_SAMPLES:
                seen = valid[self._floor_idx][inside]
                unseen = 1.0 - float(np.count_nonzero(seen)) / n_expected
        # obstacle points inside the corridor
        zv = z[valid]
        p = self._origin[None, :] + zv[:, None] * self._rays[valid]
        height_ok = (p[:, 2] > cfg.floor_band_m) & (p[:, 2] < cfg.robot_height_m)
        s_max = cfg.front_m + corridor.length_m
        s, e = _corridor_coordinates(p[height_ok, 0], p[height_ok, 1], corridor, path_xy, s_max)
        inside = (
            (np.abs(e) <= corridor.half_width_m)
            & (s >= 0.0)
            & (s <= cfg.front_m + corridor.length_m)
        )
        dist = np.maximum(s[inside] - cfg.front_m, 0.0)
        area = self._area * zv[height_ok][inside] ** 2
        distance = _cluster_distance(dist, area, cfg.cluster_depth_m, cfg.min_cluster_area_m2)
        blind = math.isfinite(unseen) and unseen >= cfg.blind_fraction
        reason = (
            f"{100 * unseen:.0f} % of the floor ahead has no valid depth (closer than "
            f"{cam.depth.min_m:g} m or covered)"
            if blind
            else ""
        )
        return DepthScan(distance, float(area.sum()), blind, unseen, reason)


def _cluster_distance(dist: FloatArray, area: FloatArray, depth_m: float, min_area: float) -> float:
    """The smallest d_i whose window [d_i, d_i + depth_m] holds ≥ min_area (+inf: none)."""
    if dist.size == 0 or float(area.sum()) < min_area:
        return math.inf
    order = np.argsort(dist, kind="stable")
    ds, cum = dist[order], np.concatenate([[0.0], np.cumsum(area[order])])
    end = np.searchsorted(ds, ds + depth_m, side="right")
    enough = np.nonzero(cum[end] - cum[:-1] >= min_area)[0]
    return float(ds[enough[0]]) if enough.size else math.inf


class ObstacleStatus(NamedTuple):
    """The obstacle stage after one tick (for the robot's operator, logs, the monitor, ROS).

    ``distance_m``: free distance from the front to the nearest obstacle (+inf: none; the last
    estimate, moved by the distance driven since, while the camera cannot see);
    ``zone``: ``"off"`` (no depth yet: passive), ``"clear"``, ``"slow"`` (the speed is bounded
    by the braking curve), ``"stop"`` or ``"blind"`` (cannot see: stopped); ``stopped``: the
    latched stop that pauses the run; ``stop_distance_m``: s(v) at the speed sent last;
    ``slow_distance_m``: s(max_vx), where the slow-down zone begins; ``clear_s``: how long the
    corridor has been clear; ``reason``: why, in words.
    """

    distance_m: float
    zone: str
    stopped: bool
    stop_distance_m: float
    slow_distance_m: float
    clear_s: float
    reason: str = ""

    @property
    def in_zone(self) -> bool:
        """True when the obstacle bounds or stops the robot (zone slow, stop or blind)."""
        return self.zone in ("slow", "stop", "blind")


@dataclass
class _Memory:
    """The last obstacle estimate, moved by what the robot drove since."""

    distance_m: float = math.inf
    age_s: float = math.inf  # since the last depth scan
    clear_s: float = 0.0


class ObstacleStage:
    """Bound, stop and resume on the obstacle scans (see the module docstring).

    Per tick :meth:`update` takes the time step, this tick's scan (None: no new depth image) and
    the command sent last; :meth:`apply` then bounds an autonomous command:

    - ``stopped`` (latched): ramp to zero within the deceleration limits,
      ``|vx| ≤ max(0, |v_sent| − decel·dt)``, ``|ωz| ≤ max(0, |ω_sent| − α·dt)``;
    - else, with an obstacle at d (moving forward): ``vx ≤ max(v_allowed(d), v_sent − decel·dt)``,
      ωz scaled with vx (the robot stays on the arc that was checked).

    It latches a stop when the camera cannot see, or when ``v_allowed(d) < stop_speed_mps``; it
    releases it when the corridor has been *clear* (seen, nothing nearer than
    ``clearance_m + resume_margin_m``) for ``resume_after_s``. Until a depth image :func:`arms`
    it (without a camera model: never) it is passive (zone ``"off"``) unless ``require_depth``.
    An estimate whose cluster vanishes while it is nearer than the camera can see at floor
    level is kept (it went into the blind spot) until the corridor has been clear for
    ``resume_after_s``.
    """

    def __init__(
        self, config: ObstacleConfig, limits: LimitsConfig, camera: CameraModel | None = None
    ) -> None:
        self.config, self.limits = config, limits
        self.scanner = (
            DepthScanner(camera, config, limits) if camera is not None and config.enabled else None
        )
        self.near_visible_m = self._near_visible(camera)
        self.reset()

    def _near_visible(self, camera: CameraModel | None) -> float:
        """The free distance below which the camera sees nothing at floor level ahead: the
        farther of the lowest ray's floor point and the depth range's minimum (m from the front)."""
        if camera is None:
            return 0.0
        r = camera.r_RC
        lowest = DepthScanner(camera, self.config, self.limits)._z_floor
        finite = lowest[np.isfinite(lowest)]
        reach = float(np.min(finite)) if finite.size else math.inf
        reach = max(reach, camera.depth.min_m)
        return max(0.0, float(r[0]) + reach - self.config.front_m)

    def reset(self) -> None:
        self._memory = _Memory()
        self._armed = self.config.require_depth
        self._stopped = False
        self._blind = False
        self._why = ""
        self._observed = math.nan  # the distance the last scan saw (NaN: blind)
        self.status = ObstacleStatus(
            math.inf, "off", False, self.config.clearance_m,
            stopping_distance(self.limits.max_vx_mps, self.config), 0.0,
        )  # fmt: skip

    def update(
        self,
        dt_s: float,
        depth: Any,
        sent: Planar,
        depth_given: bool,
        path_xy: FloatArray | None = None,
    ) -> ObstacleStatus:
        """Advance by ``dt_s`` with this tick's depth image (``depth_given`` False: none came);
        ``path_xy``: the path about to be followed, for the corridor (None: the sent arc)."""
        cfg, mem = self.config, self._memory
        dt = dt_s if math.isfinite(dt_s) and dt_s > 0 else 0.0
        if not cfg.enabled:
            return self.status
        driven = sent.vx * dt if math.isfinite(sent.vx) else 0.0
        mem.distance_m = max(0.0, mem.distance_m - driven)
        mem.age_s += dt
        scan: DepthScan | None = None
        armed_now = self._armed or arms(depth, self.scanner.camera if self.scanner else None)
        if depth_given and self.scanner is not None and armed_now:
            self._armed = True
            scan = self.scanner.scan(depth, sent, path_xy)
        if not self._armed:
            return self.status
        clear_from = cfg.clearance_m + cfg.resume_margin_m
        if scan is not None:
            mem.age_s = 0.0
            self._blind, self._why = scan.blind, scan.reason
            self._observed = math.nan if scan.blind else scan.distance_m
            if not scan.blind:
                if math.isfinite(scan.distance_m):
                    mem.distance_m = scan.distance_m
                elif mem.distance_m >= self.near_visible_m:
                    mem.distance_m = math.inf  # gone, not hidden in the blind spot
        elif mem.age_s > cfg.depth_timeout_s:
            self._blind, self._why = True, f"no depth image for {mem.age_s:.3g} s"
            self._observed = math.nan
        seen_clear = not self._blind and self._observed >= clear_from
        mem.clear_s = mem.clear_s + dt if seen_clear else 0.0
        if seen_clear and mem.clear_s >= cfg.resume_after_s:
            mem.distance_m = max(mem.distance_m, self._observed)  # forget a hidden estimate
        d = 0.0 if self._blind else mem.distance_m
        v_ok = allowed_speed(d, cfg)
        if self._blind or v_ok < cfg.stop_speed_mps:
            self._stopped = True
        elif self._stopped and seen_clear and mem.clear_s >= cfg.resume_after_s:
            self._stopped = False
        if self._blind:
            zone, why = "blind", f"cannot see: {self._why}"
        elif self._stopped:
            zone = "stop"
            why = (
                f"obstacle {mem.distance_m:.2f} m ahead"
                if mem.distance_m < clear_from
                else f"corridor clear for {mem.clear_s:.2g} s of {cfg.resume_after_s:g} s"
            )
        elif v_ok < self.limits.max_vx_mps:
            zone, why = "slow", f"obstacle {d:.2f} m ahead: vx ≤ {v_ok:.2f} m/s"
        else:
            zone, why = "clear", ""
        self.status = ObstacleStatus(
            mem.distance_m, zone, self._stopped, stopping_distance(abs(sent.vx), cfg),
            stopping_distance(self.limits.max_vx_mps, cfg), mem.clear_s, why,
        )  # fmt: skip
        return self.status

    def apply(self, cmd: Planar, sent: Planar, dt_s: float) -> StageOut:
        """Bound an autonomous command by the current status (never faster than ``cmd``)."""
        st, cfg = self.status, self.config
        if st.zone in ("off", "clear"):
            return cmd, ""
        dt = dt_s if math.isfinite(dt_s) and dt_s > 0 else 0.0
        if st.stopped:
            vmax = max(0.0, abs(sent.vx) - cfg.decel_mps2 * dt)
            wmax = max(0.0, abs(sent.wz) - self.limits.max_alpha_radps2 * dt)
            out = Planar(clip(cmd.vx, vmax), cmd.vy, clip(cmd.wz, wmax))
            return out, f"{st.reason}: ramp to zero (|vx| ≤ {vmax:.3g} m/s)"
        if cmd.vx <= 0.0:
            return cmd, ""
        bound = max(allowed_speed(st.distance_m, cfg), sent.vx - cfg.decel_mps2 * dt, 0.0)
        if cmd.vx <= bound:
            return cmd, ""
        k = bound / cmd.vx
        return Planar(bound, cmd.vy, cmd.wz * k), f"{st.reason} (ωz × {k:.3g}, same arc)"
