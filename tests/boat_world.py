"""A closed loop of the boat's arbiter and the simulated catamaran without a camera: homing is
the exact pose of a node on a straight path along +x (optionally with noise), the boat is
``snapnav.sim.dynamics.BoatPlant`` (true dynamics, not the arbiter's model). Shared by the
boat law's tests and ``bench/boat_response.py``."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from snapnav.core.arbiter import Arbiter, ArbiterConfig, ArbiterInput, ArbiterMode, BoatStage
from snapnav.core.arbiter.config import BoatControlConfig
from snapnav.core.homing.result import HomingResult
from snapnav.sim.dynamics import BoatPhysics, BoatPlant, Water
from snapnav.sim.poses import Pose2D

V = 0.3  # the recorded speed (m/s), a straight path along +x from the origin


def homing_from_truth(
    pose: Pose2D, node_x: float, rng: np.random.Generator | None = None, noise: float = 0.0
) -> HomingResult:
    """The homing result towards a path node at (node_x, 0, 0): the snapshot pose in the robot
    frame as ν_R = λ·(x, y, θ), λ = 1; with ``noise`` σ (m for x, y; rad for θ) from ``rng``."""
    dx, dy = node_x - pose.x, -pose.y
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    t = np.array([c * dx + s * dy, -s * dx + c * dy, 0.0, 0.0, 0.0, -pose.yaw])
    if rng is not None and noise > 0.0:
        t[[0, 1, 5]] += noise * rng.normal(size=3)
    return HomingResult(
        ok=True, twist_camera=t.copy(), twist_robot=t, magnitude=float(np.hypot(t[0], t[1])),
        n_matches=40, n_inliers=30, current_uv=np.zeros((0, 2)), target_uv=np.zeros((0, 2)),
        fallback_fraction=0.0,
    )  # fmt: skip


def heavy_boat(seed: int = 5) -> BoatPhysics:
    """The simulated catamaran with masses × 2, every drag × 0.5 and thrusts lagging 1 s: its
    yaw responds in ≈ 8 s."""
    p = BoatPhysics(seed=seed)
    return BoatPhysics(
        mass_kg=2 * p.mass_kg, inertia_kgm2=2 * p.inertia_kgm2,
        added_mass_surge_kg=2 * p.added_mass_surge_kg, added_mass_sway_kg=2 * p.added_mass_sway_kg,
        added_inertia_kgm2=2 * p.added_inertia_kgm2, drag_surge_lin=0.5 * p.drag_surge_lin,
        drag_surge_quad=0.5 * p.drag_surge_quad, drag_sway_lin=0.5 * p.drag_sway_lin,
        drag_sway_quad=0.5 * p.drag_sway_quad, drag_yaw_lin=0.5 * p.drag_yaw_lin,
        drag_yaw_quad=0.5 * p.drag_yaw_quad, thrust_lag_s=1.0, seed=seed,
    )  # fmt: skip


def run(
    water: Water,
    start_y: float,
    seconds: float,
    physics: BoatPhysics | None = None,
    thrusts: bool = True,
    config: BoatControlConfig | None = None,
    noise: float = 0.0,
    seed: int = 0,
    compass: bool = False,
    on_step: Callable[[Arbiter], None] | None = None,
    gyro_sigma: float | None = None,
) -> tuple[np.ndarray, Arbiter, list[float]]:
    """Closed loop at 10 Hz: returns the true (t, x, y, yaw) rows, the arbiter and the sent vx.
    ``thrusts`` False commands the boat through the twist only (its own steady-state inverse);
    ``compass``: the homing's heading counts as a heading sensor's (``sensor_yaw_rad``);
    ``on_step`` is called with the arbiter after every tick; ``gyro_sigma`` (rad/s; None: no
    gyro): every tick carries the boat's true yaw rate with that noise."""
    config = config or BoatControlConfig()
    if gyro_sigma is not None:
        config = dataclasses.replace(config, gyro=True)
    arb = Arbiter(ArbiterConfig(boat=config), BoatStage())
    assert arb.dense_law == "boat"
    boat = BoatPlant(physics or BoatPhysics(seed=3), water)
    boat.reset(Pose2D(0.0, start_y, 0.0))
    rng = np.random.default_rng(seed)
    recorded = np.array([V, 0.0, 0.0, 0.0, 0.0, 0.0])
    rows, sent = [], []
    dt = 0.1
    for k in range(int(seconds / dt)):
        t = k * dt
        pose = boat.pose
        node_x = V * t  # the playback reference: the node of this frame, no lead
        homing = homing_from_truth(pose, node_x, rng, noise)
        if compass:
            homing = dataclasses.replace(homing, sensor_yaw_rad=-float(homing.twist_robot[5]))
        rate = None
        if gyro_sigma is not None:
            rate = float(boat.velocity_body[2]) + gyro_sigma * float(rng.normal())
        out = arb.step(
            ArbiterInput(t, ArbiterMode.DENSE, homing, recorded_twist=recorded, yaw_rate_radps=rate)
        )
        assert np.all(np.isfinite(out.actuators))
        if on_step is not None:
            on_step(arb)
        if thrusts:
            boat.step_thrust(float(out.actuators[0]), float(out.actuators[1]), dt)
        else:
            boat.step(out.twist_robot, dt)
        rows.append((t, pose.x, pose.y, pose.yaw))
        sent.append(float(out.twist_robot[0]))
    return np.array(rows), arb, sent
