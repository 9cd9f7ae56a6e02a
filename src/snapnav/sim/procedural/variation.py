"""The robot and sensor variation of one evaluation run: camera rate, latency, motor lag, slip,
teach speed (:class:`Variation`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from snapnav.errors import InputError

_KIND_CODE = {"corridor": 1, "hall": 2, "open": 3}
_VARIATION_STREAM = 99


# --------------------------------------------------------------------------------------------------
# Variation of robot and sensor
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Variation:
    """Robot and sensor variation of one run; the defaults are the simulator's nominal robot.

    ``camera_hz`` → :attr:`Scenario.camera_hz`; ``latency_s`` → :attr:`Scenario.latency_s` (the
    command computed from a frame is applied that long after its capture); ``motor_tau_s`` →
    :attr:`Scenario.motor_tau_s` (first-order lag of the wheel speeds); ``slip_sigma`` →
    :attr:`Scenario.slip_sigma`; ``teach_speed_mps`` — the operator's speed on every segment.
    """

    camera_hz: float = 10.0
    latency_s: float = 0.0
    motor_tau_s: float = 0.0
    slip_sigma: float = 0.02
    teach_speed_mps: float = 0.3

    #: Ranges :meth:`sample` draws from (documented in docs/simulator.md).
    CAMERA_HZ = (10.0, 15.0, 30.0)
    LATENCY_S = (0.0, 0.1)
    MOTOR_TAU_S = (0.05, 0.3)
    SLIP_SIGMA = (0.0, 0.05)
    TEACH_SPEED_MPS = (0.2, 0.8)

    def __post_init__(self) -> None:
        if not (self.camera_hz > 0 and math.isfinite(self.camera_hz)):
            raise InputError(f"camera_hz must be positive, got {self.camera_hz}")
        for name in ("latency_s", "motor_tau_s", "slip_sigma"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise InputError(f"Variation.{name} must be finite and ≥ 0, got {v}")
        if not 0 < self.teach_speed_mps <= 1.0:
            raise InputError(f"teach speed must be in (0, 1] m/s, got {self.teach_speed_mps}")

    @classmethod
    def sample(cls, seed: int) -> Variation:
        """A variation drawn from the ranges above (uniform; the camera rate from its three)."""
        rng = np.random.default_rng((int(seed), _VARIATION_STREAM))
        return cls(
            camera_hz=float(rng.choice(cls.CAMERA_HZ)),
            latency_s=round(float(rng.uniform(*cls.LATENCY_S)), 3),
            motor_tau_s=round(float(rng.uniform(*cls.MOTOR_TAU_S)), 3),
            slip_sigma=round(float(rng.uniform(*cls.SLIP_SIGMA)), 4),
            teach_speed_mps=round(float(rng.uniform(*cls.TEACH_SPEED_MPS)), 3),
        )

    @classmethod
    def fixed(cls) -> Variation:
        """The reference condition: 10 Hz camera, τ = 0.15 s, 3 % slip, 0.35 m/s, no latency."""
        return cls(
            camera_hz=10.0, latency_s=0.0, motor_tau_s=0.15, slip_sigma=0.03, teach_speed_mps=0.35
        )

    def to_dict(self) -> dict[str, float]:
        return asdict(self)
