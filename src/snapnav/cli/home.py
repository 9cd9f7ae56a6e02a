"""``snapnav home CURRENT TARGET``: visual homing between two image files (thesis ch. 4).

Describes both images (with optional depth images), homes the current view to the target
(snapshot) view and prints the twist in the robot and camera frames, the magnitude and the
counts; ``--out`` writes a picture of the inlier matches with their displacement arrows.

Without ``--camera`` the camera model is derived from the image size: principal point at the
image centre and fx = fy = W / (2·tan 30°), a 60° horizontal field of view.

Exit codes: 0 homing succeeded, 1 homing failed (the reason is printed), 2 bad input (a file
that cannot be read, images of different sizes, an unknown feature type, …).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, cast

import cv2
import numpy as np
import typer
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.features import FeatureConfig, detector_names
from snapnav.core.homing import HomingConfig, Prefilter, VisualHoming
from snapnav.core.homing.result import HomingResult
from snapnav.errors import SnapnavError

__all__ = ["ASSUMED_HFOV_DEG", "camera_from_size", "draw_matches", "register"]

#: Horizontal field of view assumed when no camera file is given.
ASSUMED_HFOV_DEG = 60.0

_EXIT_FAILED = 1
_EXIT_BAD_INPUT = 2
_TWIST = ("vx", "vy", "vz", "ωx", "ωy", "ωz")


def camera_from_size(width: int, height: int) -> CameraModel:
    """A pinhole camera for an image size: centred principal point, 60° horizontal FOV."""
    f = width / (2.0 * math.tan(math.radians(ASSUMED_HFOV_DEG) / 2.0))
    return CameraModel(
        fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=width, height=height
    )


def draw_matches(
    current: NDArray[np.uint8], target: NDArray[np.uint8], result: HomingResult
) -> NDArray[np.uint8]:
    """Side by side: current image with arrows p → p* (where each feature should move) and the
    target image with the matched features; lines join each inlier pair. BGR H×2W×3."""

    def bgr(img: NDArray[np.uint8]) -> NDArray[np.uint8]:
        return img if img.ndim == 3 else np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), np.uint8)

    left, right = bgr(current), bgr(target)
    canvas = np.ascontiguousarray(np.hstack((left, right)))
    w = left.shape[1]
    pairs = [
        ((round(u), round(v)), (round(us), round(vs)))
        for (u, v), (us, vs) in zip(result.current_uv, result.target_uv, strict=True)
    ]
    lines = canvas.copy()
    for p, q in pairs:
        cv2.line(lines, p, (q[0] + w, q[1]), (200, 200, 200), 1, cv2.LINE_AA)
    canvas = np.asarray(cv2.addWeighted(lines, 0.35, canvas, 0.65, 0.0), np.uint8)
    for p, q in pairs:
        cv2.arrowedLine(canvas, p, q, (0, 255, 0), 2, cv2.LINE_AA, tipLength=0.25)
        cv2.circle(canvas, p, 3, (0, 0, 255), -1, cv2.LINE_AA)
        cv2.circle(canvas, (q[0] + w, q[1]), 3, (255, 0, 0), -1, cv2.LINE_AA)
    label = (
        f"{result.n_inliers}/{result.n_matches} inliers, magnitude {result.magnitude:.3f}"
        if result.ok
        else f"FAILED: {result.detail}"
    )
    cv2.putText(canvas, label, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(canvas, label, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1,
                cv2.LINE_AA)  # fmt: skip
    return canvas


def _print_result(result: HomingResult, camera_note: str) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(soft_wrap=True)
    console.print(camera_note)
    counts = (
        f"features: current {result.n_current_features}, target {result.n_target_features}; "
        f"matches {result.n_matches}; inliers {result.n_inliers}"
    )
    if not result.ok:
        reason = result.reason.name if result.reason is not None else "FAILED"
        console.print(f"[bold red]homing failed[/]: {reason}: {result.detail}")
        console.print(counts)
        return
    table = Table(title="homing twist (m/s, rad/s)")
    table.add_column("frame")
    for name in _TWIST:
        table.add_column(name, justify="right")
    table.add_row("robot", *(f"{x:+.4f}" for x in result.twist_robot))
    table.add_row("camera", *(f"{x:+.4f}" for x in result.twist_camera))
    console.print(table)
    console.print(f"magnitude: [bold]{result.magnitude:.4f}[/] (metres-equivalent)")
    console.print(counts)
    console.print(
        f"fallback depth: {100 * result.fallback_fraction:.0f}% of inliers; "
        f"residual {result.residual_px:.2f} px"
    )


def _fail(message: str) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(_EXIT_BAD_INPUT)


def home_command(
    current: Annotated[Path, typer.Argument(help="Current image (PNG, JPEG, …).")],
    target: Annotated[Path, typer.Argument(help="Target (snapshot) image.")],
    depth_current: Annotated[
        Path | None,
        typer.Option(help="Depth image of CURRENT (.npy metres, or 16-bit PNG in depth units)."),
    ] = None,
    depth_target: Annotated[Path | None, typer.Option(help="Depth image of TARGET.")] = None,
    camera: Annotated[
        Path | None, typer.Option(help="Camera YAML (ROS CameraInfo layout).")
    ] = None,
    features: Annotated[
        str, typer.Option(help=f"Feature type: {', '.join(detector_names())}.")
    ] = "brisk",
    prefilter: Annotated[
        str, typer.Option(help="Geometric pre-filter: none, homography or fundamental.")
    ] = "none",
    out: Annotated[
        Path | None, typer.Option(help="Write a picture of the inlier matches here.")
    ] = None,
) -> None:
    """Home CURRENT to TARGET and print the twist, magnitude and match counts."""
    from snapnav.io.camera_yaml import load_camera_yaml
    from snapnav.io.images import read_depth, read_image

    try:
        img_c, img_t = read_image(current), read_image(target)
        if img_c.shape != img_t.shape:
            raise _fail(
                f"images differ in size: {current} is {img_c.shape[1]}×{img_c.shape[0]}, "
                f"{target} is {img_t.shape[1]}×{img_t.shape[0]}"
            )
        d_c = read_depth(depth_current) if depth_current is not None else None
        d_t = read_depth(depth_target) if depth_target is not None else None
        if camera is not None:
            cam = load_camera_yaml(camera)
            note = f"camera: {camera} (fx {cam.fx:.1f}, fy {cam.fy:.1f} px)"
        else:
            cam = camera_from_size(img_c.shape[1], img_c.shape[0])
            note = (
                f"camera: none given; assumed fx = fy = {cam.fx:.1f} px "
                f"({ASSUMED_HFOV_DEG:.0f}° horizontal field of view), principal point at the "
                "image centre"
            )
        config = HomingConfig(
            features=FeatureConfig(type=features), prefilter=cast(Prefilter, prefilter)
        )
        homing = VisualHoming(cam, config)
        view_c = homing.describe(img_c, d_c)
        view_t = homing.describe(img_t, d_t)
        result = homing.home(view_c, view_t)
    except SnapnavError as exc:
        raise _fail(str(exc)) from None

    _print_result(result, note)
    if out is not None:
        from snapnav.io.files import special_kind

        if (kind := special_kind(out)) is not None:
            raise _fail(f"cannot write {out}: it is {kind}, not a regular file")
        picture = draw_matches(img_c, img_t, result)
        try:
            ok, buf = cv2.imencode(out.suffix or ".png", picture)
        except cv2.error:
            ok = False
        if not ok:
            raise _fail(f"cannot write {out}: OpenCV cannot encode {out.suffix!r} images")
        try:
            out.write_bytes(buf.tobytes())
        except OSError as exc:
            raise _fail(f"cannot write {out}: {exc.strerror}") from None
        typer.echo(f"wrote {out}")
    if not result.ok:
        raise typer.Exit(_EXIT_FAILED)


def register(app: typer.Typer) -> None:
    """Add ``snapnav home`` to the application."""
    app.command("home")(home_command)
