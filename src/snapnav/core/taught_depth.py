"""Depth for taught keypoints beyond the sensor's range, triangulated between taught nodes.

A range-limited depth camera (a Kinect: 0.5–4 m) measures nothing in an open space, a long
hall or on the water: every keypoint of such a snapshot sits at the constant fallback depth
(thesis 4.2.1). At one depth for all points, a sideways offset and a turn move the image alike
(f·t_y/Z against f·ω), so homing cannot tell them apart and the repeat settles beside the path
(thesis 7.2, 8: "depth beyond the sensor's range"). The taught path itself holds what separates
them: the same far points seen from two nodes a few decimetres apart.

For node *i* and a partner node *j* about ``baseline_m`` further along the path:

1. **Translation from the recorded commands.** The robot's planar motion from *i* to *j* is the
   unicycle integral of the recorded commands between the node stamps,
   x += v·cos θ·Δt, y += v·sin θ·Δt, θ += ω·Δt. Its length is good to the wheel slip (a few
   per cent); its heading is not (a motor lag of 0.15 s in a turn of 0.3 rad/s is 2.6°, more
   than the parallax of a point 10 m away).
2. **Yaw from the images, with the translation known.** The rays of one point from both
   nodes and the baseline B lie in one plane (the epipolar constraint, with the camera offset
   r_RC in the robot frame: B = T + R_z(θ)·r_RC − r_RC). For yaw candidates θ around the
   integrated heading the constraint's out-of-plane residual e_k = |n_k · R_z(θ) d_j,k| with
   n_k = B × d_i,k / |B × d_i,k| is counted against ``inlier_px``/f; the yaw with the most
   inliers is refined by least squares over its inliers. One unknown instead of the five of
   an essential matrix: the known length and direction keep it well posed at the small
   parallax of far points, where a free essential matrix is not.
3. **Depth by the midpoint of the two rays**, for inliers whose rays meet at a parallax angle
   of at least ``min_parallax_deg``, in front of both cameras and nearer than ``max_depth_m``.
   Where the snapshot also measured some points, the median ratio of measured to
   triangulated depth rescales the rest (the slip), clipped to ±25 %.

Only keypoints without a measured depth get the triangulated one; ``depth_valid`` then marks
them as having a depth (no longer the fallback constant). The homing borrows a snapshot's depth
where the current frame has none (``HomingConfig.depth_source``), so the far points enter the
solve at their estimated depths.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.matching import MatchConfig, match_descriptors
from snapnav.core.path import PathLike
from snapnav.core.path_ahead import dead_reckoned_poses
from snapnav.core.view import View
from snapnav.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TaughtDepthConfig:
    """Options of the triangulated snapshot depth (module docstring).

    Attributes:
        enabled: triangulate at all (False: snapshots keep only their measured depths).
        baseline_m: recorded-command distance from a node to its partner (the first node at
            least this far along the path, else the last one before it).
        min_baseline_m: no triangulation when the partner is nearer than this.
        min_parallax_deg: least angle between a point's two rays (below it the depth is too
            uncertain: 1 px of noise at 1° is a quarter of the depth at f = 250 px).
        max_depth_m: farthest triangulated depth kept.
        inlier_px: epipolar residual, pixels, for the yaw vote and the points kept.
        yaw_search_rad: half-width of the yaw search around the integrated heading.
        min_points: fewest epipolar inliers for the yaw to count (else the snapshot is kept).
        match_ratio: ratio test of the node-to-node matching.
        boat: also for a boat (default; there with ``far_points``, ``fill_radius_px`` and
            ``calibrate_scale`` on unless set: without them the far points sit at the fallback
            depth and the boat's commands overstate its distances, ``docs/boat.md``).
        sparse: also for a sparse path (off by default: in the simulated office the sparse
            repeat tracked 1 cm worse with it, 11.7 against 10.6 cm RMS).
        far_points: also give the epipolar inliers that are certainly farther than
            ``far_min_m`` their depth's lower bound (:func:`_far_points`), so that they
            measure rotation instead of sitting at the fallback depth (None: on for a boat,
            off for a ground robot).
        far_min_m: the least lower bound of a far point's depth (2.5 × the Kinect's 10 m
            fallback).
        fill_radius_px: a keypoint left without a depth gets the median inverse depth of
            the keypoints with one within this radius (:func:`_fill_from_neighbours`); 0: off
            (None: an eighth of the image width for a boat, off for a ground robot).
        fill_min: the fewest neighbours with a depth for a fill.
        calibrate_scale: rescale the recorded commands' distances by :func:`command_scale`
            before triangulating (for a robot that does not reach its commanded speed; None:
            on for a boat, off for a ground robot).
        scale_nodes: how many nodes with measured depth :func:`command_scale` uses.
    """

    enabled: bool = True
    baseline_m: float = 1.0
    min_baseline_m: float = 0.15
    min_parallax_deg: float = 0.5
    max_depth_m: float = 60.0
    inlier_px: float = 1.5
    yaw_search_rad: float = 0.12
    min_points: int = 12
    match_ratio: float = 0.8
    boat: bool = True
    sparse: bool = False
    far_points: bool | None = None
    far_min_m: float = 25.0
    fill_radius_px: float | None = None
    fill_min: int = 3
    calibrate_scale: bool | None = None
    scale_nodes: int = 8

    def __post_init__(self) -> None:
        checks = {
            "baseline_m must be > 0": self.baseline_m > 0,
            "min_baseline_m must be in (0, baseline_m]": 0 < self.min_baseline_m <= self.baseline_m,
            "min_parallax_deg must be > 0": self.min_parallax_deg > 0,
            "max_depth_m must be > 0": self.max_depth_m > 0,
            "inlier_px must be > 0": self.inlier_px > 0,
            "yaw_search_rad must be > 0": self.yaw_search_rad > 0,
            "min_points must be >= 3": self.min_points >= 3,
            "match_ratio must be in (0, 1]": 0 < self.match_ratio <= 1,
        }
        fill = self.fill_radius_px
        checks.update({
            "far_min_m must be > 0": self.far_min_m > 0,
            "fill_radius_px must be None or >= 0": (
                fill is None or (fill >= 0 and math.isfinite(fill))
            ),
            "fill_min must be >= 1": self.fill_min >= 1,
            "scale_nodes must be >= 2": self.scale_nodes >= 2,
        })  # fmt: skip
        for what, ok in checks.items():
            if not (ok and math.isfinite(float(self.baseline_m))):
                raise ConfigError(f"TaughtDepthConfig: {what}")

    def resolved(self, robot: str, image_width: int) -> TaughtDepthConfig:
        """The options left None set for ``robot``: on for a boat (the fill radius an eighth
        of ``image_width``), off for a ground robot.

        >>> c = TaughtDepthConfig().resolved("boat", 640)
        >>> c.far_points, c.fill_radius_px, c.calibrate_scale
        (True, 80.0, True)
        >>> TaughtDepthConfig().resolved("diff_drive", 640).fill_radius_px
        0.0
        """
        boat = robot == "boat"
        return replace(
            self,
            far_points=boat if self.far_points is None else self.far_points,
            fill_radius_px=(image_width / 8.0 if boat else 0.0)
            if self.fill_radius_px is None
            else self.fill_radius_px,
            calibrate_scale=boat if self.calibrate_scale is None else self.calibrate_scale,
        )


@dataclass(frozen=True)
class PlanarMotion:
    """The robot's pose at a partner node in the frame of a node: x forward, y left (m), yaw
    (rad), and the path length driven between them (m)."""

    x: float
    y: float
    yaw: float
    length_m: float


@dataclass(frozen=True)
class Triangulation:
    """What :func:`triangulate_view` found: the view with the new depths, how many keypoints
    got one, the yaw it measured (rad) and the number of epipolar inliers."""

    view: View
    n_triangulated: int
    yaw: float
    n_inliers: int
    scale: float
    #: median measured / triangulated depth over the points with both (NaN: too few)
    ratio: float = math.nan


def integrate_commands(path: PathLike, first: int, last: int) -> PlanarMotion:
    """The unicycle integral of the recorded commands from node ``first`` to node ``last``
    (either order; :func:`~snapnav.core.path_ahead.dead_reckoned_poses`), as the pose of node
    ``last`` in node ``first``'s frame, with the path length driven between them."""
    lo, hi = (first, last) if first <= last else (last, first)
    stamps = [path.stamp(k) for k in range(lo, hi + 1)]
    commands = np.array([path.command(k) for k in range(lo, hi + 1)], dtype=np.float64)
    poses = dead_reckoned_poses(stamps, commands)
    length = float(np.sum(np.abs(commands[:-1, 0]) * np.diff(stamps)))
    x, y, th = (float(v) for v in poses[-1])
    if first <= last:
        return PlanarMotion(x, y, th, length)
    c, s = math.cos(th), math.sin(th)
    return PlanarMotion(-(c * x + s * y), -(-s * x + c * y), -th, length)


@dataclass(frozen=True)
class PathOdometry:
    """The whole path dead-reckoned once: node poses (N×3: x, y, yaw in node 0's frame,
    :func:`~snapnav.core.path_ahead.dead_reckoned_poses`) and the recorded driving from node
    0 to each node, arc[k] = Σ_{m<k} |v_m|·(t_{m+1} − t_m) (N,)."""

    poses: FloatArray
    arc: FloatArray
    #: true metres per recorded-command metre (:func:`command_scale`; 1: as recorded)
    length_scale: float = 1.0

    @classmethod
    def of(cls, stamps: Sequence[float] | FloatArray, commands: FloatArray) -> PathOdometry:
        """From the node stamps (N,) and recorded commands (N×6)."""
        t = np.asarray(stamps, dtype=np.float64)
        v = np.abs(np.asarray(commands, dtype=np.float64).reshape(-1, 6)[:, 0])
        arc = np.concatenate([[0.0], np.cumsum(v[:-1] * np.diff(t))])
        return cls(dead_reckoned_poses(t, commands), arc)

    def motion(self, first: int, last: int) -> PlanarMotion:
        """Node ``last``'s pose in node ``first``'s frame and the driving between them (the
        same as :func:`integrate_commands`, from the poses integrated once)."""
        x0, y0, th0 = (float(v) for v in self.poses[first])
        x1, y1, th1 = (float(v) for v in self.poses[last])
        c, s = math.cos(th0), math.sin(th0)
        dx, dy = x1 - x0, y1 - y0
        yaw = math.atan2(math.sin(th1 - th0), math.cos(th1 - th0))
        length = abs(float(self.arc[last] - self.arc[first])) * self.length_scale
        return PlanarMotion(c * dx + s * dy, -s * dx + c * dy, yaw, length)

    def scaled(self, factor: float) -> PathOdometry:
        """The same path with every translation × ``factor`` (yaws unchanged); the arc, by
        which partners are chosen, stays in recorded-command metres."""
        poses = self.poses.copy()
        poses[:, :2] *= factor
        return PathOdometry(poses, self.arc, self.length_scale * factor)

    def partner(self, index: int, config: TaughtDepthConfig) -> int | None:
        """:func:`partner_node` from the arc lengths (a search instead of a walk)."""
        arc, n = self.arc, self.arc.shape[0]
        ahead = int(np.searchsorted(arc, arc[index] + config.baseline_m, side="left"))
        if ahead < n:
            return ahead
        best: int | None = None
        if index < n - 1 and arc[-1] - arc[index] >= config.min_baseline_m:
            best = n - 1
        behind = int(np.searchsorted(arc, arc[index] - config.baseline_m, side="right")) - 1
        if index > 0 and behind >= 0:
            return behind
        if best is None and index > 0 and arc[index] - arc[0] >= config.min_baseline_m:
            best = 0
        return best


def command_scale(
    cam: CameraModel,
    odometry: PathOdometry,
    view_of: Callable[[int], View],
    config: TaughtDepthConfig | None = None,
) -> float:
    """True metres per recorded-command metre, from the nodes whose snapshots measured depth.

    A robot that does not reach its commanded speed — a boat whose thrusters were set from a
    model, a robot against its acceleration limits — covers less than its recorded commands
    say, and every triangulated depth is then too long by the same factor. Where a snapshot
    measured ``min_points`` of its triangulated points, k_i = median(Z_measured/Z_triangulated)
    measures that factor; the path's k is the median over up to ``scale_nodes`` such nodes
    (checked among ``16·scale_nodes`` spread evenly), clipped to [0.5, 2]; 1 when fewer than
    two nodes measure it.
    """
    cfg = config or TaughtDepthConfig()
    n = odometry.arc.shape[0]
    if n < 2:
        return 1.0
    probe = np.unique(np.linspace(0, n - 1, min(n, 16 * cfg.scale_nodes)).round().astype(int))
    ratios: list[float] = []
    for i in probe:
        view = view_of(int(i))
        if int(np.count_nonzero(view.depth_valid)) < cfg.min_points or view.depth_valid.all():
            continue
        j = odometry.partner(int(i), cfg)
        if j is None:
            continue
        t = triangulate_view(cam, view, view_of(j), odometry.motion(int(i), j), cfg)
        if math.isfinite(t.ratio) and t.ratio > 0.0:
            ratios.append(t.ratio)
        if len(ratios) >= cfg.scale_nodes:
            break
    if len(ratios) < 2:
        return 1.0
    return float(np.clip(np.median(ratios), 0.5, 2.0))


def partner_node(path: PathLike, index: int, config: TaughtDepthConfig) -> int | None:
    """The node about ``baseline_m`` of recorded driving after ``index`` (before it near the
    path's end), or None when no node is at least ``min_baseline_m`` away."""
    n = len(path)
    best: int | None = None
    for step in (1, -1):
        length, k = 0.0, index
        while 0 <= k + step < n:
            j = k + step
            lo = min(k, j)
            dt = path.stamp(lo + 1) - path.stamp(lo)
            length += abs(float(path.command(lo)[0])) * dt
            k = j
            if length >= config.baseline_m:
                return k
        if length >= config.min_baseline_m and best is None:
            best = k
    return best


def _rays(cam: CameraModel, uv: FloatArray) -> FloatArray:
    """Robot-frame ray directions A_RC·K⁻¹·(u, v, 1) (camera z = 1 before the rotation)."""
    x = (uv[:, 0] - cam.cx) / cam.fx
    y = (uv[:, 1] - cam.cy) / cam.fy
    d_c = np.stack((x, y, np.ones_like(x)), axis=1)
    return np.asarray(d_c @ cam.A_RC.T)


def _rz(yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations about z for an array of yaws: shape (K, 3, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack(
        (np.stack((c, -s, z), -1), np.stack((s, c, z), -1), np.stack((z, z, o), -1)), -2
    )


def _out_of_plane(
    yaws: FloatArray, T: FloatArray, r: FloatArray, d_i: FloatArray, d_j: FloatArray
) -> FloatArray:
    """Sine of each ray pair's angle out of its epipolar plane, for every yaw: (K, N)."""
    R = _rz(yaws)  # K×3×3
    B = T[None, :] + np.einsum("kab,b->ka", R, r) - r[None, :]  # K×3
    n = np.cross(B[:, None, :], d_i[None, :, :])  # K×N×3
    n /= np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-12)
    dj = np.einsum("kab,nb->kna", R, d_j)
    dj /= np.linalg.norm(dj, axis=2, keepdims=True)
    return np.asarray(np.abs(np.einsum("kna,kna->kn", n, dj)))


def _far_points(
    idx: NDArray[np.intp],
    rays: FloatArray,
    baseline: FloatArray,
    parallax: FloatArray,
    tol: float,
    cfg: TaughtDepthConfig,
) -> tuple[NDArray[np.intp], FloatArray]:
    """The epipolar inliers that are certainly beyond ``far_min_m``, with that lower bound.

    A point at depth Z seen at angle α from the baseline B shows a parallax p ≈ |B|·sin α / Z;
    with the measured p and the epipolar tolerance σ (rad), Z ≥ Z_low = |B|·sin α / (p + σ).
    Where Z_low > ``far_min_m`` the point is far: its depth is set to Z_low, so that its
    translation columns (∝ 1/Z) nearly vanish and it measures rotation, not translation at the
    fallback depth (thesis 8). Points near the direction of travel (small α) never qualify:
    any depth fits them.
    """
    if not cfg.far_points or idx.size == 0:
        return idx[:0], np.zeros(0)
    b = float(np.linalg.norm(baseline))
    if b <= 0.0:
        return idx[:0], np.zeros(0)
    cos_a = (rays @ baseline) / (np.linalg.norm(rays, axis=1) * b)
    sin_a = np.sqrt(np.clip(1.0 - cos_a**2, 0.0, 1.0))
    z_low = b * sin_a / (parallax + tol)
    far = np.isfinite(z_low) & (z_low > cfg.far_min_m)
    return idx[far], np.asarray(z_low[far], dtype=np.float64)


def triangulate_view(
    cam: CameraModel,
    view: View,
    partner: View,
    motion: PlanarMotion,
    config: TaughtDepthConfig | None = None,
) -> Triangulation:
    """Depths for ``view``'s unmeasured keypoints from ``partner`` seen after ``motion``
    (module docstring, steps 2 and 3)."""
    cfg = config or TaughtDepthConfig()
    none = Triangulation(view, 0, math.nan, 0, 1.0)
    if view.n == 0 or partner.n == 0 or motion.length_m < cfg.min_baseline_m:
        return none
    m = match_descriptors(view.descriptors, partner.descriptors, MatchConfig(cfg.match_ratio))
    qi, tj = np.asarray(m.query_idx), np.asarray(m.train_idx)
    if qi.size < cfg.min_points:
        return none
    d_i, d_j = _rays(cam, view.uv[qi]), _rays(cam, partner.uv[tj])
    r = np.asarray(cam.r_RC, dtype=np.float64)
    T = np.array([motion.x, motion.y, 0.0])
    f = 0.5 * (cam.fx + cam.fy)
    tol = cfg.inlier_px / f
    # vote at ~2 px of yaw over the search range, again at ~0.5 px around the best, then a
    # fine least-squares step over the inliers
    coarse = 2.0 / f
    yaws = motion.yaw + np.arange(-cfg.yaw_search_rad, cfg.yaw_search_rad + coarse, coarse)
    counts = np.count_nonzero(_out_of_plane(yaws, T, r, d_i, d_j) < tol, axis=1)
    step = 0.5 / f
    yaws = yaws[int(np.argmax(counts))] + np.arange(-4, 5) * step
    e = _out_of_plane(yaws, T, r, d_i, d_j)
    counts = np.count_nonzero(e < tol, axis=1)
    k = int(np.argmax(counts))
    if counts[k] < cfg.min_points:
        return none
    fine = yaws[k] + np.linspace(-step, step, 21)
    inl0 = e[k] < tol
    cost = np.sum(np.minimum(_out_of_plane(fine, T, r, d_i[inl0], d_j[inl0]), tol) ** 2, axis=1)
    yaw = float(fine[int(np.argmin(cost))])
    e1 = _out_of_plane(np.array([yaw]), T, r, d_i, d_j)[0]
    inl = e1 < tol
    # midpoint of the two rays: c_i + λ·d_i ≈ o_j + μ·R·d_j
    R = _rz(np.array([yaw]))[0]
    o_j = T + R @ r
    a = d_i[inl]
    b = d_j[inl] @ R.T
    w0 = r[None, :] - o_j[None, :]
    aa, bb, ab = np.sum(a * a, 1), np.sum(b * b, 1), np.sum(a * b, 1)
    aw, bw = np.sum(a * w0, 1), np.sum(b * w0, 1)
    den = aa * bb - ab * ab
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (ab * bw - bb * aw) / den
        mu = (aa * bw - ab * aw) / den
    cosang = ab / np.sqrt(aa * bb)
    parallax = np.arccos(np.clip(cosang, -1.0, 1.0))
    ok = (
        np.isfinite(lam)
        & (lam > 0)
        & (mu > 0)
        & (parallax >= math.radians(cfg.min_parallax_deg))
        & (lam <= cfg.max_depth_m)
    )
    idx = qi[inl][ok]
    Z = lam[ok]  # the camera ray has z = 1, so λ is the depth Z in node i's camera
    far_idx, far_Z = _far_points(qi[inl], d_i[inl], T + R @ r - r, parallax, tol, cfg)
    keep = ~np.isin(far_idx, idx)
    far_mask = np.concatenate((np.zeros(idx.size, bool), np.ones(int(keep.sum()), bool)))
    idx, Z = np.concatenate((idx, far_idx[keep])), np.concatenate((Z, far_Z[keep]))
    measured = view.depth_valid[idx]
    d_idx = view.depth_m[idx]
    usable = measured & np.isfinite(d_idx) & (d_idx > 0.0)  # a damaged depth never rescales
    scale, ratio = 1.0, math.nan
    if np.count_nonzero(usable) >= cfg.min_points:
        ratio = float(np.median(d_idx[usable] / Z[usable]))
        scale = float(np.clip(ratio, 0.8, 1.25))
    new = ~measured & ((Z * scale <= cfg.max_depth_m) | far_mask)
    if not np.any(new):
        return Triangulation(view, 0, yaw, int(np.count_nonzero(inl)), scale, ratio)
    depth = view.depth_m.copy()
    valid = view.depth_valid.copy()
    depth[idx[new]] = Z[new] * scale
    valid[idx[new]] = True
    n_new = int(np.count_nonzero(new))
    if cfg.fill_radius_px:
        filled = _fill_from_neighbours(view.uv, depth, valid, cfg.fill_radius_px, cfg.fill_min)
        n_new += int(np.count_nonzero(filled & ~valid))
        valid = valid | filled
    out = replace(view, depth_m=depth, depth_valid=valid)
    return Triangulation(out, n_new, yaw, int(np.count_nonzero(inl)), scale, ratio)


def _fill_from_neighbours(
    uv: FloatArray, depth: FloatArray, valid: NDArray[np.bool_], radius_px: float, least: int
) -> NDArray[np.bool_]:
    """Depth for keypoints without one from the keypoints with one around them, in place.

    A keypoint gets 1/median(1/Z_k) of the keypoints k with a depth within ``radius_px``
    when there are at least ``least`` of them (the median of inverse depths is robust to a
    few neighbours across a depth edge). Returns the mask of keypoints filled.
    """
    filled = np.zeros(valid.shape, dtype=bool)
    todo = np.flatnonzero(~valid)
    have = np.flatnonzero(valid & np.isfinite(depth) & (depth > 0.0))
    if todo.size == 0 or have.size < least:
        return filled
    d2 = np.sum((uv[todo, None, :] - uv[None, have, :]) ** 2, axis=2)
    near = d2 <= radius_px * radius_px
    count = np.count_nonzero(near, axis=1)
    rows = np.flatnonzero(count >= least)
    if rows.size == 0:
        return filled
    inv = np.where(near[rows], 1.0 / depth[have][None, :], np.nan)
    depth[todo[rows]] = 1.0 / np.nanmedian(inv, axis=1)
    filled[todo[rows]] = True
    return filled


def triangulated_view(
    cam: CameraModel,
    path: PathLike,
    index: int,
    view_of: Callable[[int], View],
    config: TaughtDepthConfig | None = None,
    odometry: PathOdometry | None = None,
) -> Triangulation:
    """:func:`triangulate_view` of node ``index`` with its :func:`partner_node`; with the
    path's ``odometry`` (integrated once by the caller) the partner and the motion come from it
    instead of walking the recorded commands."""
    cfg = config or TaughtDepthConfig()
    view = view_of(index)
    if not cfg.enabled or bool(np.all(view.depth_valid)):
        return Triangulation(view, 0, math.nan, 0, 1.0)  # nothing to triangulate
    if odometry is not None:
        j = odometry.partner(index, cfg)
        if j is None:
            return Triangulation(view, 0, math.nan, 0, 1.0)
        return triangulate_view(cam, view, view_of(j), odometry.motion(index, j), cfg)
    j = partner_node(path, index, cfg)
    if j is None:
        return Triangulation(view, 0, math.nan, 0, 1.0)
    return triangulate_view(cam, view, view_of(j), integrate_commands(path, index, j), cfg)
