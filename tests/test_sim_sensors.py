"""The simulated RGB-D sensor: depth range and noise, exposure, blur, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.camera import kinect_camera
from snapnav.errors import InputError
from snapnav.sim.sensors import (
    AutoExposure,
    Compass,
    DepthNoise,
    RGBDSensor,
    SensorConfig,
    blur_kernel,
    depth_sigma_m,
)


def flat_rgb(value: int, h: int = 48, w: int = 64) -> np.ndarray:
    return np.full((h, w, 3), value, np.uint8)


def test_depth_is_invalid_outside_range_and_noisier_far_away() -> None:
    sensor = RGBDSensor(kinect_camera(), SensorConfig(seed=3))
    z = np.concatenate([np.full((100, 100), 1.0), np.full((100, 100), 3.5)])
    z[0, 0], z[0, 1], z[0, 2] = 0.3, 6.0, np.inf
    d = sensor.measure_depth(z)
    assert d.dtype == np.float32
    assert np.isnan(d[0, :3]).all()
    near, far = d[1:100].astype(float), d[100:].astype(float)
    assert near.std() == pytest.approx(float(depth_sigma_m(np.array(1.0), DepthNoise())), rel=0.1)
    assert far.std() == pytest.approx(float(depth_sigma_m(np.array(3.5), DepthNoise())), rel=0.1)
    assert far.std() > 5 * near.std()
    zero = RGBDSensor(kinect_camera(), SensorConfig(depth=DepthNoise(invalid_value=0.0)))
    assert zero.measure_depth(np.array([[0.2, 2.0]]))[0, 0] == 0.0


def test_image_is_bgr_and_noise_is_seeded() -> None:
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[..., 0] = 200  # red
    ideal = RGBDSensor(kinect_camera(), SensorConfig.ideal()).measure_image(rgb, 0.0)
    assert ideal[0, 0].tolist() == [0, 0, 200]
    a = RGBDSensor(kinect_camera(), SensorConfig(seed=1)).measure_image(flat_rgb(100), 0.0)
    b = RGBDSensor(kinect_camera(), SensorConfig(seed=1)).measure_image(flat_rgb(100), 0.0)
    assert np.array_equal(a, b)
    assert a.astype(float).std() == pytest.approx(2.0, rel=0.2)


def test_auto_exposure_follows_brightness_with_a_lag() -> None:
    cfg = SensorConfig(
        exposure=AutoExposure(enabled=True, target_mean=100.0, time_constant_s=1.0),
        image_noise_sigma=0.0,
    )
    sensor = RGBDSensor(kinect_camera(), cfg)
    first = sensor.measure_image(flat_rgb(50), 0.0)
    assert sensor.gain == pytest.approx(2.0)  # the first frame sets the gain directly
    assert first.mean() == pytest.approx(100.0, abs=1.0)
    saturated = sensor.measure_image(flat_rgb(200), 0.1)  # the scene got 4× brighter
    # g = 2 + (1 − e^{−0.1/1})·(0.5 − 2)
    assert sensor.gain == pytest.approx(2.0 + (1 - math.exp(-0.1)) * (0.5 - 2.0), rel=1e-6)
    assert saturated.min() == 255  # over-exposed until the gain catches up (thesis fig. 7.7)
    for k in range(2, 100):
        settled = sensor.measure_image(flat_rgb(200), 0.1 * k)
    assert settled.mean() == pytest.approx(100.0, abs=2.0)


def test_motion_blur_smears_along_the_motion() -> None:
    rgb = np.zeros((21, 41, 3), np.uint8)
    rgb[:, 20] = 255  # a vertical line
    cfg = SensorConfig(image_noise_sigma=0.0, motion_blur=True, exposure_time_s=0.02)
    sensor = RGBDSensor(kinect_camera(), cfg)
    still = sensor.measure_image(rgb, 0.0, yaw_rate=0.0)
    moving = sensor.measure_image(rgb, 0.0, yaw_rate=1.0)  # 0.02·1·fx ≈ 12 px
    assert (still[10, :, 0] > 0).sum() == 1
    assert (moving[10, :, 0] > 0).sum() >= 9
    k = blur_kernel(5.0, 0.0)
    assert k.sum() == pytest.approx(1.0)
    assert k.shape == (5, 5)


def test_the_compass_reads_the_yaw_with_a_bias_per_run_and_noise_per_frame() -> None:
    cam = kinect_camera()
    z = np.full((48, 64), 2.0)
    off = RGBDSensor(cam, SensorConfig(seed=2))
    assert off.measure(flat_rgb(100), z, 0.0, yaw_rad=0.3).heading_rad is None
    cfg = SensorConfig(seed=2, compass=Compass(enabled=True))
    sensor = RGBDSensor(cam, cfg)
    biases = []
    for run in range(40):
        sensor.reseed(run)
        sensor.reset()  # a new run: a new bias
        errors = [sensor.measure_heading(0.3) - 0.3 for _ in range(50)]  # type: ignore[operator]
        biases.append(float(np.mean(errors)))
        assert float(np.std(errors)) == pytest.approx(cfg.compass.sigma_rad, rel=0.35)
    assert float(np.std(biases)) == pytest.approx(cfg.compass.bias_sigma_rad, rel=0.35)
    # the compass has its own random stream: the image noise is the same with it on or off
    a = RGBDSensor(cam, SensorConfig(seed=2)).measure(flat_rgb(100), z, 0.0, yaw_rad=0.3)
    b = RGBDSensor(cam, cfg).measure(flat_rgb(100), z, 0.0, yaw_rad=0.3)
    assert np.array_equal(a.image, b.image)
    assert b.heading_rad is not None
    with pytest.raises(InputError, match="sigma_rad"):
        Compass(enabled=True, sigma_rad=-1.0)
