"""Offscreen rendering of the simulated worlds: textured images with features, metric depth."""

from __future__ import annotations

import math
from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from snapnav.core.camera import CameraModel, kinect_camera
from snapnav.errors import InputError
from snapnav.sim import render, worlds
from snapnav.sim.poses import T_world_robot


def small_camera(height_m: float = 0.3) -> CameraModel:
    cam = kinect_camera((0.0, 0.0, height_m))
    return cam.with_(fx=cam.fx / 2, fy=cam.fy / 2, cx=159.5, cy=119.5, width=320, height=240)


@pytest.fixture(scope="module")
def mini_renderer() -> Iterator[render.WorldRenderer]:
    model = render.compile_world(worlds.make_world("mini"))
    with render.WorldRenderer(model, small_camera()) as r:
        yield r


def pose(cam: CameraModel, x: float, y: float, yaw: float) -> np.ndarray:
    return T_world_robot(x, y, yaw) @ cam.T_robot_camera


def n_brisk(rgb: np.ndarray) -> int:
    return len(cv2.BRISK_create().detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)))


def test_backend_is_offscreen() -> None:
    assert render.BACKEND in ("egl", "osmesa")


def test_mini_render_is_textured_with_metric_depth(mini_renderer: render.WorldRenderer) -> None:
    cam = mini_renderer.camera
    out = mini_renderer.render(pose(cam, 0.5, 0.0, 0.0))
    assert out.rgb.shape == (240, 320, 3)
    assert out.rgb.dtype == np.uint8
    assert out.depth_m.shape == (240, 320)
    assert out.depth_m.dtype == np.float32
    assert out.rgb.std() > 30  # photographs, not a flat colour
    assert n_brisk(out.rgb) > 200
    # the front wall is at x = 4 m: the optical axis meets it at Z = 3.5 m
    assert out.depth_m[120, 160] == pytest.approx(3.5, abs=0.01)
    # the floor 0.3 m below the camera, seen at the bottom row: Z = 0.3·fy / (v − cy)
    v = 239
    assert out.depth_m[v, 160] == pytest.approx(0.3 * cam.fy / (v - cam.cy), rel=0.02)


def test_depth_matches_mujoco_renderer(mini_renderer: render.WorldRenderer) -> None:
    import mujoco

    cam = mini_renderer.camera
    ours = mini_renderer.render(pose(cam, 1.0, 0.2, 0.4)).depth_m
    ref = mujoco.Renderer(mini_renderer.model, cam.height, cam.width)
    try:
        ref.enable_depth_rendering()
        ref.update_scene(mini_renderer.data, camera=render.EYE_CAMERA)
        theirs = ref.render()
    finally:
        ref.close()
    assert np.nanmax(np.abs(ours - theirs)) < 1e-3


def test_the_camera_moves_with_the_pose(mini_renderer: render.WorldRenderer) -> None:
    cam = mini_renderer.camera
    near = mini_renderer.render(pose(cam, 2.5, 0.0, 0.0)).depth_m[120, 160]
    turned = mini_renderer.render(pose(cam, 2.0, 0.0, math.pi / 2)).depth_m[120, 160]
    assert near == pytest.approx(1.5, abs=0.01)
    assert turned == pytest.approx(1.5, abs=0.01)  # facing the left wall at y = 1.5


def test_office_has_features_and_a_feature_poor_stretch() -> None:
    cam = kinect_camera()
    model = render.compile_world(worlds.make_world("office"))
    with render.WorldRenderer(model, cam) as r:
        rich = r.render(pose(cam, 1.2, 1.2, 0.0))
        poor = r.render(pose(cam, 6.6, 5.0, math.pi / 2))  # facing the plain wall
    assert rich.rgb.shape == (480, 640, 3)
    assert n_brisk(rich.rgb) > 500
    assert n_brisk(poor.rgb) < n_brisk(rich.rgb) / 3  # a plain wall: only the floor has texture
    valid = (rich.depth_m >= 0.5) & (rich.depth_m <= 4.0)
    assert 0.2 < valid.mean() < 1.0  # the far wall (6.4 m) lies beyond the Kinect's range


def test_twin_walls_look_alike_and_harbor_is_far() -> None:
    cam = small_camera()
    model = render.compile_world(worlds.make_world("twin_walls"))
    with render.WorldRenderer(model, cam) as r:
        wall1 = r.render(pose(cam, 1.8, 0.0, 0.0)).rgb  # 1.2 m in front of wall 1
        wall2 = r.render(pose(cam, 1.7, -4.4, -math.pi / 2)).rgb  # 1.2 m in front of wall 2
    g1 = cv2.cvtColor(wall1, cv2.COLOR_RGB2GRAY).astype(float)
    g2 = cv2.cvtColor(wall2, cv2.COLOR_RGB2GRAY).astype(float)
    assert np.corrcoef(g1.ravel(), g2.ravel())[0, 1] > 0.99
    boat_cam = small_camera(0.5)
    model = render.compile_world(worlds.make_world("harbor"))
    with render.WorldRenderer(model, boat_cam) as r:
        out = r.render(pose(boat_cam, 0.0, 0.0, 0.0))
    assert n_brisk(out.rgb) > 50
    valid = (out.depth_m >= 0.5) & (out.depth_m <= 4.0)
    assert valid.mean() < 0.6  # sky and far shore are out of range; only near water is valid
    assert float(np.max(out.depth_m)) > 50.0


def test_renderer_rejects_cameras_it_cannot_render() -> None:
    with pytest.raises(InputError, match="square pixels"):
        render.fovy_deg(kinect_camera().with_(fy=500.0))
    with pytest.raises(InputError, match="principal point"):
        render.fovy_deg(kinect_camera().with_(cx=300.0))
    assert render.fovy_deg(kinect_camera()) == pytest.approx(
        math.degrees(2 * math.atan(240 / kinect_camera().fy))
    )


def test_unknown_world() -> None:
    with pytest.raises(InputError, match="unknown world"):
        worlds.make_world("moon")
