"""Drawing and encoding on the server thread: the camera panel with its matches, the target
snapshot, and the JSON of the plots. Nothing here runs on the control thread."""

from __future__ import annotations

import json
import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.monitor.hub import EventRow, PathInfo, Picture, Sample

#: Binary WebSocket messages: one kind byte, then a JPEG.
KIND_CAMERA = 1
KIND_TARGET = 2

INLIER_BGR = (80, 220, 60)  # green
REJECTED_BGR = (40, 40, 230)  # red
TARGET_BGR = (255, 200, 0)  # cyan: where the inliers are in the snapshot


def _bgr(image: NDArray[Any]) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    return np.ascontiguousarray(img[:, :, :3])


def camera_jpeg(pic: Picture, quality: int = 70, max_width: int = 640) -> bytes:
    """The camera image with each match drawn from its current to its target position
    (inliers green, rejected red), as JPEG."""
    img = _bgr(pic.image).copy()
    h, w = img.shape[:2]
    scale = min(1.0, max_width / w)
    if scale < 1.0:
        size = (round(w * scale), round(h * scale))
        img = np.asarray(cv2.resize(img, size, interpolation=cv2.INTER_AREA), dtype=np.uint8)
    for pairs, colour in ((pic.rejected_uv, REJECTED_BGR), (pic.inlier_uv, INLIER_BGR)):
        for u, v, us, vs in pairs[:400] * scale:
            if not all(map(math.isfinite, (u, v, us, vs))):
                continue
            a, b = (round(u), round(v)), (round(us), round(vs))
            cv2.line(img, a, b, colour, 1, cv2.LINE_AA)
            cv2.circle(img, a, 2, colour, -1, cv2.LINE_AA)
    return _jpeg(img, quality)


def target_jpeg(pic: Picture, size: tuple[int, int], quality: int = 75) -> bytes | None:
    """The target snapshot at the camera's size ``(w, h)`` with the inliers' target positions,
    or None when there is no snapshot picture."""
    if pic.target_image is None:
        return None
    img = _bgr(pic.target_image)
    w, h = size
    if img.shape[1] != w or img.shape[0] != h:
        img = np.asarray(cv2.resize(img, (w, h), interpolation=cv2.INTER_LINEAR), dtype=np.uint8)
    img = img.copy()
    for _, _, us, vs in pic.inlier_uv[:400]:
        if math.isfinite(us) and math.isfinite(vs):
            cv2.circle(img, (round(us), round(vs)), 2, TARGET_BGR, -1, cv2.LINE_AA)
    return _jpeg(img, quality)


def _jpeg(img: NDArray[np.uint8], quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 BGR image
        raise RuntimeError("JPEG encoding failed")
    return bytes(buf.tobytes())


def _num(x: float, digits: int = 4) -> float | None:
    return round(x, digits) if math.isfinite(x) else None


def update_json(
    samples: list[Sample],
    events: list[EventRow],
    status: dict[str, Any],
    path: PathInfo | None,
    clients: int,
) -> str:
    """One server → page update: new plot points (columns), new events, the status and, when
    it changed, the path."""
    cols: dict[str, list[Any]] = {
        "seq": [s.seq for s in samples],
        "t": [_num(s.stamp) for s in samples],
        "state": [s.state for s in samples],
        "node": [s.node_index for s in samples],
        "mag": [_num(s.magnitude) for s in samples],
        "inl": [s.inliers for s in samples],
        "vx": [_num(s.vx) for s in samples],
        "wz": [_num(s.wz) for s in samples],
        "x": [_num(s.x) for s in samples],
        "y": [_num(s.y) for s in samples],
        "obs": [_num(min(s.obstacle_m, 99.0)) for s in samples],  # 99: nothing ahead
        "zone": [s.obstacle_zone for s in samples],
    }
    msg: dict[str, Any] = {
        "type": "update",
        "samples": cols,
        "events": [
            {
                "seq": e.seq,
                "t": _num(e.stamp),
                "trigger": e.trigger,
                "source": e.source,
                "target": e.target,
                "node": e.node_index,
                "reason": e.reason[:200],
            }
            for e in events
        ],
        "status": {**status, "clients": clients},
    }
    if path is not None:
        msg["path"] = {
            "version": path.version, "label": path.label, "n_nodes": path.n_nodes,
            "taught": [[round(x, 3), round(y, 3)] for x, y in path.taught_xy[:: max(
                1, len(path.taught_xy) // 1500)]],
        }  # fmt: skip
    return json.dumps(msg, separators=(",", ":"), allow_nan=False)
