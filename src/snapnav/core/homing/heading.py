"""A robust heading prior: histogram voting of the matches' horizontal shifts (Bearnav).

A robot that turns by Δθ moves every image point sideways by about fx·Δθ, whatever its depth;
translation adds a parallax that depends on the depth. Krajník et al. (Bearnav, 2017) steer on
the *mode* of the horizontal shifts of all matches, which survives a majority of wrong matches
as long as the right ones agree. With Δuᵢ = u*ᵢ − uᵢ (target minus current, pixels) over all
ratio-test matches:

    h_k = #{ i : ⌊(Δuᵢ + W) / b⌋ = k },     k* = argmax_k (h_{k−1} + h_k + h_{k+1})
    s = median{ Δuᵢ : |Δuᵢ − c_{k*}| ≤ 1.5·b },   support = that count / N

with W the image width, b the bin width (``bin_px``, scaled with the image: 8 px at 640 px) and
c_k the centre of bin k. ``s`` is the horizontal shift that takes the current view onto the
target's. A snapshot taken facing Δθ to the left of the current heading (robot z up) shows a
point straight ahead of it at u = cx − fx·tan Δθ in the current image, so s = fx·tan Δθ: s > 0
means the robot homes by turning left (ω_z > 0).

**Centre-equivalent shifts** (:func:`centre_shifts`). Under perspective a turn does not move
every pixel by the same amount: a point at azimuth φ, tan φ = (u − cx)/fx, moves by
fx·(tan(φ + Δθ) − tan φ), a quarter more at the edge of a 57° view than at the centre when
Δθ = 14°. What a turn keeps is the azimuth difference, φ* − φ = Δθ for every point (a rotation
about the camera's vertical axis), so each match votes with the shift of the image centre that
its azimuth difference means:

    Δuᵢ = fx·tan(φ*ᵢ − φᵢ) = (u*ᵢ − uᵢ) / (1 + (u*ᵢ − cx)(uᵢ − cx)/fx²)

(the tangent of a difference); equal to u* − u at the centre, exact for a pure turn anywhere.

:func:`vote_horizontal_shift` is pure and costs one ``np.bincount``. The pipeline reports the
vote in :class:`~snapnav.core.homing.result.HomingResult` (``shift_px``, ``shift_support``) and,
with ``HomingConfig.heading_prior = "seed"``, hands RANSAC only the matches that agree with the
vote within ``heading_window`` of the image width (the motion model still solves on them). With
``"check"`` (a ground robot's default) the vote checks a weak twist instead: where RANSAC kept
fewer than ``heading_check_max_inliers`` matches and the twist's heading θ = ω_z/λ disagrees,

    |fx·tan θ − s| > ``heading_check_tolerance`` · W,

RANSAC runs again on the matches within ``heading_window``·W of s, and its consensus replaces
the first when it agrees with the vote. With a dozen inliers a twist can share the shift
between a turn and a sideways step, or rest on a chance consensus of wrong matches; the mode of
all matches is the better judge then, and a strong homing (where beside the path the parallax
of a translation moves the vote) is never second-guessed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The bin width at 640 px of image width (scaled with the image).
DEFAULT_BIN_PX = 8.0


@dataclass(frozen=True)
class ShiftVote:
    """The voted horizontal shift ``shift_px`` (target minus current, px), the share of all
    matches that voted for it (``support`` ∈ [0, 1]) and how many matches voted (``n``)."""

    shift_px: float
    support: float
    n: int


def centre_shifts(u_current: FloatArray, u_target: FloatArray, cx: float, fx: float) -> FloatArray:
    """The centre-equivalent horizontal shifts fx·tan(φ* − φ) (N,) of matches at columns
    ``u_current`` and ``u_target`` (px) of a camera with principal point ``cx`` and focal
    length ``fx`` (module docstring); NaN where the azimuths differ by 90° or more.

    >>> f, cx, turn = 500.0, 320.0, math.radians(14)
    >>> u = np.array([320.0, 100.0, 600.0])                  # three points, a pure turn
    >>> phi = np.arctan((u - cx) / f)
    >>> u_star = cx + f * np.tan(phi + turn)
    >>> (u_star - u).round(1).tolist()                        # raw shifts differ …
    [124.7, 134.1, 190.3]
    >>> centre_shifts(u, u_star, cx, f).round(1).tolist()     # … the turn does not
    [124.7, 124.7, 124.7]
    """
    a = (np.asarray(u_target, np.float64) - cx) / fx
    b = (np.asarray(u_current, np.float64) - cx) / fx
    den = 1.0 + a * b
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 1e-6, fx * (a - b) / den, math.nan)


def vote_horizontal_shift(
    du: FloatArray, width: int, bin_px: float = DEFAULT_BIN_PX
) -> ShiftVote | None:
    """The mode of the horizontal shifts ``du`` (N,) of one image ``width`` px wide (see the
    module docstring); None for no matches (shifts of a whole width or more do not count).
    ``bin_px`` is at 640 px and scales with ``width``.

    >>> du = np.r_[np.full(30, 41.0), np.linspace(-300, 300, 20)]   # 30 agree, 20 scattered
    >>> v = vote_horizontal_shift(du, 640)
    >>> v.shift_px, round(v.support, 2)
    (41.0, 0.62)
    """
    d = np.asarray(du, dtype=np.float64).reshape(-1)
    d = d[np.isfinite(d) & (np.abs(d) < width)]  # a shift beyond the image is no turn seen
    if d.size == 0:
        return None
    b = bin_px * width / 640.0
    nbins = max(1, math.ceil(2 * width / b))
    k = np.clip(((d + width) // b).astype(np.intp), 0, nbins - 1)
    h = np.bincount(k, minlength=nbins)
    smooth = h.copy()
    smooth[1:] += h[:-1]
    smooth[:-1] += h[1:]
    best = int(np.argmax(smooth))
    centre = (best + 0.5) * b - width
    near = d[np.abs(d - centre) <= 1.5 * b]
    return ShiftVote(float(np.median(near)), float(near.size / d.size), int(d.size))
