"""Feature detection and description: a detector registry and :func:`describe` (thesis 4.2.2).

A *detector* finds keypoints in a grey image and computes one descriptor per keypoint. The thesis
uses BRISK (Leutenegger et al. 2011) for its speed at SIFT-like matching quality; snapnav keeps it
as the default and registers ORB, AKAZE and SIFT beside it. Further detectors plug in with
:func:`register_detector`.

*Upright* detectors describe every keypoint at orientation 0 (the image's own up). A robot's
camera stays upright, so orientation invariance buys nothing in teach and repeat and costs
distinctiveness: the descriptor of a corner seen under other light may be sampled at another
estimated angle (Krajník et al., GRIEF, 2017). ``orb_upright`` (ORB's keypoints, its rBRIEF
pattern steered to 0) and ``akaze_upright`` (AKAZE's MLDB_UPRIGHT) need plain OpenCV; with the
contrib modules (``cv2.xfeatures2d``, opencv-contrib-python) ``brisk_teblid`` (BRISK keypoints,
upright TEBLID, Suárez et al. 2021), ``orb_teblid`` and ``star_brief`` (CenSurE + BRIEF, Calonder
et al. 2010) are registered too.

*Normalisation* (``FeatureConfig.normalize = "clahe"``, the default) equalises the grey image before
detection with contrast-limited adaptive histogram equalisation (Zuiderveld 1994): the histogram
of each of 8×8 tiles is clipped at ``clip`` × its mean bin count, equalised, and the tiles'
mappings are interpolated bilinearly. It restores the local contrast of dark, washed-out or
hazy regions, so that a detector's fixed threshold (BRISK's FAST score) finds their corners
again: binary descriptors compare intensities and survive a monotonic brightness change, the
detection threshold does not.

*Selection* (``FeatureConfig.max_features``, ``grid``): a 640×480 frame of a textured scene
gives BRISK 1,500–2,000 keypoints, crowded where the texture is strongest. The cap keeps at
most ``max_features`` spread over a grid of cells: in round r every cell gives its r-th
strongest keypoint, rounds are taken in order (within a round the stronger first) until the cap
is reached (:func:`select_keypoints`). Every cell with texture keeps its strongest keypoints, so
the points cover the image (what constrains a twist) instead of piling up on one poster. For
detectors whose detection and description are separate steps (BRISK, and the upright
detectors, registered with ``select_before_compute``) the selection runs between them: only the
kept keypoints are described, and fewer are matched.

:func:`describe` turns one camera frame (grey or BGR image, optional depth image) into a
:class:`~snapnav.core.view.View`: keypoint positions (undistorted when the camera has distortion),
descriptors, and a depth per keypoint sampled robustly from the depth image, with the camera's
constant fallback depth where there is no valid measurement (thesis 4.2.1).

Accepted inputs (checked at the boundary, :mod:`snapnav.errors` on violation):

- image: ``uint8`` H×W (grey), H×W×1, or H×W×3 (BGR, converted to grey). ``uint16`` and float
  images are rejected: their brightness scale (10-, 12- or 16-bit; 0–1 or 0–255) cannot be known
  here and guessing would silently change which features are found — convert them to 8 bit first.
  H×W must equal the camera model's height×width.
- depth: H×W (the image's size), ``float32``/``float64`` in metres, or ``uint16`` in the depth
  model's units (multiplied by ``camera.depth.scale``, e.g. 0.001 for millimetres). NaN, ±inf and
  0 are *missing* measurements (Kinect, OpenNI), not errors; so is an all-missing depth image.

This module is core: it reads no files and keeps no state besides a cache of constructed detectors.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Final, Literal, Protocol, runtime_checkable

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.view import View
from snapnav.errors import ConfigError, DepthError, ImageError

__all__ = [
    "DEFAULT_FEATURE_TYPE",
    "Detector",
    "FeatureConfig",
    "UprightDetector",
    "create_detector",
    "describe",
    "detector_names",
    "normalize_grey",
    "register_detector",
    "sample_depth",
    "select_keypoints",
    "taught_downscale",
    "to_grey",
]

#: The thesis's detector (4.2.2).
DEFAULT_FEATURE_TYPE = "fast_brisk"

#: The detectors that describe keypoints at orientation 0 (those registered, see the docstring).
UPRIGHT_TYPES = (
    "orb_upright",
    "akaze_upright",
    "fast_orb",
    "brisk_teblid",
    "orb_teblid",
    "star_brief",
)

#: Image normalisations before detection (:func:`normalize_grey`); ``"auto"`` is CLAHE, except
#: that a boat's :class:`~snapnav.core.navigator.Navigator` resolves it to ``"none"``.
Normalize = Literal["auto", "none", "clahe"]

#: CLAHE's clip limit (× the mean bin count of a tile) and tile grid.
CLAHE_CLIP = 2.0
CLAHE_TILES = (8, 8)

#: Half-width of the depth neighbourhood sampled around each keypoint (2 → 5×5 pixels).
DEPTH_WINDOW_RADIUS = 2

#: The default grid (columns, rows) the keypoint cap spreads over: cells of 80×80 px at 640×480.
DEFAULT_GRID = (8, 6)

#: The default keypoint cap. ORB's own default budget; for BRISK on the rendered benchmark
#: frames (``bench/homing.py``: 1,500–1,900 keypoints on a textured 640×480 office frame) the
#: twist error against the simulator's true pose was the same as with every keypoint (median
#: 2.1° and 4.4° against 2.3° and 4.4° on offset pairs and repeat frames), at 15 ms less per
#: frame on textured views; 300 lost accuracy on repeat frames (5.2–5.7°), and the same 500
#: without the grid lost more (3.5° and 7.3°).
DEFAULT_MAX_FEATURES = 500


@runtime_checkable
class Detector(Protocol):
    """What :func:`describe` needs of a detector (OpenCV's ``Feature2D`` satisfies it).

    ``detectAndCompute(grey, None)`` returns N keypoints (``cv2.KeyPoint``) and an N×D descriptor
    array (None when N = 0); ``descriptorSize()`` gives D and ``descriptorType()`` the OpenCV
    element type (``cv2.CV_8U`` for binary descriptors, ``cv2.CV_32F`` for SIFT).
    """

    def detectAndCompute(
        self, image: NDArray[np.uint8], mask: None
    ) -> tuple[Sequence[Any], NDArray[Any] | None]: ...

    def descriptorSize(self) -> int: ...

    def descriptorType(self) -> int: ...


@runtime_checkable
class SplitDetector(Detector, Protocol):
    """A :class:`Detector` whose detection and description can run apart (OpenCV's
    ``Feature2D``): ``detect(grey, None)`` gives keypoints, ``compute(grey, keypoints)`` their
    descriptors (and the keypoints it kept: it may drop some near the border)."""

    def detect(self, image: NDArray[np.uint8], mask: None) -> Sequence[Any]: ...

    def compute(
        self, image: NDArray[np.uint8], keypoints: Sequence[Any]
    ) -> tuple[Sequence[Any], NDArray[Any] | None]: ...


#: A factory builds a detector from keyword parameters and an optional keypoint budget.
DetectorFactory = Callable[[Mapping[str, Any], int | None], Detector]


@dataclass(frozen=True, eq=False)
class FeatureConfig:
    """Which detector to use and how.

    Attributes:
        type: a registered detector name (:func:`detector_names`): ``"fast_brisk"`` (default:
            FAST corners, BRISK descriptors), ``"brisk"`` (OpenCV's BRISK, thesis 4.2.2),
            ``"orb"``, ``"akaze"``, ``"sift"``, …
        params: keyword arguments of the OpenCV constructor (``{"thresh": 40}`` for BRISK,
            ``{"nfeatures": 1000}`` for ORB, …).
        max_features: keep at most this many keypoints (default 500), spread over ``grid`` by
            response (:func:`select_keypoints`; None: all). ORB and SIFT also get it as their own
            ``nfeatures`` budget. BRISK and the upright detectors select before description
            (only the kept keypoints are described); AKAZE after it (saves matching only).
        grid: (columns, rows) of the cells the cap spreads the keypoints over; None: the
            strongest of the whole image.
        normalize: ``"clahe"``, ``"none"`` or ``"auto"`` (default): equalise the grey image
            before detection (contrast-limited adaptive histogram equalisation,
            :func:`normalize_grey`). On the 10,000-node map of ``bench/localize_map.py`` it
            took localization at dusk from 91 % to 100 % correct with the closed loop of the
            evaluation worlds unchanged (``docs/appearance.md``). ``"auto"`` is CLAHE for a
            ground robot and none for a boat (the navigator resolves it): on water CLAHE turns
            the waves' glitter into corners (harbor at 4.5 m/s: 3.4 m off the path instead of
            under 2.5 m).
    """

    type: str = DEFAULT_FEATURE_TYPE
    params: Mapping[str, Any] = field(default_factory=dict)
    max_features: int | None = DEFAULT_MAX_FEATURES
    grid: tuple[int, int] | None = DEFAULT_GRID
    normalize: Normalize = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.type, str) or not self.type:
            raise ConfigError(f"FeatureConfig.type must be a detector name, got {self.type!r}")
        object.__setattr__(self, "type", self.type.lower())
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        if self.max_features is not None and (
            not isinstance(self.max_features, int) or self.max_features < 1
        ):
            raise ConfigError(
                f"FeatureConfig.max_features must be a positive int or None, "
                f"got {self.max_features!r}"
            )
        if self.grid is not None:
            g = tuple(self.grid)
            if len(g) != 2 or not all(isinstance(c, int) and c >= 1 for c in g):
                raise ConfigError(
                    f"FeatureConfig.grid must be (columns, rows) of positive ints or None, "
                    f"got {self.grid!r}"
                )
            object.__setattr__(self, "grid", g)
        if self.normalize not in ("auto", "none", "clahe"):
            raise ConfigError(
                f"FeatureConfig.normalize must be 'auto', 'none' or 'clahe', got {self.normalize!r}"
            )

    def key(self) -> tuple[Any, ...]:
        """A hashable identity of the detector (for caching detectors; normalisation is not
        part of the detector)."""
        return (self.type, tuple(sorted(self.params.items())), self.max_features)


# -- registry ---------------------------------------------------------------------------------

_REGISTRY: dict[str, DetectorFactory] = {}
_CACHE: dict[tuple[Any, ...], Detector] = {}
_SELECT_FIRST: set[str] = set()


def register_detector(
    name: str, factory: DetectorFactory, *, select_before_compute: bool = False
) -> None:
    """Register (or replace) a detector factory under ``name`` (case-insensitive).

    ``factory(params, max_features)`` returns a :class:`Detector`; ``max_features`` is a hint that
    detectors with their own budget (ORB, SIFT) may use — :func:`describe` enforces it anyway.
    ``select_before_compute``: the detector is a :class:`SplitDetector` whose separate
    ``detect`` and ``compute`` cost no more than ``detectAndCompute`` (BRISK; not ORB, SIFT or
    AKAZE, whose ``compute`` builds the scale space again), so :func:`describe` selects the
    capped keypoints between the two and describes only those.
    """
    if not name or not isinstance(name, str):
        raise ConfigError(f"detector name must be a non-empty string, got {name!r}")
    _REGISTRY[name.lower()] = factory
    if select_before_compute:
        _SELECT_FIRST.add(name.lower())
    else:
        _SELECT_FIRST.discard(name.lower())
    for key in [k for k in _CACHE if k[0] == name.lower()]:
        del _CACHE[key]


def detector_names() -> tuple[str, ...]:
    """The registered detector names, sorted."""
    return tuple(sorted(_REGISTRY))


def create_detector(config: FeatureConfig) -> Detector:
    """A detector for ``config`` (constructed once per distinct configuration, then reused)."""
    try:
        key: tuple[Any, ...] | None = config.key()
        hash(key)
    except TypeError:
        key = None  # unhashable parameter values: build a fresh detector
    if key is not None and key in _CACHE:
        return _CACHE[key]
    factory = _REGISTRY.get(config.type)
    if factory is None:
        raise ConfigError(
            f"unknown feature type {config.type!r}; registered: {', '.join(detector_names())}"
        )
    try:
        detector = factory(config.params, config.max_features)
    except (TypeError, ValueError, cv2.error) as exc:
        raise ConfigError(
            f"cannot create {config.type} detector with params {dict(config.params)}: {exc}"
        ) from exc
    if key is not None:
        _CACHE[key] = detector
    return detector


def _brisk(params: Mapping[str, Any], max_features: int | None) -> Detector:
    det: Detector = cv2.BRISK.create(**params)
    return det


def _orb(params: Mapping[str, Any], max_features: int | None) -> Detector:
    kw = dict(params)
    if max_features is not None:
        kw.setdefault("nfeatures", max_features)
    det: Detector = cv2.ORB.create(**kw)
    return det


def _akaze(params: Mapping[str, Any], max_features: int | None) -> Detector:
    det: Detector = cv2.AKAZE.create(**params)
    return det


def _sift(params: Mapping[str, Any], max_features: int | None) -> Detector:
    kw = dict(params)
    if max_features is not None:
        kw.setdefault("nfeatures", max_features)
    det: Detector = cv2.SIFT.create(**kw)
    return det


class _ExtractorDescribed:
    """What a detector whose descriptors come from ``self._extractor`` (an OpenCV
    ``Feature2D``) shares: ``detectAndCompute`` as ``compute(detect(…))`` and the extractor's
    descriptor size and type. Subclasses set ``_extractor`` and define ``detect``/``compute``."""

    _extractor: Any

    def detect(self, image: NDArray[np.uint8], mask: None) -> Sequence[Any]:
        raise NotImplementedError

    def compute(
        self, image: NDArray[np.uint8], keypoints: Sequence[Any]
    ) -> tuple[Sequence[Any], NDArray[Any] | None]:
        raise NotImplementedError

    def detectAndCompute(
        self, image: NDArray[np.uint8], mask: None
    ) -> tuple[Sequence[Any], NDArray[Any] | None]:
        return self.compute(image, self.detect(image, mask))

    def descriptorSize(self) -> int:
        return int(self._extractor.descriptorSize())

    def descriptorType(self) -> int:
        return int(self._extractor.descriptorType())


class UprightDetector(_ExtractorDescribed):
    """Keypoints of one detector, described at orientation 0 by another extractor.

    ``detectAndCompute`` runs ``detector.detect``, sets every keypoint's angle to 0 and runs
    ``extractor.compute``: the descriptor pattern is sampled in the image's own axes (upright).
    Satisfies :class:`Detector`.
    """

    def __init__(self, detector: Any, extractor: Any) -> None:
        self._detector = detector
        self._extractor = extractor

    def detect(self, image: NDArray[np.uint8], mask: None) -> Sequence[Any]:
        found: Sequence[Any] = self._detector.detect(image, mask)
        return found

    def compute(
        self, image: NDArray[np.uint8], keypoints: Sequence[Any]
    ) -> tuple[Sequence[Any], NDArray[Any] | None]:
        upright = [
            cv2.KeyPoint(k.pt[0], k.pt[1], k.size, 0.0, k.response, k.octave, k.class_id)
            for k in keypoints
        ]
        if not upright:
            return (), None
        kept, descriptors = self._extractor.compute(image, upright)
        return kept, descriptors


def _orb_upright(params: Mapping[str, Any], max_features: int | None) -> Detector:
    orb = _orb(params, max_features)
    return UprightDetector(orb, orb)


def _akaze_upright(params: Mapping[str, Any], max_features: int | None) -> Detector:
    kw = {"descriptor_type": cv2.AKAZE_DESCRIPTOR_MLDB_UPRIGHT, **params}
    det: Detector = cv2.AKAZE.create(**kw)
    return det


def _xfeatures2d() -> Any:
    """OpenCV's contrib module of descriptors (None without opencv-contrib)."""
    return getattr(cv2, "xfeatures2d", None)


def _brisk_teblid(params: Mapping[str, Any], max_features: int | None) -> Detector:
    # TEBLID's sampling window for BRISK's keypoint sizes (OpenCV's documented scale: 5.0)
    x2d = _xfeatures2d()
    return UprightDetector(cv2.BRISK.create(**params), x2d.TEBLID.create(5.0))


def _orb_teblid(params: Mapping[str, Any], max_features: int | None) -> Detector:
    x2d = _xfeatures2d()
    return UprightDetector(_orb(params, max_features), x2d.TEBLID.create(1.0))


def _star_brief(params: Mapping[str, Any], max_features: int | None) -> Detector:
    x2d = _xfeatures2d()
    star = x2d.StarDetector.create(**params)
    return UprightDetector(star, x2d.BriefDescriptorExtractor.create(32))


class PyramidCorners(_ExtractorDescribed):
    """FAST-9 corners on a small image pyramid, described by BRISK or ORB (``fast_brisk``,
    ``fast_orb``).

    Level l of ``levels`` is the grey image resized by 1/sˡ (s = ``scale``, bilinear);
    FAST-9/16 (Rosten & Drummond 2006, the segment test BRISK's AGAST also runs) with
    non-maximum suppression finds corners on each level at ``threshold``. A corner found at
    (u, v) on level l is the keypoint (sˡu, sˡv) of size ``size``·sˡ, octave l and the FAST
    score as response; corners within ``border`` · size of the image edge, where the
    descriptor's pattern would not fit, are dropped before the cap so that it is not spent on
    them. The descriptor is computed only for the keypoints :func:`describe` keeps.

    It does less than BRISK's own detector on purpose: BRISK searches 3 octaves and their
    intra-octaves with a 3-D non-maximum suppression and refines every keypoint's position and
    scale, then computes an orientation for each of the 1,500–2,000 keypoints of a textured
    640×480 frame before the cap keeps 500. In teach and repeat the scale between a snapshot
    and the current view changes little (the robot is within a metre of the taught pose), so
    three levels 1.5× apart cover it; the orientation and descriptor are computed for the kept
    keypoints only. ``bench/homing.py`` measures it against BRISK (speed and twist accuracy).

    With ``downscale`` d > 1 level 0 is the image reduced by d (area averaging): corners are
    found and described there, a quarter of the pixels for d = 2, and a corner at (u, v) of the
    reduced image is the keypoint (d·(u + ½) − ½, d·(v + ½) − ½) of size d·``size``·sˡ in
    the full image, where its depth is sampled. Teach and repeat should use the same d (it is
    one of the map's feature parameters).
    """

    def __init__(
        self,
        extractor: Any,
        *,
        threshold: int = 20,
        levels: int = 3,
        scale: float = 1.5,
        size: float = 12.0,
        border: float = 1.7,
        upright: bool = False,
        downscale: int = 1,
    ) -> None:
        if not 1 <= int(levels) <= 8 or not 1.0 < float(scale) <= 2.0:
            raise ValueError(f"levels must be 1..8 and scale in (1, 2], got {levels}, {scale}")
        if int(downscale) != downscale or not 1 <= int(downscale) <= 4:
            raise ValueError(f"downscale must be an integer 1..4, got {downscale!r}")
        self._fast = cv2.FastFeatureDetector.create(
            int(threshold), True, cv2.FAST_FEATURE_DETECTOR_TYPE_9_16
        )
        self._extractor = extractor
        self.levels = int(levels)
        self.scale = float(scale)
        self.size = float(size)
        self.border = float(border)
        self.upright = bool(upright)
        self.downscale = int(downscale)

    def reduced(self, grey: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The image the corners are found and described on: ``grey`` itself, or reduced by
        ``downscale`` d (area averaging, ⌊W/d⌋×⌊H/d⌋)."""
        d = self.downscale
        if d == 1:
            return grey
        h, w = grey.shape[:2]
        need = math.ceil(2 * self.border * self.size) + 1
        if min(w // d, h // d) < need:
            raise ImageError(
                f"a {w}×{h} image reduced by {d} ({w // d}×{h // d}) is too small for these "
                f"keypoints: the descriptor needs at least {need}×{need} pixels there; use a "
                f"smaller downscale"
            )
        small = cv2.resize(grey, (w // d, h // d), interpolation=cv2.INTER_AREA)
        return np.asarray(small, dtype=np.uint8)

    def candidates(
        self, image: NDArray[np.uint8]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
        """Every corner of every level: positions (N×2, level-0 pixels), FAST scores (N,) and
        levels (N,)."""
        h, w = image.shape[:2]
        need = math.ceil(2 * self.border * self.size) + 1
        if min(h, w) < need:
            raise ImageError(
                f"a {w}×{h} image is too small for these keypoints: the descriptor needs at "
                f"least {need}×{need} pixels"
            )
        uvs, responses, octaves = [], [], []
        for level in range(self.levels):
            f = self.scale**level
            img: NDArray[Any] = image
            if level > 0:
                lw, lh = round(w / f), round(h / f)
                if min(lw, lh) < 16:
                    break
                img = cv2.resize(image, (lw, lh), interpolation=cv2.INTER_LINEAR)
            kps = self._fast.detect(img, None)
            if not kps:
                continue
            uv = np.asarray(cv2.KeyPoint.convert(kps), np.float64).reshape(-1, 2) * f
            margin = self.border * self.size * f
            inside = (
                (uv[:, 0] >= margin)
                & (uv[:, 0] < w - margin)
                & (uv[:, 1] >= margin)
                & (uv[:, 1] < h - margin)
            )
            uvs.append(uv[inside])
            responses.append(np.fromiter(map(_RESPONSE, kps), np.float64, len(kps))[inside])
            octaves.append(np.full(int(inside.sum()), level, np.intp))
        if not uvs:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.intp)
        return np.concatenate(uvs), np.concatenate(responses), np.concatenate(octaves)

    def keypoints(self, uv: NDArray[np.float64], octave: NDArray[np.intp]) -> list[Any]:
        """``cv2.KeyPoint`` objects for the given corners (size ``size``·sˡ, octave l, angle
        and response unset), grouped by level in the order given (built in C, one call per
        level)."""
        out: list[Any] = []
        for level in np.unique(octave).tolist():
            pts = np.ascontiguousarray(uv[octave == level], np.float32)
            size = float(self.size * self.scale**level)
            out.extend(cv2.KeyPoint.convert(pts, size, 0.0, int(level)))  # type: ignore[call-overload]
        if self.upright:  # the extractor keeps a given angle (ORB): describe at 0, upright
            for k in out:
                k.angle = 0.0
        return out

    def detect(self, image: NDArray[np.uint8], mask: None) -> Sequence[Any]:
        uv, response, octave = self.candidates(image)
        kps = self.keypoints(uv, octave)
        for k, r in zip(kps, response[np.argsort(octave, kind="stable")].tolist(), strict=True):
            k.response = r
        return kps

    def compute(
        self, image: NDArray[np.uint8], keypoints: Sequence[Any]
    ) -> tuple[Sequence[Any], NDArray[Any] | None]:
        if len(keypoints) == 0:
            return (), None
        kept, descriptors = self._extractor.compute(image, list(keypoints))
        return kept, descriptors


class BuiltAside:
    """An OpenCV extractor constructed on a worker thread, for an extractor slow to construct.

    ``cv2.BRISK.create`` spends about 40 ms building its sampling pattern (its 60 points and
    their rotations). OpenCV releases the GIL while it works, so a navigator's start goes on
    meanwhile — the map's recorded commands are read, the first frame is converted, normalised
    and its corners found — and the first call that needs the extractor waits for it
    (``result()``; an exception raised by ``factory`` is raised there). Attribute access is
    forwarded to the built extractor.
    """

    def __init__(self, factory: Callable[[], Any]) -> None:
        self._factory = factory
        self._pid = os.getpid()
        self._future = _builder().submit(factory)
        self._built: Any = None

    def result(self) -> Any:
        """The built extractor (waits for it; built here in a process forked before it was
        ready, where the worker thread does not exist)."""
        if self._built is None:
            if os.getpid() != self._pid and not self._future.done():
                self._built = self._factory()
            else:
                self._built = self._future.result()
        return self._built

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):  # not forwarded (and unset while unpickling or copying)
            raise AttributeError(name)
        return getattr(self.result(), name)


_BUILDER: list[ThreadPoolExecutor] = []
_BUILDER_LOCK = threading.Lock()


def _builder() -> ThreadPoolExecutor:
    """The one worker thread that builds extractors aside (started on first use)."""
    with _BUILDER_LOCK:
        if not _BUILDER:
            _BUILDER.append(ThreadPoolExecutor(1, thread_name_prefix="snapnav-extractor"))
        return _BUILDER[0]


def _forget_builder() -> None:
    """In a forked child: the parent's worker thread does not exist there; start another."""
    _BUILDER.clear()


os.register_at_fork(after_in_child=_forget_builder)


def taught_downscale(view: View, detector: Any) -> int | None:
    """The ``downscale`` a :class:`PyramidCorners` detector's ``view`` was described with, read
    from its level-0 keypoint sizes (d·``size``); None for another detector or no level-0
    keypoint."""
    if not isinstance(detector, PyramidCorners) or view.n == 0:
        return None
    level0 = view.size[view.octave == 0]
    if level0.size == 0:
        return None
    return max(1, round(float(np.median(level0)) / detector.size))


def _fast_brisk(params: Mapping[str, Any], max_features: int | None) -> Detector:
    kw = dict(params)
    return PyramidCorners(BuiltAside(cv2.BRISK.create), **kw)


def _fast_orb(params: Mapping[str, Any], max_features: int | None) -> Detector:
    kw = {"scale": 1.5, "levels": 3, "size": 31.0, "border": 1.0, "upright": True, **params}
    # ORB's compute reads each keypoint's level from its octave and builds its own pyramid
    # with scaleFactor; it must be the corners' pyramid
    orb = cv2.ORB.create(nlevels=int(kw["levels"]), scaleFactor=float(kw["scale"]))
    return PyramidCorners(orb, **kw)


register_detector("brisk", _brisk, select_before_compute=True)
register_detector("orb", _orb)
register_detector("fast_brisk", _fast_brisk, select_before_compute=True)
register_detector("fast_orb", _fast_orb, select_before_compute=True)
register_detector("akaze", _akaze)
register_detector("sift", _sift)
register_detector("orb_upright", _orb_upright, select_before_compute=True)
register_detector("akaze_upright", _akaze_upright)
if _xfeatures2d() is not None:  # opencv-contrib installed instead of opencv
    register_detector("brisk_teblid", _brisk_teblid, select_before_compute=True)
    register_detector("orb_teblid", _orb_teblid, select_before_compute=True)
    register_detector("star_brief", _star_brief, select_before_compute=True)


def resolved_normalize(method: Normalize, robot: str) -> Normalize:
    """``method`` with ``"auto"`` resolved for a robot type: ``"none"`` for a boat (on water CLAHE
    turns the waves' glitter into corners), ``"clahe"`` otherwise.

    >>> resolved_normalize("auto", "boat"), resolved_normalize("auto", "diff_drive")
    ('none', 'clahe')
    """
    if method != "auto":
        return method
    return "none" if robot == "boat" else "clahe"


def normalize_grey(grey: NDArray[np.uint8], method: Normalize) -> NDArray[np.uint8]:
    """The grey image (H×W uint8) normalised before detection: ``"none"`` returns it unchanged,
    ``"clahe"`` (and ``"auto"``) equalises it tile by tile (8×8 tiles, clip limit 2, see the
    module docstring).

    >>> flat = np.full((32, 32), 40, np.uint8)
    >>> int(normalize_grey(flat, "clahe").std())   # a uniform image stays uniform
    0
    """
    if method == "none":
        return grey
    clahe = cv2.createCLAHE(clipLimit=CLAHE_CLIP, tileGridSize=CLAHE_TILES)
    out: NDArray[np.uint8] = np.asarray(clahe.apply(grey), np.uint8)
    return out


# -- input checks -----------------------------------------------------------------------------


#: The (width, height) of the grey thumbnail of every described frame (``View.thumbnail``).
THUMBNAIL_PX: Final = (80, 60)


def thumbnail(
    image: NDArray[Any], size: tuple[int, int] = THUMBNAIL_PX
) -> NDArray[np.uint8] | None:
    """The grey ``size`` = (width, height) thumbnail of an H×W grey or H×W×3 uint8 image (area
    interpolation; the colour image is shrunk first, which equals grey-then-shrink up to
    rounding since both are linear); None for anything else."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or min(img.shape[:2]) < 1:
        return None
    small = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    if small.ndim == 3:
        if small.shape[2] != 3:
            return None
        small = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY)
    return np.asarray(small, dtype=np.uint8)


def to_grey(image: NDArray[Any], camera: CameraModel | None = None) -> NDArray[np.uint8]:
    """Check an image and return it as contiguous H×W ``uint8`` grey.

    Accepts ``uint8`` H×W, H×W×1 and H×W×3 (BGR). Raises :class:`~snapnav.errors.ImageError` for
    anything else, and when ``camera`` is given and H×W differs from its height×width.
    """
    if not isinstance(image, np.ndarray):
        raise ImageError(f"image must be a numpy array, got {type(image).__name__}")
    if image.size == 0:
        raise ImageError(f"image is empty (shape {image.shape})")
    if image.dtype != np.uint8:
        raise ImageError(
            f"image must be uint8 (grey H×W or BGR H×W×3), got dtype {image.dtype}; "
            "convert 16-bit or float images to 8 bit first"
        )
    if image.ndim == 3 and image.shape[2] == 3:
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif image.ndim == 3 and image.shape[2] == 1:
        grey = image[:, :, 0]
    elif image.ndim == 2:
        grey = image
    else:
        raise ImageError(f"image must be H×W grey or H×W×3 BGR, got shape {image.shape}")
    if camera is not None and grey.shape != (camera.height, camera.width):
        raise ImageError(
            f"image is {grey.shape[1]}×{grey.shape[0]} (W×H) but the camera model is "
            f"{camera.width}×{camera.height}"
        )
    return np.ascontiguousarray(grey)


def _check_depth(depth: NDArray[Any], shape: tuple[int, int]) -> NDArray[Any]:
    """Check a depth image's type, dtype and size against the image's (H, W)."""
    if not isinstance(depth, np.ndarray):
        raise DepthError(f"depth must be a numpy array, got {type(depth).__name__}")
    if depth.dtype not in (np.float32, np.float64, np.uint16):
        raise DepthError(
            f"depth must be float32/float64 metres or uint16 (scaled by camera.depth.scale), "
            f"got dtype {depth.dtype}"
        )
    d = depth[:, :, 0] if depth.ndim == 3 and depth.shape[2] == 1 else depth
    if d.shape != shape:
        raise DepthError(
            f"depth image has shape {depth.shape} but the image is {shape[0]}×{shape[1]} (H×W)"
        )
    return d


# -- depth per keypoint -----------------------------------------------------------------------


def sample_depth(
    depth: NDArray[Any],
    uv: NDArray[np.float64],
    camera: CameraModel,
    radius: int = DEPTH_WINDOW_RADIUS,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Depth Z (metres) at each keypoint: the median of the valid values around it (thesis 4.2.1).

    Args:
        depth: H×W depth image (float metres, or uint16 times ``camera.depth.scale``).
        uv: N×2 pixel positions in the depth image (u right, v down).
        camera: supplies the valid range [min_m, max_m], the scale and the fallback depth.
        radius: half-width of the square window ((2r+1)² pixels, clipped at the border).

    Returns:
        ``(depth_m, valid)``, both shape (N,): the median of the window's values that are finite,
        non-zero and inside the range; ``camera.depth.fallback_m`` where the window holds none.
        Vectorised: one gather of N×(2r+1)² values and one sort.
    """
    n = uv.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=bool)
    h, w = depth.shape
    offsets = np.arange(-radius, radius + 1)
    cols = np.rint(uv[:, 0]).astype(np.intp)[:, None] + offsets[None, :]  # N×k
    rows = np.rint(uv[:, 1]).astype(np.intp)[:, None] + offsets[None, :]  # N×k
    np.clip(cols, 0, w - 1, out=cols)
    np.clip(rows, 0, h - 1, out=rows)
    window = depth[rows[:, :, None], cols[:, None, :]].reshape(n, -1)  # N×k²
    metres = window.astype(np.float64)
    if depth.dtype == np.uint16:
        metres *= camera.depth.scale
    ok = camera.depth.valid(metres)  # finite and within [min_m, max_m]; 0 is below min_m
    count = ok.sum(axis=1)
    metres[~ok] = np.inf  # sorts invalid values to the end of each row
    metres.sort(axis=1)
    lo = np.maximum((count - 1) // 2, 0)
    hi = np.maximum(count // 2, 0)
    idx = np.arange(n)
    with np.errstate(invalid="ignore"):
        median = 0.5 * (metres[idx, lo] + metres[idx, hi])
    valid = count > 0
    depth_m = np.where(valid, median, camera.depth.fallback_m)
    return depth_m, valid


# -- describe ---------------------------------------------------------------------------------

_KEYPOINT_ATTRS = operator.attrgetter("size", "angle", "response", "octave")
_RESPONSE = operator.attrgetter("response")
_ANGLE = operator.attrgetter("angle")


def select_keypoints(
    uv: NDArray[np.float64],
    response: NDArray[Any],
    max_features: int | None,
    size: tuple[int, int],
    grid: tuple[int, int] | None = DEFAULT_GRID,
) -> NDArray[np.intp] | None:
    """Which of N keypoints the cap keeps: sorted indices, or None to keep all (N ≤ cap).

    With ``grid`` = (C, R) the W×H image (``size``) is cut into C×R cells. A keypoint's *rank*
    is its place among its cell's keypoints by descending response (0: the cell's strongest).
    The kept keypoints are the first ``max_features`` ordered by (rank, −response): every cell's
    strongest first, then every cell's second, …, a round ordered by response. Without a grid
    the ``max_features`` strongest are kept. Ties go to the earlier keypoint.

    >>> uv = np.array([[10.0, 10], [20, 10], [30, 10], [600, 400]])
    >>> select_keypoints(uv, np.array([5.0, 9, 7, 1]), 2, (640, 480), (2, 1)).tolist()
    [1, 3]
    >>> select_keypoints(uv, np.array([5.0, 9, 7, 1]), 2, (640, 480), None).tolist()
    [1, 2]
    """
    n = int(response.shape[0])
    if max_features is None or n <= max_features:
        return None
    neg = -np.asarray(response, dtype=np.float64)
    if grid is None:
        keep = np.lexsort((np.arange(n), neg))[:max_features]
        return np.sort(keep).astype(np.intp)
    cols, rows = grid
    w, h = size
    cx = np.clip((uv[:, 0] * (cols / w)).astype(np.intp), 0, cols - 1)
    cy = np.clip((uv[:, 1] * (rows / h)).astype(np.intp), 0, rows - 1)
    cell = cy * cols + cx
    order = np.lexsort((neg, cell))  # by cell, strongest first within a cell (stable)
    in_order = cell[order]
    rank = np.empty(n, dtype=np.intp)
    rank[order] = np.arange(n) - np.searchsorted(in_order, in_order, side="left")
    keep = np.lexsort((neg, rank))[:max_features]
    return np.sort(keep).astype(np.intp)


def _undistort(uv: NDArray[np.float64], camera: CameraModel) -> NDArray[np.float64]:
    """Undistorted pixel positions (N×2) of distorted ones (``cv2.undistortPoints``, P = K)."""
    K = camera.K
    pts = cv2.undistortPoints(
        uv.reshape(-1, 1, 2), K, np.asarray(camera.distortion, dtype=np.float64), P=K
    )
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def _cv2_message(exc: Exception) -> str:
    """The one informative line of an OpenCV error (its text spans several lines)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    line = next((x for x in reversed(lines) if "error:" in x), lines[-1] if lines else "")
    return line.split("error:", 1)[-1].strip()


def _describe_corners(
    det: PyramidCorners,
    grey: NDArray[np.uint8],
    depth_img: NDArray[Any] | None,
    camera: CameraModel,
    cfg: FeatureConfig,
    stamp: float | None,
) -> View:
    """:func:`describe` for a :class:`PyramidCorners` detector: the cap selects on the corners'
    arrays, and only the kept corners become keypoints and are described."""
    uv0, response, octave = det.candidates(grey)
    chosen = select_keypoints(uv0, response, cfg.max_features, grey.shape[::-1], cfg.grid)
    if chosen is not None:
        uv0, response, octave = uv0[chosen], response[chosen], octave[chosen]
    # candidates() concatenates the levels in order and the selection keeps it (sorted indices),
    # so the corners are grouped by level as keypoints() returns them
    keypoints, descriptors = det.compute(grey, det.keypoints(uv0, octave))
    if descriptors is None or len(keypoints) == 0:
        binary = det.descriptorType() == cv2.CV_8U
        return View.empty(
            cfg.type, camera.width, camera.height, det.descriptorSize(), binary, stamp
        )
    uv_raw = np.asarray(cv2.KeyPoint.convert(keypoints), dtype=np.float64).reshape(-1, 2)
    angle = np.fromiter(map(_ANGLE, keypoints), np.float32, len(keypoints))
    if len(keypoints) != len(uv0):  # the extractor dropped some: find the kept ones' corners
        index = {(round(u, 1), round(v, 1)): i for i, (u, v) in enumerate(uv0.tolist())}
        kept = [index.get((round(u, 1), round(v, 1)), -1) for u, v in uv_raw.tolist()]
        ok = np.asarray(kept) >= 0
        uv_raw, angle, descriptors = uv_raw[ok], angle[ok], descriptors[ok]
        take = np.asarray(kept, np.intp)[ok]
        response, octave = response[take], octave[take]
    d = det.downscale
    size = (d * det.size * det.scale ** octave.astype(np.float64)).astype(np.float32)
    if d > 1:  # reduced-image pixel centres to full-image ones
        uv_raw = d * (uv_raw + 0.5) - 0.5
    return _view(uv_raw, size, angle, response, octave, descriptors, depth_img, camera, cfg, stamp)


def _view(
    uv_raw: NDArray[np.float64],
    size: NDArray[Any],
    angle: NDArray[Any],
    response: NDArray[Any],
    octave: NDArray[Any],
    descriptors: NDArray[Any],
    depth_img: NDArray[Any] | None,
    camera: CameraModel,
    cfg: FeatureConfig,
    stamp: float | None,
) -> View:
    """The :class:`View` of described keypoints (raw pixel positions): depth sampled at the raw
    positions, positions undistorted."""
    if depth_img is None:
        n = uv_raw.shape[0]
        depth_m = np.full(n, camera.depth.fallback_m)
        depth_valid = np.zeros(n, dtype=bool)
    else:
        depth_m, depth_valid = sample_depth(depth_img, uv_raw, camera)
    uv = _undistort(uv_raw, camera) if camera.has_distortion else uv_raw
    return View(
        uv=uv,
        size=np.asarray(size, np.float32),
        angle=np.asarray(angle, np.float32),
        response=np.asarray(response, np.float32),
        octave=np.asarray(octave, np.int32),
        descriptors=np.ascontiguousarray(descriptors),
        depth_m=depth_m,
        depth_valid=depth_valid,
        feature_type=cfg.type,
        image_width=camera.width,
        image_height=camera.height,
        stamp=stamp,
    )


def describe(
    image: NDArray[Any],
    depth: NDArray[Any] | None = None,
    *,
    camera: CameraModel,
    config: FeatureConfig | None = None,
    stamp: float | None = None,
    detector: Detector | None = None,
) -> View:
    """Detect keypoints, compute descriptors and sample depth: one frame → one :class:`View`.

    Args:
        image: H×W ``uint8`` grey or H×W×3 ``uint8`` BGR, H×W the camera's height×width.
        depth: optional H×W depth image registered to ``image`` (float metres or uint16 units
            of ``camera.depth.scale``); missing values (NaN, inf, 0) and values outside the
            depth range get ``camera.depth.fallback_m`` (thesis 4.2.1).
        camera: the camera model (size, intrinsics, distortion, depth model).
        config: the detector to use (default BRISK, thesis 4.2.2).
        stamp: capture time in seconds, copied into the view.
        detector: an already constructed detector to use instead of looking one up for
            ``config`` (``config.type`` still names the view's feature type).

    Returns:
        A :class:`View` with N keypoints: ``uv`` (N×2, undistorted if the camera has distortion;
        depth is sampled at the raw position, where the depth image is registered), descriptors
        (N×D), ``depth_m`` and ``depth_valid`` (N,). A black or uniform image gives an empty view.

    Raises:
        ImageError, DepthError: for inputs that cannot be used (see the module docstring),
            including an image the detector itself rejects (BRISK and AKAZE raise on images
            of a few pixels, or with a pyramid deeper than the image allows).
    """
    cfg = config if config is not None else FeatureConfig()
    raw = to_grey(image, camera)
    det = detector if detector is not None else create_detector(cfg)
    # a PyramidCorners detector's image reduced first (itself for downscale 1), then normalised:
    # CLAHE on a quarter of the pixels for 2; area averaging composes, so the thumbnail of the
    # reduced image is the same up to rounding
    work = det.reduced(raw) if isinstance(det, PyramidCorners) else raw
    view = _describe_grey(normalize_grey(work, cfg.normalize), depth, camera, cfg, stamp, det,
                          raw.shape)  # fmt: skip
    small = cv2.resize(work, THUMBNAIL_PX, interpolation=cv2.INTER_AREA)
    return dataclasses.replace(view, thumbnail=np.asarray(small, dtype=np.uint8))


def _describe_grey(
    grey: NDArray[np.uint8],
    depth: NDArray[Any] | None,
    camera: CameraModel,
    cfg: FeatureConfig,
    stamp: float | None,
    det: Detector,
    full_shape: tuple[int, ...],
) -> View:
    """:func:`describe` after the grey conversion, reduction and normalisation (no
    thumbnail); ``full_shape`` the (H, W) of the camera image, which a :class:`PyramidCorners`
    detector's reduced ``grey`` is not."""
    depth_img = None if depth is None else _check_depth(depth, (full_shape[0], full_shape[1]))

    split = (
        det
        if cfg.max_features is not None
        and cfg.type in _SELECT_FIRST
        and isinstance(det, SplitDetector)
        else None
    )
    wh = (grey.shape[1], grey.shape[0])
    try:
        if isinstance(det, PyramidCorners):  # with or without the cap
            return _describe_corners(det, grey, depth_img, camera, cfg, stamp)
        if split is not None:  # detect, select, then describe only the kept keypoints
            keypoints = split.detect(grey, None)
            if len(keypoints) > 0:
                uv0 = np.asarray(cv2.KeyPoint.convert(keypoints), np.float64).reshape(-1, 2)
                response = np.fromiter(map(_RESPONSE, keypoints), np.float64, len(keypoints))
                chosen = select_keypoints(uv0, response, cfg.max_features, wh, cfg.grid)
                if chosen is not None:
                    keypoints = [keypoints[i] for i in chosen]
            keypoints, descriptors = split.compute(grey, keypoints)
        else:
            keypoints, descriptors = det.detectAndCompute(grey, None)
    except cv2.error as exc:  # e.g. an image smaller than the detector's border or pyramid
        raise ImageError(
            f"the {cfg.type} detector cannot describe a {grey.shape[1]}×{grey.shape[0]} image "
            f"with params {dict(cfg.params)}: {_cv2_message(exc)}"
        ) from exc
    if descriptors is None or len(keypoints) == 0:
        binary = det.descriptorType() == cv2.CV_8U
        size = det.descriptorSize()
        return View.empty(cfg.type, camera.width, camera.height, size, binary, stamp)

    # Attribute extraction runs in C (map + attrgetter), not in a Python-level loop.
    uv_raw = np.asarray(cv2.KeyPoint.convert(keypoints), dtype=np.float64).reshape(-1, 2)
    attrs = np.array(list(map(_KEYPOINT_ATTRS, keypoints)), dtype=np.float64).reshape(-1, 4)
    keep = select_keypoints(uv_raw, attrs[:, 2], cfg.max_features, wh, cfg.grid)
    if keep is not None:
        uv_raw, attrs, descriptors = uv_raw[keep], attrs[keep], descriptors[keep]
    return _view(uv_raw, attrs[:, 0], attrs[:, 1], attrs[:, 2], attrs[:, 3], descriptors,
                 depth_img, camera, cfg, stamp)  # fmt: skip
