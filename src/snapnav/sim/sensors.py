"""A Kinect-like RGB-D sensor model applied to clean renders.

Input: a clean render (RGB H×W×3 uint8, depth Z H×W in metres). Output: a :class:`snapnav.Frame`
with a BGR uint8 image and a float32 depth image in metres. Each effect is configurable and can
be switched off; the random generator is seeded, so a run is reproducible.

Depth (Khoshelham & Elberink 2012 for the Kinect): valid only for Z ∈ [min_m, max_m]; outside that
(and where nothing was hit) the pixel gets ``invalid_value`` (NaN by default; 0 like the raw Kinect
driver). Inside, axial noise grows with the square of the distance,

    Z_meas = Z + ε,   ε ~ N(0, σ(Z)²),   σ(Z) = σ₀ + k·Z²   (σ₀ = 1 mm, k = 1.4 mm/m²),

optionally quantised to ``quantum_m``.

Automatic exposure (thesis 7.2, fig. 7.7): the camera scales the image by a gain g that chases the
target mean brightness with a first-order lag,

    g* = clip(target / mean(I_raw), g_min, g_max),
    g_k = g_{k−1} + (1 − e^{−Δt/τ})·(g* − g_{k−1}),    I = clip(g_k · I_raw, 0, 255),

so a view dominated by a dark boathouse saturates the bright far shore and the other way round.
``hunting_amplitude`` adds a slow oscillation g_k·(1 + a·sin(2πt/T)) like a camera searching for
its exposure.

Image noise: additive Gaussian, σ in grey levels, per channel. For speed both noises are drawn
from a bank of pre-generated standard-normal fields (seeded), cut out at a random offset with a
random sign each frame: successive frames get different noise at a fraction of the cost of fresh
draws (a 640×480 frame: ~5 ms instead of ~80 ms). Motion blur: a line kernel of
length L = t_exp·(|ω_yaw|·fx + |ω_pitch|·fy) pixels (robot yaw rate and camera pitch rate, rad/s)
along the image motion, applied before noise.

Compass (off by default; a boat's or a rover's compass / IMU heading, :class:`Compass`): the
frame's ``heading_rad`` is the robot's true yaw plus a bias drawn once per run (each
:meth:`RGBDSensor.reset`: a compass's deviation differs between a teach and a repeat run) and
white noise per frame,

    ψ_meas = ψ + b + ε,   b ~ N(0, σ_b²) per run,   ε ~ N(0, σ²) per frame,

from a random stream of its own, so that switching it on leaves the image noise as it was.

Gyro (off by default; an IMU's angular velocity about the robot's z axis, :class:`Gyro`): the
frame's ``yaw_rate_radps`` is the true yaw rate plus a bias per run and white noise per frame,
r_meas = r + b_r + ε_r, from a stream of its own as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.frame import Frame
from snapnav.errors import InputError


@dataclass(frozen=True)
class DepthNoise:
    """Depth validity and noise: σ(Z) = sigma0_m + k_per_m·Z², values outside range → invalid."""

    enabled: bool = True
    min_m: float = 0.5
    max_m: float = 4.0
    sigma0_m: float = 0.001
    k_per_m: float = 0.0014
    quantum_m: float = 0.0
    invalid_value: float = math.nan


@dataclass(frozen=True)
class AutoExposure:
    """First-order automatic exposure (see module docstring); off by default."""

    enabled: bool = False
    target_mean: float = 110.0
    time_constant_s: float = 0.4
    min_gain: float = 0.25
    max_gain: float = 4.0
    hunting_amplitude: float = 0.0
    hunting_period_s: float = 2.0


def _require_nonnegative(config: object, names: tuple[str, ...]) -> None:
    """Each of ``config``'s fields ``names`` finite and >= 0, else a clear
    :class:`~snapnav.errors.InputError` naming it."""
    for name in names:
        v = getattr(config, name)
        if not (math.isfinite(v) and v >= 0.0):
            raise InputError(f"{type(config).__name__}.{name} must be finite and >= 0, got {v}")


@dataclass(frozen=True)
class Compass:
    """A heading sensor (see module docstring): off by default; σ per frame, σ_b per run."""

    enabled: bool = False
    sigma_rad: float = math.radians(1.0)
    bias_sigma_rad: float = math.radians(1.0)

    def __post_init__(self) -> None:
        _require_nonnegative(self, ("sigma_rad", "bias_sigma_rad"))


@dataclass(frozen=True)
class Gyro:
    """A yaw-rate sensor (see module docstring): off by default; σ per frame, σ_b per run
    (rad/s; an IMU's MEMS gyro: about 0.5°/s of noise at a camera's rate, 0.2°/s of bias)."""

    enabled: bool = False
    sigma_radps: float = math.radians(0.5)
    bias_sigma_radps: float = math.radians(0.2)

    def __post_init__(self) -> None:
        _require_nonnegative(self, ("sigma_radps", "bias_sigma_radps"))


@dataclass(frozen=True)
class SensorConfig:
    """All sensor effects. ``image_noise_sigma`` in grey levels; ``exposure_time_s`` for blur."""

    depth: DepthNoise = field(default_factory=DepthNoise)
    exposure: AutoExposure = field(default_factory=AutoExposure)
    compass: Compass = field(default_factory=Compass)
    gyro: Gyro = field(default_factory=Gyro)
    image_noise_sigma: float = 2.0
    motion_blur: bool = False
    exposure_time_s: float = 0.02
    seed: int = 0

    @classmethod
    def ideal(cls) -> SensorConfig:
        """No noise, no exposure changes, no blur; depth still limited to the valid range."""
        return cls(
            depth=DepthNoise(sigma0_m=0.0, k_per_m=0.0), image_noise_sigma=0.0, motion_blur=False
        )


def depth_sigma_m(z_m: NDArray[np.float64], cfg: DepthNoise) -> NDArray[np.float64]:
    """σ(Z) = σ₀ + k·Z² (metres) for depths Z (any shape)."""
    return cfg.sigma0_m + cfg.k_per_m * np.square(z_m)


def blur_kernel(length_px: float, angle_rad: float) -> NDArray[np.float32]:
    """A normalised line kernel (odd size) of ``length_px`` along ``angle_rad`` (0 = horizontal)."""
    n = max(1, math.ceil(length_px))
    size = n if n % 2 == 1 else n + 1
    k = np.zeros((size, size), np.float32)
    c = size // 2
    dx, dy = math.cos(angle_rad), math.sin(angle_rad)
    for t in np.linspace(-length_px / 2, length_px / 2, 2 * size + 1):
        k[round(c + t * dy), round(c + t * dx)] = 1.0
    out: NDArray[np.float32] = k / k.sum()
    return out


class RGBDSensor:
    """Turns clean renders into realistic :class:`Frame` s (stateful: exposure lag, RNG).

    >>> # sensor = RGBDSensor(kinect_camera(), SensorConfig()); frame = sensor.measure(rgb, z, t)
    """

    def __init__(self, camera: CameraModel, config: SensorConfig | None = None) -> None:
        self.camera = camera
        self.config = config or SensorConfig()
        self._rng = np.random.default_rng(self.config.seed)
        self._compass_rng = np.random.default_rng([self.config.seed, 0x43])
        self._gyro_rng = np.random.default_rng([self.config.seed, 0x47])
        self._bias = 0.0
        self._rate_bias = 0.0
        self._gain = 1.0
        self._last_stamp: float | None = None
        self._banks: dict[tuple[int, ...], NDArray[np.float32]] = {}

    _PAD = 64

    def _noise(self, shape: tuple[int, ...]) -> NDArray[np.float32]:
        """A standard-normal field of ``shape`` cut from a seeded bank at a random offset."""
        bank = self._banks.get(shape)
        if bank is None:
            big = (shape[0] + self._PAD, shape[1] + self._PAD, *shape[2:])
            bank = self._rng.standard_normal(big, dtype=np.float32)
            self._banks[shape] = bank
        dy, dx = (int(v) for v in self._rng.integers(0, self._PAD, size=2))
        cut = bank[dy : dy + shape[0], dx : dx + shape[1]]
        return cut if self._rng.random() < 0.5 else -cut

    @property
    def gain(self) -> float:
        """Current exposure gain (1.0 with automatic exposure off)."""
        return self._gain

    def reseed(self, seed: int) -> None:
        """Restart the random stream from ``seed`` (the noise fields already drawn are kept)."""
        self._rng = np.random.default_rng(seed)
        self._compass_rng = np.random.default_rng([seed, 0x43])
        self._gyro_rng = np.random.default_rng([seed, 0x47])

    def reset(self) -> None:
        """Forget the exposure state and draw the compass's bias of a new run (keeps the random
        streams going)."""
        self._gain = 1.0
        self._last_stamp = None
        self._bias = float(self._compass_rng.normal(0.0, self.config.compass.bias_sigma_rad))
        self._rate_bias = float(self._gyro_rng.normal(0.0, self.config.gyro.bias_sigma_radps))

    def measure_yaw_rate(self, yaw_rate_radps: float) -> float | None:
        """The gyro's yaw rate for the robot's true one: r + b_r + ε_r (None when it is off)."""
        cfg = self.config.gyro
        if not cfg.enabled:
            return None
        noise = float(self._gyro_rng.normal(0.0, cfg.sigma_radps))
        return float(yaw_rate_radps) + self._rate_bias + noise

    def measure_heading(self, yaw_rad: float) -> float | None:
        """The compass's heading for the robot's true yaw: ψ + b + ε (None when it is off)."""
        cfg = self.config.compass
        if not cfg.enabled:
            return None
        return float(yaw_rad) + self._bias + float(self._compass_rng.normal(0.0, cfg.sigma_rad))

    def measure_depth(self, z_m: NDArray[np.floating]) -> NDArray[np.float32]:
        """Noisy, range-limited depth (H×W float32 m) from true Z (H×W)."""
        cfg = self.config.depth
        z = np.asarray(z_m, dtype=np.float64)
        valid = np.isfinite(z) & (z >= cfg.min_m) & (z <= cfg.max_m)
        if cfg.enabled and (cfg.sigma0_m > 0 or cfg.k_per_m > 0):
            sigma = depth_sigma_m(np.where(valid, z, 0.0), cfg)
            z = z + self._noise(z.shape) * sigma
            if cfg.quantum_m > 0:
                z = np.round(z / cfg.quantum_m) * cfg.quantum_m
        out = z.astype(np.float32)
        out[~valid] = cfg.invalid_value
        return out

    def _exposure(self, rgb: NDArray[np.uint8], stamp: float) -> float:
        cfg = self.config.exposure
        if not cfg.enabled:
            return 1.0
        mean = max(float(rgb.mean()), 1e-3)
        target = min(cfg.max_gain, max(cfg.min_gain, cfg.target_mean / mean))
        if self._last_stamp is None:
            self._gain = target
        else:
            dt = max(0.0, stamp - self._last_stamp)
            alpha = 1.0 - math.exp(-dt / max(cfg.time_constant_s, 1e-9))
            self._gain += alpha * (target - self._gain)
        self._last_stamp = stamp
        g = self._gain
        if cfg.hunting_amplitude:
            g *= 1.0 + cfg.hunting_amplitude * math.sin(2 * math.pi * stamp / cfg.hunting_period_s)
        return g

    def measure_image(
        self, rgb: NDArray[np.uint8], stamp: float, yaw_rate: float = 0.0, pitch_rate: float = 0.0
    ) -> NDArray[np.uint8]:
        """BGR uint8 image (H×W×3) from a clean RGB render, with exposure, blur and noise."""
        cfg = self.config
        img = np.asarray(rgb)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise InputError(f"render must be H×W×3 uint8, got {img.dtype} {img.shape}")
        g = self._exposure(img, stamp)
        work = img.astype(np.float32)
        if g != 1.0:
            work *= g
        if cfg.motion_blur:
            lx = cfg.exposure_time_s * abs(yaw_rate) * self.camera.fx
            ly = cfg.exposure_time_s * abs(pitch_rate) * self.camera.fy
            length = math.hypot(lx, ly)
            if length >= 1.5:
                work = np.asarray(
                    cv2.filter2D(work, -1, blur_kernel(length, math.atan2(ly, lx))), np.float32
                )
        if cfg.image_noise_sigma > 0:
            work += self._noise(work.shape) * np.float32(cfg.image_noise_sigma)
        out = np.clip(work, 0, 255).astype(np.uint8)
        return np.ascontiguousarray(out[:, :, ::-1])

    def measure(
        self,
        rgb: NDArray[np.uint8],
        depth_m: NDArray[np.floating],
        stamp: float,
        yaw_rate: float = 0.0,
        pitch_rate: float = 0.0,
        yaw_rad: float = 0.0,
    ) -> Frame:
        """A :class:`Frame` (BGR image, float32 depth in m with invalid pixels, stamp, the
        compass's heading for the true ``yaw_rad`` and the gyro's rate for the true
        ``yaw_rate`` when they are on)."""
        image = self.measure_image(rgb, stamp, yaw_rate, pitch_rate)
        return Frame(
            image=image,
            stamp=float(stamp),
            depth=self.measure_depth(depth_m),
            heading_rad=self.measure_heading(yaw_rad),
            yaw_rate_radps=self.measure_yaw_rate(yaw_rate),
        )
