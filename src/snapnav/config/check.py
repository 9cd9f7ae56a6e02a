"""``snapnav config --check``: a configuration is valid only if everything it configures runs.

Parsing (:mod:`snapnav.config.settings`) checks types, keys and each class's own constraints;
:func:`check_settings` then builds what the file configures — the Navigator with its robot model
and arbiter, the detector — and runs them on a synthetic test frame of the camera's size: it
describes the frame, homes it to itself and takes teach steps (the command must be finite). So
``wheel_base_m: 0``, a detector parameter OpenCV does not know or a pyramid deeper than the image
allows are reported here, as a :class:`~snapnav.errors.ConfigError`, not on the robot.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.config.settings import Settings, map_metadata
from snapnav.core.camera import CameraModel, kinect_camera
from snapnav.errors import ConfigError, SnapnavError

__all__ = ["check_settings", "synthetic_frame"]


def synthetic_frame(camera: CameraModel, seed: int = 0) -> NDArray[np.uint8]:
    """A textured grey image of the camera's size (random 8×8-pixel blocks): corners everywhere."""
    rng = np.random.default_rng(seed)
    blocks = rng.integers(0, 256, (camera.height // 8 + 1, camera.width // 8 + 1), dtype=np.uint8)
    image = np.kron(blocks, np.ones((8, 8), np.uint8))[: camera.height, : camera.width]
    return np.ascontiguousarray(image)


def check_settings(settings: Settings) -> list[str]:
    """Build the Navigator, robot model and detector of ``settings`` and run them on a test
    frame; returns notes on what was run. Raises :class:`ConfigError` naming what failed.

    Without a camera section the test frame is 640×480 (a Kinect-like camera): the real size
    then comes from CameraInfo and is checked when the first frame arrives.
    """
    from snapnav.core.frame import Frame
    from snapnav.core.navigator import Navigator
    from snapnav.core.path import TaughtPath

    camera = settings.camera if settings.camera is not None else kinect_camera()
    try:
        nav: Any = Navigator(camera, settings.navigator)
    except SnapnavError as exc:
        raise ConfigError(f"the navigator cannot be built: {exc}") from exc
    image = synthetic_frame(camera)
    try:
        view = nav.homing.describe(image, None, 0.0)
    except SnapnavError as exc:
        raise ConfigError(
            f"the detector fails on a {camera.width}×{camera.height} test frame: {exc}"
        ) from exc
    try:
        homed = nav.homing.home(view, view)
        store = TaughtPath(map_metadata(camera, settings.navigator, "config check"))
        nav.start_teach(store)
        steps = [
            nav.teach_step(Frame(synthetic_frame(camera, seed), 0.1 * seed), np.zeros(6))
            for seed in range(3)
        ]
        nav.stop_teach()
    except SnapnavError as exc:
        raise ConfigError(f"the navigator fails on a test frame: {exc}") from exc
    twists = [np.asarray(s.command.twist_robot, np.float64) for s in steps]
    if not all(np.all(np.isfinite(t)) for t in twists):
        raise ConfigError("the navigator's command on a test frame is not finite")
    return [
        f"ran on a {camera.width}×{camera.height} test frame: {view.n} {view.feature_type} "
        f"features, self-homing {'ok' if homed.ok else 'failed'}, "
        f"{len(steps)} teach steps, robot {nav.robot.__class__.__name__}",
    ]
