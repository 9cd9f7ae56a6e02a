"""One error family for snapnav.

Every error snapnav raises on purpose derives from :class:`SnapnavError`, so a caller can catch the
whole family with one clause and still tell the kinds apart. Messages say what was wrong and what
was expected (shape, dtype, range), never just "invalid input"; :func:`describe` and
:func:`did_you_mean` phrase the "got …" and the hint for a misspelt key.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Sequence
from types import ModuleType
from typing import Any


class SnapnavError(Exception):
    """Base class of every error snapnav raises on purpose."""


class InputError(SnapnavError, ValueError):
    """An argument has the wrong shape, dtype, size or value (empty image, NaN depth, …)."""


class ImageError(InputError):
    """An image cannot be used: empty, wrong dtype, wrong number of dimensions or channels."""


class DepthError(InputError):
    """A depth image cannot be used: wrong size or dtype, or values that are not finite."""


class CameraModelError(InputError):
    """Camera intrinsics or extrinsics that are not physical (non-positive focal length, …)."""


class ConfigError(SnapnavError, ValueError):
    """A configuration value or file is invalid; the message names the key and the constraint."""


class MapError(SnapnavError):
    """A path map file cannot be used."""


class NotAMapError(MapError):
    """The file is not a snapnav path map (foreign SQLite file, random bytes, empty file)."""


class CorruptMapError(MapError):
    """The file is a snapnav map but damaged (truncated, flipped bytes, missing rows)."""


class MapVersionError(MapError):
    """The map was written by a newer snapnav whose format this version cannot read."""


class MapWriteError(MapError):
    """Writing the map failed (read-only location, full disk); the map is left as it was."""


class MapLockedError(MapWriteError):
    """Another writer (:meth:`PathMap.create`/``resume``) holds the map; the message names its
    process id (``pid``, None when it could not be read). One writer per map, enforced."""

    def __init__(self, message: str, pid: int | None = None) -> None:
        super().__init__(message)
        self.pid = pid


class MapNotFoundError(MapError, FileNotFoundError):
    """The map file does not exist (also a :class:`FileNotFoundError`)."""


class MapExistsError(MapWriteError, FileExistsError):
    """Creating or saving a map refused to replace an existing file."""


class BagError(SnapnavError):
    """A bag cannot be read or written as a run (missing file or topic, wrong message type)."""


class StateError(SnapnavError, RuntimeError):
    """A call that the current state does not allow (repeat before a map is loaded, …)."""


class FrameError(InputError):
    """A camera frame is unusable as a whole: timestamps out of order or repeated, not finite."""


class MissingExtraError(SnapnavError, ImportError):
    """A feature needs an optional dependency that is not installed; the message names the
    extra that brings it (``pip install 'snapnav[sim]'``). The extras: ``index`` (faiss-cpu, the
    place index), ``bags`` (rosbags), ``report`` (matplotlib), ``sim`` (mujoco, scikit-image,
    matplotlib), ``ros`` (rosbags; rospy is a system package), ``all``."""


#: The PyPI distribution that provides each optional module.
DISTRIBUTIONS = {
    "faiss": "faiss-cpu",
    "rosbags": "rosbags",
    "matplotlib": "matplotlib",
    "mujoco": "mujoco",
    "skimage": "scikit-image",
}


def import_extra(module: str, extra: str) -> ModuleType:
    """``importlib.import_module(module)``, or a :class:`MissingExtraError` naming ``extra``.

    >>> import_extra("json", "none").__name__
    'json'
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        raise MissingExtraError(
            f"{module} is not installed: this needs snapnav's '{extra}' extra "
            f"(pip install 'snapnav[{extra}]', or pip install {DISTRIBUTIONS.get(top, top)})"
        ) from exc


def describe(value: Any) -> str:
    """A short ``repr`` of an offending value for an error message."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def did_you_mean(key: str, choices: Sequence[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, else `` (known keys: …)``."""
    prefixed = [c for c in choices if c.startswith(key) or key.startswith(c)]
    close = prefixed[:1] or difflib.get_close_matches(key, choices, n=1, cutoff=0.6)
    if close:
        return f" (did you mean {close[0]!r}?)"
    return f" (known keys: {', '.join(choices)})" if choices else ""
