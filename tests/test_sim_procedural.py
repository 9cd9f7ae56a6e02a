"""Procedural evaluation worlds and the robot/sensor variation: determinism, free space around
the route, deliberate texture repetition, motor lag and command latency."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from snapnav.errors import ConfigError, InputError
from snapnav.sim import procedural
from snapnav.sim.dynamics import DiffDrivePhysics, DiffDrivePlant
from snapnav.sim.operator import straight
from snapnav.sim.poses import Pose2D
from snapnav.sim.procedural import CLEARANCE_M, KINDS, Variation
from snapnav.sim.scenarios import SCENARIOS, make_scenario
from snapnav.sim.simulation import CommandDelay
from snapnav.sim.worlds import make_world

SEEDS = range(8)


def twist(v: float, w: float = 0.0) -> np.ndarray:
    return np.array([v, 0.0, 0.0, 0.0, 0.0, w])


# -- worlds ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_worlds_are_deterministic_per_seed_and_differ_across_seeds(kind: str) -> None:
    a = procedural.build_world(procedural.plans._PLANNERS[kind](5))
    b = procedural.build_world(procedural.plans._PLANNERS[kind](5))
    c = procedural.build_world(procedural.plans._PLANNERS[kind](6))
    assert a.xml == b.xml
    assert dict(a.assets) == dict(b.assets)
    assert a.xml != c.xml
    assert procedural.plan(kind, 5).legs != procedural.plan(kind, 6).legs
    assert make_world(f"proc:{kind}:5").xml == a.xml  # through the world registry


@pytest.mark.parametrize("kind", KINDS)
def test_routes_are_8_to_15_m_and_keep_clear_of_walls_and_objects(kind: str) -> None:
    for seed in SEEDS:
        p = procedural.plan(kind, seed)
        assert 8.0 <= p.route_length_m <= 15.0
        assert procedural.clearance(p) >= CLEARANCE_M, (kind, seed)
        for speed in Variation.TEACH_SPEED_MPS:  # the operator's smoothed drive, both extremes
            driven = procedural.driven_route(p.start, p.legs, speed)
            assert procedural.clearance(p, driven) >= CLEARANCE_M - 0.05, (kind, seed, speed)


def _ray_hits(o: np.ndarray, d: np.ndarray, walls: list[np.ndarray]) -> bool:
    for w in walls:
        a, b = w[0], w[1]
        m = np.column_stack([d, a - b])
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        t, u = np.linalg.solve(m, a - o)
        if t > 0 and 0 <= u <= 1:
            return True
    return False


@pytest.mark.parametrize("kind", ["corridor", "hall"])
def test_indoor_routes_are_enclosed_by_walls(kind: str) -> None:
    for seed in SEEDS:
        p = procedural.plan(kind, seed)
        walls = [np.array([s.a, s.b]) for s in p.surfaces]
        for q in p.route(0.5)[:, :2]:
            for ang in np.linspace(0, 2 * math.pi, 8, endpoint=False):
                assert _ray_hits(q, np.array([math.cos(ang), math.sin(ang)]), walls), (seed, q)


@pytest.mark.parametrize("kind", KINDS)
def test_textures_repeat_along_the_route(kind: str) -> None:
    for seed in SEEDS:
        p = procedural.plan(kind, seed)
        centres: dict[str, list[tuple[float, float]]] = {}
        for s in p.surfaces:
            centres.setdefault(s.texture, []).append(((s.a[0] + s.b[0]) / 2, (s.a[1] + s.b[1]) / 2))
        for b in p.blocks:
            centres.setdefault(b.texture, []).append((b.center[0], b.center[1]))
        pool = [n for n, (recipe, *_) in p.textures if recipe != "plain"]
        repeated = [
            n for n in pool
            if len(centres.get(n, [])) >= 2
            and max(math.dist(u, v) for u in centres[n] for v in centres[n]) >= 2.0
        ]  # fmt: skip
        assert len(repeated) >= 2, (kind, seed, p.texture_uses())
    w = procedural.world(kind, 1)
    name = repeated[0]
    assert w.xml.count(f'material="{name}"') >= 2  # one material, several geoms


def test_bad_names_and_kinds_are_rejected() -> None:
    for bad in ("proc:maze:1", "proc:corridor", "proc:corridor:x", "proc:hall:1:weird"):
        with pytest.raises(InputError):
            make_scenario(bad)
    with pytest.raises(InputError):
        procedural.plan("maze", 1)


def test_truncated_route() -> None:
    legs = procedural.plan("corridor", 3).legs
    cut = procedural.truncate(legs, 3.0)
    assert sum(leg.length_m for leg in cut) == pytest.approx(3.0)
    assert procedural.truncate(legs, None) == legs


# -- variation ------------------------------------------------------------------------------------


def test_variation_is_sampled_per_seed_within_its_ranges() -> None:
    samples = [Variation.sample(s) for s in range(40)]
    assert Variation.sample(7) == samples[7]
    assert len(set(samples)) == 40
    for v in samples:
        assert v.camera_hz in Variation.CAMERA_HZ
        for name, (lo, hi) in (
            ("latency_s", Variation.LATENCY_S), ("motor_tau_s", Variation.MOTOR_TAU_S),
            ("slip_sigma", Variation.SLIP_SIGMA), ("teach_speed_mps", Variation.TEACH_SPEED_MPS),
        ):  # fmt: skip
            assert lo <= getattr(v, name) <= hi
    assert {v.camera_hz for v in samples} == set(Variation.CAMERA_HZ)
    with pytest.raises(InputError):
        Variation(camera_hz=0.0)
    with pytest.raises(InputError):
        Variation(latency_s=-0.01)


def test_scenarios_carry_the_variation_and_named_ones_are_unchanged() -> None:
    sc = make_scenario("proc:corridor:4:fixed")
    assert (sc.camera_hz, sc.motor_tau_s, sc.slip_sigma, sc.latency_s) == (10.0, 0.15, 0.03, 0.0)
    assert sc.script[0].v_mps == pytest.approx(0.35)
    v = Variation.sample(4)
    sampled = make_scenario("proc:corridor:4")
    assert (sampled.camera_hz, sampled.latency_s, sampled.motor_tau_s) == (
        v.camera_hz, v.latency_s, v.motor_tau_s,
    )  # fmt: skip
    nominal = make_scenario("proc:open:2:nominal")
    assert (nominal.motor_tau_s, nominal.latency_s) == (0.0, 0.0)
    for name in SCENARIOS:
        named = make_scenario(name)
        assert (named.motor_tau_s, named.latency_s) == (0.0, 0.0)


# -- motor lag ------------------------------------------------------------------------------------


def test_motor_lag_is_a_first_order_step_response() -> None:
    tau, v = 0.15, 0.4
    robot = DiffDrivePlant(
        physics=DiffDrivePhysics(slip_sigma=0.0, motor_accel_mps2=100.0, motor_tau_s=tau)
    )
    t = 0.0
    for dt in (0.05, 0.1, 0.15, 0.3, 0.4):
        robot.step(twist(v), dt)
        t += dt
        assert robot.speed == pytest.approx(v * (1 - math.exp(-t / tau)), rel=1e-9)
    # distance: ∫ v(1 − e^{−t/τ}) dt = v·(t − τ(1 − e^{−t/τ})), up to the Euler step
    assert robot.pose.x == pytest.approx(v * (t - tau * (1 - math.exp(-t / tau))), abs=2e-3)


def test_motor_lag_keeps_the_acceleration_limit_and_defaults_to_none() -> None:
    robot = DiffDrivePlant(
        physics=DiffDrivePhysics(slip_sigma=0.0, motor_accel_mps2=1.0, motor_tau_s=0.05)
    )
    robot.step(twist(0.5), 0.1)  # the lag alone would ask (0.5 − v)/0.05 ≈ 10 m/s²
    assert robot.speed == pytest.approx(0.1, abs=1e-9)
    assert DiffDrivePhysics().motor_tau_s == 0.0
    a = DiffDrivePlant(physics=DiffDrivePhysics(slip_sigma=0.0))
    b = DiffDrivePlant(physics=DiffDrivePhysics(slip_sigma=0.0, motor_tau_s=0.0))
    for _ in range(5):
        a.step(twist(0.3, 0.2), 0.1)
        b.step(twist(0.3, 0.2), 0.1)
    assert a.pose == b.pose


# -- latency --------------------------------------------------------------------------------------


def _applied(latency: float, commands: list[str], dt: float) -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    q = CommandDelay(latency, idle="rest")
    for k, c in enumerate(commands):
        q.advance(k * dt, dt, c, lambda cmd, d: out.append((cmd, round(d, 9))))
    return out


def test_command_delay_applies_each_command_after_the_latency() -> None:
    assert _applied(0.0, ["A", "B"], 0.1) == [("A", 0.1), ("B", 0.1)]
    assert _applied(0.04, ["A", "B", "C"], 0.1) == [
        ("rest", 0.04), ("A", 0.06), ("A", 0.04), ("B", 0.06), ("B", 0.04), ("C", 0.06),
    ]  # fmt: skip
    # longer than a frame period (100 ms at 30 Hz): a queue; the robot rests until A is due
    dt = 1 / 30
    merged: list[list[Any]] = []
    for cmd, d in _applied(0.1, ["A", "B", "C", "D", "E"], dt):
        if merged and merged[-1][0] == cmd:
            merged[-1][1] += d
        else:
            merged.append([cmd, d])
    assert [c for c, _ in merged] == ["rest", "A", "B"]
    assert [d for _, d in merged] == pytest.approx([0.1, dt, dt])
    with pytest.raises(ConfigError):
        CommandDelay(-0.1)


class _Cmd:
    def __init__(self, v: float) -> None:
        self.twist_robot = twist(v)


@pytest.mark.parametrize("latency", [0.0, 0.05, 0.25])
def test_simulation_applies_a_command_only_after_the_latency(latency: float) -> None:
    from snapnav.sim.simulation import Simulation

    sc = make_scenario("mini").with_(latency_s=latency, slip_sigma=0.0, camera_hz=10.0)
    ref = DiffDrivePlant(physics=DiffDrivePhysics(slip_sigma=0.0))
    ref.reset(sc.start)
    with Simulation(sc) as sim:
        sim.place(sc.start)
        xs: list[float] = []
        for _ in range(6):
            sim.actuate(_Cmd(0.3))
            xs.append(sim.dynamics.pose.x)
    # the same plant given zero for the latency, then 0.3 m/s
    if latency > 0:
        ref.step(twist(0.0), latency)
    ref.step(twist(0.3), 0.6 - latency)
    assert xs[-1] == pytest.approx(ref.pose.x, abs=1e-9)
    frames_at_rest = math.floor(latency / 0.1 + 1e-9)
    assert all(x == pytest.approx(sc.start.x, abs=1e-12) for x in xs[:frames_at_rest])
    assert xs[frames_at_rest] > sc.start.x


# -- closed loop ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_dense_repeat_completes_in_a_small_procedural_corridor() -> None:
    from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
    from snapnav.sim.simulation import Simulation

    sc = procedural.procedural_scenario(
        "corridor", 3, Variation.fixed(), half_resolution=True, route_m=3.0
    )
    assert sc.script == (straight(3.0, 0.35),)  # leg 1 of this corridor is longer than 3 m
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        result: Any = repeat(
            sim, taught.paths["dense"], taught.path_poses(), "dense",
            repeat_start(sc, 0.1, 0.0), time_limit(sc, taught.duration_s),
        )  # fmt: skip
    m = result.metrics
    assert result.log.states[-1] == "FINISHED"
    assert m.completed
    assert m.progress_fraction > 0.97
    assert m.final_position_error_m < 0.15
    start = result.log.pose_array()[0]
    assert math.hypot(start[0] - sc.start.x, start[1] - sc.start.y) == pytest.approx(0.1)
    assert Pose2D(*start).yaw == pytest.approx(sc.start.yaw)
