"""CameraModel, DepthModel and CameraInfo YAML loading."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from snapnav import CameraModel, DepthModel, kinect_camera
from snapnav.core.camera import A_RC_FORWARD, forward_looking_pose
from snapnav.errors import CameraModelError
from snapnav.io.camera_yaml import load_camera_yaml


def test_forward_looking_rotation_matches_design() -> None:
    T = forward_looking_pose((0.2, 0.0, 0.3))
    np.testing.assert_allclose(T[:3, :3], A_RC_FORWARD)
    np.testing.assert_allclose(T[:3, 3], [0.2, 0.0, 0.3])
    # camera z (optical axis) is robot x, camera x (right) is robot -y, camera y (down) is robot -z
    np.testing.assert_allclose(T[:3, :3] @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(T[:3, :3] @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_allclose(T[:3, :3] @ [0, 1, 0], [0, 0, -1])


def test_pitch_down_tilts_optical_axis_to_floor() -> None:
    T = forward_looking_pose(pitch_down_rad=math.radians(10))
    axis_R = T[:3, :3] @ [0, 0, 1]
    assert axis_R[2] < 0
    assert axis_R[0] > 0.98


def test_kinect_fov_is_57_degrees() -> None:
    cam = kinect_camera()
    assert math.degrees(cam.horizontal_fov_rad) == pytest.approx(57.0)
    assert (cam.depth.min_m, cam.depth.max_m) == (0.5, 4.0)


def test_project_back_project_round_trip() -> None:
    cam = CameraModel(fx=500.0, fy=510.0, cx=320.0, cy=240.0, width=640, height=480)
    P = np.array([[0.1, -0.2, 2.0], [1.0, 0.5, 4.0]])
    uv = cam.project(P)
    np.testing.assert_allclose(cam.back_project(uv, P[:, 2]), P)
    assert cam.in_image(uv).all()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"fx": 0.0},
        {"fy": -1.0},
        {"fx": math.nan},
        {"width": 0},
        {"T_robot_camera": np.eye(3)},
        {"T_robot_camera": np.diag([1.0, 1.0, -1.0, 1.0])},
        {"distortion": (0.1, 0.2)},
    ],
)
def test_invalid_camera_rejected(kwargs: dict[str, object]) -> None:
    base: dict[str, object] = {"fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0}
    base.update({"width": 640, "height": 480})
    base.update(kwargs)
    with pytest.raises(CameraModelError):
        CameraModel(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs", [{"min_m": 0.0}, {"min_m": 5.0}, {"fallback_m": -1.0}, {"max_m": math.inf}]
)
def test_invalid_depth_model_rejected(kwargs: dict[str, float]) -> None:
    with pytest.raises(CameraModelError):
        DepthModel(**kwargs)


def test_depth_valid_mask() -> None:
    dm = DepthModel(0.5, 4.0, 3.0)
    mask = dm.valid(np.array([0.0, 0.49, 0.5, 2.0, 4.0, 4.1, np.nan, np.inf]))
    assert mask.tolist() == [False, False, True, True, True, False, False, False]


def test_dict_round_trip() -> None:
    cam = kinect_camera((0.1, 0.0, 0.4))
    back = CameraModel.from_dict(cam.to_dict())
    np.testing.assert_allclose(back.T_robot_camera, cam.T_robot_camera)
    assert (back.fx, back.width, back.depth) == (cam.fx, cam.width, cam.depth)


def test_load_ros_calibration_yaml(tmp_path: Path) -> None:
    f = tmp_path / "cam.yaml"
    f.write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: rgb\n"
        "camera_matrix: {rows: 3, cols: 3, data: [525.0, 0, 319.5, 0, 526.0, 239.5, 0, 0, 1]}\n"
        "distortion_model: plumb_bob\n"
        "distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n"
        "camera_offset_m: [0.2, 0.0, 0.3]\n"
        "depth: {min_m: 0.5, max_m: 4.0, fallback_m: 2.5, scale: 0.001}\n"
    )
    cam = load_camera_yaml(f)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (525.0, 526.0, 319.5, 239.5)
    assert cam.depth.fallback_m == 2.5
    assert cam.depth.scale == 0.001
    np.testing.assert_allclose(cam.r_RC, [0.2, 0.0, 0.3])
    assert not cam.has_distortion


def test_load_message_layout_yaml(tmp_path: Path) -> None:
    f = tmp_path / "info.yaml"
    f.write_text("width: 320\nheight: 240\nK: [300, 0, 160, 0, 300, 120, 0, 0, 1]\nD: []\n")
    cam = load_camera_yaml(f)
    assert (cam.width, cam.height, cam.fx) == (320, 240, 300.0)


@pytest.mark.parametrize(
    "text",
    ["- just\n- a list\n", "width: 640\n", "{{{not yaml", "width: 640\nheight: 480\nK: [1, 2]\n"],
)
def test_bad_camera_yaml_gives_clear_error(tmp_path: Path, text: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(CameraModelError):
        load_camera_yaml(f)


def test_missing_camera_file(tmp_path: Path) -> None:
    with pytest.raises(CameraModelError, match="cannot read"):
        load_camera_yaml(tmp_path / "nope.yaml")
