"""The whole configuration file: :class:`Settings` and the functions that read it.

The file's top level holds the ``camera`` section (parsed by :mod:`snapnav.io.camera_yaml`),
every field of the navigator config class (validated by :mod:`snapnav.config.schema`) and the
``joy`` section (:class:`snapnav.io.messages.JoyMapping`). :func:`map_metadata` derives a map's
metadata from the navigator config it was taught with.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from snapnav.config.schema import configurable_fields, from_mapping
from snapnav.core.camera import CameraModel
from snapnav.errors import CameraModelError, ConfigError, describe, did_you_mean
from snapnav.io.camera_yaml import camera_from_mapping, load_camera_yaml
from snapnav.io.messages import JoyMapping

#: Top-level keys that are not fields of the navigator config.
CAMERA_KEY = "camera"
JOY_KEY = "joy"


@dataclass(frozen=True)
class Settings:
    """Everything a configuration file holds."""

    camera: CameraModel | None
    navigator: Any  # NavigatorConfig (or the root class passed to parse_config)
    joy: JoyMapping = field(default_factory=JoyMapping)


def navigator_class() -> type:
    """:class:`snapnav.core.navigator.NavigatorConfig`, the default root of the file."""
    # imported lazily: the navigator façade is heavy (OpenCV) and not needed to read a file
    from snapnav.core.navigator import NavigatorConfig

    return NavigatorConfig


def camera_from_config(value: Any, base_dir: Path | None = None) -> CameraModel | None:
    """The camera section: null, the path of a CameraInfo YAML file (relative to the
    configuration file) or a camera mapping (see :mod:`snapnav.io.camera_yaml`)."""
    if value is None:
        return None
    if isinstance(value, str):
        try:
            return load_camera_yaml(Path(value) if base_dir is None else base_dir / value)
        except CameraModelError as exc:
            raise ConfigError(f"{CAMERA_KEY}: {exc}") from exc
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"{CAMERA_KEY}: expected a mapping, a CameraInfo file path or null, "
            f"got {describe(value)}"
        )
    try:
        return camera_from_mapping(value, where=CAMERA_KEY, strict=True)
    except CameraModelError as exc:
        raise ConfigError(str(exc)) from exc


def parse_config(
    data: Any,
    *,
    root: type | None = None,
    source: str = "configuration",
    base_dir: Path | None = None,
) -> Settings:
    """Validate a parsed configuration mapping; ``root`` is the navigator config class
    (default :class:`snapnav.core.navigator.NavigatorConfig`)."""
    cls = root or navigator_class()
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: must hold a mapping, got {describe(data)}")
    data = dict(data)
    fields = [f.name for f in configurable_fields(cls)]
    reserved = set(fields) & {CAMERA_KEY, JOY_KEY}
    if reserved:  # a navigator field with the same name would be shadowed
        raise ConfigError(f"{cls.__name__} fields {sorted(reserved)} clash with top-level keys")
    known = [CAMERA_KEY, *fields, JOY_KEY]
    try:
        for key in data:
            if key not in known:
                raise ConfigError(f"{key}: unknown key{did_you_mean(str(key), known)}")
        camera = camera_from_config(data.pop(CAMERA_KEY, None), base_dir)
        joy = from_mapping(JoyMapping, data.pop(JOY_KEY, None), JOY_KEY)
        navigator: Any = from_mapping(cls, data, "")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    return Settings(camera=camera, navigator=navigator, joy=joy)


def read_config(path: str | Path, *, root: type | None = None) -> Settings:
    """Read and validate a configuration file (see :mod:`snapnav.config` for its layout)."""
    p = Path(path)
    try:
        text = _read_regular(p).decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read configuration file {p}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{p}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
            "a configuration file is UTF-8 YAML"
        ) from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from exc
    return parse_config(data, root=root, source=str(p), base_dir=p.parent)


#: A configuration file is small; a larger one is refused before it is read.
MAX_CONFIG_BYTES = 1 << 20


def _read_regular(p: Path) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_CONFIG_BYTES` (a named pipe or a
    device is refused at once instead of blocking or reading forever)."""
    fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise ConfigError(f"cannot read configuration file {p}: {kind}")
        if st.st_size > MAX_CONFIG_BYTES:
            raise ConfigError(
                f"configuration file {p} is {st.st_size} bytes; at most {MAX_CONFIG_BYTES}"
            )
        chunks = []
        while chunk := os.read(fd, 1 << 16):
            chunks.append(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def load_config(path: str | Path, *, root: type | None = None) -> tuple[CameraModel | None, Any]:
    """``(camera or None, NavigatorConfig)`` from a configuration file."""
    settings = read_config(path, root=root)
    return settings.camera, settings.navigator


def map_metadata(camera: CameraModel, navigator: Any, name: str = "") -> Any:
    """The :class:`snapnav.core.path.MapMetadata` of a map taught with ``navigator`` (a
    NavigatorConfig): its camera, detector, variant and robot type."""
    from snapnav.core.path import MapMetadata

    homing = getattr(navigator, "homing", None)
    features = getattr(homing, "features", None)
    kwargs: dict[str, Any] = {"camera": camera, "name": name}
    if features is not None:
        kwargs["feature_type"] = features.type
        kwargs["feature_params"] = dict(features.params)
    for key in ("variant", "robot"):
        if hasattr(navigator, key):
            kwargs[key] = getattr(navigator, key)
    return MapMetadata(**kwargs)
