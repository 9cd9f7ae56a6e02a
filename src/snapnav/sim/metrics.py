"""Ground-truth metrics of a repeat run against the taught path (pure functions).

Trajectories are arrays of planar poses, N×3 ``(x, y, ψ)`` in the world frame (m, rad); the taught
path is the teach run's trajectory, M×3, used as a polyline of M − 1 segments.

For a pose p with position q, the nearest point of the polyline is found over all segments
(projection clamped to each segment). Then

- lateral error e_lat: the signed distance to it, positive when q lies to the *left* of the path's
  direction (e_lat = t × (q − q_near), t the unit tangent of that segment);
- heading error e_ψ = wrap(ψ − ψ_path), ψ_path = atan2(t_y, t_x) of that segment;
- progress s: the arc length of the nearest point along the path (0 … L).

A run *completed* when the navigator reported the end of the path and the final position lies
within ``completion_radius_m`` of the path's last pose.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError
from snapnav.sim.operator import REST_SPEED_MPS

FloatArray = NDArray[np.float64]


def _poses(a: Any, name: str) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or arr.shape[0] == 0:
        raise InputError(f"{name} must be N×3 (x, y, yaw) or N×2, got shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class PathProjection:
    """Per pose: signed lateral error (m), heading error (rad; NaN without yaw), progress (m)."""

    lateral_m: FloatArray
    heading_rad: FloatArray
    progress_m: FloatArray
    path_length_m: float


def path_length(path: Any) -> float:
    """Length of the polyline through the path's positions (m)."""
    p = _poses(path, "path")[:, :2]
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def project_onto_path(trajectory: Any, path: Any) -> PathProjection:
    """Nearest-point projection of every trajectory pose onto the path polyline (module docs)."""
    traj = _poses(trajectory, "trajectory")
    pth = _poses(path, "path")
    q = traj[:, :2]
    a = pth[:-1, :2]
    d = np.diff(pth[:, :2], axis=0)
    seg_len = np.linalg.norm(d, axis=1)
    keep = seg_len > 1e-9
    if not np.any(keep):  # a path that does not move: distance to its point
        diff = q - pth[0, :2]
        dist = np.linalg.norm(diff, axis=1)
        nan = np.full(len(q), np.nan)
        return PathProjection(dist, nan, np.zeros(len(q)), 0.0)
    a, d, seg_len = a[keep], d[keep], seg_len[keep]
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    t = d / seg_len[:, None]
    # (N, S) projections, clamped to each segment
    rel = q[:, None, :] - a[None, :, :]
    s = np.clip(np.einsum("nsk,sk->ns", rel, t), 0.0, seg_len[None, :])
    near = a[None, :, :] + s[..., None] * t[None, :, :]
    dist2 = np.sum((q[:, None, :] - near) ** 2, axis=2)
    best = np.argmin(dist2, axis=1)
    idx = np.arange(len(q))
    off = q - near[idx, best]
    tb = t[best]
    lateral = tb[:, 0] * off[:, 1] - tb[:, 1] * off[:, 0]
    progress = cum[best] + s[idx, best]
    if traj.shape[1] == 3:
        psi_path = np.arctan2(tb[:, 1], tb[:, 0])
        heading = np.arctan2(np.sin(traj[:, 2] - psi_path), np.cos(traj[:, 2] - psi_path))
    else:
        heading = np.full(len(q), np.nan)
    return PathProjection(lateral, heading, progress, float(cum[-1]))


def rms(x: Any) -> float:
    """Root mean square of the finite values (NaN if there are none)."""
    v = np.asarray(x, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


@dataclass(frozen=True)
class RepeatMetrics:
    """Ground-truth figures of one repeat run (SI units; see the module docstring)."""

    lateral_rms_m: float
    lateral_max_m: float
    lateral_rms_settled_m: float  # after the first ``settle_m`` of progress
    heading_rms_rad: float
    heading_max_rad: float
    final_position_error_m: float
    final_heading_error_rad: float
    progress_fraction: float  # the farthest progress reached, over the path length
    completed: bool
    finished: bool  # the navigator reported the end of the path
    duration_s: float
    path_length_m: float
    nodes: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def repeat_metrics(
    trajectory: Any,
    path: Any,
    stamps: Any,
    finished: bool,
    nodes: int,
    completion_radius_m: float = 0.3,
    settle_m: float = 1.0,
) -> RepeatMetrics:
    """All :class:`RepeatMetrics` of a repeat ``trajectory`` (N×3) against the taught ``path``."""
    traj = _poses(trajectory, "trajectory")
    pth = _poses(path, "path")
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    if t.shape[0] != traj.shape[0]:
        raise InputError(f"need one stamp per pose: {t.shape[0]} stamps, {traj.shape[0]} poses")
    proj = project_onto_path(traj, pth)
    final_err = float(np.linalg.norm(traj[-1, :2] - pth[-1, :2]))
    if traj.shape[1] == 3 and pth.shape[1] == 3:
        dpsi = traj[-1, 2] - pth[-1, 2]
        final_heading = float(abs(math.atan2(math.sin(dpsi), math.cos(dpsi))))
    else:
        final_heading = math.nan
    settled = proj.progress_m >= settle_m
    length = proj.path_length_m
    return RepeatMetrics(
        lateral_rms_m=rms(proj.lateral_m),
        lateral_max_m=float(np.max(np.abs(proj.lateral_m))),
        lateral_rms_settled_m=rms(proj.lateral_m[settled]) if np.any(settled) else math.nan,
        heading_rms_rad=rms(proj.heading_rad),
        heading_max_rad=float(np.nanmax(np.abs(proj.heading_rad)))
        if np.any(np.isfinite(proj.heading_rad))
        else math.nan,
        final_position_error_m=final_err,
        final_heading_error_rad=final_heading,
        progress_fraction=float(np.max(proj.progress_m) / length) if length > 0 else math.nan,
        completed=bool(finished and final_err <= completion_radius_m),
        finished=bool(finished),
        duration_s=float(t[-1] - t[0]) if t.size > 1 else 0.0,
        path_length_m=length,
        nodes=int(nodes),
    )


@dataclass(frozen=True)
class RestMetrics:
    """Where a robot comes to rest after the navigator reported the end of the path.

    A ground robot told to stop stops; a boat coasts on — through the water at the speed it had
    when the run ended, by its surge time constant τ about v·τ — and a run measured at the
    moment it ends reports a boat docked that is still moving. The simulation goes on with the
    navigator's commands after the end (:func:`rest_metrics`): the speed over ground at the
    end, the distance coasted, and the position error where the robot is at rest (speed over
    ground below ``rest_speed_mps`` over one second) or, in wind or current, where it is when
    the time given runs out.
    """

    finish_speed_mps: float  # speed over ground when the run ended
    coast_m: float  # distance from the end's position to the rest position
    coast_s: float  # time from the end to rest (or to the limit)
    rest_position_error_m: float  # distance of the rest position from the path's last pose
    at_rest: bool  # False: still moving when the time given ran out

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def ground_speed(trajectory: Any, stamps: Any) -> float:
    """The speed over ground (m/s) between the last two poses of ``trajectory`` (N×3).

    >>> round(ground_speed([[0.0, 0.0, 0.0], [0.03, 0.04, 0.0]], [0.0, 0.1]), 9)
    0.5
    """
    traj = _poses(trajectory, "trajectory")
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    if traj.shape[0] < 2 or t.shape[0] != traj.shape[0] or not t[-1] > t[-2]:
        return math.nan
    return float(np.hypot(*(traj[-1, :2] - traj[-2, :2])) / (t[-1] - t[-2]))


def rest_metrics(
    trajectory: Any, stamps: Any, path: Any, rest_speed_mps: float = REST_SPEED_MPS
) -> RestMetrics:
    """:class:`RestMetrics` from the poses after a run's end: ``trajectory`` (N×3) and
    ``stamps`` (N,) start with the end's pose; at rest once the speed over ground, averaged over
    the last second, is below ``rest_speed_mps`` (the first such pose is the rest pose).

    >>> traj = [[1.0, 0.0, 0.0], [1.2, 0.0, 0.0], [1.3, 0.0, 0.0]] + [[1.3, 0.0, 0.0]] * 11
    >>> r = rest_metrics(traj, [0.1 * k for k in range(14)], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    >>> round(r.coast_m, 3), round(r.rest_position_error_m, 3), r.at_rest
    (0.3, 0.3, True)
    """
    traj = _poses(trajectory, "trajectory")
    pth = _poses(path, "path")
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    if t.shape[0] != traj.shape[0] or traj.shape[0] == 0:
        raise InputError(f"need one stamp per pose: {t.shape[0]} stamps, {traj.shape[0]} poses")
    speed0 = ground_speed(traj[:2], t[:2]) if traj.shape[0] >= 2 else 0.0
    rest = traj.shape[0] - 1
    at_rest = False
    for k in range(1, traj.shape[0]):
        j = int(np.searchsorted(t, t[k] - 1.0, side="left"))
        if t[k] - t[j] < 1.0 - 1e-9:
            continue
        moved = float(np.hypot(*(traj[k, :2] - traj[j, :2])))
        if moved / (t[k] - t[j]) < rest_speed_mps:
            rest, at_rest = j, True
            break
    return RestMetrics(
        finish_speed_mps=speed0,
        coast_m=float(np.hypot(*(traj[rest, :2] - traj[0, :2]))),
        coast_s=float(t[rest] - t[0]),
        rest_position_error_m=float(np.linalg.norm(traj[rest, :2] - pth[-1, :2])),
        at_rest=at_rest,
    )


@dataclass(frozen=True)
class LateralAfter:
    """Lateral error over the poses whose progress is at least ``after_m`` (m; NaN if none)."""

    rms_m: float
    max_m: float
    samples: int
    after_m: float


def lateral_after(trajectory: Any, path: Any, after_m: float = 3.0) -> LateralAfter:
    """RMS and largest |e_lat| of the ``trajectory`` poses projected at progress s ≥ ``after_m``
    along ``path`` — the tracking error once the start transient is over. Poses before that
    point, however far off, do not count; a run that never got that far has NaN and 0 samples.
    """
    if not (after_m >= 0 and math.isfinite(after_m)):
        raise InputError(f"after_m must be finite and ≥ 0, got {after_m}")
    proj = project_onto_path(trajectory, path)
    lat = proj.lateral_m[proj.progress_m >= after_m]
    if lat.size == 0:
        return LateralAfter(math.nan, math.nan, 0, float(after_m))
    return LateralAfter(rms(lat), float(np.max(np.abs(lat))), int(lat.size), float(after_m))


def basin_fraction(completed: Any) -> float:
    """Share of completed runs in a basin-of-attraction grid (any shape of booleans)."""
    c = np.asarray(completed, dtype=bool)
    return float(c.mean()) if c.size else math.nan


def _segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> float:
    """Distance from point p to the segment a–b."""
    d = b - a
    n = float(d @ d)
    t = 0.0 if n == 0.0 else min(1.0, max(0.0, float((p - a) @ d) / n))
    return float(np.linalg.norm(p - (a + t * d)))


def polygon_gap(a: Any, b: Any) -> float:
    """The smallest distance between two convex polygons (K×2 corners in order), 0 when they
    touch or overlap — the ground-truth clearance between a robot's footprint and an obstacle's.

    Separated convex polygons have a separating axis among their edge normals; then the gap is
    the smallest distance from a corner of one to an edge of the other.

    >>> square = [(0, 0), (1, 0), (1, 1), (0, 1)]
    >>> polygon_gap(square, [(2, 0), (3, 0), (3, 1), (2, 1)]), polygon_gap(square, square)
    (1.0, 0.0)
    """
    pa = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    pb = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if len(pa) < 3 or len(pb) < 3 or not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
        raise InputError("polygon_gap needs two polygons of at least 3 finite corners")
    for poly in (pa, pb):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.column_stack((-edges[:, 1], edges[:, 0]))
        for nrm in normals:
            ra, rb = pa @ nrm, pb @ nrm
            if ra.max() < rb.min() or rb.max() < ra.min():
                break
        else:
            continue
        break
    else:
        return 0.0  # no separating axis: they overlap
    gap = math.inf
    for p, q in ((pa, pb), (pb, pa)):
        for corner in p:
            for i in range(len(q)):
                gap = min(gap, _segment_distance(corner, q[i], q[(i + 1) % len(q)]))
    return gap


@dataclass(frozen=True)
class ObstacleMetrics:
    """Ground truth and the obstacle stage's behaviour over one repeat.

    ``min_clearance_m``: the smallest gap between the robot's and the obstacle's footprints
    (NaN without an obstacle); ``stops``: how often the run paused for an obstacle (rising edges
    of the pause); ``resumes``: how often it drove on after one; ``paused_s``: the time paused;
    ``slowed_s``: the time the speed was bounded by the braking curve.
    """

    min_clearance_m: float
    stops: int
    resumes: int
    paused_s: float
    slowed_s: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def obstacle_metrics(clearance_m: Any, paused: Any, slowed: Any, dt_s: float) -> ObstacleMetrics:
    """:class:`ObstacleMetrics` from per-frame truth gaps (NaN/inf: no obstacle), pause flags
    and slow-down flags of a run sampled every ``dt_s``."""
    gaps = np.asarray(clearance_m, dtype=np.float64).reshape(-1)
    held = np.asarray(paused, dtype=bool).reshape(-1)
    slow = np.asarray(slowed, dtype=bool).reshape(-1)
    finite = gaps[np.isfinite(gaps)]
    edges = np.diff(np.concatenate([[False], held, [False]]).astype(np.int8))
    stops = int(np.count_nonzero(edges == 1))
    resumes = int(np.count_nonzero(edges[:-1] == -1)) if held.size else 0
    return ObstacleMetrics(
        min_clearance_m=float(finite.min()) if finite.size else math.nan,
        stops=stops,
        resumes=resumes,
        paused_s=float(np.count_nonzero(held)) * dt_s,
        slowed_s=float(np.count_nonzero(slow)) * dt_s,
    )
