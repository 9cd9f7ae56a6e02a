"""The complete, commented configuration file that ``snapnav config --default`` writes.

Each key is preceded by its description, read from the ``Attributes:`` section (Google style)
of the config class that owns it; a section without an entry of its own gets the first
paragraph of its class's docstring. One entry may document several fields
(``watchdog_s, watchdog_ramp_s: …``); it is written once, above the first.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
from pathlib import Path
from typing import Any

import yaml

from snapnav.config.schema import configurable_fields, to_plain
from snapnav.config.settings import JOY_KEY, navigator_class
from snapnav.core.camera import CameraModel
from snapnav.errors import ConfigError
from snapnav.io.messages import JoyMapping

HEADER = """\
# snapnav configuration: one file for the CLI (--config), the ROS nodes (~config) and the
# Python API (snapnav.config.load_config). Every key is optional; a missing key keeps the
# default shown here. Units are SI (m, s, rad); magnitudes are the homing-vector magnitude
# (snapnav.core.homing.result.homing_magnitude, metres-equivalent).
"""

#: ``name: text`` or ``name1, name2 (type): text`` opening an entry of an Attributes: section.
_ENTRY = re.compile(r"^(\s+)(\w+(?:\s*,\s*\w+)*)\s*(?:\([^)]*\))?:\s*(.*)$")


def field_docs(cls: type) -> dict[str, str]:
    """Field name → one-paragraph description, from the class docstring's ``Attributes:``."""
    names = {f.name for f in dataclasses.fields(cls)}
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    if "Attributes:" not in lines:
        return {}
    docs: dict[str, str] = {}
    current: list[str] = []
    indent = 0
    for line in lines[lines.index("Attributes:") + 1 :]:
        if not line.strip():
            current = []
            continue
        if not line[0].isspace():
            break  # the section ends where its indentation does
        m = _ENTRY.match(line)
        entry = [n.strip() for n in m.group(2).split(",")] if m else []
        if m and set(entry) <= names and (not current or len(m.group(1)) <= indent):
            current, indent = entry, len(m.group(1))
            docs.update(dict.fromkeys(current, m.group(3).strip()))
        elif current and len(line) - len(line.lstrip()) > indent:
            docs.update({n: f"{docs[n]} {line.strip()}" for n in current})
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
        if doc and doc != previous:  # one entry may document several fields
            out.extend(_wrap_comment(doc, indent))
        previous = doc
        if is_section:
            out.append(f"{indent}{f.name}:")
            out.extend(_render_dataclass(value, indent + "  "))
        else:
            out.append(f"{indent}{f.name}: {_scalar(to_plain(value))}")
    return out


_CAMERA_EXAMPLE = """\
camera: null
# null: take the camera from the CameraInfo topic (ROS) or the bag. Or give the
# path of a CameraInfo YAML file (relative to this file), or the model itself:
# camera:
#   fx: 525.0
#   fy: 525.0
#   cx: 319.5
#   cy: 239.5
#   width: 640
#   height: 480
#   distortion: []            # OpenCV order k1, k2, p1, p2[, k3]
#   camera_offset_m: [0.0, 0.0, 0.3]   # camera origin in the robot frame (x fwd, y left, z up)
#   camera_pitch_down_rad: 0.0
#   depth: {min_m: 0.5, max_m: 4.0, fallback_m: 3.0, scale: 1.0}"""


def _render_camera(camera: CameraModel | None) -> list[str]:
    if camera is None:
        return _CAMERA_EXAMPLE.splitlines()
    out = ["camera:"]
    for key in ("fx", "fy", "cx", "cy", "width", "height"):
        out.append(f"  {key}: {_scalar(getattr(camera, key))}")
    out.append(f"  distortion: {_scalar(list(camera.distortion))}")
    out.append("  # pose of the camera on the robot (4×4, camera → robot frame)")
    out.append(f"  T_robot_camera: {_scalar(camera.T_robot_camera.tolist())}")
    out.append("  depth:")
    out.extend(_render_dataclass(camera.depth, "    "))
    return out


def dump_config(
    navigator: Any = None,
    camera: CameraModel | None = None,
    joy: JoyMapping | None = None,
    path: str | Path | None = None,
    *,
    root: type | None = None,
) -> str:
    """A complete, commented configuration file (defaults unless values are given).

    Reading it back with :func:`snapnav.config.read_config` gives the same configuration.
    Written to ``path`` when given; the text is returned either way.
    """
    nav = navigator if navigator is not None else (root or navigator_class())()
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
