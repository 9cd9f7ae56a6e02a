"""Stages of the arbiter (thesis ch. 6) with hand-computed values, and the arbiter's behaviour.

Sign convention (robot frame: x forward, y left, z up): a homing vy > 0 means the snapshot is to
the robot's left; ωz > 0 turns the robot left.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from snapnav.core.arbiter import (
    Arbiter,
    ArbiterConfig,
    ArbiterInput,
    ArbiterMode,
    DenseCorrectionConfig,
    LimitsConfig,
    Planar,
    SafetyConfig,
    SparseCorrection,
    SparseCorrectionConfig,
    StampClock,
    ThetaFirstConfig,
    clip,
    clip_limits,
    dense_correction,
    fuse,
    planar_reduction,
    ramp_down,
    rate_limit,
    stop_envelope,
    theta_first,
    theta_first_coefficient,
)
from snapnav.core.homing.result import FailureReason, HomingResult, homing_magnitude
from snapnav.errors import ConfigError, InputError


def homing(
    vx: float = 0.0, vy: float = 0.0, wz: float = 0.0, *, extra: float = 0.0
) -> HomingResult:
    t = np.array([vx, vy, extra, extra, extra, wz], dtype=np.float64)
    return HomingResult(
        ok=True, twist_camera=t.copy(), twist_robot=t, magnitude=homing_magnitude(t),
        n_matches=50, n_inliers=40, current_uv=np.zeros((0, 2)), target_uv=np.zeros((0, 2)),
        fallback_fraction=0.0,
    )  # fmt: skip


FAILED = HomingResult.failure(FailureReason.TOO_FEW_MATCHES)


def twist(vx: float = 0.0, vy: float = 0.0, wz: float = 0.0) -> np.ndarray:
    return np.array([vx, vy, 0.0, 0.0, 0.0, wz])


# -- clip and planar reduction ------------------------------------------------------------------


def test_clip_is_the_thesis_function() -> None:
    assert clip(0.7, 0.5) == 0.5
    assert clip(-0.7, 0.5) == -0.5
    assert clip(0.2, 0.5) == 0.2
    assert clip(math.inf, 0.5) == 0.5


def test_planar_reduction_keeps_vx_vy_wz_and_reports_dropped() -> None:
    cmd, reason = planar_reduction(np.array([0.1, 0.2, 0.3, 0.4, -0.5, 0.6]))
    assert cmd == Planar(0.1, 0.2, 0.6)
    assert "0.5" in reason
    assert planar_reduction(twist(0.1, 0.2, 0.6)) == (Planar(0.1, 0.2, 0.6), "")
    np.testing.assert_array_equal(cmd.to_twist(), [0.1, 0.0, 0.0, 0.0, 0.0, 0.6])


# -- sparse y-offset correction (6.1.1) ---------------------------------------------------------


def test_sparse_integral_accumulates_and_clips() -> None:
    s = SparseCorrection(SparseCorrectionConfig(ki=0.5, k1=0.2, k2=0.3, k3=2.0, k4=1.0))
    s.update(0.1)  # 0 + 0.5·0.1
    assert s.c_theta == pytest.approx(0.05)
    s.update(1.0)  # vy clipped to k1 = 0.2: + 0.1
    assert s.c_theta == pytest.approx(0.15)
    s.update(1.0)
    assert s.c_theta == pytest.approx(0.25)
    s.update(1.0)  # 0.35 clipped to k2
    assert s.c_theta == pytest.approx(0.3)
    s.update(-0.2)  # and integrates back down
    assert s.c_theta == pytest.approx(0.2)
    s.reset()
    assert s.c_theta == 0.0


def test_sparse_correction_scales_by_clipped_vx() -> None:
    s = SparseCorrection(SparseCorrectionConfig(ki=1.0, k1=0.2, k2=0.3, k3=2.0, k4=1.0))
    s.update(0.2)  # cθ = 0.2
    cmd, reason = s.apply(Planar(0.25, 0.1, 0.05))  # clip(2·0.25, 1) = 0.5 → ωz += 0.1
    assert cmd.wz == pytest.approx(0.15)
    assert cmd.vx == 0.25
    assert reason
    cmd, _ = s.apply(Planar(1.0, 0.1, 0.0))  # clip(2·1, 1) = 1 → ωz += 0.2
    assert cmd.wz == pytest.approx(0.2)
    assert s.apply(Planar(0.0, 0.1, 0.05)) == (Planar(0.0, 0.1, 0.05), "")  # vx = 0: no correction


def test_sparse_correction_turns_towards_the_path() -> None:
    s = SparseCorrection(SparseCorrectionConfig())
    s.update(0.1)  # snapshot to the left
    assert s.apply(Planar(0.3, 0.1, 0.0))[0].wz > 0  # forward: turn left
    assert s.apply(Planar(-0.3, 0.1, 0.0))[0].wz < 0  # backward: the tail turns left


# -- dense (6.2) --------------------------------------------------------------------------------


def test_fuse_is_the_sum() -> None:
    cmd, reason = fuse(Planar(0.3, 0.0, 0.1), Planar(-0.1, 0.05, 0.2))
    assert cmd == pytest.approx(Planar(0.2, 0.05, 0.3))
    assert reason
    assert fuse(Planar(0.3, 0.0, 0.1), Planar.zero()) == (Planar(0.3, 0.0, 0.1), "")
    huge = fuse(Planar(1e308, 0, 0), Planar(1e308, 0, 0))[0]
    assert math.isfinite(huge.vx)


def test_dense_correction_values_and_clip() -> None:
    cfg = DenseCorrectionConfig(k7=2.0, k8=0.3)
    cmd, reason = dense_correction(Planar(0.5, 0.1, 0.05), cfg)  # cθ = 2·0.5·0.1 = 0.1
    assert cmd.wz == pytest.approx(0.15)
    assert reason
    assert dense_correction(Planar(0.5, 1.0, 0.0), cfg)[0].wz == pytest.approx(0.3)  # clipped k8
    assert dense_correction(Planar(0.5, -1.0, 0.0), cfg)[0].wz == pytest.approx(-0.3)
    assert dense_correction(Planar(0.5, 0.0, 0.05), cfg) == (Planar(0.5, 0.0, 0.05), "")


def test_dense_correction_turns_the_robot_towards_the_path() -> None:
    """A unicycle 0.5 m right of the path y = 0 (so the path is to its left, vy > 0) closes in."""
    cfg = DenseCorrectionConfig()
    x, y, theta, dt = 0.0, -0.5, 0.0, 0.05
    for _ in range(40):
        # homing in the robot frame towards the path point 0.5 m ahead on y = 0
        dx, dy = 0.5, -y
        vy_robot = -math.sin(theta) * dx + math.cos(theta) * dy
        cmd, _ = dense_correction(Planar(0.3, vy_robot, 0.0), cfg)
        theta += cmd.wz * dt
        x += cmd.vx * math.cos(theta) * dt
        y += cmd.vx * math.sin(theta) * dt
    assert theta > 0  # turned left, towards the path
    assert abs(y) < 0.5


# -- theta first (6.1.3, eq. 6.1) ---------------------------------------------------------------


def test_theta_first_coefficient_values() -> None:
    assert theta_first_coefficient(0.45, 30.0, 0.45) == pytest.approx(0.5, abs=1e-15)
    assert theta_first_coefficient(-0.45) == pytest.approx(0.5, abs=1e-15)  # |ωz|
    for wz in (0.0, 0.2, 0.5, 1.0, -0.7):
        expected = 1.0 / (1.0 + math.exp(30.0 * (abs(wz) - 0.45)))
        assert theta_first_coefficient(wz) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert theta_first_coefficient(1e308) == 0.0  # no overflow


def test_theta_first_halves_vx_at_k6() -> None:
    cmd, reason = theta_first(Planar(0.4, 0.1, 0.45), ThetaFirstConfig())
    assert cmd == pytest.approx(Planar(0.2, 0.1, 0.45))
    assert reason
    cmd, reason = theta_first(Planar(0.4, 0.0, 0.0), ThetaFirstConfig())
    assert cmd.vx == pytest.approx(0.4, abs=1e-6)


# -- rate limit and clip (6.1.2) ----------------------------------------------------------------


def test_rate_limit_per_component() -> None:
    lim = LimitsConfig(max_ax_mps2=0.5, max_alpha_radps2=2.0)
    cmd, reason = rate_limit(Planar(1.0, 0.3, -1.0), Planar(0.1, 0.0, 0.0), 0.1, lim)
    assert cmd == pytest.approx(Planar(0.15, 0.3, -0.2))
    assert "vx" in reason
    assert "ωz" in reason
    assert rate_limit(Planar(0.12, 0, 0.1), Planar(0.1, 0, 0), 0.1, lim) == (
        Planar(0.12, 0, 0.1),
        "",
    )
    held, _ = rate_limit(Planar(1.0, 0.0, 1.0), Planar(0.1, 0.0, 0.2), 0.0, lim)
    assert (held.vx, held.wz) == (0.1, 0.2)  # dt = 0: no integration step


def test_clip_limits() -> None:
    cmd, reason = clip_limits(
        Planar(0.9, 5.0, -3.0), LimitsConfig(max_vx_mps=0.5, max_wz_radps=1.0)
    )
    assert (cmd.vx, cmd.wz) == (0.5, -1.0)
    assert reason
    assert clip_limits(Planar(0.1, 0, 0.1), LimitsConfig()) == (Planar(0.1, 0, 0.1), "")


def test_ramp_down() -> None:
    assert ramp_down(0.0, 0.5, 0.5) == 1.0
    assert ramp_down(0.75, 0.5, 0.5) == pytest.approx(0.5)
    assert ramp_down(1.0, 0.5, 0.5) == 0.0
    assert ramp_down(math.inf, 0.5, 0.5) == 0.0


def test_stop_envelope_bounds_by_a_fraction_of_the_limits() -> None:
    lim = LimitsConfig(max_vx_mps=0.5, max_wz_radps=1.0)
    cmd, reason = stop_envelope(Planar(0.4, 0.1, -0.8), 0.5, lim)
    assert cmd == Planar(0.25, 0.1, -0.5)
    assert reason
    assert stop_envelope(Planar(0.1, 0.0, 0.2), 0.5, lim) == (Planar(0.1, 0.0, 0.2), "")
    assert stop_envelope(Planar(0.1, 0.0, 0.2), 0.0, lim)[0] == Planar(0.0, 0.0, 0.0)


# -- time ---------------------------------------------------------------------------------------


def test_stamp_clock_never_gives_negative_dt() -> None:
    c = StampClock()
    assert c.advance(10.0) == (0.0, "")
    assert c.advance(10.5) == (0.5, "")
    dt, reason = c.advance(10.5)
    assert dt == 0.0
    assert "repeated" in reason
    dt, reason = c.advance(9.0)
    assert dt == 0.0
    assert "back" in reason
    assert c.advance(9.25) == (0.25, "")  # the reset clock is the new reference
    dt, reason = c.advance(math.nan)
    assert dt == 0.0
    assert "not finite" in reason
    assert c.advance(9.5) == (0.25, "")
    assert c.stalled == 0


# -- configuration ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("build", "field_name"),
    [
        (lambda: SparseCorrectionConfig(ki=-1.0), "ki"),
        (lambda: SparseCorrectionConfig(k1=0.0), "k1"),
        (lambda: ThetaFirstConfig(k5=math.nan), "k5"),
        (lambda: LimitsConfig(max_vx_mps=-0.1), "max_vx_mps"),
        (lambda: LimitsConfig(max_ax_mps2=math.inf), "max_ax_mps2"),
        (lambda: SafetyConfig(watchdog_s=0.0), "watchdog_s"),
        (lambda: SafetyConfig(watchdog_s=0.4, watchdog_ramp_s=0.5), "watchdog_ramp_s"),
        (lambda: SafetyConfig(max_stalled_ticks=0), "max_stalled_ticks"),
        (lambda: DenseCorrectionConfig(k7="3"), "k7"),  # type: ignore[arg-type]
        (lambda: ArbiterConfig(limits=SafetyConfig()), "limits"),  # type: ignore[arg-type]
    ],
)
def test_config_errors_name_the_field(build: object, field_name: str) -> None:
    with pytest.raises(ConfigError, match=field_name):
        build()  # type: ignore[operator]


def test_arbiter_rejects_wrong_config_and_robot() -> None:
    with pytest.raises(ConfigError):
        Arbiter(LimitsConfig())  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        Arbiter(robot=object())  # type: ignore[arg-type]


def test_input_shape_errors_raise_at_construction() -> None:
    with pytest.raises(InputError, match="recorded_twist"):
        ArbiterInput(stamp=0.0, mode=ArbiterMode.DENSE, recorded_twist=np.zeros(3))
    with pytest.raises(InputError, match="mode"):
        ArbiterInput(stamp=0.0, mode="dense")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="stamp"):
        ArbiterInput(stamp="now", mode=ArbiterMode.DENSE)  # type: ignore[arg-type]
    nan_ok = ArbiterInput(
        stamp=math.nan, mode=ArbiterMode.DENSE, operator_twist=np.full(6, math.nan)
    )
    assert nan_ok.operator_twist is not None
    assert not nan_ok.operator_twist.flags.writeable


# -- the arbiter --------------------------------------------------------------------------------


def run(arb: Arbiter, t: float, mode: ArbiterMode, **kw: object) -> tuple[float, float, str]:
    out = arb.step(ArbiterInput(stamp=t, mode=mode, **kw))  # type: ignore[arg-type]
    return float(out.twist_robot[0]), float(out.twist_robot[5]), out.source


def test_sparse_drives_on_fresh_homing_with_rate_limit() -> None:
    arb = Arbiter()
    vxs = [run(arb, 0.1 * i, ArbiterMode.SPARSE, homing=homing(0.4))[0] for i in range(12)]
    assert vxs[0] == 0.0  # first call: dt = 0
    assert vxs[1] == pytest.approx(0.05)  # 0.5 m/s² · 0.1 s
    assert vxs[-1] == pytest.approx(0.4, abs=1e-5)  # theta first with ωz = 0 leaves vx ≈ vx


def test_sparse_integral_updates_per_homing_and_resets_on_node_change() -> None:
    cfg = ArbiterConfig(sparse=SparseCorrectionConfig(ki=0.1, k1=0.2, k2=0.3))
    arb = Arbiter(cfg)
    run(arb, 0.0, ArbiterMode.SPARSE, homing=homing(0.3, 0.1))
    run(arb, 0.1, ArbiterMode.SPARSE)  # no new homing: no integration
    run(arb, 0.2, ArbiterMode.SPARSE)
    assert arb.c_theta == pytest.approx(0.01)
    run(arb, 0.3, ArbiterMode.SPARSE, homing=homing(0.3, 0.1))
    assert arb.c_theta == pytest.approx(0.02)
    out = arb.step(ArbiterInput(0.4, ArbiterMode.SPARSE, homing=homing(0.3), node_changed=True))
    assert arb.c_theta == 0.0
    assert ("sparse_correction", "integral reset: node changed") in out.notes
    run(arb, 0.5, ArbiterMode.SPARSE, homing=homing(0.3, 0.1))
    run(arb, 0.6, ArbiterMode.DENSE)
    assert arb.c_theta == 0.0  # a mode change resets it too


def test_failed_homing_in_sparse_ramps_to_zero() -> None:
    arb = Arbiter()
    for i in range(20):
        run(arb, 0.1 * i, ArbiterMode.SPARSE, homing=homing(0.4, 0.0, 0.3))
    before = run(arb, 2.0, ArbiterMode.SPARSE, homing=FAILED)
    assert before[2] == "stop"
    stop_ramp = arb.config.safety.stop_ramp_s
    prev = abs(before[0])
    for i in range(1, 8):
        vx, wz, src = run(arb, 2.0 + 0.1 * i, ArbiterMode.SPARSE)
        assert abs(vx) <= prev + 1e-12  # decreasing, not jumping back up
        prev = abs(vx)
        if 0.1 * i >= stop_ramp - 1e-9:
            assert (vx, wz) == (0.0, 0.0)
    assert src == "stop"


def test_dense_feed_forward_only_after_failure_then_blind_stop() -> None:
    arb = Arbiter()
    rec = twist(0.3)
    for i in range(20):
        run(arb, 0.1 * i, ArbiterMode.DENSE, homing=homing(0.05), recorded_twist=rec)
    t_last_ok = 1.9
    vx, _, src = run(arb, 2.0, ArbiterMode.DENSE, homing=FAILED, recorded_twist=rec)
    assert src == "autonomy"
    for i in range(1, 6):
        vx, _, src = run(arb, 2.0 + 0.1 * i, ArbiterMode.DENSE, recorded_twist=rec)
    assert vx == pytest.approx(0.3, abs=1e-4)  # feed-forward alone, homing term dropped
    s = arb.config.safety
    deadline = t_last_ok + s.dense_blind_s + s.stop_ramp_s
    n_checked = 0
    for i in range(25, 60):
        t = 0.1 * i
        vx, wz, src = run(arb, t, ArbiterMode.DENSE, homing=FAILED, recorded_twist=rec)
        if t >= deadline + 1e-9:  # ages are sums of time steps: allow float rounding
            assert (vx, wz, src) == (0.0, 0.0, "stop")
            n_checked += 1
        elif t < t_last_ok + s.dense_blind_s - 1e-9:
            assert vx == pytest.approx(0.3, abs=1e-4)
    assert n_checked > 5


def test_reverse_drives_the_negated_recorded_command() -> None:
    arb = Arbiter()
    for i in range(30):
        vx, _, _ = run(
            arb, 0.1 * i, ArbiterMode.REVERSE, homing=homing(), recorded_twist=twist(-0.2)
        )
    assert vx == pytest.approx(-0.2, abs=1e-4)


def test_stop_mode_ramps_to_zero() -> None:
    arb = Arbiter()
    for i in range(20):
        run(arb, 0.1 * i, ArbiterMode.SPARSE, homing=homing(0.4))
    vx0 = run(arb, 2.0, ArbiterMode.STOP)[0]
    assert vx0 > 0.3  # a ramp, not a jump
    assert run(arb, 2.0 + arb.config.safety.stop_ramp_s, ArbiterMode.STOP)[:2] == (0.0, 0.0)


def test_operator_overrides_at_once_and_times_out() -> None:
    arb = Arbiter()
    for i in range(20):
        run(arb, 0.1 * i, ArbiterMode.SPARSE, homing=homing(0.4))
    vx, wz, src = run(
        arb, 2.0, ArbiterMode.SPARSE, homing=homing(0.4), operator_twist=twist(-0.1, 0, 0.5)
    )
    assert (vx, wz, src) == (-0.1, 0.5, "operator")  # at once, no rate limit
    vx, wz, src = run(arb, 2.4, ArbiterMode.SPARSE, homing=homing(0.4))  # within the timeout
    assert (vx, wz, src) == (-0.1, 0.5, "operator")
    vx, wz, src = run(arb, 2.6, ArbiterMode.SPARSE, homing=homing(0.4))  # older than 0.5 s
    assert src == "autonomy"
    assert vx == pytest.approx(-0.1 + 0.5 * 0.2)  # autonomy resumes from the operator's command


def test_operator_is_clipped() -> None:
    arb = Arbiter()
    vx, wz, src = run(arb, 0.0, ArbiterMode.DENSE, operator_twist=twist(3.0, 1.0, -7.0))
    assert (vx, wz, src) == (0.5, -1.0, "operator")


def test_teach_without_operator_ramps_to_zero() -> None:
    arb = Arbiter()
    run(arb, 0.0, ArbiterMode.TEACH, operator_twist=twist(0.4))
    s = arb.config.safety
    vx, _, src = run(arb, s.operator_timeout_s + 0.1, ArbiterMode.TEACH)
    assert src == "stop"
    assert 0.0 < vx < 0.4
    assert run(arb, s.operator_timeout_s + s.stop_ramp_s, ArbiterMode.TEACH)[:2] == (0.0, 0.0)


def test_nan_inputs_are_no_input_with_a_note() -> None:
    arb = Arbiter()
    run(arb, 0.0, ArbiterMode.SPARSE, homing=homing(0.4))
    out = arb.step(
        ArbiterInput(
            0.1, ArbiterMode.SPARSE, homing=homing(math.nan), operator_twist=np.full(6, math.inf)
        )
    )
    assert out.source == "autonomy"
    stages = [stage for stage, _ in out.notes]
    assert stages.count("input") == 2
    assert np.all(np.isfinite(out.twist_robot))


def test_backwards_stamp_is_no_integration_step() -> None:
    arb = Arbiter()
    for i in range(5):
        run(arb, 0.1 * i, ArbiterMode.SPARSE, homing=homing(0.4))
    vx_before = run(arb, 0.5, ArbiterMode.SPARSE, homing=homing(0.4))[0]
    out = arb.step(ArbiterInput(0.3, ArbiterMode.SPARSE, homing=homing(0.4)))
    assert out.twist_robot[0] == vx_before
    assert any(stage == "clock" and "back" in reason for stage, reason in out.notes)


def test_stalled_clock_stops_autonomy() -> None:
    cfg = ArbiterConfig(safety=replace(SafetyConfig(), max_stalled_ticks=3))
    arb = Arbiter(cfg)
    for i in range(10):
        run(arb, 0.1 * i, ArbiterMode.SPARSE, homing=homing(0.4))
    for _ in range(2):
        assert run(arb, 0.9, ArbiterMode.SPARSE, homing=homing(0.4))[0] > 0
    assert run(arb, 0.9, ArbiterMode.SPARSE, homing=homing(0.4))[:2] == (0.0, 0.0)


def test_outputs_are_read_only() -> None:
    out = Arbiter().step(ArbiterInput(0.0, ArbiterMode.STOP))
    assert not out.twist_robot.flags.writeable
    assert not out.actuators.flags.writeable
