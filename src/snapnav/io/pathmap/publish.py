"""Writing a whole map at once, atomically: what :meth:`PathMap.create` and ``save`` do.

The complete file is built beside the target as ``.<name>.<random>.tmp`` (rollback journal in
memory, one transaction, then fsynced), and only then moved into place: a hard link, which
fails atomically if the target appeared meanwhile, or a rename when overwriting (or on a file
system without hard links). The directory is fsynced after, so the new name survives power
loss. Stale ``-wal``/``-shm``/``-journal`` files of a previous map of that name are deleted
(SQLite would otherwise replay an old log into the new map). A map file is therefore never
half written; a kill during the build can leave only the ``.tmp`` file.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import sqlite3
import uuid
from collections.abc import Sequence
from pathlib import Path as FilePath

from snapnav.core.path import MapMetadata, Node, as_twist
from snapnav.core.view import View
from snapnav.errors import MapExistsError, MapWriteError
from snapnav.io.pathmap.codec import _encode_node, _encode_thumbnail, thumbnail_pixel_limit
from snapnav.io.pathmap.schema import (
    _INSERT_EXPERIENCE,
    _INSERT_HEADING,
    _INSERT_NODE,
    _SCHEMA_V3,
    APPLICATION_ID,
    FORMAT_VERSION,
    _encode_meta,
    _sidecars,
)


def _complete(metadata: MapMetadata) -> MapMetadata:
    """Metadata with ``created`` filled in (the storage edge may read the clock)."""
    if metadata.created:
        return metadata
    return MapMetadata(
        camera=metadata.camera, feature_type=metadata.feature_type,
        feature_params=dict(metadata.feature_params), variant=metadata.variant,
        robot=metadata.robot, created=_now_iso(), name=metadata.name, extra=dict(metadata.extra),
    )  # fmt: skip


def _refuse_existing(path: FilePath, overwrite: bool) -> None:
    if path.is_dir():
        raise MapWriteError(f"{path}: is a directory")
    if not overwrite and path.exists():
        raise MapExistsError(f"{path}: exists; pass overwrite=True to replace it")


def experience_row(
    name: str, index: int, view: View, offset: tuple[float, float, float], limit: int
) -> tuple[object, ...]:
    """One ``experiences`` row: the node columns of ``view`` after the experience's name;
    stamp = its capture time or 0, the offset (x, y, θ) in the vx, vy and wz columns, its
    thumbnail."""
    stamp = 0.0 if view.stamp is None else float(view.stamp)
    cols = as_twist((offset[0], offset[1], 0.0, 0.0, 0.0, offset[2]), "offset")
    return (name, *_encode_node(index, stamp, view, cols, _encode_thumbnail(view.thumbnail, limit)))


def _build(
    path: FilePath,
    metadata: MapMetadata,
    nodes: Sequence[Node],
    experiences: Sequence[tuple[str, int, View, tuple[float, float, float]]] = (),
) -> FilePath:
    """Write a complete map to a temporary file beside ``path``; return the temporary file.
    ``experiences`` are (name, node index, view, offset)."""
    directory = path.absolute().parent
    tmp = directory / f".{path.name}.{uuid.uuid4().hex[:12]}.tmp"
    entries = _encode_meta(metadata)
    limit = thumbnail_pixel_limit(metadata.camera.width, metadata.camera.height)
    rows = [
        _encode_node(i, n.stamp, n.view, as_twist(n.command_twist, "command"),
                     _encode_thumbnail(n.thumbnail, limit))
        for i, n in enumerate(nodes)
    ]  # fmt: skip
    extra = [experience_row(name, i, v, o, limit) for name, i, v, o in experiences]
    headings = [
        (i, float(n.view.heading_rad))
        for i, n in enumerate(nodes)
        if n.view.heading_rad is not None
    ]
    try:
        conn = sqlite3.connect(tmp, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode = MEMORY")  # a crash only leaves the temp file
            conn.execute("BEGIN")
            conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            conn.execute(f"PRAGMA user_version = {FORMAT_VERSION}")
            for stmt in filter(str.strip, _SCHEMA_V3.split(";")):
                conn.execute(stmt)
            conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", entries.items())
            conn.executemany(_INSERT_NODE, rows)
            conn.executemany(_INSERT_HEADING, headings)
            conn.executemany(_INSERT_EXPERIENCE, extra)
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
