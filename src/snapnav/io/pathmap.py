"""``PathMap``: a taught path on disk, one SQLite file per path (an edge: it reads, writes files).

A map holds two tables (the full description, with every encoding, is in ``docs/pathmap.md``):

- ``meta`` (key → JSON text): format name and version, camera model, feature type and
  parameters, variant, robot type, creation time, name, extras and a CRC-32 over all of them.
- ``nodes``: one row per node, committed as it is recorded (thesis ch. 5: features, not images):
  index, stamp, recorded command (six REAL columns), keypoints, descriptors, per-keypoint depth
  and an optional PNG thumbnail. Arrays are little-endian BLOBs of known dtype and count; each
  row carries a CRC-32 so that flipped bytes are reported instead of returned.

Precision: descriptors, stamps and commands are exact; keypoint positions are fixed-point with
at most 2⁻⁽ᵏ⁺¹⁾ px error (≤ 0.008 px for a 640×480 image), depth, size and response are float16
(relative error ≤ 2⁻¹¹), angles are 16-bit (≤ 0.003°). 500 BRISK features cost about 38.9 KB.

Crash safety: writers use WAL with ``synchronous=FULL`` (one fsync of the log per committed
node), so a node whose :meth:`PathMap.append` returned survives SIGKILL and power loss. A clean
:meth:`PathMap.close` folds the log back into the one file (rollback-journal mode), so a finished
map is a single self-contained file that opens anywhere, even on read-only media. Readers open
with SQLite's ``mode=ro`` and can never modify a map.

>>> import tempfile, os, numpy as np
>>> from snapnav import View, kinect_camera
>>> from snapnav.core.path import MapMetadata
>>> file = os.path.join(tempfile.mkdtemp(), "demo.snapmap")
>>> with PathMap.create(file, MapMetadata(camera=kinect_camera(), name="demo")) as m:
...     m.append(View.empty("brisk", 640, 480), stamp=0.0, command_twist=[0.2, 0, 0, 0, 0, 0.1])
0
>>> with PathMap.open(file) as m:
...     len(m), m.metadata.name, m.command(0)[[0, 5]].tolist()
(1, 'demo', [0.2, 0.1])
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import sqlite3
import struct
import threading
import uuid
import warnings
import zlib
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from pathlib import Path as FilePath
from typing import Any, Final
from urllib.parse import quote

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.path import MapMetadata, Node, PathLike, TaughtPath, as_twist
from snapnav.core.view import View
from snapnav.errors import (
    CameraModelError,
    CorruptMapError,
    InputError,
    MapError,
    MapExistsError,
    MapNotFoundError,
    MapVersionError,
    MapWriteError,
    NotAMapError,
    StateError,
)

__all__ = [
    "APPLICATION_ID",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MapExistsError",
    "MapNotFoundError",
    "PathMap",
]

#: ``PRAGMA application_id`` of every snapnav map: the ASCII bytes "SNAP".
APPLICATION_ID: Final = 0x534E4150
#: The ``format`` entry of the ``meta`` table.
FORMAT_NAME: Final = "snapnav.io.pathmap"
#: The format this module writes; it reads every version up to this one.
FORMAT_VERSION: Final = 1

_SQLITE_MAGIC: Final = b"SQLite format 3\x00"
_HEADER_SIZE: Final = 100
_ANGLE_STEPS: Final = 65535  # angle codes 0…65534 cover [0, 360); 65535 means "no angle" (-1)
_ANGLE_NONE: Final = 65535
_MAX_UV_SHIFT: Final = 12  # at most 2⁻¹² px steps
_FLOAT16_MAX: Final = 65504.0
_CACHE_NODES: Final = 256
_BUSY_TIMEOUT_MS: Final = 5000

#: Descriptor codecs and their stored bytes per value (see :func:`_encode_descriptors`).
_DESC_CODECS: Final[dict[str, int]] = {"u1": 1, "f4": 4, "f4u1": 1}
_OCTAVE_DTYPES: Final[dict[str, np.dtype[Any]]] = {
    "i1": np.dtype("i1"), "i2": np.dtype("<i2"), "i4": np.dtype("<i4"),
}  # fmt: skip

_META_KEYS: Final = (
    "format", "format_version", "writer", "camera", "feature_type", "feature_params", "variant",
    "robot", "created", "name", "extra",
)  # fmt: skip
_VARIANTS: Final = ("sparse", "dense")
_ROBOTS: Final = ("diff_drive", "boat")

_SCHEMA: Final = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY NOT NULL,
    value TEXT NOT NULL
) WITHOUT ROWID;
CREATE TABLE nodes (
    idx          INTEGER PRIMARY KEY,
    stamp        REAL    NOT NULL,
    vx REAL NOT NULL, vy REAL NOT NULL, vz REAL NOT NULL,
    wx REAL NOT NULL, wy REAL NOT NULL, wz REAL NOT NULL,
    n            INTEGER NOT NULL,
    view_stamp   REAL,
    feature_type TEXT    NOT NULL,
    image_width  INTEGER NOT NULL,
    image_height INTEGER NOT NULL,
    desc_codec   TEXT    NOT NULL,
    desc_width   INTEGER NOT NULL,
    octave_dtype TEXT    NOT NULL,
    crc          INTEGER NOT NULL,
    depth_valid  BLOB    NOT NULL,
    uv           BLOB    NOT NULL,
    depth        BLOB    NOT NULL,
    size         BLOB    NOT NULL,
    angle        BLOB    NOT NULL,
    response     BLOB    NOT NULL,
    octave       BLOB    NOT NULL,
    descriptors  BLOB    NOT NULL,
    thumbnail    BLOB
);
"""
# Small columns first: SQLite stores a row's head on the b-tree page and the rest in overflow
# pages, so stamps, commands, counts and the depth-valid bits are read without touching the
# descriptors, and the views are read without touching the thumbnails.
_VIEW_COLUMNS: Final = (
    "idx", "stamp", "vx", "vy", "vz", "wx", "wy", "wz", "n", "view_stamp", "feature_type",
    "image_width", "image_height", "desc_codec", "desc_width", "octave_dtype", "crc",
    "depth_valid", "uv", "depth", "size", "angle", "response", "octave", "descriptors",
)  # fmt: skip
_ALL_COLUMNS: Final = (*_VIEW_COLUMNS, "thumbnail")
_SELECT_VIEW: Final = f"SELECT {', '.join(_VIEW_COLUMNS)} FROM nodes"
_SELECT_NODE: Final = f"SELECT {', '.join(_ALL_COLUMNS)} FROM nodes WHERE idx = ?"
_INSERT_NODE: Final = (
    f"INSERT INTO nodes ({', '.join(_ALL_COLUMNS)}) VALUES ({', '.join('?' * len(_ALL_COLUMNS))})"
)

# What a damaged file can make the sqlite3 module raise (it decodes PRAGMA text output itself).
_DB_ERRORS: Final = (sqlite3.Error, UnicodeDecodeError)

# SQLite primary result codes (sqlite3.h) that sort an error into the right kind.
_SQLITE_BUSY, _SQLITE_LOCKED, _SQLITE_READONLY, _SQLITE_FULL, _SQLITE_CANTOPEN = 5, 6, 8, 13, 14


# -- encoding of one node ----------------------------------------------------------------------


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
    out = (q * (360.0 / _ANGLE_STEPS)).astype(np.float32)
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

    ``row`` is in :data:`_VIEW_COLUMNS` order (with whatever sits in the ``crc`` slot).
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
    """One ``nodes`` row (in :data:`_ALL_COLUMNS` order) for a view."""
    desc_codec, desc = _encode_descriptors(view.descriptors)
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
    """The :class:`View` of a ``nodes`` row (:data:`_VIEW_COLUMNS` order); ValueError if damaged."""
    n, view_stamp, feature_type, width, height = row[8:13]
    desc_codec, desc_width, octave_dtype, crc = row[13:17]
    blobs = row[17:25]
    if not all(isinstance(b, bytes) for b in blobs) or not isinstance(n, int) or n < 0:
        raise ValueError("wrong column types")
    if not isinstance(desc_width, int) or desc_width < 0:
        raise ValueError(f"descriptor width {desc_width!r}")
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


def _encode_thumbnail(thumbnail: NDArray[np.uint8] | None) -> bytes | None:
    """PNG bytes of a uint8 H×W (grey) or H×W×3/4 image, or None."""
    if thumbnail is None:
        return None
    t = np.asarray(thumbnail)
    shape_ok = t.ndim == 2 or (t.ndim == 3 and t.shape[2] in (3, 4))
    if t.dtype != np.uint8 or t.size == 0 or not shape_ok:
        raise InputError(
            f"thumbnail must be a non-empty uint8 H×W or H×W×3/4 image, got {t.dtype} {t.shape}"
        )
    import cv2  # only maps with thumbnails pay for the import

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(t))
    if not ok:
        raise InputError(f"thumbnail of shape {t.shape} could not be PNG-encoded")
    return bytes(buf.tobytes())


def _decode_thumbnail(png: bytes) -> NDArray[np.uint8]:
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint8:
        raise ValueError("thumbnail is not a readable 8-bit PNG")
    return np.asarray(img, dtype=np.uint8)


# -- metadata ------------------------------------------------------------------------------------


def _writer_name() -> str:
    try:
        from importlib.metadata import version

        return f"snapnav {version('snapnav')}"
    except Exception:  # not installed as a distribution
        return "snapnav"


def _meta_crc(entries: dict[str, str]) -> int:
    crc = 0
    for key in sorted(entries):
        if key != "checksum":
            crc = zlib.crc32(f"{key}\0{entries[key]}\0".encode(), crc)
    return crc


def _encode_meta(metadata: MapMetadata) -> dict[str, str]:
    """The ``meta`` rows (key → JSON text) for a map's metadata, with its checksum."""
    if metadata.variant not in _VARIANTS or metadata.robot not in _ROBOTS:
        raise InputError(
            f"variant must be one of {_VARIANTS} and robot one of {_ROBOTS}, "
            f"got {metadata.variant!r}, {metadata.robot!r}"
        )
    values: dict[str, Any] = {
        "format": FORMAT_NAME, "format_version": FORMAT_VERSION, "writer": _writer_name(),
        "camera": metadata.camera.to_dict(), "feature_type": metadata.feature_type,
        "feature_params": metadata.feature_params, "variant": metadata.variant,
        "robot": metadata.robot, "created": metadata.created, "name": metadata.name,
        "extra": metadata.extra,
    }  # fmt: skip
    entries: dict[str, str] = {}
    for key, value in values.items():
        try:
            entries[key] = json.dumps(value, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise InputError(f"map metadata {key!r} must be JSON-serialisable: {exc}") from exc
    entries["checksum"] = json.dumps(_meta_crc(entries))
    return entries


def _decode_meta(entries: dict[str, str]) -> tuple[MapMetadata, dict[str, Any]]:
    """(metadata, all decoded entries); ValueError/KeyError/TypeError when damaged."""
    if "checksum" not in entries or json.loads(entries["checksum"]) != _meta_crc(entries):
        raise ValueError("metadata checksum mismatch (the meta table was changed or damaged)")
    missing = [k for k in _META_KEYS if k not in entries]
    if missing:
        raise KeyError(f"metadata entries {missing} missing")
    v = {k: json.loads(s) for k, s in entries.items()}
    if v["variant"] not in _VARIANTS or v["robot"] not in _ROBOTS:
        raise ValueError(f"variant {v['variant']!r} or robot {v['robot']!r} unknown")
    for key in ("feature_params", "extra"):
        if not isinstance(v[key], dict):
            raise TypeError(f"{key} is not a mapping")
    metadata = MapMetadata(
        camera=CameraModel.from_dict(v["camera"]), feature_type=str(v["feature_type"]),
        feature_params=v["feature_params"], variant=v["variant"], robot=v["robot"],
        created=str(v["created"]), name=str(v["name"]), extra=v["extra"],
    )  # fmt: skip
    return metadata, v


# -- file checks ---------------------------------------------------------------------------------


def _sidecars(file: FilePath) -> tuple[FilePath, FilePath, FilePath]:
    """SQLite's companion files of a database: ``-wal``, ``-shm``, ``-journal``."""
    return tuple(file.with_name(file.name + s) for s in ("-wal", "-shm", "-journal"))  # type: ignore[return-value]


def _check_header(file: FilePath, *, allow_journal: bool = False) -> int:
    """Check a file is a snapnav map from its first 100 bytes, without SQLite; returns its version.

    Raises :class:`MapNotFoundError`, :class:`NotAMapError`, :class:`CorruptMapError` or
    :class:`MapVersionError`. Reads only; never creates or changes a file.
    """
    try:
        st = file.stat()
    except FileNotFoundError:
        raise MapNotFoundError(f"{file}: no such path map (file not found)") from None
    except OSError as exc:
        raise MapError(f"{file}: cannot read the path map: {exc.strerror or exc}") from exc
    if file.is_dir():
        raise NotAMapError(f"{file}: is a directory, not a snapnav path map")
    try:
        with open(file, "rb") as fh:
            head = fh.read(_HEADER_SIZE)
    except OSError as exc:
        raise MapError(f"{file}: cannot read the path map: {exc.strerror or exc}") from exc
    if not head:
        raise NotAMapError(f"{file}: empty file, not a snapnav path map")
    if not head.startswith(_SQLITE_MAGIC):
        if len(head) < len(_SQLITE_MAGIC) and _SQLITE_MAGIC.startswith(head):
            raise CorruptMapError(f"{file}: truncated to {len(head)} bytes")
        raise NotAMapError(f"{file}: not a snapnav path map (not an SQLite database)")
    if len(head) < _HEADER_SIZE:
        raise CorruptMapError(f"{file}: truncated to {len(head)} bytes (an SQLite header is 100)")
    (app_id,) = struct.unpack_from(">i", head, 68)
    if app_id != APPLICATION_ID:
        raise NotAMapError(
            f"{file}: an SQLite database but not a snapnav path map "
            f"(application_id {app_id:#x}, a map has {APPLICATION_ID:#x})"
        )
    (version,) = struct.unpack_from(">i", head, 60)
    if version > FORMAT_VERSION:
        raise MapVersionError(
            f"{file}: map format version {version} is newer than this snapnav reads "
            f"(version {FORMAT_VERSION}); upgrade snapnav to open it"
        )
    if version < 1:
        raise CorruptMapError(f"{file}: map format version {version} is not valid")
    (page_size,) = struct.unpack_from(">H", head, 16)
    page_size = 65536 if page_size == 1 else page_size
    if page_size < 512 or page_size & (page_size - 1):
        raise CorruptMapError(f"{file}: damaged header (page size {page_size})")
    wal = _sidecars(file)[0]
    if head[18] == 2 and wal.exists() and wal.stat().st_size > 0:
        # A WAL-mode map with its log (a teach run in progress or killed, even mid-checkpoint):
        # pages may live in the log only, so the size of the file itself proves nothing.
        return int(version)
    if st.st_size % page_size:
        raise CorruptMapError(
            f"{file}: truncated or damaged: {st.st_size} bytes is not a whole number of "
            f"{page_size}-byte pages"
        )
    (change,), (n_pages,) = struct.unpack_from(">I", head, 24), struct.unpack_from(">I", head, 28)
    (valid_for,) = struct.unpack_from(">I", head, 92)
    if change == valid_for and st.st_size < n_pages * page_size:
        raise CorruptMapError(
            f"{file}: truncated: {st.st_size} bytes, the header says {n_pages * page_size}"
        )
    journal = _sidecars(file)[2]
    if not allow_journal and journal.exists() and journal.stat().st_size > 0:
        raise MapError(
            f"{file}: a write was interrupted and left {journal.name}; finish it with "
            "PathMap.resume(path).close() before opening the map read-only"
        )
    return int(version)


def _error_code(exc: Exception) -> int:
    return int(getattr(exc, "sqlite_errorcode", 0)) & 0xFF


def _read_error(file: FilePath, exc: Exception, what: str) -> MapError:
    """Sort an SQLite error met while reading into the right :class:`MapError` kind."""
    code = _error_code(exc)
    if code in (_SQLITE_BUSY, _SQLITE_LOCKED):
        return MapError(f"{file}: busy (another process holds a lock) while {what}: {exc}")
    if code in (_SQLITE_CANTOPEN, _SQLITE_READONLY):
        return MapError(f"{file}: cannot open for reading while {what}: {exc}")
    return CorruptMapError(f"{file}: damaged ({exc}) while {what}")


def _fsync_dir(directory: FilePath) -> None:
    """Make a rename or a new file in ``directory`` durable (a no-op where unsupported)."""
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


# -- the map ---------------------------------------------------------------------------------------


class PathMap:
    """A taught path stored in one SQLite file; implements :class:`snapnav.core.path.PathLike`.

    Make one with :meth:`create` (writable, empty), :meth:`open` (read-only),
    :meth:`resume` (writable, to append to an existing map) or write an in-memory path with
    :meth:`save`. Use it as a context manager or call :meth:`close`.

    Reading is the same for every mode: ``len(m)``, ``m.node(i)``, ``m.view(i)``,
    ``m.command(i)`` (6,), ``m.stamp(i)``, ``m.metadata``; bulk reads ``m.views()``,
    ``m.stamps()`` (N,), ``m.commands()`` (N×6) and ``m.to_path()`` each take one query.
    Negative indices count from the end, as for :class:`snapnav.core.path.Path`.
    """

    def __init__(
        self, conn: sqlite3.Connection, file: FilePath, metadata: MapMetadata, *, writable: bool
    ) -> None:
        """Internal: use :meth:`create`, :meth:`open`, :meth:`resume` or :meth:`save`."""
        self._conn: sqlite3.Connection | None = conn
        self._file = file
        self._metadata = metadata
        self._writable = writable
        self._lock = threading.RLock()
        self._cache: OrderedDict[int, Node] = OrderedDict()
        self._format_version = FORMAT_VERSION
        self._stamps = self._read_stamps()

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def create(
        cls, file: str | os.PathLike[str], metadata: MapMetadata, *, overwrite: bool = False
    ) -> PathMap:
        """Create an empty map at ``file`` and return it open for :meth:`append`.

        The file appears atomically (built beside it, then renamed), so ``file`` is never a
        half-written map. Raises :class:`MapExistsError` if ``file`` exists and ``overwrite`` is
        False, :class:`MapWriteError` if it cannot be written (read-only location, full disk),
        :class:`InputError` for metadata that cannot be stored. ``metadata.created`` is set to
        the current UTC time when empty.
        """
        path = FilePath(file)
        _refuse_existing(path, overwrite)
        _publish(_build(path, _complete(metadata), ()), path, overwrite)
        return cls._open_writable(path)

    @classmethod
    def save(
        cls, path_obj: PathLike, file: str | os.PathLike[str], *, overwrite: bool = False
    ) -> None:
        """Write an in-memory :class:`snapnav.core.path.Path` (or any path) to ``file`` at once.

        Either the whole map appears at ``file`` or nothing does. Errors as for :meth:`create`.
        """
        path = FilePath(file)
        _refuse_existing(path, overwrite)
        nodes = [path_obj.node(i) for i in range(len(path_obj))]
        _publish(_build(path, _complete(path_obj.metadata), nodes), path, overwrite)

    @classmethod
    def open(cls, file: str | os.PathLike[str]) -> PathMap:
        """Open a map read-only (SQLite ``mode=ro``): nothing done through it can change the file.

        Checks the header (snapnav application id, format version, size), runs SQLite's
        ``PRAGMA quick_check``, the metadata checksum and the node numbering. Raises
        :class:`MapNotFoundError`, :class:`NotAMapError`, :class:`CorruptMapError` or
        :class:`MapVersionError`; the file is never modified, whatever the outcome.
        """
        path = FilePath(file)
        _check_header(path)
        uri = f"file:{quote(str(path.absolute()))}?mode=ro"
        try:
            conn = sqlite3.connect(uri, uri=True, isolation_level=None, check_same_thread=False)
        except _DB_ERRORS as exc:
            raise _read_error(path, exc, "opening") from exc
        return cls._attach(conn, path, writable=False)

    @classmethod
    def resume(cls, file: str | os.PathLike[str]) -> PathMap:
        """Open an existing map for appending more nodes (a continued or interrupted teach run).

        Also the way to fold a killed teach run's ``-wal`` file back into the map: resume, close.
        """
        path = FilePath(file)
        _check_header(path, allow_journal=True)  # SQLite rolls an interrupted write back
        return cls._open_writable(path)

    @classmethod
    def _open_writable(cls, path: FilePath) -> PathMap:
        """Validate the map, then switch it to WAL with ``synchronous=FULL`` for appending."""
        uri = f"file:{quote(str(path.absolute()))}?mode=rw"
        try:
            conn = sqlite3.connect(uri, uri=True, isolation_level=None, check_same_thread=False)
        except _DB_ERRORS as exc:
            raise MapWriteError(f"{path}: cannot open the map for writing: {exc}") from exc
        try:
            metadata, version = _validate(conn, path)  # before anything is written
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise sqlite3.OperationalError(f"journal mode is {mode}, WAL is needed")
            # WAL + FULL: each commit appends its pages to the log and fsyncs it once, so a
            # committed node survives power loss; NORMAL would survive only a process crash.
            conn.execute("PRAGMA synchronous = FULL")
            return cls._wrap(conn, path, metadata, version, writable=True)
        except sqlite3.Error as exc:
            conn.close()
            raise MapWriteError(f"{path}: cannot open the map for writing: {exc}") from exc
        except BaseException:
            conn.close()
            raise

    @classmethod
    def _attach(cls, conn: sqlite3.Connection, path: FilePath, *, writable: bool) -> PathMap:
        """Validate an open connection as a snapnav map and wrap it; closes it on failure."""
        try:
            metadata, version = _validate(conn, path)
            return cls._wrap(conn, path, metadata, version, writable=writable)
        except BaseException:
            conn.close()
            raise

    @classmethod
    def _wrap(
        cls, conn: sqlite3.Connection, path: FilePath, metadata: MapMetadata, version: int,
        *, writable: bool,
    ) -> PathMap:  # fmt: skip
        pm = cls(conn, path, metadata, writable=writable)
        pm._format_version = version
        return pm

    # -- PathLike ------------------------------------------------------------------------------
    @property
    def metadata(self) -> MapMetadata:
        """The map's metadata (camera, feature type, variant, robot, creation time, name)."""
        return self._metadata

    @property
    def file(self) -> FilePath:
        """Where the map is stored."""
        return self._file

    @property
    def format_version(self) -> int:
        """The format version of the file (see ``docs/pathmap.md``)."""
        return self._format_version

    @property
    def has_log(self) -> bool:
        """True while committed nodes sit in the ``-wal`` file (a teach run live or killed)."""
        wal = _sidecars(self._file)[0]
        return wal.exists() and wal.stat().st_size > 0

    @property
    def writable(self) -> bool:
        """True for maps from :meth:`create` and :meth:`resume`."""
        return self._writable

    @property
    def closed(self) -> bool:
        return self._conn is None

    def __len__(self) -> int:
        return int(self._stamps.shape[0])

    def __iter__(self) -> Iterator[Node]:
        return iter(self.to_path())

    def __repr__(self) -> str:
        mode = "closed" if self.closed else ("writable" if self._writable else "read-only")
        return f"PathMap({str(self._file)!r}, {len(self)} nodes, {mode})"

    def node(self, index: int) -> Node:
        """Node ``index`` (negative counts from the end) with its view, command and thumbnail."""
        i = self._check_index(index)
        with self._lock:
            cached = self._cache.get(i)
            if cached is not None:
                self._cache.move_to_end(i)
                return cached
            rows = self._query(_SELECT_NODE, (i,), f"reading node {i}")
            if not rows:
                raise CorruptMapError(f"{self._file}: node {i} is missing")
            node = self._decode_node(rows[0])
            self._cache[i] = node
            if len(self._cache) > _CACHE_NODES:
                self._cache.popitem(last=False)
            return node

    def view(self, index: int) -> View:
        """The snapshot :class:`View` of node ``index``."""
        return self.node(index).view

    def command(self, index: int) -> NDArray[np.float64]:
        """Recorded robot-frame command (6,) of node ``index``: (vx, vy, vz, wx, wy, wz)."""
        return self.node(index).command_twist

    def stamp(self, index: int) -> float:
        """Timestamp (s) of node ``index``."""
        return float(self._stamps[self._check_index(index)])

    # -- bulk reads ----------------------------------------------------------------------------
    def stamps(self) -> NDArray[np.float64]:
        """Timestamps of all nodes (N,), seconds, strictly increasing."""
        return self._stamps.copy()

    def commands(self) -> NDArray[np.float64]:
        """Recorded commands of all nodes (N×6), robot frame."""
        rows = self._query(
            "SELECT vx, vy, vz, wx, wy, wz FROM nodes WHERE idx < ? ORDER BY idx",
            (len(self),), "reading commands",
        )  # fmt: skip
        return np.array(rows, dtype=np.float64).reshape(len(rows), 6)

    def views(self) -> list[View]:
        """The views of all nodes in order, read with one query (no thumbnails)."""
        sql = f"{_SELECT_VIEW} WHERE idx < ? ORDER BY idx"
        views = []
        try:
            with self._lock:
                # row by row, so each row's small BLOBs are freed while the next is decoded
                for row in self._live().execute(sql, (len(self),)):
                    views.append(self._decode_row_view(row))
        except _DB_ERRORS as exc:
            raise _read_error(self._file, exc, "reading all views") from exc
        if len(views) != len(self):
            raise CorruptMapError(
                f"{self._file}: {len(views)} nodes readable, {len(self)} expected"
            )
        return views

    def keypoint_counts(self) -> NDArray[np.int64]:
        """Keypoints per node (N,), read without decoding any view."""
        rows = self._query(
            "SELECT n FROM nodes WHERE idx < ? ORDER BY idx", (len(self),), "reading counts"
        )
        return np.array([r[0] for r in rows], dtype=np.int64)

    def fallback_counts(self) -> NDArray[np.int64]:
        """Keypoints per node (N,) whose depth is the fallback constant (``depth_valid`` False)."""
        rows = self._query(
            "SELECT n, depth_valid FROM nodes WHERE idx < ? ORDER BY idx",
            (len(self),), "reading depth flags",
        )  # fmt: skip
        out = np.empty(len(rows), dtype=np.int64)
        for k, (n, bits) in enumerate(rows):
            if not isinstance(bits, bytes) or len(bits) != (n + 7) // 8:
                raise CorruptMapError(f"{self._file}: node {k}: damaged depth_valid column")
            valid = np.unpackbits(np.frombuffer(bits, np.uint8), count=n)
            out[k] = n - int(np.count_nonzero(valid))
        return out

    def thumbnail_indices(self) -> list[int]:
        """Indices of the nodes that have a thumbnail."""
        rows = self._query(
            "SELECT idx FROM nodes WHERE thumbnail IS NOT NULL AND idx < ? ORDER BY idx",
            (len(self),), "reading thumbnails",
        )  # fmt: skip
        return [int(r[0]) for r in rows]

    def to_path(self) -> TaughtPath:
        """An in-memory :class:`snapnav.core.path.Path` copy of the whole map."""
        sql = f"SELECT {', '.join(_ALL_COLUMNS)} FROM nodes WHERE idx < ? ORDER BY idx"
        rows = self._query(sql, (len(self),), "reading all nodes")
        if len(rows) != len(self):
            raise CorruptMapError(f"{self._file}: {len(rows)} nodes readable, {len(self)} expected")
        return TaughtPath(self._metadata, [self._decode_node(r) for r in rows])

    # -- writing -------------------------------------------------------------------------------
    def append(
        self,
        view: View,
        stamp: float,
        command_twist: Any = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        thumbnail: NDArray[np.uint8] | None = None,
    ) -> int:
        """Record one node and commit it (one transaction, durable when this returns).

        ``stamp`` (s) must be finite and larger than the previous node's; ``command_twist`` (6,)
        is the operator's robot-frame command; ``thumbnail`` an optional small uint8 image
        (80×60 grey costs about 3–5 KB). Returns the node's index. Raises :class:`InputError`
        for bad arguments and :class:`MapWriteError` if the write fails (full disk, read-only
        map); the map is then left exactly as it was.
        """
        conn = self._live()
        if not self._writable:
            raise MapWriteError(
                f"{self._file}: opened read-only (PathMap.open); use PathMap.resume to append"
            )
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise InputError(f"node stamp must be finite, got {stamp}")
        if len(self) and stamp <= self._stamps[-1]:
            raise InputError(
                f"node stamps must increase strictly: {stamp} after {float(self._stamps[-1])}"
            )
        if not isinstance(view, View):
            raise InputError(f"append needs a View, got {type(view).__name__}")
        command = as_twist(command_twist, "command_twist")
        index = len(self)
        row = _encode_node(index, stamp, view, command, _encode_thumbnail(thumbnail))
        with self._lock:
            try:
                conn.execute("BEGIN IMMEDIATE")
                conn.execute(_INSERT_NODE, row)
                conn.execute("COMMIT")
            except sqlite3.Error as exc:
                if conn.in_transaction:
                    with contextlib.suppress(sqlite3.Error):
                        conn.execute("ROLLBACK")
                raise MapWriteError(
                    f"{self._file}: node {index} was not written ({exc}); the map keeps its "
                    f"{index} nodes"
                ) from exc
            self._stamps = np.append(self._stamps, stamp)
        return index

    # -- derived data ----------------------------------------------------------------------------
    def store_derived(self, key: str, data: bytes) -> None:
        """Store ``data`` computed from the nodes (e.g. the place index) under ``key``.

        Kept in a table of its own, ``derived``, with the node count it was computed for and a
        CRC-32; :meth:`read_derived` ignores it once more nodes are appended. Committed in one
        transaction; raises :class:`MapWriteError` like :meth:`append`.
        """
        conn = self._live()
        if not self._writable:
            raise MapWriteError(f"{self._file}: opened read-only (PathMap.open)")
        with self._lock:
            try:
                conn.execute("BEGIN IMMEDIATE")
                conn.execute(
                    "CREATE TABLE IF NOT EXISTS derived (key TEXT PRIMARY KEY NOT NULL, "
                    "n_nodes INTEGER NOT NULL, crc INTEGER NOT NULL, value BLOB NOT NULL)"
                )
                conn.execute(
                    "INSERT OR REPLACE INTO derived VALUES (?, ?, ?, ?)",
                    (key, len(self), zlib.crc32(data), sqlite3.Binary(data)),
                )
                conn.execute("COMMIT")
            except sqlite3.Error as exc:
                if conn.in_transaction:
                    with contextlib.suppress(sqlite3.Error):
                        conn.execute("ROLLBACK")
                raise MapWriteError(f"{self._file}: {key!r} was not written ({exc})") from exc

    def read_derived(self, key: str) -> bytes | None:
        """The data stored by :meth:`store_derived` under ``key``, or None if there is none, it
        was computed for another node count, or its CRC does not match (then recompute it)."""
        conn = self._live()
        try:
            row = conn.execute(
                "SELECT n_nodes, crc, value FROM derived WHERE key = ?", (key,)
            ).fetchone()
        except sqlite3.Error:
            return None  # no such table (older maps), or unreadable: recompute
        if row is None or row[0] != len(self) or not isinstance(row[2], bytes | memoryview):
            return None
        data = bytes(row[2])
        return data if zlib.crc32(data) == row[1] else None

    # -- closing -------------------------------------------------------------------------------
    def close(self) -> None:
        """Close the map. A writable map is first folded into one self-contained file.

        Idempotent. If the fold is impossible (a reader still has the map open, full disk), the
        committed nodes stay safe in the ``-wal`` file beside the map and a warning says so.
        """
        with self._lock:
            conn, self._conn = self._conn, None
            if conn is None:
                return
            try:
                if self._writable:
                    try:
                        conn.execute("PRAGMA busy_timeout = 200")  # a reader may hold the map
                        mode = conn.execute("PRAGMA journal_mode = DELETE").fetchone()[0]
                        if str(mode).lower() != "delete":
                            raise sqlite3.OperationalError(f"journal mode stayed {mode}")
                    except sqlite3.Error as exc:
                        warnings.warn(
                            f"{self._file}: left in WAL mode ({exc}); its nodes are safe in "
                            f"{self._file.name}-wal, keep both files together",
                            RuntimeWarning,
                            stacklevel=2,
                        )
            finally:
                conn.close()
                self._cache.clear()

    def __enter__(self) -> PathMap:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        conn = getattr(self, "_conn", None)
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()

    # -- internals -----------------------------------------------------------------------------
    def _live(self) -> sqlite3.Connection:
        if self._conn is None:
            raise StateError(f"{self._file}: the map is closed")
        return self._conn

    def _check_index(self, index: int) -> int:
        n = len(self)
        if not -n <= index < n:
            raise IndexError(f"node {index} out of range for a map of {n} nodes")
        return int(index) % n

    def _query(self, sql: str, params: tuple[Any, ...], what: str) -> list[Any]:
        """All rows of one query; SQLite errors become the right :class:`MapError`."""
        try:
            with self._lock:
                return self._live().execute(sql, params).fetchall()
        except _DB_ERRORS as exc:
            raise _read_error(self._file, exc, what) from exc

    def _read_stamps(self) -> NDArray[np.float64]:
        data = self._query("SELECT idx, stamp FROM nodes ORDER BY idx", (), "reading stamps")
        idx = [r[0] for r in data]
        if idx != list(range(len(idx))):
            raise CorruptMapError(f"{self._file}: node indices are not 0…{len(idx) - 1}")
        try:
            stamps = np.array([r[1] for r in data], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise CorruptMapError(f"{self._file}: damaged node stamps ({exc})") from exc
        if not np.all(np.isfinite(stamps)) or np.any(np.diff(stamps) <= 0):
            raise CorruptMapError(f"{self._file}: node stamps are not finite and increasing")
        return stamps

    def _decode_row_view(self, row: Sequence[Any]) -> View:
        try:
            return _decode_view(row)
        except (ValueError, TypeError, KeyError, struct.error, InputError) as exc:
            raise CorruptMapError(f"{self._file}: node {row[0]} is damaged: {exc}") from exc

    def _decode_node(self, row: Sequence[Any]) -> Node:
        view = self._decode_row_view(row)
        idx, stamp = int(row[0]), float(row[1])
        if not 0 <= idx < len(self) or stamp != self._stamps[idx]:
            raise CorruptMapError(f"{self._file}: node {idx} does not match the node index")
        png = row[len(_VIEW_COLUMNS)]
        thumb = None
        if png is not None:
            try:
                if not isinstance(png, bytes):
                    raise ValueError("thumbnail column is not a BLOB")
                thumb = _decode_thumbnail(png)
            except Exception as exc:  # cv2.error has no common base beyond Exception
                msg = f"{self._file}: node {idx}: damaged thumbnail ({exc})"
                raise CorruptMapError(msg) from exc
        command = np.array(row[2:8], dtype=np.float64)
        return Node(idx, stamp, view, command, thumb)


# -- module helpers for construction ------------------------------------------------------------


def _complete(metadata: MapMetadata) -> MapMetadata:
    """Metadata with ``created`` filled in (the storage edge may read the clock)."""
    if metadata.created:
        return metadata
    return MapMetadata(
        camera=metadata.camera, feature_type=metadata.feature_type,
        feature_params=dict(metadata.feature_params), variant=metadata.variant,
        robot=metadata.robot, created=_now_iso(), name=metadata.name, extra=dict(metadata.extra),
    )  # fmt: skip


def _validate(conn: sqlite3.Connection, path: FilePath) -> tuple[MapMetadata, int]:
    """Check an open connection holds an intact snapnav map; return its metadata and version."""
    try:
        conn.execute(f"PRAGMA busy_timeout = {_BUSY_TIMEOUT_MS}")
        app_id = conn.execute("PRAGMA application_id").fetchone()[0]
        version = conn.execute("PRAGMA user_version").fetchone()[0]
    except _DB_ERRORS as exc:
        raise _read_error(path, exc, "reading the header") from exc
    if app_id != APPLICATION_ID:
        raise NotAMapError(f"{path}: not a snapnav path map (application_id {app_id:#x})")
    if version > FORMAT_VERSION:
        raise MapVersionError(
            f"{path}: map format version {version} is newer than this snapnav reads "
            f"(version {FORMAT_VERSION}); upgrade snapnav to open it"
        )
    try:
        problems = [r[0] for r in conn.execute("PRAGMA quick_check(5)").fetchall()]
    except _DB_ERRORS as exc:
        raise _read_error(path, exc, "checking the file") from exc
    if problems != ["ok"]:
        raise CorruptMapError(f"{path}: damaged: {'; '.join(map(str, problems))}")
    try:
        entries = dict(conn.execute("SELECT key, value FROM meta").fetchall())
    except _DB_ERRORS as exc:
        raise _read_error(path, exc, "reading the metadata") from exc
    try:
        metadata, values = _decode_meta(entries)
    except (ValueError, KeyError, TypeError, AttributeError, CameraModelError) as exc:
        raise CorruptMapError(f"{path}: damaged metadata: {exc}") from exc
    if values["format"] != FORMAT_NAME or values["format_version"] != version:
        raise CorruptMapError(
            f"{path}: metadata says {values['format']!r} version {values['format_version']}, "
            f"the header says version {version}"
        )
    return metadata, int(version)


def _refuse_existing(path: FilePath, overwrite: bool) -> None:
    if path.is_dir():
        raise MapWriteError(f"{path}: is a directory")
    if not overwrite and path.exists():
        raise MapExistsError(f"{path}: exists; pass overwrite=True to replace it")


def _build(path: FilePath, metadata: MapMetadata, nodes: Sequence[Node]) -> FilePath:
    """Write a complete map to a temporary file beside ``path``; return the temporary file."""
    directory = path.absolute().parent
    tmp = directory / f".{path.name}.{uuid.uuid4().hex[:12]}.tmp"
    entries = _encode_meta(metadata)
    rows = [
        _encode_node(i, n.stamp, n.view, as_twist(n.command_twist, "command"),
                     _encode_thumbnail(n.thumbnail))
        for i, n in enumerate(nodes)
    ]  # fmt: skip
    try:
        conn = sqlite3.connect(tmp, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode = MEMORY")  # a crash only leaves the temp file
            conn.execute("BEGIN")
            conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            conn.execute(f"PRAGMA user_version = {FORMAT_VERSION}")
            for stmt in filter(str.strip, _SCHEMA.split(";")):
                conn.execute(stmt)
            conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", entries.items())
            conn.executemany(_INSERT_NODE, rows)
            conn.execute("COMMIT")
        finally:
            conn.close()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
    except (sqlite3.Error, OSError) as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise MapWriteError(f"{path}: cannot write the map: {exc}") from exc
    return tmp


def _publish(tmp: FilePath, path: FilePath, overwrite: bool) -> None:
    """Move a finished temporary map to ``path`` atomically (replacing it only if allowed)."""
    try:
        if overwrite:
            for side in _sidecars(path):  # a stale log must never be replayed into the new map
                side.unlink(missing_ok=True)
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if path exists, atomically
            except FileExistsError:
                raise MapExistsError(f"{path}: exists; pass overwrite=True to replace it") from None
            except OSError:  # a file system without hard links
                if path.exists():
                    raise MapExistsError(
                        f"{path}: exists; pass overwrite=True to replace it"
                    ) from None
                os.replace(tmp, path)
            for side in _sidecars(path):
                side.unlink(missing_ok=True)
        _fsync_dir(path.absolute().parent)
    except OSError as exc:
        raise MapWriteError(f"{path}: cannot write the map: {exc}") from exc
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
