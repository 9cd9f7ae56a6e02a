"""Encoding of one node: the ``nodes`` row of a :class:`~snapnav.core.view.View` and back.

A row is a tuple in :data:`snapnav.io.pathmap.schema._ALL_COLUMNS` order: index, stamp, the
six command components, N, view stamp, feature type, image size, descriptor codec and width,
octave dtype, CRC, then eight array BLOBs and an optional PNG thumbnail. Every array is
little-endian:

- ``depth_valid``: ⌈N/8⌉ bytes of ``numpy.packbits``;
- ``uv``: header ``<iiBB`` (origin u, v = ⌊min⌋; shifts kᵤ, kᵥ ≤ 12), then N×2 ``<u2`` of
  round((x − origin)·2ᵏ): at most 2⁻⁽ᵏ⁺¹⁾ px error (0.0078 px on a 640-pixel axis);
- ``depth`` and ``size``: N ``<f2`` (relative error ≤ 2⁻¹¹; values beyond 65504 are refused);
- ``angle``: N ``<u2`` steps of 360/65535° (≤ 0.003°); 65535 means "no angle" (OpenCV's -1);
- ``response``: ``<f4`` scale = max |r|, then N ``<f2`` of r/scale;
- ``octave``: N values of the narrowest of ``i1``/``i2``/``i4`` that holds them;
- ``descriptors``: row-major N×D as ``u1`` (uint8), ``f4`` (float32) or ``f4u1`` (float32 whose
  values are all integers 0…255, stored as one byte each: OpenCV's SIFT).

The ``crc`` column is a CRC-32 over every column but itself and the thumbnail (PNG has its
own); reading checks it and every BLOB's exact length (:func:`_blob_sizes`), so flipped or
missing bytes are a ValueError instead of a wrong view. Re-encoding a decoded view gives the
same bytes: the quantisation is idempotent.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from snapnav.core.view import View
from snapnav.errors import InputError
from snapnav.io.pathmap.schema import (
    MAX_BLOB_BYTES,
    MAX_DESCRIPTOR_WIDTH,
    MAX_KEYPOINTS,
    MAX_THUMBNAIL_BYTES,
    MAX_THUMBNAIL_PIXELS,
    THUMBNAIL_FREE_PIXELS,
)

_ANGLE_STEPS: Final = 65535  # angle codes 0…65534 cover [0, 360); 65535 means "no angle" (-1)
_ANGLE_NONE: Final = 65535
_MAX_UV_SHIFT: Final = 12  # at most 2⁻¹² px steps
_FLOAT16_MAX: Final = 65504.0

#: Descriptor codecs and their stored bytes per value (see :func:`_encode_descriptors`).
_DESC_CODECS: Final[dict[str, int]] = {"u1": 1, "f4": 4, "f4u1": 1}
_OCTAVE_DTYPES: Final[dict[str, np.dtype[Any]]] = {
    "i1": np.dtype("i1"), "i2": np.dtype("<i2"), "i4": np.dtype("<i4"),
}  # fmt: skip


def _encode_uv(uv: NDArray[np.float64]) -> bytes:
    """Fixed-point keypoint positions: header ``<iiBB`` (origin u, v; shift u, v) + 2N ``<u2``.

    Each axis is stored as ``round((x − origin)·2^shift)`` with ``origin = floor(min x)`` and the
    largest shift (≤ 12) for which the span fits in 16 bits, so the error is at most
    2⁻⁽ˢʰⁱᶠᵗ⁺¹⁾ px: 0.0078 px for a 640-pixel axis, 0.016 px for a 1920-pixel one.
    """
    if uv.shape[0] == 0:
        return struct.pack("<iiBB", 0, 0, 0, 0)
    if not np.all(np.isfinite(uv)):
        raise InputError("keypoint positions (View.uv) must be finite")
    origin = np.floor(uv.min(axis=0))
    span = uv.max(axis=0) - origin
    shifts = []
    for s in span:
        shift = _MAX_UV_SHIFT
        while shift >= 0 and s * 2.0**shift > 65535.0:
            shift -= 1
        if shift < 0:
            raise InputError(f"keypoints span {s:.0f} px on one axis; at most 65535 px is stored")
        shifts.append(shift)
    if np.any(np.abs(origin) > 2**31 - 1):
        raise InputError(f"keypoint positions out of range: origin {origin.tolist()}")
    scale = np.array([2.0 ** shifts[0], 2.0 ** shifts[1]])
    q = np.rint((uv - origin) * scale).astype(np.dtype("<u2"))
    head = struct.pack("<iiBB", int(origin[0]), int(origin[1]), shifts[0], shifts[1])
    return head + bytes(q.tobytes())


def _decode_uv(blob: bytes, n: int) -> NDArray[np.float64]:
    """Inverse of :func:`_encode_uv`: (N×2) float64 pixels."""
    u0, v0, su, sv = struct.unpack_from("<iiBB", blob)
    if su > _MAX_UV_SHIFT or sv > _MAX_UV_SHIFT:
        raise ValueError(f"keypoint position shift {su}, {sv} exceeds {_MAX_UV_SHIFT}")
    uv = np.frombuffer(blob, dtype="<u2", count=2 * n, offset=10).reshape(n, 2).astype(np.float64)
    uv *= np.array([2.0**-su, 2.0**-sv])  # exact: powers of two
    uv += np.array([u0, v0], np.float64)
    return uv


def _encode_angle(angle: NDArray[np.float32]) -> bytes:
    """Angles in degrees [0, 360) as ``<u2`` steps of 360/65535°; negative (OpenCV's -1) → 65535."""
    a = angle.astype(np.float64)
    q = np.rint(np.mod(a, 360.0) * (_ANGLE_STEPS / 360.0)).astype(np.int64) % _ANGLE_STEPS
    q[~(a >= 0.0)] = _ANGLE_NONE  # also NaN
    return q.astype("<u2").tobytes()


def _decode_angle(blob: bytes, n: int) -> NDArray[np.float32]:
    q = np.frombuffer(blob, dtype="<u2", count=n)
    out: NDArray[np.float32] = (q * (360.0 / _ANGLE_STEPS)).astype(np.float32)
    out[q == _ANGLE_NONE] = -1.0
    return out


def _encode_response(response: NDArray[np.float32]) -> bytes:
    """Header ``<f4`` scale (max |r|) + N ``<f2`` of r/scale: relative precision, any detector."""
    r = response.astype(np.float64)
    finite = r[np.isfinite(r)]
    scale = float(np.max(np.abs(finite))) if finite.size else 0.0
    scale = scale if 0.0 < scale < 3.0e38 else 1.0
    return struct.pack("<f", scale) + (r / np.float32(scale)).astype("<f2").tobytes()


def _decode_response(blob: bytes, n: int) -> NDArray[np.float32]:
    (scale,) = struct.unpack_from("<f", blob)
    r16 = np.frombuffer(blob, dtype="<f2", count=n, offset=4)
    return (r16.astype(np.float32) * np.float32(scale)).astype(np.float32)


def _encode_float16(values: NDArray[Any], name: str) -> bytes:
    v = np.asarray(values, dtype=np.float64)
    if np.any(np.abs(v[np.isfinite(v)]) > _FLOAT16_MAX):
        raise InputError(f"View.{name} values beyond {_FLOAT16_MAX:g} cannot be stored")
    return v.astype("<f2").tobytes()


def _octave_dtype(octave: NDArray[np.int32]) -> str:
    """The narrowest of int8/int16/int32 that holds every octave (SIFT packs layers into int32)."""
    if octave.size == 0:
        return "i1"
    lo, hi = int(octave.min()), int(octave.max())
    for code in ("i1", "i2"):
        info = np.iinfo(_OCTAVE_DTYPES[code].type)
        if info.min <= lo and hi <= info.max:
            return code
    return "i4"


def _encode_descriptors(desc: NDArray[Any]) -> tuple[str, bytes]:
    """(codec, bytes): uint8 raw; float32 raw, or as uint8 when every value is an integer 0…255.

    OpenCV's SIFT descriptors are such integers, so SIFT maps cost no more than 128-byte binary.
    """
    if desc.dtype == np.uint8:
        return "u1", np.ascontiguousarray(desc).tobytes()
    if desc.dtype == np.float32:
        as_u1 = desc.astype(np.uint8)
        if np.array_equal(as_u1.astype(np.float32), desc):
            return "f4u1", as_u1.tobytes()
        return "f4", np.ascontiguousarray(desc, dtype="<f4").tobytes()
    raise InputError(f"descriptors must be uint8 (binary) or float32, got {desc.dtype}")


def _decode_descriptors(codec: str, blob: bytes, n: int, width: int) -> NDArray[Any]:
    if codec == "u1":  # no copy: a read-only array over the row's bytes (most of a map's memory)
        return np.frombuffer(blob, dtype=np.uint8, count=n * width).reshape(n, width)
    if codec == "f4u1":
        u1 = np.frombuffer(blob, dtype=np.uint8, count=n * width).reshape(n, width)
        return u1.astype(np.float32)
    if codec == "f4":
        f4 = np.frombuffer(blob, dtype="<f4", count=n * width).reshape(n, width)
        return f4.astype(np.float32)
    raise ValueError(f"unknown descriptor codec {codec!r}")


def _blob_sizes(n: int, desc_codec: str, desc_width: int, octave_dtype: str) -> dict[str, int]:
    """Exact byte length of each array column of a node with ``n`` keypoints."""
    if desc_codec not in _DESC_CODECS:
        raise ValueError(f"unknown descriptor codec {desc_codec!r}")
    if octave_dtype not in _OCTAVE_DTYPES:
        raise ValueError(f"unknown octave dtype {octave_dtype!r}")
    return {
        "depth_valid": (n + 7) // 8, "uv": 10 + 4 * n, "depth": 2 * n, "size": 2 * n,
        "angle": 2 * n, "response": 4 + 2 * n, "octave": n * _OCTAVE_DTYPES[octave_dtype].itemsize,
        "descriptors": n * desc_width * _DESC_CODECS[desc_codec],
    }  # fmt: skip


def _node_crc(row: Sequence[Any]) -> int:
    """CRC-32 over every column of a node row except ``crc`` and ``thumbnail`` (PNG has its own).

    ``row`` is in ``schema._VIEW_COLUMNS`` order (with whatever sits in the ``crc`` slot).
    """
    idx, stamp, vx, vy, vz, wx, wy, wz, n, view_stamp = row[:10]
    feature_type, width, height, desc_codec, desc_width, octave_dtype = row[10:16]
    head = struct.pack(
        "<qd6dq?d3q", idx, stamp, vx, vy, vz, wx, wy, wz, n, view_stamp is not None,
        0.0 if view_stamp is None else view_stamp, width, height, desc_width,
    )  # fmt: skip
    crc = zlib.crc32(head)
    crc = zlib.crc32(f"{feature_type}\0{desc_codec}\0{octave_dtype}".encode(), crc)
    for blob in row[17:25]:
        crc = zlib.crc32(blob, crc)
    return crc


def _encode_node(
    index: int, stamp: float, view: View, command: NDArray[np.float64], png: bytes | None
) -> tuple[Any, ...]:
    """One ``nodes`` row (in ``schema._ALL_COLUMNS`` order) for a view."""
    if view.n > MAX_KEYPOINTS or view.descriptors.shape[1] > MAX_DESCRIPTOR_WIDTH:
        raise InputError(
            f"a node holds at most {MAX_KEYPOINTS} keypoints of at most {MAX_DESCRIPTOR_WIDTH} "
            f"descriptor values, got {view.n}×{view.descriptors.shape[1]}"
        )
    desc_codec, desc = _encode_descriptors(view.descriptors)
    if len(desc) > MAX_BLOB_BYTES:
        raise InputError(f"descriptors of {len(desc)} bytes exceed the {MAX_BLOB_BYTES}-byte cap")
    octave_dtype = _octave_dtype(view.octave)
    row: list[Any] = [
        # "+ 0.0" turns -0.0 into 0.0: SQLite stores integral REALs as integers and loses the sign
        index, float(stamp) + 0.0, *(float(c) + 0.0 for c in command), view.n,
        None if view.stamp is None else float(view.stamp) + 0.0, str(view.feature_type),
        int(view.image_width), int(view.image_height), desc_codec, int(view.descriptors.shape[1]),
        octave_dtype, 0,
        np.packbits(view.depth_valid.astype(bool)).tobytes(),
        _encode_uv(view.uv.astype(np.float64)),
        _encode_float16(view.depth_m, "depth_m"),
        _encode_float16(view.size, "size"),
        _encode_angle(view.angle),
        _encode_response(view.response),
        view.octave.astype(_OCTAVE_DTYPES[octave_dtype]).tobytes(),
        desc,
    ]  # fmt: skip
    row[16] = _node_crc(row)
    return (*row, png)


def _decode_view(row: Sequence[Any]) -> View:
    """The :class:`View` of a row in ``schema._VIEW_COLUMNS`` order; ValueError if damaged."""
    n, view_stamp, feature_type, width, height = row[8:13]
    desc_codec, desc_width, octave_dtype, crc = row[13:17]
    blobs = row[17:25]
    if any(isinstance(b, int) for b in blobs):  # the select yields a length beyond the cap
        raise ValueError(f"an array column exceeds the {MAX_BLOB_BYTES}-byte cap")
    if not all(isinstance(b, bytes) for b in blobs) or not isinstance(n, int):
        raise ValueError("wrong column types")
    if not 0 <= n <= MAX_KEYPOINTS:
        raise ValueError(f"keypoint count {n} outside 0…{MAX_KEYPOINTS}")
    if not isinstance(desc_width, int) or not 0 <= desc_width <= MAX_DESCRIPTOR_WIDTH:
        raise ValueError(f"descriptor width {desc_width!r} outside 0…{MAX_DESCRIPTOR_WIDTH}")
    expected = _blob_sizes(n, str(desc_codec), desc_width, str(octave_dtype))
    for (name, size), blob in zip(expected.items(), blobs, strict=True):
        if len(blob) != size:
            raise ValueError(f"column {name} holds {len(blob)} bytes, {size} expected ({n} points)")
    if _node_crc(row) != crc:
        raise ValueError("checksum mismatch (the node's bytes were changed)")
    valid_b, uv_b, depth_b, size_b, angle_b, resp_b, octave_b, desc_b = blobs
    valid = np.unpackbits(np.frombuffer(valid_b, np.uint8), count=n).astype(bool)
    return View(
        uv=_decode_uv(uv_b, n),
        size=np.frombuffer(size_b, "<f2", count=n).astype(np.float32),
        angle=_decode_angle(angle_b, n),
        response=_decode_response(resp_b, n),
        octave=np.frombuffer(octave_b, _OCTAVE_DTYPES[octave_dtype], count=n).astype(np.int32),
        descriptors=_decode_descriptors(desc_codec, desc_b, n, desc_width),
        depth_m=np.frombuffer(depth_b, "<f2", count=n).astype(np.float64),
        depth_valid=valid,
        feature_type=str(feature_type), image_width=int(width), image_height=int(height),
        stamp=None if view_stamp is None else float(view_stamp),
    )  # fmt: skip


def thumbnail_pixel_limit(camera_width: int, camera_height: int) -> int:
    """The most pixels (W×H) a thumbnail of a map with this camera may have: the camera's image,
    at least :data:`THUMBNAIL_FREE_PIXELS`, at most :data:`MAX_THUMBNAIL_PIXELS`."""
    return min(MAX_THUMBNAIL_PIXELS, max(THUMBNAIL_FREE_PIXELS, camera_width * camera_height))


def _encode_thumbnail(
    thumbnail: NDArray[np.uint8] | None, max_pixels: int = MAX_THUMBNAIL_PIXELS
) -> bytes | None:
    """PNG bytes of a uint8 H×W (grey) or H×W×3/4 image of at most ``max_pixels``, or None."""
    if thumbnail is None:
        return None
    t = np.asarray(thumbnail)
    shape_ok = t.ndim == 2 or (t.ndim == 3 and t.shape[2] in (3, 4))
    if t.dtype != np.uint8 or t.size == 0 or not shape_ok:
        raise InputError(
            f"thumbnail must be a non-empty uint8 H×W or H×W×3/4 image, got {t.dtype} {t.shape}"
        )
    if t.shape[0] * t.shape[1] > max_pixels:
        raise InputError(
            f"thumbnail of {t.shape[1]}×{t.shape[0]} px exceeds the {max_pixels}-pixel cap"
        )
    import cv2  # only maps with thumbnails pay for the import

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(t))
    if not ok or len(buf) > MAX_THUMBNAIL_BYTES:
        raise InputError(f"thumbnail of shape {t.shape} could not be PNG-encoded within the cap")
    return bytes(buf.tobytes())


_PNG_SIGNATURE: Final = b"\x89PNG\r\n\x1a\n"


def _png_header(png: bytes) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's IHDR chunk, without decoding it."""
    if len(png) < 33 or not png.startswith(_PNG_SIGNATURE) or png[12:16] != b"IHDR":
        raise ValueError("thumbnail is not a PNG")
    width, height, depth, colour = struct.unpack_from(">IIBB", png, 16)
    return int(width), int(height), int(depth), int(colour)


def _decode_thumbnail(png: bytes, max_pixels: int = MAX_THUMBNAIL_PIXELS) -> NDArray[np.uint8]:
    """The image of a stored PNG thumbnail; its header is checked first (8-bit, at most
    ``max_pixels``), so a crafted PNG cannot make the decoder allocate more than 4 bytes per
    allowed pixel (a decompression bomb is refused before it is decompressed)."""
    width, height, depth, colour = _png_header(png)
    if depth != 8 or colour not in (0, 2, 3, 4, 6):
        raise ValueError(f"thumbnail is a {depth}-bit PNG of colour type {colour}, not 8-bit")
    if width < 1 or height < 1 or width * height > max_pixels:
        raise ValueError(f"thumbnail of {width}×{height} px exceeds the {max_pixels}-pixel cap")
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint8 or img.shape[:2] != (height, width):
        raise ValueError("thumbnail is not a readable 8-bit PNG")
    return np.asarray(img, dtype=np.uint8)
