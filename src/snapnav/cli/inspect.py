"""``snapnav inspect MAP [--sheet sheet.png] [--json]``: what a path map holds, at a glance.

Prints the map's metadata, node count, duration, features per node, the fraction of keypoints on
the fallback depth, the ranges of the recorded commands and the file's size per node. Opens the
map read-only; a file that is not a usable map gives a one-line error and exit code 2, any other
failure (the sheet cannot be written, the map has no thumbnails) exit code 1.

``--json`` prints the summary as strict JSON: a number that is not finite is ``null``. The
contact sheet holds at most ``--max-thumbnails`` thumbnails, each shrunk to at most
:data:`SHEET_TILE_PX` pixels a side as soon as it is read, so its memory is bounded whatever
the map holds (the map reader bounds each decoded thumbnail, ``docs/pathmap.md``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from snapnav.errors import MapError, SnapnavError
from snapnav.io import jsonout
from snapnav.io.pathmap import PathMap

__all__ = ["SHEET_TILE_PX", "register", "summarize"]

#: Longest side of a thumbnail on the contact sheet (larger ones are shrunk as they are read).
SHEET_TILE_PX = 256

_TWIST_NAMES = ("vx", "vy", "vz", "wx", "wy", "wz")
_EXIT_BAD_MAP = 2
_EXIT_FAILED = 1


def summarize(m: PathMap) -> dict[str, Any]:
    """A JSON-ready description of a map: metadata, nodes, features, depth, commands, size.

    Reads only the small columns of each node (counts, depth flags, stamps, commands), so it is
    fast even for maps of many thousand nodes.
    """
    md = m.metadata
    cam = md.camera
    n = len(m)
    stamps = m.stamps()
    counts = m.keypoint_counts()
    fallback = m.fallback_counts()
    commands = m.commands()
    size = m.file.stat().st_size
    total_kp = int(counts.sum())
    with np.errstate(over="ignore"):  # stamps 1e-320 s apart: an infinite rate, written as null
        rate = float((n - 1) / (stamps[-1] - stamps[0])) if n > 1 else None
    return {
        "file": str(m.file),
        "format_version": m.format_version,
        "name": md.name,
        "created": md.created,
        "variant": md.variant,
        "robot": md.robot,
        "feature_type": md.feature_type,
        "feature_params": md.feature_params,
        "camera": {k: getattr(cam, k) for k in ("fx", "fy", "cx", "cy", "width", "height")},
        "extra": md.extra,
        "nodes": n,
        "first_stamp_s": float(stamps[0]) if n else None,
        "duration_s": float(stamps[-1] - stamps[0]) if n else 0.0,
        "node_rate_hz": rate,
        "features_per_node": None
        if n == 0
        else {
            "min": int(counts.min()),
            "median": float(np.median(counts)),
            "max": int(counts.max()),
        },
        "keypoints": total_kp,
        "fallback_depth_fraction": float(fallback.sum() / total_kp) if total_kp else None,
        "command_ranges": {
            name: [float(commands[:, k].min()), float(commands[:, k].max())] if n else None
            for k, name in enumerate(_TWIST_NAMES)
        },
        "thumbnails": len(m.thumbnail_indices()),
        "file_bytes": size,
        "bytes_per_node": round(size / n, 1) if n else None,
        "unfolded_log": m.has_log,
    }


def _print_summary(s: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"path map {s['file']}", show_header=False, title_justify="left")
    table.add_column("key", style="bold")
    table.add_column("value")
    cam = s["camera"]
    fpn = s["features_per_node"]
    rows = [
        ("name", s["name"] or "—"),
        ("created", s["created"]),
        ("format", f"version {s['format_version']}"),
        ("variant / robot", f"{s['variant']} / {s['robot']}"),
        ("features", f"{s['feature_type']} {json.dumps(s['feature_params'])}"),
        ("camera", f"{cam['width']}×{cam['height']}, fx={cam['fx']:.1f} fy={cam['fy']:.1f}, "
                   f"c=({cam['cx']:.1f}, {cam['cy']:.1f})"),
        ("nodes", str(s["nodes"])),
        ("duration", f"{s['duration_s']:.2f} s"
         + (f" ({s['node_rate_hz']:.1f} nodes/s)" if s["node_rate_hz"] else "")),
        ("features per node", "—" if fpn is None
         else f"min {fpn['min']}, median {fpn['median']:g}, max {fpn['max']}"),
        ("fallback depth", "—" if s["fallback_depth_fraction"] is None
         else f"{100 * s['fallback_depth_fraction']:.1f} % of {s['keypoints']} keypoints"),
    ]  # fmt: skip
    for name, rng in s["command_ranges"].items():
        unit = "m/s" if name.startswith("v") else "rad/s"
        rows.append(
            (f"command {name}", "—" if rng is None else f"{rng[0]:+.3f} … {rng[1]:+.3f} {unit}")
        )
    rows += [
        ("thumbnails", str(s["thumbnails"])),
        ("file size", f"{s['file_bytes'] / 1e6:.2f} MB"
         + (f", {s['bytes_per_node'] / 1000:.1f} KB per node" if s["bytes_per_node"] else "")),
    ]  # fmt: skip
    if s["extra"]:
        rows.append(("extra", json.dumps(s["extra"])))
    if s["unfolded_log"]:
        rows.append(("note", "nodes in the -wal log: a teach run is live or was interrupted"))
    for k, v in rows:
        table.add_row(k, v)
    Console().print(table)


def _write_sheet(m: PathMap, out: Path, max_thumbnails: int) -> int:
    """Write the contact sheet; returns how many thumbnails it shows (0: none in the map)."""
    from snapnav.report.contact_sheet import evenly_spaced, write_contact_sheet

    picks = evenly_spaced(m.thumbnail_indices(), max_thumbnails) if max_thumbnails > 0 else []
    thumbs = []
    for i in picks:
        thumb = m.thumbnail(i)  # one at a time, not cached: memory holds one full thumbnail
        if thumb is not None:
            thumbs.append((i, _tile(thumb)))
    if thumbs:
        title = f"{m.metadata.name or m.file.name}: {len(thumbs)} of {len(m)} nodes"
        write_contact_sheet(thumbs, out, title=title)
    return len(thumbs)


def _tile(thumb: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """A thumbnail shrunk to at most :data:`SHEET_TILE_PX` a side (a copy: frees the original)."""
    h, w = thumb.shape[:2]
    scale = SHEET_TILE_PX / max(h, w)
    if scale >= 1.0:
        return thumb
    import cv2

    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return np.asarray(cv2.resize(thumb, size, interpolation=cv2.INTER_AREA), dtype=np.uint8)


def _fail(message: str, code: int) -> typer.Exit:
    typer.echo(f"snapnav inspect: error: {' '.join(message.split())}", err=True)
    return typer.Exit(code)


def inspect_map(
    map_file: Annotated[Path, typer.Argument(help="The path map file (.snapmap).")],
    sheet: Annotated[
        Path | None, typer.Option("--sheet", help="Write a contact sheet of thumbnails (PNG).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    max_thumbnails: Annotated[
        int,
        typer.Option(
            "--max-thumbnails", min=0, help="Most thumbnails on the sheet (spread evenly)."
        ),
    ] = 100,
) -> None:
    """Describe a taught path map: metadata, nodes, features, depth, commands, file size."""
    from snapnav.io.files import special_kind

    if sheet is not None and (kind := special_kind(sheet)) is not None:
        raise _fail(f"{sheet}: is {kind}; --sheet names a PNG file to write", _EXIT_FAILED)
    try:
        with PathMap.open(map_file) as m:
            summary = summarize(m)
            shown = _write_sheet(m, sheet, max_thumbnails) if sheet is not None else None
    except MapError as exc:
        raise _fail(str(exc), _EXIT_BAD_MAP) from None
    except SnapnavError as exc:
        raise _fail(str(exc), _EXIT_FAILED) from None
    except OSError as exc:
        where = exc.filename or sheet or map_file
        raise _fail(f"{where}: {exc.strerror or exc}", _EXIT_FAILED) from None
    if sheet is not None:
        summary["sheet"] = {"file": str(sheet), "thumbnails": shown} if shown else None
    if as_json:
        typer.echo(jsonout.dumps(summary, indent=2))  # strict JSON: ∞ and NaN are null
    else:
        _print_summary(summary)
        if shown:
            typer.echo(f"contact sheet of {shown} thumbnails written to {sheet}")
    if sheet is not None and not shown:
        raise _fail(
            f"{map_file}: the map has no thumbnails; no contact sheet written", _EXIT_FAILED
        )


def register(app: typer.Typer) -> None:
    """Add ``inspect`` to the ``snapnav`` command line."""
    app.command("inspect")(inspect_map)
