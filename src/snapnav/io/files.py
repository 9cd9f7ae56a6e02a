"""Which paths snapnav reads and writes: regular files (and directories where a bag is one).

A named pipe, a device or a socket given where a file is expected would block a reader forever
(opening a pipe waits for a writer) or never end (``/dev/zero``). Every reader of a user-given
path checks :func:`special_kind` first and refuses such a path with its own documented error;
every writer refuses to write onto one.

>>> special_kind("/dev/null")
'a character device'
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ["special_kind"]

_KINDS = (
    (stat.S_ISFIFO, "a named pipe"), (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
)  # fmt: skip


def special_kind(path: str | os.PathLike[str]) -> str | None:
    """What ``path`` is when it is neither a regular file nor a directory ("a named pipe", …);
    None for a regular file, a directory, or a path that does not exist or cannot be examined."""
    try:
        mode = Path(path).stat().st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "a special file")
