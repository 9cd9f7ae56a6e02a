"""One YAML configuration file for the CLI, the ROS nodes and the Python API (an edge: it reads
files).

The file holds the camera, the navigator's options (variant, robot, homing with its features,
supervisor thresholds, arbiter constants) and the joystick mapping::

    camera:            # optional: null means "from the CameraInfo topic / the bag"
      fx: 525.0
      ...
    variant: dense     # every field of NavigatorConfig, at the top level
    robot: diff_drive
    homing: {...}      # HomingConfig fields
    supervisor: {...}
    arbiter: {...}
    joy: {...}         # snapnav.io.messages.JoyMapping

It is validated on load against the frozen config dataclasses themselves: the reader is generic
(a recursive dataclass-from-mapping with type checks), so a field added to any config class is
configurable, documented in ``snapnav config --default`` and checked without touching this file.
Errors are :class:`snapnav.errors.ConfigError` naming the file, the key path and the constraint::

    snapnav.yaml: arbiter.max_linaer_mps: unknown key (did you mean 'max_linear_mps'?)
    snapnav.yaml: homing.ransac_iterations: expected an integer, got 'many'

Nothing in the core imports this module.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import inspect
import math
import re
import sys
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

import numpy as np
import yaml

from snapnav.core.camera import CameraModel
from snapnav.errors import CameraModelError, ConfigError, SnapnavError
from snapnav.io.camera_yaml import camera_from_mapping, load_camera_yaml
from snapnav.io.messages import JoyMapping

T = TypeVar("T")

#: Top-level keys that are not fields of the navigator config.
CAMERA_KEY = "camera"
JOY_KEY = "joy"


# -- the generic reader --------------------------------------------------------------------------
def _where(path: str) -> str:
    return path if path else "(top level)"


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _did_you_mean(key: str, choices: list[str]) -> str:
    prefixed = [c for c in choices if c.startswith(key) or key.startswith(c)]
    close = prefixed[:1] or difflib.get_close_matches(key, choices, n=1, cutoff=0.6)
    if close:
        return f" (did you mean {close[0]!r}?)"
    return f" (known keys: {', '.join(choices)})" if choices else ""


def _type_name(tp: Any) -> str:
    if tp is type(None):
        return "null"
    origin = get_origin(tp)
    if origin is Literal:
        return " or ".join(repr(a) for a in get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp))
    if origin in (tuple, list):
        return "a list"
    if origin in (dict, Mapping):
        return "a mapping"
    if origin is np.ndarray or tp is np.ndarray:
        return "a list of numbers"
    if dataclasses.is_dataclass(tp):
        return f"a mapping of {getattr(tp, '__name__', tp)} fields"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return " or ".join(repr(m.value) for m in tp)
    return names.get(tp, getattr(tp, "__name__", str(tp)))


def resolve_hints(cls: type) -> dict[str, Any]:
    """Field name → resolved type of a dataclass (unresolvable annotations become ``Any``)."""
    try:
        return typing.get_type_hints(cls)
    except (NameError, TypeError, AttributeError):
        pass
    module_globals = vars(sys.modules[cls.__module__]) if cls.__module__ in sys.modules else {}
    hints: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        tp = f.type
        if isinstance(tp, str):
            try:
                tp = eval(tp, dict(module_globals), {})  # annotations of our own config classes
            except Exception:
                tp = Any
        hints[f.name] = tp
    return hints


def _coerce(tp: Any, value: Any, path: str) -> Any:
    """``value`` (parsed YAML) converted to type ``tp``; :class:`ConfigError` if it does not fit."""
    if tp is Any or tp is object:
        return value
    origin, args = get_origin(tp), get_args(tp)
    if origin is typing.Annotated:
        return _coerce(args[0], value, path)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        # an exact type match first (so 1 stays an int in ``int | float``)
        options.sort(key=lambda a: 0 if isinstance(a, type) and type(value) is a else 1)
        for option in options:
            try:
                return _coerce(option, value, path)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) == 1:
            raise errors[0]
        raise ConfigError(f"{_where(path)}: expected {_type_name(tp)}, got {_describe(value)}")
    if origin is Literal:
        if value in args and all(type(value) is type(a) for a in args if a == value):
            return value
        hint = _did_you_mean(str(value), [str(a) for a in args]) if isinstance(value, str) else ""
        raise ConfigError(
            f"{_where(path)}: must be {_type_name(tp)}, got {_describe(value)}"
            + (hint if "did you mean" in hint else "")
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_mapping(tp, value, path)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        for member in tp:
            if value == member.value or (
                isinstance(value, str) and value.lower() == member.name.lower()
            ):
                return member
        raise ConfigError(f"{_where(path)}: must be {_type_name(tp)}, got {_describe(value)}")
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{_where(path)}: expected true or false, got {_describe(value)}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{_where(path)}: expected an integer, got {_describe(value)}")
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{_where(path)}: expected a number, got {_describe(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{_where(path)}: expected a string, got {_describe(value)}")
    if tp is Path:
        if isinstance(value, str):
            return Path(value)
        raise ConfigError(f"{_where(path)}: expected a file path, got {_describe(value)}")
    if origin is np.ndarray or tp is np.ndarray:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            arr = None
        if arr is None or isinstance(value, str | bytes | Mapping) or value is None:
            raise ConfigError(f"{_where(path)}: expected a list of numbers, got {_describe(value)}")
        return arr
    if origin is tuple or tp is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{_where(path)}: expected a list, got {_describe(value)}")
        if not args or (len(args) == 2 and args[1] is Ellipsis):
            item = args[0] if args else Any
            return tuple(_coerce(item, v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(
                f"{_where(path)}: expected a list of {len(args)} items, got {len(value)}"
            )
        return tuple(
            _coerce(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin in (list, typing.Sequence) or tp is list:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{_where(path)}: expected a list, got {_describe(value)}")
        item = args[0] if args else Any
        return [_coerce(item, v, f"{path}[{i}]") for i, v in enumerate(value)]
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{_where(path)}: expected a mapping, got {_describe(value)}")
        vt = args[1] if len(args) == 2 else Any
        return {str(k): _coerce(vt, v, f"{path}.{k}") for k, v in value.items()}
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(f"{_where(path)}: a {_type_name(tp)} cannot be set from a configuration file")


def configurable_fields(cls: type) -> list[dataclasses.Field[Any]]:
    """The fields of a config dataclass that a file can set (``init=True``)."""
    return [f for f in dataclasses.fields(cls) if f.init]


def from_mapping(cls: type[T], data: Any, path: str = "") -> T:
    """An instance of the dataclass ``cls`` from a parsed YAML mapping, type-checked recursively.

    Missing keys keep their defaults; unknown keys are rejected with a did-you-mean; the class's
    own validation (``__post_init__``) runs and its message is prefixed with the key path.
    """
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"{cls!r} is not a dataclass")
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{_where(path)}: expected a mapping of {cls.__name__} fields, got {_describe(data)}"
        )
    fields = {f.name: f for f in configurable_fields(cls)}
    hints = resolve_hints(cls)
    prefix = f"{path}." if path else ""
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        key_s = str(key)
        if key_s not in fields:
            raise ConfigError(f"{prefix}{key_s}: unknown key{_did_you_mean(key_s, list(fields))}")
        kwargs[key_s] = _coerce(hints.get(key_s, Any), value, prefix + key_s)
    for name, f in fields.items():
        no_default = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if name not in kwargs and no_default:
            raise ConfigError(f"{prefix}{name}: missing required key")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{_where(path)}: {exc}") from exc
    except (SnapnavError, ValueError, TypeError) as exc:
        raise ConfigError(f"{_where(path)}: {exc}") from exc


def to_plain(value: Any) -> Any:
    """A YAML-safe plain value (dict, list, str, number, bool, None) of a config value."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in configurable_fields(type(value))}
    if isinstance(value, enum.Enum):
        return to_plain(value.value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_plain(v) for v in value]
    return value


# -- field documentation (for the commented default file) ----------------------------------------
_ATTR_LINE = re.compile(
    r"^(\s*)([A-Za-z_][A-Za-z0-9_]*(?:\s*,\s*[A-Za-z_][A-Za-z0-9_]*)*)\s*(?:\([^)]*\))?:\s*(.*)$"
)


def _bullet_items(lines: list[str]) -> list[str]:
    items: list[str] = []
    current: str | None = None
    for line in lines:
        text = line.strip()
        if text.startswith("- "):
            if current:
                items.append(current)
            current = text[2:]
        elif current is not None and text and line.startswith(" "):
            current = f"{current} {text}"
        else:
            if current:
                items.append(current)
            current = None
    if current:
        items.append(current)
    return items


def field_docs(cls: type) -> dict[str, str]:
    """Field name → one-paragraph description of a config dataclass's fields.

    Sources, the later winning: a trailing ``# comment`` on the field's line in the source; a
    bullet of the class docstring that starts with the field name (``- ``k1 = 0.2`` m/s: …``);
    an ``Attributes:`` section (Google style); the field's ``metadata["doc"]``.
    """
    docs: dict[str, str] = {}
    names = {f.name for f in dataclasses.fields(cls)}
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        source = ""
    for line in source.splitlines():
        m = re.match(r"^\s+([A-Za-z_][A-Za-z0-9_]*)\s*:[^#]*#\s*(.+)$", line)
        if m and m.group(1) in names and "fmt:" not in m.group(2):
            docs[m.group(1)] = m.group(2).strip()
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    for item in _bullet_items(lines):
        head = item.split(":", 1)[0]
        for name in re.findall(r"``([A-Za-z_][A-Za-z0-9_]*)(?:\s*=[^`]*)?``", head):
            if name in names:
                docs[name] = item
    in_attrs, indent = False, 0
    current: list[str] = []
    for line in lines:
        if re.match(r"^\s*(Attributes|Fields|Parameters):\s*$", line):
            in_attrs, current = True, []
            continue
        if not in_attrs:
            continue
        if not line.strip():
            current = []
            continue
        m = _ATTR_LINE.match(line)
        entry = [n.strip() for n in m.group(2).split(",")] if m else []
        if m and all(n in names for n in entry) and (not current or len(m.group(1)) <= indent):
            current, indent = entry, len(m.group(1))
            for name in current:
                docs[name] = m.group(3).strip()
        elif current and len(line) - len(line.lstrip()) > indent:
            for name in current:
                docs[name] = f"{docs[name]} {line.strip()}".strip()
        elif not line.startswith(" "):
            in_attrs = False
    for f in dataclasses.fields(cls):
        if "doc" in f.metadata:
            docs[f.name] = str(f.metadata["doc"])
    return {k: _plain_rst(v) for k, v in docs.items()}


def _plain_rst(text: str) -> str:
    """Docstring markup made readable in a YAML comment (``x`` → `x`, :func:`~a.b` → `b`)."""
    text = re.sub(r":[a-z]+:`~?(?:[A-Za-z_][\w.]*\.)?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def class_summary(cls: type) -> str:
    """The first paragraph of a class's docstring, on one line."""
    paragraph = inspect.cleandoc(cls.__doc__ or "").split("\n\n", 1)[0]
    return _plain_rst(" ".join(paragraph.split()))


def _scalar(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=10**6, allow_unicode=True)
    return "\n".join(x for x in text.splitlines() if x != "...").strip()


def _wrap_comment(text: str, indent: str, width: int = 96) -> list[str]:
    words, lines, line = text.split(), [], ""
    for w in words:
        if line and len(indent) + 2 + len(line) + 1 + len(w) > width:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}" if line else w
    if line:
        lines.append(line)
    return [f"{indent}# {x}" for x in lines]


def _render_dataclass(obj: Any, indent: str) -> list[str]:
    out: list[str] = []
    docs = field_docs(type(obj))
    previous = ""
    for f in configurable_fields(type(obj)):
        value = getattr(obj, f.name)
        is_section = dataclasses.is_dataclass(value) and not isinstance(value, type)
        doc = docs.get(f.name) or (class_summary(type(value)) if is_section else "")
        if doc and doc != previous:  # one bullet may document several fields
            out.extend(_wrap_comment(doc, indent))
        previous = doc
        if is_section:
            out.append(f"{indent}{f.name}:")
            out.extend(_render_dataclass(value, indent + "  "))
        else:
            out.append(f"{indent}{f.name}: {_scalar(to_plain(value))}")
    return out


# -- the camera section --------------------------------------------------------------------------
def camera_from_config(value: Any, path: str = CAMERA_KEY, base_dir: Path | None = None) -> (
    CameraModel | None
):  # fmt: skip
    """The camera section: null, a path to a CameraInfo YAML file (relative to the config file),
    or a camera mapping (see :mod:`snapnav.io.camera_yaml`)."""
    if value is None:
        return None
    if isinstance(value, str):
        file = Path(value) if base_dir is None else base_dir / value
        try:
            return load_camera_yaml(file)
        except SnapnavError as exc:
            raise ConfigError(f"{path}: {exc}") from exc
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"{path}: expected a mapping, a CameraInfo file path or null, got {_describe(value)}"
        )
    try:
        return camera_from_mapping(value, where=path, strict=True)
    except CameraModelError as exc:
        raise ConfigError(str(exc)) from exc


def _render_camera(camera: CameraModel | None) -> list[str]:
    if camera is None:
        example = [
            "camera: null",
            "# null: take the camera from the CameraInfo topic (ROS) or the bag. Or give the",
            "# path of a CameraInfo YAML file (relative to this file), or the model itself:",
            "# camera:",
            "#   fx: 525.0",
            "#   fy: 525.0",
            "#   cx: 319.5",
            "#   cy: 239.5",
            "#   width: 640",
            "#   height: 480",
            "#   distortion: []            # OpenCV order k1, k2, p1, p2[, k3]",
            "#   camera_offset_m: [0.0, 0.0, 0.3]   # camera origin in the robot frame (x fwd,"
            " y left, z up)",
            "#   camera_pitch_down_rad: 0.0",
            "#   depth: {min_m: 0.5, max_m: 4.0, fallback_m: 3.0, scale: 1.0}",
        ]
        return example
    out = ["camera:"]
    for key in ("fx", "fy", "cx", "cy", "width", "height"):
        out.append(f"  {key}: {_scalar(getattr(camera, key))}")
    out.append(f"  distortion: {_scalar(list(camera.distortion))}")
    out.append("  # pose of the camera on the robot (4×4, camera → robot frame)")
    out.append(f"  T_robot_camera: {_scalar(camera.T_robot_camera.tolist())}")
    out.append("  depth:")
    out.extend(_render_dataclass(camera.depth, "    "))
    return out


# -- the whole file ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Settings:
    """Everything a configuration file holds."""

    camera: CameraModel | None
    navigator: Any  # NavigatorConfig (or the root class passed to parse_config)
    joy: JoyMapping = field(default_factory=JoyMapping)


def _navigator_class() -> type:
    # imported lazily: the navigator façade is heavy (OpenCV) and not needed to read a file
    from snapnav.core.navigator import NavigatorConfig

    return NavigatorConfig


def parse_config(
    data: Any,
    *,
    root: type | None = None,
    source: str = "configuration",
    base_dir: Path | None = None,
) -> Settings:
    """Validate a parsed configuration mapping; ``root`` is the navigator config class
    (default :class:`snapnav.core.navigator.NavigatorConfig`)."""
    cls = root or _navigator_class()
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: must hold a mapping, got {_describe(data)}")
    data = dict(data)
    reserved = {f.name for f in configurable_fields(cls)} & {CAMERA_KEY, JOY_KEY}
    if reserved:  # a navigator field with the same name would be shadowed
        raise ConfigError(f"{cls.__name__} fields {sorted(reserved)} clash with top-level keys")
    known = [CAMERA_KEY, *(f.name for f in configurable_fields(cls)), JOY_KEY]
    try:
        for key in data:
            if key not in known:
                raise ConfigError(f"{key}: unknown key{_did_you_mean(str(key), known)}")
        camera = camera_from_config(data.pop(CAMERA_KEY, None), CAMERA_KEY, base_dir)
        joy = from_mapping(JoyMapping, data.pop(JOY_KEY, None), JOY_KEY)
        navigator: Any = from_mapping(cls, data, "")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    return Settings(camera=camera, navigator=navigator, joy=joy)


def read_config(path: str | Path, *, root: type | None = None) -> Settings:
    """Read and validate a configuration file (see the module docstring for its layout)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read configuration file {p}: {exc.strerror}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from exc
    return parse_config(data, root=root, source=str(p), base_dir=p.parent)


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


HEADER = """\
# snapnav configuration: one file for the CLI (--config), the ROS nodes (~config) and the
# Python API (snapnav.config.load_config). Every key is optional; a missing key keeps the
# default shown here. Units are SI (m, s, rad); magnitudes are the homing-vector magnitude
# (snapnav.core.homing.result.homing_magnitude, metres-equivalent).
"""


def dump_config(
    navigator: Any = None,
    camera: CameraModel | None = None,
    joy: JoyMapping | None = None,
    path: str | Path | None = None,
    *,
    root: type | None = None,
) -> str:
    """A complete, commented configuration file (defaults unless values are given).

    Reading it back with :func:`read_config` gives the same configuration. Written to ``path``
    when given; the text is returned either way.
    """
    nav = navigator if navigator is not None else (root or _navigator_class())()
    lines = [HEADER.rstrip(), ""]
    lines.extend(_render_camera(camera))
    lines.append("")
    lines.append(f"# --- {type(nav).__name__} ---")
    lines.extend(_render_dataclass(nav, ""))
    lines.append("")
    lines.append("# --- joystick (ROS nodes, bags with a Joy topic) ---")
    lines.append(f"{JOY_KEY}:")
    lines.extend(_render_dataclass(joy or JoyMapping(), "  "))
    text = "\n".join(lines) + "\n"
    if path is not None:
        try:
            Path(path).write_text(text)
        except OSError as exc:
            raise ConfigError(f"cannot write configuration file {path}: {exc.strerror}") from exc
    return text
