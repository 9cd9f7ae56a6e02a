"""One writer per map: an advisory lock on ``<map>-lock``, held for the writer's whole life.

:meth:`PathMap.create` and :meth:`PathMap.resume` take an exclusive ``flock`` on the file
``<map>-lock`` beside the map and write their process id into it; :meth:`PathMap.close`
deletes it. A second writer — another process, or another ``PathMap`` in the same one — gets a
:class:`~snapnav.errors.MapLockedError` naming the holder's PID, before anything is written.
The kernel drops the lock when the holder dies (even by SIGKILL), so a lock file left behind by
a killed writer is stale and the next writer simply takes it over. Readers never touch it.

Where ``fcntl.flock`` does not exist (Windows) the lock file is written but not enforced.
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path as FilePath
from typing import Final

from snapnav.errors import MapLockedError, MapWriteError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

#: Suffix of the writer lock file beside a map.
LOCK_SUFFIX: Final = "-lock"
_ATTEMPTS: Final = 5  # a lock file being replaced by a finishing writer is retried


def lock_file(map_file: FilePath) -> FilePath:
    """The writer lock file of a map: ``<map>-lock``."""
    return map_file.with_name(map_file.name + LOCK_SUFFIX)


def _holder(path: FilePath) -> int | None:
    with contextlib.suppress(OSError, ValueError):
        text = path.read_text(encoding="ascii").strip()
        return int(text) if text else None
    return None


class WriterLock:
    """The held lock of one writer; :meth:`release` (idempotent) gives it up."""

    def __init__(self, fd: int, path: FilePath) -> None:
        self._fd: int | None = fd
        self.path = path

    @classmethod
    def acquire(cls, map_file: FilePath) -> WriterLock:
        """Take the writer lock of ``map_file`` or raise :class:`MapLockedError`."""
        path = lock_file(map_file)
        for attempt in range(_ATTEMPTS):
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
            except OSError as exc:
                raise MapWriteError(
                    f"{map_file}: cannot open the map for writing: cannot write its writer lock "
                    f"{path.name}: {exc.strerror or exc}"
                ) from exc
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except BlockingIOError:
                os.close(fd)
                if attempt + 1 < _ATTEMPTS:
                    time.sleep(0.02)  # a reader of the PID, or a writer just finishing
                    continue
                pid = _holder(path)
                who = f"process {pid}" if pid is not None else "another process"
                raise MapLockedError(
                    f"{map_file}: {who} is writing this map (it holds {path.name}); one writer "
                    "per map — wait for it to finish or stop it",
                    pid,
                ) from None
            except OSError:  # the lock file was deleted by a writer finishing meanwhile
                os.close(fd)
                continue
            if not same:  # locked a file that a finishing writer had just unlinked: retry
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode("ascii"))
            return cls(fd, path)
        raise MapWriteError(f"{map_file}: cannot take the writer lock {path.name}")

    def release(self) -> None:
        """Delete the lock file and drop the lock (in that order: see :meth:`acquire`)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(fd)

    def __del__(self) -> None:
        fd = getattr(self, "_fd", None)
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)
