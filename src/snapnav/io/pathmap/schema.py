"""The map format: version, SQL schema, metadata and the checks that a file is an intact map.

A map is an SQLite database whose header (its first 100 bytes) says ``application_id`` =
0x534E4150 ("SNAP") and ``user_version`` = the format version, so a foreign or newer file is
recognised before SQLite reads anything else (:func:`_check_header`). This snapnav writes
:data:`FORMAT_VERSION` and reads every version up to it; a larger one is a
:class:`MapVersionError` naming both.

Four tables (``docs/pathmap.md`` has every column):

- ``meta`` (key TEXT PRIMARY KEY → JSON text): ``format`` (:data:`FORMAT_NAME`),
  ``format_version`` (equal to ``user_version``), ``writer``, ``camera``, ``feature_type``,
  ``feature_params``, ``variant``, ``robot``, ``created``, ``name``, ``extra`` and ``checksum``,
  a CRC-32 over ``key \\0 value \\0`` of all other entries, keys sorted.
- ``nodes``: one row per node, small columns first, so that stamps, commands, counts and depth
  flags are read without touching the descriptors and views without touching the thumbnails
  (their encoding is :mod:`snapnav.io.pathmap.codec`).
- ``experiences`` (version 2): the same path seen under other conditions, one row per
  (experience name, node) with the node's view columns.
- ``headings`` (version 3): the compass / IMU heading (radians) of the nodes whose frames
  carried one (:attr:`snapnav.Frame.heading_rad`), one row per such node.

Beside a map SQLite may keep ``-wal``, ``-shm`` and ``-journal`` files (:func:`_sidecars`); a
WAL log holds committed nodes, a non-empty journal an interrupted rollback-mode write.
"""

from __future__ import annotations

import json
import os
import sqlite3
import stat
import struct
import zlib
from pathlib import Path as FilePath
from typing import Any, Final

from snapnav.core.camera import CameraModel
from snapnav.core.path import ROBOT_TYPES, VARIANTS, MapMetadata
from snapnav.errors import (
    CameraModelError,
    CorruptMapError,
    InputError,
    MapError,
    MapNotFoundError,
    MapVersionError,
    NotAMapError,
)

#: ``PRAGMA application_id`` of every snapnav map: the ASCII bytes "SNAP".
APPLICATION_ID: Final = 0x534E4150
#: The ``format`` entry of the ``meta`` table.
FORMAT_NAME: Final = "snapnav.pathmap"
#: The format this snapnav writes; it reads every version up to this one (1: nodes only;
#: 2: the ``experiences`` table; 3: the ``headings`` table; an older map gains the tables it
#: lacks, and version 3, the first time an experience or a node with a heading is added to it:
#: :func:`_migrate`).
FORMAT_VERSION: Final = 3

_SQLITE_MAGIC: Final = b"SQLite format 3\x00"
_HEADER_SIZE: Final = 100
_BUSY_TIMEOUT_MS: Final = 5000

_META_KEYS: Final = (
    "format", "format_version", "writer", "camera", "feature_type", "feature_params", "variant",
    "robot", "created", "name", "extra",
)  # fmt: skip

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
# The same path seen under other conditions: one row per (experience, node) with the node's
# columns (``idx`` is the node it belongs to, ``stamp`` the view's capture time, vx, vy and wz
# the offset (x, y, θ) of the node from the view, the other command columns zero), so rows
# encode and decode exactly like nodes.
_EXPERIENCE_SCHEMA: Final = (
    _SCHEMA.split("CREATE TABLE nodes (", 1)[1]
    .replace("idx          INTEGER PRIMARY KEY,", "name TEXT NOT NULL, idx INTEGER NOT NULL,")
    .rsplit(")", 1)[0]
)
_CREATE_EXPERIENCES: Final = (
    f"CREATE TABLE IF NOT EXISTS experiences ({_EXPERIENCE_SCHEMA}, PRIMARY KEY (name, idx))"
)
_CREATE_HEADINGS: Final = (
    "CREATE TABLE IF NOT EXISTS headings (idx INTEGER PRIMARY KEY, heading REAL NOT NULL)"
)
_SCHEMA_V3: Final = _SCHEMA + _CREATE_EXPERIENCES + ";\n" + _CREATE_HEADINGS + ";\n"
_INSERT_HEADING: Final = "INSERT OR REPLACE INTO headings (idx, heading) VALUES (?, ?)"
# Small columns first: SQLite stores a row's head on the b-tree page and the rest in overflow
# pages, so stamps, commands, counts and the depth-valid bits are read without touching the
# descriptors, and the views are read without touching the thumbnails.
_VIEW_COLUMNS: Final = (
    "idx", "stamp", "vx", "vy", "vz", "wx", "wy", "wz", "n", "view_stamp", "feature_type",
    "image_width", "image_height", "desc_codec", "desc_width", "octave_dtype", "crc",
    "depth_valid", "uv", "depth", "size", "angle", "response", "octave", "descriptors",
)  # fmt: skip
_ALL_COLUMNS: Final = (*_VIEW_COLUMNS, "thumbnail")

#: Hard caps on what one node may hold, checked before anything is decoded (and on writing, so
#: every map snapnav writes reads back): keypoints, values per descriptor, bytes of one array
#: column, bytes of one PNG thumbnail and its pixels (W×H; also at most the camera's W×H or
#: :data:`THUMBNAIL_FREE_PIXELS`, whichever is larger).
MAX_KEYPOINTS: Final = 1 << 20
MAX_DESCRIPTOR_WIDTH: Final = 4096
MAX_BLOB_BYTES: Final = 64 << 20
MAX_THUMBNAIL_BYTES: Final = 32 << 20
MAX_THUMBNAIL_PIXELS: Final = 1 << 22
THUMBNAIL_FREE_PIXELS: Final = 1 << 20
_BLOB_COLUMNS: Final = _VIEW_COLUMNS[17:]


def _capped(column: str) -> str:
    """A select expression that yields a BLOB column's length instead of its bytes when the
    length exceeds the cap: SQLite reads a BLOB's length from the row header, so an oversized
    value is refused without loading it."""
    if column in _BLOB_COLUMNS or column == "thumbnail":
        cap = MAX_THUMBNAIL_BYTES if column == "thumbnail" else MAX_BLOB_BYTES
        return f"CASE WHEN length({column}) > {cap} THEN length({column}) ELSE {column} END"
    return column


_SELECT_VIEW: Final = f"SELECT {', '.join(map(_capped, _VIEW_COLUMNS))} FROM nodes"
_SELECT_ALL: Final = f"SELECT {', '.join(map(_capped, _ALL_COLUMNS))} FROM nodes"
_SELECT_NODE: Final = f"{_SELECT_ALL} WHERE idx = ?"
_SELECT_THUMBNAIL: Final = f"SELECT {_capped('thumbnail')} FROM nodes WHERE idx = ?"
_SELECT_THUMBNAILS: Final = (
    f"SELECT idx, {_capped('thumbnail')} FROM nodes WHERE idx < ? ORDER BY idx"
)
_INSERT_EXPERIENCE: Final = (
    f"INSERT OR REPLACE INTO experiences (name, {', '.join(_ALL_COLUMNS)}) "
    f"VALUES ({', '.join('?' * (len(_ALL_COLUMNS) + 1))})"
)
_SELECT_EXPERIENCES: Final = (
    f"SELECT name, {', '.join(map(_capped, _VIEW_COLUMNS))} FROM experiences WHERE idx = ? "
    "ORDER BY name"
)
_INSERT_NODE: Final = (
    f"INSERT INTO nodes ({', '.join(_ALL_COLUMNS)}) VALUES ({', '.join('?' * len(_ALL_COLUMNS))})"
)

# What a damaged file can make the sqlite3 module raise (it decodes PRAGMA text output itself).
_DB_ERRORS: Final = (sqlite3.Error, UnicodeDecodeError)

# SQLite primary result codes (sqlite3.h) that sort an error into the right kind.
_SQLITE_BUSY, _SQLITE_LOCKED, _SQLITE_READONLY, _SQLITE_FULL, _SQLITE_CANTOPEN = 5, 6, 8, 13, 14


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
    if metadata.variant not in VARIANTS or metadata.robot not in ROBOT_TYPES:
        raise InputError(
            f"variant must be one of {VARIANTS} and robot one of {ROBOT_TYPES}, "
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
    if v["variant"] not in VARIANTS or v["robot"] not in ROBOT_TYPES:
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


def _read_head(file: FilePath) -> tuple[bytes, os.stat_result]:
    """The first 100 bytes of a regular file and its status; anything else is refused.

    Opened with ``O_NONBLOCK`` and checked with ``fstat`` on that very descriptor, so a named
    pipe, a device or a socket is refused at once instead of blocking the reader forever.
    """
    try:
        fd = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except IsADirectoryError:
        raise NotAMapError(f"{file}: is a directory, not a snapnav path map") from None
    except OSError as exc:
        raise MapError(f"{file}: cannot read the path map: {exc.strerror or exc}") from exc
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise NotAMapError(f"{file}: is a directory, not a snapnav path map")
        if not stat.S_ISREG(st.st_mode):
            raise NotAMapError(
                f"{file}: not a regular file ({_file_kind(st.st_mode)}), not a snapnav path map"
            )
        try:
            return os.read(fd, _HEADER_SIZE), st
        except OSError as exc:
            raise MapError(f"{file}: cannot read the path map: {exc.strerror or exc}") from exc
    finally:
        os.close(fd)


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISFIFO, "a named pipe"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))  # fmt: skip
    return next((name for test, name in kinds if test(mode)), "a special file")


def _check_header(file: FilePath, *, allow_journal: bool = False) -> int:
    """Check a file is a snapnav map from its first 100 bytes, without SQLite; returns its version.

    Raises :class:`MapNotFoundError`, :class:`NotAMapError`, :class:`CorruptMapError` or
    :class:`MapVersionError`. Reads only; never creates or changes a file.
    """
    try:
        file.stat()
    except FileNotFoundError:
        raise MapNotFoundError(f"{file}: no such path map (file not found)") from None
    except OSError as exc:
        raise MapError(f"{file}: cannot read the path map: {exc.strerror or exc}") from exc
    head, st = _read_head(file)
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
            f"{file}: a write was interrupted and left {journal.name}; run "
            f"'snapnav repair {file}' (or PathMap.repair) to roll it back, then open the map"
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


#: The memory map ``PRAGMA quick_check`` reads the file through (SQLite caps it at its own
#: maximum; beyond it the rest is read as usual).
_CHECK_MMAP_BYTES = 1 << 30


def _migrate(conn: sqlite3.Connection) -> None:
    """Bring an older map to :data:`FORMAT_VERSION` inside the caller's transaction: create
    the tables it lacks (``experiences``, ``headings``) and set the version in the header and
    the metadata (checksum renewed). The nodes are not touched."""
    entries = dict(conn.execute("SELECT key, value FROM meta").fetchall())
    entries["format_version"] = json.dumps(FORMAT_VERSION)
    entries["checksum"] = json.dumps(_meta_crc(entries))
    conn.execute(_CREATE_EXPERIENCES)
    conn.execute(_CREATE_HEADINGS)
    conn.executemany(
        "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
        [(k, entries[k]) for k in ("format_version", "checksum")],
    )
    conn.execute(f"PRAGMA user_version = {FORMAT_VERSION}")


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
        # read through a memory map for the check only (a 400 MB map: 0.11 → 0.04 s); it is
        # switched off again at once, so that a file cut short while a run reads it later is
        # an I/O error, never a SIGBUS
        conn.execute(f"PRAGMA mmap_size = {_CHECK_MMAP_BYTES}")
        try:
            problems = [r[0] for r in conn.execute("PRAGMA quick_check(5)").fetchall()]
        finally:
            conn.execute("PRAGMA mmap_size = 0")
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
