"""The boat's dense law (core/arbiter/boat_tracking.py) in closed loop with the simulated
catamaran (true dynamics, not the arbiter's model) in steady cross wind and gusts, measured from
the true pose: the boat crabs into the wind, holds its line and never stops to wait."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from boat_world import V, heavy_boat, homing_from_truth, run
from snapnav.core.arbiter import Arbiter, ArbiterConfig, ArbiterInput, ArbiterMode, BoatStage
from snapnav.core.arbiter.boat_tracking import DriftEstimate, boat_timing, boat_track
from snapnav.core.arbiter.config import BoatControlConfig
from snapnav.core.arbiter.stages import Planar
from snapnav.core.arbiter.tracking import PathError, path_error
from snapnav.errors import ConfigError
from snapnav.sim.dynamics import BoatPhysics, BoatPlant, Water
from snapnav.sim.poses import Pose2D


def test_the_boat_crabs_into_a_cross_wind_and_holds_its_line() -> None:
    wind = Water(wind_mps=(0.0, -3.0), gust_sigma=0.2, gust_tau_s=3.0)  # blowing towards −y
    rows, arb, sent = run(wind, 0.0, 150.0)
    t, y, yaw = rows[:, 0], rows[:, 2], rows[:, 3]
    late = t > 100.0
    # the wind alone drifts the boat ≈ 0.1 m/s; the law holds it near the line …
    assert np.sqrt(np.mean(y[late] ** 2)) < 0.25
    assert np.abs(y).max() < 1.5
    # … by turning the bow into the wind (left, yaw > 0) and learning the drift (to the right)
    assert np.mean(yaw[late]) > math.radians(5.0)
    assert arb.drift_mps < -0.03
    # it never stopped to wait: past the start ramp at least the steerage speed
    cfg = BoatControlConfig()
    assert min(sent[50:]) >= cfg.min_steerage_mps - 1e-9


@pytest.mark.parametrize("start_y", [-1.0, 1.0])
def test_from_a_metre_beside_the_path_the_boat_returns_without_crossing_far(start_y: float) -> None:
    rows, _, _ = run(Water.calm(), start_y, 120.0)
    y = rows[:, 2]
    assert abs(y[-1]) < 0.1
    overshoot = -y * math.copysign(1.0, start_y)
    assert overshoot.max() < 0.35 * abs(start_y)  # measured 0.29: the integrals overshoot a little


def test_a_heavier_draggier_boat_commanded_by_twist_only_returns_to_its_line() -> None:
    """Masses × 2, drag × 0.5, thrusts lagging 1 s, its own steady-state inverse of the twist:
    with ``response_s`` set to its slower response (docs/boat.md) it converges from 1 m."""
    slow = BoatControlConfig(response_s=2.0)
    rows, _, _ = run(Water.calm(), 1.0, 150.0, heavy_boat(), thrusts=False, config=slow)
    y = rows[:, 2]
    assert np.abs(y[rows[:, 0] > 100.0]).max() < 0.3
    assert y.min() > -1.0  # bounded: measured overshoot 0.88 m (its yaw lags 8 s; docs/boat.md)


def test_with_a_trusted_heading_the_drift_observer_holds_the_line_in_strong_wind() -> None:
    """4.5 m/s of gusting cross wind, exact homing (heading included): the observer of
    ḋ = u·sin ψ + w learns the drift within T_o = 12·T_θ, where the integral alone takes
    T_y·T_I."""
    wind = Water(wind_mps=(0.0, -4.5), gust_sigma=0.2, gust_tau_s=3.0)
    rms = {}
    for option in ("on", "off"):
        cfg = BoatControlConfig(drift_observer=option, crab_speed=option)
        rows, _, _ = run(wind, 0.0, 120.0, config=cfg, noise=0.02)
        late = rows[:, 0] > 20.0
        rms[option] = float(np.sqrt(np.mean(rows[late, 2] ** 2)))
    assert rms["on"] < 0.6 * rms["off"]  # measured 1.32 against 2.43 m (1.18 with T_o = 2·T_θ,
    # 1.00 with drift_start="uncertain")


def test_an_uncertain_drift_start_crabs_into_wind_met_on_setting_off() -> None:
    """3 m/s of gusting cross wind from the first second, compass: ``drift_start="uncertain"``
    (a Kalman filter whose drift is unknown at the start) learns it within seconds; the
    default steady start lets the wind push the boat further off first."""
    wind = Water(wind_mps=(0.0, -3.0), gust_sigma=0.2, gust_tau_s=3.0)
    for seed in range(3):
        rms = {}
        for start in ("steady", "uncertain"):
            cfg = BoatControlConfig(drift_start=start)
            rows, _, _ = run(wind, 0.0, 60.0, config=cfg, noise=0.05, seed=seed, compass=True)
            y = rows[:, 2]
            rms[start] = float(np.sqrt(np.mean(y**2)))
            if start == "uncertain":
                assert np.abs(y).max() < 1.0  # measured 0.80–0.90 m (steady: 1.25–1.31 m)
        assert rms["uncertain"] < 0.7 * rms["steady"]  # measured 0.36–0.39 against 0.71–0.75 m


def test_the_uncertain_drift_start_does_not_take_a_mismodelled_speed_for_a_drift() -> None:
    """Calm water, started 1 m beside the path, compass, ``drift_start="uncertain"``: the boat
    model's speed through the water (0.47 m/s) is not the simulated boat's (0.33 m/s), so the
    fast-starting filter runs on the feed-forward speed, and the approach at 20–30° is not
    taken for a drift (on the model's speed its drift estimate reached 0.07 m/s)."""
    cfg = BoatControlConfig(drift_start="uncertain")
    for start in (1.0, -1.0):
        seen: list[float] = []
        run(Water.calm(), start, 40.0, config=cfg, noise=0.05, compass=True,
            on_step=lambda arb, seen=seen: seen.append(abs(arb._drift.observed)))  # fmt: skip
        assert max(seen) < 0.03  # measured 0.018 / 0.013 m/s


def test_auto_turns_the_observer_on_only_for_a_heading_from_a_sensor() -> None:
    for aided in (False, True):
        arb = Arbiter(ArbiterConfig(boat=BoatControlConfig()), BoatStage())
        recorded = np.array([V, 0.0, 0.0, 0.0, 0.0, 0.0])
        for k in range(30):
            pose = Pose2D(V * k * 0.1, -0.1 * k * 0.1, 0.05)  # drifting right, bow turned
            h = homing_from_truth(pose, V * k * 0.1)
            if aided:
                h = dataclasses.replace(h, sensor_yaw_rad=-pose.yaw)
            arb.step(ArbiterInput(0.1 * k, ArbiterMode.DENSE, h, recorded_twist=recorded))
        assert (arb._drift.observed != 0.0) is aided


def test_the_drift_estimate_is_bounded_and_held_when_too_slow() -> None:
    cfg = BoatControlConfig(drift_observer="on")
    timing = boat_timing(0.1, cfg)
    est = DriftEstimate()
    for _ in range(100_000):
        est.update(PathError(0.0, 5.0, 0.0), V, 0.1, timing, cfg)
    assert est.value == pytest.approx(V * math.tan(cfg.max_crab_rad))  # anti-windup
    held = est.value
    assert est.update(PathError(0.0, -5.0, 0.0), 0.01, 0.1, timing, cfg).startswith("drift")
    assert est.value == held


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from([0.0, 0.3, -3.0, 50.0, 1e12, math.nan, math.inf, -math.inf]),
            st.sampled_from([0.0, -0.5, 0.3, math.nan, math.inf]),
            st.sampled_from([0.3, 0.0, -0.2, 5.0, math.nan, math.inf]),
            st.sampled_from([0.1, 0.0, -1.0, 1e6, math.nan]),
        ),
        min_size=1,
        max_size=60,
    ),
    st.sampled_from(["steady", "uncertain"]),
)
def test_the_drift_estimate_stays_finite_and_bounded_on_any_input(
    ticks: list[tuple[float, float, float, float]], start: str
) -> None:
    cfg = BoatControlConfig(drift_observer="on", drift_start=start)  # type: ignore[arg-type]
    timing = boat_timing(0.1, cfg)
    est = DriftEstimate()
    for cross, heading, v, dt in ticks:
        est.update(PathError(0.0, cross, heading), v, dt, timing, cfg)
        assert math.isfinite(est.value)
        assert abs(est.value) <= 5.0 * math.tan(cfg.max_crab_rad) + 1e-12  # the crab bound


@pytest.mark.parametrize("thrusts", [False, True])
def test_a_boat_behind_a_played_back_braking_comes_on_to_the_end(thrusts: bool) -> None:
    """The taught run braked at the dock with reverse (recorded vx −0.05 m/s); a boat that fell
    1.5 m behind its playback gets that braking while still short of the end. The along-track
    correction must bring it on: the steerage floor used to turn the correction into the
    braking's reverse, and the boat stood 1.5 m short (``harbor:6:twist`` from 1 m right)."""
    end_x = 10.0
    arb = Arbiter(ArbiterConfig(boat=BoatControlConfig()), BoatStage())
    boat = BoatPlant(BoatPhysics(seed=3), Water.calm())
    boat.reset(Pose2D(end_x - 1.5, 0.0, 0.0))
    braking = np.array([-0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    xs, sent = [], []
    for k in range(300):  # 30 s of the braking played back at the end node
        pose = boat.pose
        h = homing_from_truth(pose, end_x)
        out = arb.step(ArbiterInput(0.1 * k, ArbiterMode.DENSE, h, recorded_twist=braking))
        assert np.all(np.isfinite(out.actuators))
        if thrusts:
            boat.step_thrust(float(out.actuators[0]), float(out.actuators[1]), 0.1)
        else:
            boat.step(out.twist_robot, 0.1)
        xs.append(pose.x)
        sent.append(float(out.setpoint[0]) if out.setpoint is not None else math.nan)
    assert sent[5] > 0.0  # forward, towards the end, not the braking's reverse
    assert abs(xs[-1] - end_x) < 0.3  # measured 0.07 / 0.09 m short; before the boat backed
    # off with the braking's reverse and ended 3.0 / 2.2 m short
    assert max(xs) < end_x + 0.5  # it does not overrun the end


def test_lag_changes_the_speed_not_whether_the_boat_moves() -> None:
    cfg = BoatControlConfig()
    timing = boat_timing(0.1, cfg)
    far_ahead = PathError(50.0, 0.0, 0.0)  # far ahead of the reference: slow down …
    cmd, _ = boat_track(Planar(0.2, 0.0, 0.0), far_ahead, 0.0, 0.0, timing, cfg)
    assert cmd.vx == pytest.approx(cfg.min_steerage_mps)  # … but keep steerage
    cmd, _ = boat_track(Planar(-0.2, 0.0, 0.0), PathError(-50.0, 0.0, 0.0), 0.0, 0.0, timing, cfg)
    assert cmd.vx == pytest.approx(-cfg.min_steerage_mps)  # backwards too
    cmd, _ = boat_track(Planar(0.0, 0.0, 0.0), None, 0.0, 0.0, timing, cfg)
    assert cmd == Planar(0.0, 0.0, 0.0)  # the recorded command stopped: so does the boat


def test_the_time_constants_follow_the_delay() -> None:
    cfg = BoatControlConfig(response_s=2.0)
    t = boat_timing(0.2, cfg)
    assert t.delay_s == pytest.approx(0.1 + 2.0 + 0.2)
    assert t.heading_s == pytest.approx(2 * t.delay_s)
    assert (t.cross_s, t.drift_s) == pytest.approx((4 * t.heading_s, 16 * t.heading_s))


def _settled_rms(rows: np.ndarray, after_s: float = 100.0) -> float:
    return float(np.sqrt(np.mean(rows[rows[:, 0] > after_s, 2] ** 2)))


def test_a_measured_yaw_gain_turns_a_boat_its_model_overrates_onto_its_crab_angle() -> None:
    """The simulated catamaran's yaw drag is four times the default ``BoatModel``'s: driven by
    the model's thrusts it turns at about a third of the commanded rate, and in 3 m/s of
    gusting cross wind its bow reaches the crab angle late. ``yaw_gain="measured"`` divides the
    yaw-rate command by the gain measured online (compass, 2 cm of homing noise, 3 seeds)."""
    wind = Water(wind_mps=(0.0, -3.0), gust_sigma=0.2, gust_tau_s=3.0)
    for seed in range(3):
        rms, settled, gains = {}, {}, []
        for option in ("model", "measured"):
            cfg = BoatControlConfig(yaw_gain=option)  # type: ignore[arg-type]
            rows, arb, _ = run(wind, 1.0, 150.0, BoatPhysics(seed=seed), config=cfg,
                               noise=0.02, seed=seed, compass=True)  # fmt: skip
            rms[option] = float(np.sqrt(np.mean(rows[:, 2] ** 2)))
            settled[option] = _settled_rms(rows)
            if option == "measured":
                gains.append(arb.yaw_gain)
        assert 0.25 <= gains[-1] < 0.9  # measured 0.25–0.26: the boat turns slower than modelled
        assert settled["measured"] < 0.7 * settled["model"]  # measured 0.17–0.19 vs 0.31–0.51 m
        assert rms["measured"] < 0.8 * rms["model"]  # measured 0.24–0.34 against 0.39–0.54 m


def test_a_measured_yaw_gain_leaves_calm_water_and_a_slow_boat_alone() -> None:
    """Calm water from 1 m beside the path: the boat with a measured gain converges at least
    as close (measured 0.6 against 3.7 cm settled). The heavy boat (masses × 2, drag × 0.5,
    thrusts lagging 1 s, twist only) responds slowly, not weakly: its surge response is
    measured slow and the gain is never applied (boosting its lag as a gain put it 10–28 m off
    its line in 3 m/s of wind)."""
    cfg = BoatControlConfig(yaw_gain="measured")
    rows, _, _ = run(Water.calm(), 1.0, 150.0, config=cfg, noise=0.02, compass=True)
    base, _, _ = run(Water.calm(), 1.0, 150.0, noise=0.02, compass=True)
    assert _settled_rms(rows) <= _settled_rms(base) + 0.005
    assert _settled_rms(rows) < 0.03
    wind = Water(wind_mps=(0.0, -3.0), gust_sigma=0.2, gust_tau_s=3.0)
    applied: list[float] = []
    heavy, arb, _ = run(wind, 0.0, 150.0, heavy_boat(), thrusts=False, config=cfg, noise=0.02,
                        compass=True, on_step=lambda a: applied.append(a.yaw_gain))  # fmt: skip
    plain, _, _ = run(wind, 0.0, 150.0, heavy_boat(), thrusts=False, noise=0.02, compass=True)
    assert max(applied) == 1.0 == min(applied)
    assert arb.response_s[1] > 2.0  # the surge measured slow
    np.testing.assert_allclose(heavy[:, 1:], plain[:, 1:], atol=1e-9)


def test_bad_boat_control_config_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="margin"):
        BoatControlConfig(margin=1.0)
    with pytest.raises(ConfigError, match="max_crab_rad"):
        BoatControlConfig(max_crab_rad=1.4)
    with pytest.raises(ConfigError, match="response_s"):
        BoatControlConfig(response_s=math.nan)
    with pytest.raises(ConfigError, match="drift_observer"):
        BoatControlConfig(drift_observer=True)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="crab_speed"):
        BoatControlConfig(crab_speed="fast")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="drift_start"):
        BoatControlConfig(drift_start="fast")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="yaw_gain"):
        BoatControlConfig(yaw_gain="on")  # type: ignore[arg-type]


def test_theta_first_never_takes_the_steerage_away() -> None:
    """A boat whose bow is far off and turning hard still moves at the steerage speed: theta
    first (thesis 6.1.3) would stop it, and a boat that stops to turn drifts, or never gets
    under way when it turns slowly."""
    arb = Arbiter(ArbiterConfig(), BoatStage())
    recorded = np.array([V, 0.0, 0.0, 0.0, 0.0, 0.0])
    far_off = homing_from_truth(Pose2D(0.0, 0.0, 1.2), 0.0)  # 69° off: |ωz| saturates
    sent = []
    for k in range(300):  # 30 s: the yaw bias adds its share to the turn
        out = arb.step(ArbiterInput(0.1 * k, ArbiterMode.DENSE, far_off, recorded_twist=recorded))
        sent.append((float(out.twist_robot[0]), float(out.twist_robot[5])))
    vx, wz = np.array(sent).T
    assert np.abs(wz[-10:]).min() > ArbiterConfig().theta_first.k6  # theta first would act …
    assert vx[-10:].min() >= BoatControlConfig().min_steerage_mps - 1e-9  # … but it moves


def _sparse_run(
    water: Water, n_nodes: int, seconds: float, config: BoatControlConfig | None = None
) -> tuple[np.ndarray, list[float]]:
    """Sparse nodes every 0.3 m along +x, the recorded speed V at each but the last (zero, as
    the supervisor sends with ``sparse.passing``); the next node once the true pose is past
    the current one (along ≥ 0, the supervisor's rule). Rows (t, x, y, yaw, node), sent vx."""
    arb = Arbiter(ArbiterConfig(boat=config or BoatControlConfig()), BoatStage())
    boat = BoatPlant(BoatPhysics(seed=3), water)
    boat.reset(Pose2D(0.0, 0.0, 0.0))
    node, rows, sent = 1, [], []
    for k in range(int(seconds / 0.1)):
        t, pose = 0.1 * k, boat.pose
        homing = homing_from_truth(pose, 0.3 * node)
        last = node == n_nodes - 1
        if not last and path_error(*homing.pose_error()).along_m >= 0.0:
            node += 1
            homing = homing_from_truth(pose, 0.3 * node)
        recorded = np.array([0.0 if node == n_nodes - 1 else V, 0, 0, 0, 0, 0], dtype=float)
        out = arb.step(ArbiterInput(t, ArbiterMode.SPARSE, homing, recorded_twist=recorded))
        assert np.all(np.isfinite(out.actuators))
        boat.step_thrust(float(out.actuators[0]), float(out.actuators[1]), 0.1)
        rows.append((t, pose.x, pose.y, pose.yaw, node))
        sent.append(float(out.twist_robot[0]))
    return np.array(rows), sent


def test_a_sparse_boat_drives_through_its_nodes_crabbing_into_the_wind() -> None:
    """``boat.sparse``: node by node with the boat law. In 3 m/s cross wind the boat passes
    every node at the steerage speed or more, holds its line and stops at the last node."""
    wind = Water(wind_mps=(0.0, -3.0), gust_sigma=0.2, gust_tau_s=3.0)
    rows, sent = _sparse_run(wind, 400, 160.0)
    t, _x, y, yaw, node = rows.T
    moving = (t > 5.0) & (node < 399)
    assert min(np.array(sent)[moving]) >= BoatControlConfig().min_steerage_mps - 1e-9
    late = moving & (t > 100.0)
    assert late.any()
    assert np.sqrt(np.mean(y[late] ** 2)) < 0.25
    assert np.mean(yaw[late]) > math.radians(5.0)  # … by turning the bow into the wind


def test_a_sparse_boat_stops_at_its_last_node() -> None:
    rows, sent = _sparse_run(Water.calm(), 20, 60.0)
    _t, x, y, _, node = rows.T
    assert node[-1] == 19
    assert abs(x[-1] - 0.3 * 19) < 0.1
    assert abs(y[-1]) < 0.05
    assert abs(sent[-1]) < 0.02  # homed onto it: at rest


def test_without_boat_sparse_a_sparse_boat_homes_the_thesis_way() -> None:
    """``boat.sparse = False``: the thesis's sparse homing (6.1), which ignores the recorded
    command: from behind a node the boat drives at the homing's speed, not the recorded one."""
    arb = Arbiter(ArbiterConfig(boat=BoatControlConfig(sparse=False)), BoatStage())
    homing = homing_from_truth(Pose2D(0.0, 0.0, 0.0), -0.3)  # the node behind
    recorded = np.array([V, 0.0, 0.0, 0.0, 0.0, 0.0])
    vx = [
        float(arb.step(ArbiterInput(0.1 * k, ArbiterMode.SPARSE, homing, recorded_twist=recorded))
              .twist_robot[0])
        for k in range(30)
    ]  # fmt: skip
    assert vx[-1] < 0.0  # backs towards it
    arb = Arbiter(ArbiterConfig(), BoatStage())
    vx = [
        float(arb.step(ArbiterInput(0.1 * k, ArbiterMode.SPARSE, homing, recorded_twist=recorded))
              .twist_robot[0])
        for k in range(30)
    ]  # fmt: skip
    assert vx[-1] >= BoatControlConfig().min_steerage_mps - 1e-9  # the boat law drives on
