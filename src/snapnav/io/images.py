"""Read images and depth images from files (an edge: it reads files; the core never does).

- :func:`read_image`: any format OpenCV decodes (PNG, JPEG, TIFF, BMP, …), optionally
  gzip-compressed (``.gz``); returned as ``uint8`` BGR H×W×3 (OpenCV reduces 16-bit images to
  8 bit and drops alpha), or grey H×W with ``grey=True``.
- :func:`read_depth`: ``.npy`` (float metres or uint16), or a 16-bit / float single-channel
  image (PNG, TIFF: the uint16 millimetres that OpenNI and most ROS drivers write). Values are
  returned as stored; :func:`snapnav.core.features.describe` applies ``camera.depth.scale`` to
  uint16.

Errors are :class:`~snapnav.errors.ImageError` / :class:`~snapnav.errors.DepthError` with the
file name and the reason, in one line.
"""

from __future__ import annotations

import gzip
import io
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.errors import DepthError, ImageError
from snapnav.io.files import special_kind

__all__ = ["read_depth", "read_image"]


def _read_bytes(path: Path, error: type[ImageError | DepthError], what: str) -> bytes:
    if (kind := special_kind(path)) is not None:
        raise error(f"{what} file {path} is {kind}, not a regular file")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} file {path} does not exist") from None
    except IsADirectoryError:
        raise error(f"{what} file {path} is a directory") from None
    except OSError as exc:
        raise error(f"cannot read {what} file {path}: {exc.strerror}") from None
    if path.suffix == ".gz":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError) as exc:
            raise error(f"{what} file {path} is not valid gzip: {exc}") from None
    if not data:
        raise error(f"{what} file {path} is empty")
    return data


def read_image(path: str | Path, grey: bool = False) -> NDArray[np.uint8]:
    """An image file as ``uint8`` BGR (H×W×3) or grey (H×W)."""
    p = Path(path)
    data = _read_bytes(p, ImageError, "image")
    flag = cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
    if img is None or img.size == 0:
        raise ImageError(f"image file {p} is not an image OpenCV can decode")
    return np.asarray(img, dtype=np.uint8)


def read_depth(path: str | Path) -> NDArray[Any]:
    """A depth image file as stored: H×W ``uint16`` (depth units) or ``float32``/``float64`` (m)."""
    p = Path(path)
    data = _read_bytes(p, DepthError, "depth")
    stem_suffix = Path(p.stem).suffix if p.suffix == ".gz" else p.suffix
    if stem_suffix == ".npy":
        try:
            arr = np.load(io.BytesIO(data), allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise DepthError(f"depth file {p} is not a valid .npy array: {exc}") from None
    else:
        arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise DepthError(f"depth file {p} is not an image OpenCV can decode")
    arr = np.asarray(arr)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2:
        raise DepthError(f"depth file {p} must hold one channel (H×W), got shape {arr.shape}")
    if arr.dtype not in (np.uint16, np.float32, np.float64):
        raise DepthError(
            f"depth file {p} has dtype {arr.dtype}; expected uint16 (e.g. millimetres) or float "
            "metres"
        )
    return arr
