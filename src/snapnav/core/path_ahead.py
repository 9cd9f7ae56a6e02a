"""The taught path ahead of a node, dead-reckoned from the recorded commands (pure).

The obstacle stage (:mod:`snapnav.core.arbiter.safety`) lays its corridor along the path the
robot is about to drive. In a dense repeat that is the taught path: the recorded commands from
the current node on. Their unicycle integral, with command k held from stamp k to stamp k+1,

    θ_{k+1} = θ_k + ω_k·Δt_k,   (x, y)_{k+1} = (x, y)_k + v_k·Δt_k·(cos, sin)(θ_k + ω_k·Δt_k/2),

gives every node's pose in one frame (:func:`dead_reckoned_poses`, once per path);
:func:`path_ahead` expresses the next metres of it in node *i*'s robot frame. Dead reckoning
drifts over a path's length, but over the two metres of a corridor the drift is the wheel slip
of two metres — centimetres.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def dead_reckoned_poses(stamps: ArrayLike, commands: ArrayLike) -> FloatArray:
    """(N, 3) poses (x, y, θ) of the N nodes in node 0's frame, from the recorded (vx, ωz).

    >>> dead_reckoned_poses([0.0, 1.0, 2.0], [[0.5, 0, 0, 0, 0, 0]] * 3).round(3).tolist()
    [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    c = np.asarray(commands, dtype=np.float64).reshape(-1, 6)
    n = t.size
    poses = np.zeros((n, 3))
    if n < 2:
        return poses
    dt = np.diff(t)
    v, w = c[:-1, 0], c[:-1, 5]
    dth = w * dt
    theta = np.concatenate([[0.0], np.cumsum(dth)])
    mid = theta[:-1] + 0.5 * dth
    poses[1:, 0] = np.cumsum(v * dt * np.cos(mid))
    poses[1:, 1] = np.cumsum(v * dt * np.sin(mid))
    poses[:, 2] = theta
    return poses


def path_ahead(
    poses: FloatArray, index: int, length_m: float, step_m: float = 0.1
) -> FloatArray | None:
    """The nodes after ``index`` up to ``length_m`` of path, in node ``index``'s frame (x
    forward, y left), as a polyline from the origin thinned to points at least ``step_m``
    apart (K×2); None when the path ahead is shorter than ``step_m`` (the end, or standing).

    >>> p = dead_reckoned_poses([0, 1, 2, 3], [[1, 0, 0, 0, 0, 0]] * 4)
    >>> path_ahead(p, 1, 5.0).tolist()
    [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    """
    n = poses.shape[0]
    if not 0 <= index < n - 1:
        return None
    x0, y0, th0 = poses[index]
    c, s = np.cos(th0), np.sin(th0)
    rel = poses[index:, :2] - (x0, y0)
    local = np.stack((c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]), axis=1)
    steps = np.hypot(*np.diff(local, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    within = local[arc <= length_m]
    if arc[-1] > length_m and within.shape[0] < local.shape[0]:
        within = np.vstack((within, local[within.shape[0]]))  # the first node beyond the length
    keep = [0]
    pts = within.tolist()  # plain floats: this loop runs once per repeat step
    lx, ly = pts[0]
    for k in range(1, len(pts)):
        x, y = pts[k]
        if math.hypot(x - lx, y - ly) >= step_m:
            keep.append(k)
            lx, ly = x, y
    if len(keep) < 2:
        return None
    return np.asarray(within[keep])
