"""``View``: what snapnav keeps of one camera frame — keypoints, descriptors, depth per keypoint.

A View is computed once per frame by :meth:`snapnav.VisualHoming.describe` and, for snapshots,
once at teach time and stored in the path map (thesis ch. 5: features, not images).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.frame import as_heading, as_stamp
from snapnav.errors import InputError


@dataclass(frozen=True, eq=False)
class View:
    """Keypoints of one image with their descriptors and depths.

    Shapes (N keypoints, D descriptor bytes or floats):

    - ``uv`` (N×2 float64): keypoint positions in pixels (undistorted when the camera has
      distortion), u right, v down.
    - ``size``, ``angle``, ``response`` (N, float32) and ``octave`` (N, int32): OpenCV's keypoint
      attributes.
    - ``descriptors`` (N×D): uint8 for binary detectors (BRISK, ORB, AKAZE), float32 for SIFT.
    - ``depth_m`` (N, float64): depth Z of each keypoint in metres; the depth model's constant
      where the depth image had no valid value (thesis 4.2.1).
    - ``depth_valid`` (N, bool): True where ``depth_m`` came from the depth image.
    - ``thumbnail`` (optional h×w uint8): the grey frame shrunk to 80×60, which the place index
      compares as a whole (:mod:`snapnav.core.localize.glance`). ``describe`` sets it; a view
      read back from a map has None (a map keeps its nodes' thumbnails beside the views).
    - ``heading_rad`` (optional): the robot's heading from a compass or an IMU when the frame
      was captured (:attr:`snapnav.Frame.heading_rad`); None: none.
    """

    uv: NDArray[np.float64]
    size: NDArray[np.float32]
    angle: NDArray[np.float32]
    response: NDArray[np.float32]
    octave: NDArray[np.int32]
    descriptors: NDArray[Any]  # uint8 (binary) or float32 (SIFT)
    depth_m: NDArray[np.float64]
    depth_valid: NDArray[np.bool_]
    feature_type: str
    image_width: int
    image_height: int
    stamp: float | None = None
    thumbnail: NDArray[np.uint8] | None = None
    heading_rad: float | None = None

    def __post_init__(self) -> None:
        n = self.uv.shape[0]
        if self.uv.ndim != 2 or self.uv.shape[1] != 2:
            raise InputError(f"View.uv must be N×2, got shape {self.uv.shape}")
        for name in ("size", "angle", "response", "octave", "depth_m", "depth_valid"):
            arr = getattr(self, name)
            if arr.shape != (n,):
                raise InputError(f"View.{name} must have shape ({n},), got {arr.shape}")
        if self.descriptors.ndim != 2 or self.descriptors.shape[0] != n:
            raise InputError(f"View.descriptors must be {n}×D, got shape {self.descriptors.shape}")
        if self.stamp is not None:
            object.__setattr__(self, "stamp", as_stamp(self.stamp, "View.stamp"))
        object.__setattr__(self, "heading_rad", as_heading(self.heading_rad, "View.heading_rad"))
        t = self.thumbnail
        if t is not None and (not isinstance(t, np.ndarray) or t.ndim != 2 or t.dtype != np.uint8):
            raise InputError("View.thumbnail must be an h×w uint8 array or None")

    @property
    def n(self) -> int:
        """Number of keypoints."""
        return int(self.uv.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def fallback_fraction(self) -> float:
        """Fraction of keypoints whose depth is the constant fallback (1.0 for an empty view)."""
        return 1.0 if self.n == 0 else float(1.0 - np.count_nonzero(self.depth_valid) / self.n)

    @property
    def is_binary(self) -> bool:
        """True for binary descriptors (matched by Hamming distance)."""
        return bool(self.descriptors.dtype == np.uint8)

    @classmethod
    def empty(
        cls, feature_type: str, image_width: int, image_height: int, descriptor_size: int = 64,
        binary: bool = True, stamp: float | None = None,
    ) -> View:  # fmt: skip
        """A view with no keypoints (a black or uniform image)."""
        dtype = np.uint8 if binary else np.float32
        return cls(
            uv=np.zeros((0, 2)), size=np.zeros(0, np.float32), angle=np.zeros(0, np.float32),
            response=np.zeros(0, np.float32), octave=np.zeros(0, np.int32),
            descriptors=np.zeros((0, descriptor_size), dtype), depth_m=np.zeros(0),
            depth_valid=np.zeros(0, bool), feature_type=feature_type, image_width=image_width,
            image_height=image_height, stamp=stamp,
        )  # fmt: skip

    def subset(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> View:
        """The view restricted to some keypoints (an index array or a boolean mask)."""
        return View(
            uv=self.uv[index], size=self.size[index], angle=self.angle[index],
            response=self.response[index], octave=self.octave[index],
            descriptors=self.descriptors[index], depth_m=self.depth_m[index],
            depth_valid=self.depth_valid[index], feature_type=self.feature_type,
            image_width=self.image_width, image_height=self.image_height, stamp=self.stamp,
            thumbnail=self.thumbnail, heading_rad=self.heading_rad,
        )  # fmt: skip
