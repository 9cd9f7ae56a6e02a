"""``PathMap``: an open map file, for reading nodes and for appending them one at a time.

(Over 500 lines because it is one class: every method shares the connection, the writer's lock
and the node cache; the codec, schema and publishing around it are modules of their own.)

Writers (:meth:`PathMap.create`, :meth:`PathMap.resume`) use WAL with ``synchronous=FULL``:
each :meth:`PathMap.append` is one transaction whose pages are appended to the ``-wal`` log
and fsynced once, so a node whose ``append`` returned survives SIGKILL and power loss, and a
failed write is rolled back, leaving the map as it was. A clean :meth:`PathMap.close` folds the
log back into the one file (rollback-journal mode), so a finished map is a single
self-contained file that opens anywhere, even on read-only media. Readers
(:meth:`PathMap.open`) connect with SQLite's ``mode=ro`` and can never modify a map; a map
closed cleanly (no ``-wal`` or ``-journal`` beside it) is opened ``immutable=1`` as well, so
SQLite creates no ``-shm`` file and takes no lock: the directory is left untouched.

One writer per map: writers hold an exclusive lock on ``<map>-lock`` for their whole life
(:mod:`snapnav.io.pathmap.lock`); a second one gets :class:`~snapnav.errors.MapLockedError`
naming the holder's PID. :meth:`PathMap.repair` (``snapnav repair MAP``) rolls back a write
that was interrupted in rollback-journal mode (a hot ``-journal``) and folds a killed teach
run's ``-wal`` log back into the map.

Every size read from a node is bounded before it is decoded (keypoints, descriptor width, array
and thumbnail bytes, thumbnail pixels: the caps in :mod:`snapnav.io.pathmap.schema`).

Data computed from the nodes (e.g. the place index) lives in a third table, ``derived`` (key,
n_nodes, crc, value), created on first use; an entry counts only while the map still has the
``n_nodes`` nodes it was computed for and its CRC-32 matches.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sqlite3
import struct
import threading
import warnings
import zlib
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from pathlib import Path as FilePath
from typing import Any, Final
from urllib.parse import quote

import numpy as np
from numpy.typing import NDArray

from snapnav.core.path import (
    Experience,
    MapMetadata,
    Node,
    PathLike,
    TaughtPath,
    as_twist,
    check_experience_name,
    check_offset,
)
from snapnav.core.view import View
from snapnav.errors import CorruptMapError, InputError, MapWriteError, StateError
from snapnav.io.pathmap.codec import (
    _decode_thumbnail,
    _decode_view,
    _encode_node,
    _encode_thumbnail,
    thumbnail_pixel_limit,
)
from snapnav.io.pathmap.lock import WriterLock
from snapnav.io.pathmap.publish import (
    _build,
    _complete,
    _publish,
    _refuse_existing,
    experience_row,
)
from snapnav.io.pathmap.schema import (
    _DB_ERRORS,
    _INSERT_EXPERIENCE,
    _INSERT_HEADING,
    _INSERT_NODE,
    _SELECT_ALL,
    _SELECT_EXPERIENCES,
    _SELECT_NODE,
    _SELECT_THUMBNAIL,
    _SELECT_THUMBNAILS,
    _SELECT_VIEW,
    _VIEW_COLUMNS,
    FORMAT_VERSION,
    MAX_KEYPOINTS,
    MAX_THUMBNAIL_BYTES,
    _check_header,
    _migrate,
    _read_error,
    _sidecars,
    _validate,
)

_CACHE_NODES: Final = 256
_COMMAND_COLUMNS: Final = ("vx", "vy", "vz", "wx", "wy", "wz")


@contextlib.contextmanager
def _transaction(
    conn: sqlite3.Connection, file: FilePath, what: str, kept: str = ""
) -> Iterator[sqlite3.Connection]:
    """One ``BEGIN IMMEDIATE`` … ``COMMIT`` around the body, committed when it ends.

    An SQLite error in the body or the commit rolls the transaction back, so the map is left
    exactly as it was, and becomes ``MapWriteError("<file>: <what> was not written (<error>)
    <kept>")``.
    """
    try:
        conn.execute("BEGIN IMMEDIATE")
        yield conn
        conn.execute("COMMIT")
    except sqlite3.Error as exc:
        if conn.in_transaction:
            with contextlib.suppress(sqlite3.Error):
                conn.execute("ROLLBACK")
        raise MapWriteError(f"{file}: {what} was not written ({exc}){kept}") from exc


def _experiences_of(path: Any, index: int) -> dict[str, Experience]:
    """A path's experiences of node ``index`` (none for a path without experiences)."""
    of = getattr(path, "experiences", None)
    return dict(of(index)) if callable(of) else {}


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
        self._writer_lock: WriterLock | None = None
        self._thumb_pixels = thumbnail_pixel_limit(metadata.camera.width, metadata.camera.height)
        self._stamps = self._read_stamps()
        self._commands: NDArray[np.float64] | None = None  # read on the first command()
        self._headings: dict[int, float] | None = None  # read on the first decoded view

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
        lock = WriterLock.acquire(path)  # before publishing: never replace a map being written
        try:
            _publish(_build(path, _complete(metadata), ()), path, overwrite)
        except BaseException:
            lock.release()
            raise
        return cls._open_writable(path, lock)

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
        experiences = [
            (name, i, e.view, e.offset)
            for i in range(len(path_obj))
            for name, e in _experiences_of(path_obj, i).items()
        ]
        _publish(_build(path, _complete(path_obj.metadata), nodes, experiences), path, overwrite)

    @classmethod
    def open(cls, file: str | os.PathLike[str]) -> PathMap:
        """Open a map read-only (SQLite ``mode=ro``): nothing done through it can change the file.

        Only a regular file is opened (a named pipe or a device is a :class:`NotAMapError` at
        once). Checks the header (snapnav application id, format version, size), runs SQLite's
        ``PRAGMA quick_check``, the metadata checksum and the node numbering. Raises
        :class:`MapNotFoundError`, :class:`NotAMapError`, :class:`CorruptMapError` or
        :class:`MapVersionError`; the file is never modified, whatever the outcome. A map closed
        cleanly (no ``-wal`` or ``-journal`` beside it) is opened ``immutable=1``: no ``-shm``
        file appears and no lock is taken.
        """
        path = FilePath(file)
        _check_header(path)
        clean = not any(side.exists() for side in _sidecars(path)[::2])  # -wal, -journal
        uri = f"file:{quote(str(path.absolute()))}?mode=ro" + ("&immutable=1" if clean else "")
        try:
            conn = sqlite3.connect(uri, uri=True, isolation_level=None, check_same_thread=False)
        except _DB_ERRORS as exc:
            raise _read_error(path, exc, "opening") from exc
        return cls._attach(conn, path, writable=False)

    @classmethod
    def resume(cls, file: str | os.PathLike[str]) -> PathMap:
        """Open an existing map for appending more nodes (a continued or interrupted teach run).

        Also the way to fold a killed teach run's ``-wal`` file back into the map, and to roll
        back a hot ``-journal``: resume, close (what :meth:`repair` does). Raises
        :class:`MapLockedError` while another writer has the map open.
        """
        path = FilePath(file)
        _check_header(path, allow_journal=True)  # SQLite rolls an interrupted write back
        return cls._open_writable(path, WriterLock.acquire(path))

    @classmethod
    def repair(cls, file: str | os.PathLike[str]) -> dict[str, Any]:
        """Make a map whole again after a crash, and say what was done (``snapnav repair``).

        Rolls back a write interrupted in rollback-journal mode (a hot ``-journal``, e.g. a
        SIGKILL inside :meth:`close`) and folds a killed teach run's ``-wal`` log back into the
        map, leaving one self-contained file. Returns ``{"file", "nodes", "journal", "log"}``
        (whether a journal was rolled back and a log folded). A map with neither beside it is
        only checked (opened read-only) and left untouched. Raises what :meth:`resume` raises:
        :class:`MapLockedError` if a writer is live, a :class:`MapError` for a damaged map.
        """
        path = FilePath(file)
        wal, _, journal = _sidecars(path)
        had_journal = journal.exists() and journal.stat().st_size > 0
        had_log = wal.exists() and wal.stat().st_size > 0
        if not (wal.exists() or journal.exists()):  # nothing to do: check it, change nothing
            with cls.open(path) as m:
                return {"file": str(path), "nodes": len(m), "journal": False, "log": False}
        with cls.resume(path) as m:
            nodes = len(m)
        if wal.exists() or journal.exists():
            raise MapWriteError(f"{path}: the repair could not fold the map into one file")
        return {"file": str(path), "nodes": nodes, "journal": had_journal, "log": had_log}

    @classmethod
    def _open_writable(cls, path: FilePath, lock: WriterLock) -> PathMap:
        """Validate the map, then switch it to WAL with ``synchronous=FULL`` for appending.

        ``lock`` is the writer lock, held by the returned map until :meth:`close` (released
        here if the map cannot be opened)."""
        uri = f"file:{quote(str(path.absolute()))}?mode=rw"
        try:
            conn = sqlite3.connect(uri, uri=True, isolation_level=None, check_same_thread=False)
        except _DB_ERRORS as exc:
            lock.release()
            raise MapWriteError(f"{path}: cannot open the map for writing: {exc}") from exc
        try:
            metadata, version = _validate(conn, path)  # before anything is written
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise sqlite3.OperationalError(f"journal mode is {mode}, WAL is needed")
            # WAL + FULL: each commit appends its pages to the log and fsyncs it once, so a
            # committed node survives power loss; NORMAL would survive only a process crash.
            conn.execute("PRAGMA synchronous = FULL")
            pm = cls._wrap(conn, path, metadata, version, writable=True)
            pm._writer_lock = lock
            return pm
        except sqlite3.Error as exc:
            conn.close()
            lock.release()
            raise MapWriteError(f"{path}: cannot open the map for writing: {exc}") from exc
        except BaseException:
            conn.close()
            lock.release()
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
        """Recorded robot-frame command (6,) of node ``index``: (vx, vy, vz, wx, wy, wz).

        The first call reads every node's command in one query (:meth:`commands`), not the
        nodes themselves: a repeat reads all of them at its start, and decoding 10,000 nodes
        with their views for that took seconds. A node's CRC is checked when it is read."""
        i = self._check_index(index)
        with self._lock:
            if self._commands is None or self._commands.shape[0] != len(self):
                self._commands = self.commands()
            row: NDArray[np.float64] = self._commands[i].copy()
            return row

    def stamp(self, index: int) -> float:
        """Timestamp (s) of node ``index``."""
        return float(self._stamps[self._check_index(index)])

    # -- bulk reads ----------------------------------------------------------------------------
    def stamps(self) -> NDArray[np.float64]:
        """Timestamps of all nodes (N,), seconds, strictly increasing."""
        return self._stamps.copy()

    def commands(self) -> NDArray[np.float64]:
        """Recorded commands of all nodes (N×6), robot frame."""
        # the column types are checked by SQLite in the same scan (a Python check of each of
        # the 60,000 values of a 10,000-node map took 35 ms of the first command)
        numeric = " + ".join(f"(typeof({c}) IN ('real', 'integer'))" for c in _COMMAND_COLUMNS)
        rows = self._query(
            f"SELECT {', '.join(_COMMAND_COLUMNS)}, {numeric} FROM nodes WHERE idx < ? "
            "ORDER BY idx", (len(self),), "reading commands",
        )  # fmt: skip
        bad = next((k for k, row in enumerate(rows) if row[6] != 6), None)
        if bad is not None:
            raise CorruptMapError(f"{self._file}: node {bad}: damaged command columns")
        commands = np.array(rows, dtype=np.float64).reshape(len(rows), 7)[:, :6].copy()
        finite = np.isfinite(commands).all(axis=1)
        if not finite.all():
            k = int(np.argmin(finite))
            raise CorruptMapError(f"{self._file}: node {k}: damaged command columns")
        return commands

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
        return np.array([self._count(k, r[0]) for k, r in enumerate(rows)], dtype=np.int64)

    def _count(self, k: int, n: Any) -> int:
        """A stored keypoint count, checked: an integer within 0…MAX_KEYPOINTS."""
        if type(n) is not int or not 0 <= n <= MAX_KEYPOINTS:
            raise CorruptMapError(f"{self._file}: node {k}: damaged keypoint count {n!r}")
        return n

    def fallback_counts(self) -> NDArray[np.int64]:
        """Keypoints per node (N,) whose depth is the fallback constant (``depth_valid`` False)."""
        rows = self._query(
            "SELECT n, depth_valid FROM nodes WHERE idx < ? ORDER BY idx",
            (len(self),), "reading depth flags",
        )  # fmt: skip
        out = np.empty(len(rows), dtype=np.int64)
        for k, (n, bits) in enumerate(rows):
            n = self._count(k, n)
            if not isinstance(bits, bytes) or len(bits) != (n + 7) // 8:
                raise CorruptMapError(f"{self._file}: node {k}: damaged depth_valid column")
            valid = np.unpackbits(np.frombuffer(bits, np.uint8), count=n)
            out[k] = n - int(np.count_nonzero(valid))
        return out

    def thumbnail(self, index: int) -> NDArray[np.uint8] | None:
        """Node ``index``'s thumbnail (None if it has none), read and decoded on its own and not
        cached: what a contact sheet of many thumbnails uses, so memory holds one at a time."""
        i = self._check_index(index)
        rows = self._query(_SELECT_THUMBNAIL, (i,), f"reading thumbnail {i}")
        if not rows:
            raise CorruptMapError(f"{self._file}: node {i} is missing")
        return self._decode_thumb(i, rows[0][0])

    def thumbnails(self) -> list[NDArray[np.uint8] | None]:
        """Every node's thumbnail in order (None where a node has none), read with one query:
        what the place index compares as whole images (about 5 KB each)."""
        sql = _SELECT_THUMBNAILS
        out: list[NDArray[np.uint8] | None] = []
        try:
            with self._lock:
                for k, (idx, blob) in enumerate(self._live().execute(sql, (len(self),))):
                    if idx != k:
                        raise CorruptMapError(f"{self._file}: node {k} is missing")
                    out.append(self._decode_thumb(k, blob))
        except _DB_ERRORS as exc:
            raise _read_error(self._file, exc, "reading thumbnails") from exc
        if len(out) != len(self):
            raise CorruptMapError(f"{self._file}: {len(out)} nodes readable, {len(self)} expected")
        return out

    def thumbnail_indices(self) -> list[int]:
        """Indices of the nodes that have a thumbnail."""
        rows = self._query(
            "SELECT idx FROM nodes WHERE thumbnail IS NOT NULL AND idx < ? ORDER BY idx",
            (len(self),), "reading thumbnails",
        )  # fmt: skip
        return [int(r[0]) for r in rows]

    def to_path(self) -> TaughtPath:
        """An in-memory :class:`snapnav.core.path.Path` copy of the whole map, experiences
        included."""
        sql = f"{_SELECT_ALL} WHERE idx < ? ORDER BY idx"
        rows = self._query(sql, (len(self),), "reading all nodes")
        if len(rows) != len(self):
            raise CorruptMapError(f"{self._file}: {len(rows)} nodes readable, {len(self)} expected")
        path = TaughtPath(self._metadata, [self._decode_node(r) for r in rows])
        for name in self.experience_names():
            for i in self._experience_nodes(name):
                e = self.experiences(i)[name]
                path.add_experience(name, i, e.view, e.offset)
        return path

    def _experience_nodes(self, name: str) -> list[int]:
        rows = self._query(
            "SELECT idx FROM experiences WHERE name = ? AND idx < ? ORDER BY idx",
            (name, len(self)), "reading experiences",
        )  # fmt: skip
        return [int(r[0]) for r in rows]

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
        png = _encode_thumbnail(thumbnail, self._thumb_pixels)
        row = _encode_node(index, stamp, view, command, png)
        kept = f"; the map keeps its {index} nodes"
        heading = view.heading_rad
        with self._lock:
            headings = self._read_headings() if heading is not None else None
            with _transaction(conn, self._file, f"node {index}", kept):
                if heading is not None and self._format_version < FORMAT_VERSION:
                    _migrate(conn)
                conn.execute(_INSERT_NODE, row)
                if heading is not None:
                    conn.execute(_INSERT_HEADING, (index, float(heading)))
            if heading is not None:
                self._format_version = FORMAT_VERSION
                if headings is not None:
                    headings[index] = float(heading)
            self._stamps = np.append(self._stamps, stamp)
            self._commands = None
        return index

    # -- experiences -----------------------------------------------------------------------------
    def add_experience(
        self, name: str, index: int, view: View, offset: Any = (0.0, 0.0, 0.0)
    ) -> None:
        """Keep ``view`` as how node ``index`` looked in experience ``name`` (another light or
        season, recorded by a repeat run: ``Navigator.start_repeat(experience=…)``), taken
        ``offset`` = (x, y, θ) away from the node (:class:`~snapnav.core.path.Experience`);
        one view per node and experience, a later one replaces it. Committed at once, like
        :meth:`append`. A version-1 map becomes version 2 (the ``experiences`` table is
        added, its nodes are untouched) in the same transaction."""
        conn = self._live()
        if not self._writable:
            raise MapWriteError(
                f"{self._file}: opened read-only (PathMap.open); use PathMap.resume to add "
                "experiences"
            )
        check_experience_name(name)
        i = self._check_index(index)
        if not isinstance(view, View):
            raise InputError(f"an experience needs a View, got {type(view).__name__}")
        row = experience_row(name, i, view, check_offset(offset), self._thumb_pixels)
        with self._lock:
            with _transaction(conn, self._file, f"experience {name!r} of node {i}"):
                if self._format_version < FORMAT_VERSION:
                    _migrate(conn)
                conn.execute(_INSERT_EXPERIENCE, row)
            self._format_version = FORMAT_VERSION

    def experience_names(self) -> list[str]:
        """The names of the experiences any node has, sorted (none in a version-1 map)."""
        if self._format_version < 2:
            return []
        rows = self._query(
            "SELECT DISTINCT name FROM experiences ORDER BY name", (), "reading experiences"
        )
        return [str(r[0]) for r in rows]

    def experiences(self, index: int) -> dict[str, Experience]:
        """Node ``index``'s experiences by name (empty when it has none)."""
        i = self._check_index(index)
        if self._format_version < 2:
            return {}
        rows = self._query(_SELECT_EXPERIENCES, (i,), f"reading the experiences of node {i}")
        out: dict[str, Experience] = {}
        for row in rows:
            name, offset = row[0], (row[3], row[4], row[8])  # the vx, vy and wz columns
            if not isinstance(name, str) or row[1] != i:
                raise CorruptMapError(f"{self._file}: node {i}: damaged experience row")
            view = self._decode_row_view(row[1:], heading=False)
            try:
                out[name] = Experience(view, check_offset(offset))
            except InputError as exc:
                raise CorruptMapError(f"{self._file}: node {i}: damaged experience offset") from exc
        return out

    def experience_signature(self) -> str | None:
        """What the experiences hold, in one short string (None without any): per name its
        rows and the sum of their checksums, so it changes whenever an experience view is added
        or replaced (a stored index of the experiences is valid for one signature)."""
        if self._format_version < 2:
            return None
        rows = self._query(
            "SELECT name, count(*), total(crc) FROM experiences GROUP BY name ORDER BY name",
            (), "reading the experiences",
        )  # fmt: skip
        if not rows:
            return None
        return ";".join(f"{name}:{int(n)}:{int(t)}" for name, n, t in rows)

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
        with self._lock, _transaction(conn, self._file, repr(key)):
            conn.execute(
                "CREATE TABLE IF NOT EXISTS derived (key TEXT PRIMARY KEY NOT NULL, "
                "n_nodes INTEGER NOT NULL, crc INTEGER NOT NULL, value BLOB NOT NULL)"
            )
            conn.execute(
                "INSERT OR REPLACE INTO derived VALUES (?, ?, ?, ?)",
                (key, len(self), zlib.crc32(data), sqlite3.Binary(data)),
            )

    def read_derived(self, key: str) -> bytes | None:
        """The data stored by :meth:`store_derived` under ``key``, or None if there is none, it
        was computed for another node count, or its CRC does not match (then recompute it)."""
        conn = self._live()
        try:
            row = conn.execute(
                "SELECT rowid, n_nodes, crc, typeof(value) FROM derived WHERE key = ?", (key,)
            ).fetchone()
            if row is None or row[1] != len(self) or row[3] != "blob":
                return None
            # read through SQLite's incremental blob I/O: a 38 MB place index in 45 ms where
            # the same SELECT of the value takes 80 ms
            with conn.blobopen("derived", "value", row[0], readonly=True) as blob:
                data = blob.read()
        except sqlite3.Error:
            return None  # no such table (older maps), or unreadable: recompute
        return data if zlib.crc32(data) == row[2] else None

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
                if self._writer_lock is not None:
                    self._writer_lock.release()
                    self._writer_lock = None

    def __enter__(self) -> PathMap:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        conn = getattr(self, "_conn", None)
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()
        lock = getattr(self, "_writer_lock", None)
        if lock is not None:
            with contextlib.suppress(Exception):
                lock.release()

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

    def _read_headings(self) -> dict[int, float]:
        """The nodes' compass / IMU headings (version 3; none before), read once."""
        if self._headings is None:
            headings: dict[int, float] = {}
            if self._format_version >= 3:
                rows = self._query(
                    "SELECT idx, heading, typeof(heading) FROM headings ORDER BY idx", (),
                    "reading headings",
                )  # fmt: skip
                for idx, value, kind in rows:
                    ok = kind in ("real", "integer") and isinstance(idx, int)
                    if not ok or not math.isfinite(float(value)) or not 0 <= idx < len(self):
                        raise CorruptMapError(f"{self._file}: damaged heading of node {idx!r}")
                    headings[idx] = float(value)
            self._headings = headings
        return self._headings

    def _decode_row_view(self, row: Sequence[Any], heading: bool = True) -> View:
        """A node's view (with its heading; ``heading=False``: an experience's, which has
        none)."""
        try:
            view = _decode_view(row)
        except (ValueError, TypeError, KeyError, struct.error, InputError) as exc:
            raise CorruptMapError(f"{self._file}: node {row[0]} is damaged: {exc}") from exc
        value = self._read_headings().get(int(row[0])) if heading else None
        return view if value is None else dataclasses.replace(view, heading_rad=value)

    def _decode_thumb(self, idx: int, png: Any) -> NDArray[np.uint8] | None:
        if png is None:
            return None
        try:
            if isinstance(png, int):  # the select yields a length beyond the cap
                raise ValueError(f"{png} bytes, more than the {MAX_THUMBNAIL_BYTES}-byte cap")
            if not isinstance(png, bytes):
                raise ValueError("thumbnail column is not a BLOB")
            return _decode_thumbnail(png, self._thumb_pixels)
        except Exception as exc:  # cv2.error has no common base beyond Exception
            msg = f"{self._file}: node {idx}: damaged thumbnail ({exc})"
            raise CorruptMapError(msg) from exc

    def _decode_node(self, row: Sequence[Any]) -> Node:
        view = self._decode_row_view(row)
        idx, stamp = int(row[0]), float(row[1])
        if not 0 <= idx < len(self) or stamp != self._stamps[idx]:
            raise CorruptMapError(f"{self._file}: node {idx} does not match the node index")
        thumb = self._decode_thumb(idx, row[len(_VIEW_COLUMNS)])
        command = np.array(row[2:8], dtype=np.float64)
        return Node(idx, stamp, view, command, thumb)
