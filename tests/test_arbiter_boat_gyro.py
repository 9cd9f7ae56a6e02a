"""The boat's yaw-rate loop on a gyro (``BoatStage.observe_yaw_rate``, ``Frame.yaw_rate_radps``)
in closed loop with the simulated catamaran (true dynamics, not the arbiter's model), measured
from the true pose; and what the loop must never do with bad or missing rates."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from boat_world import heavy_boat, run
from snapnav.core.arbiter import BoatStage
from snapnav.core.camera import kinect_camera
from snapnav.core.frame import Frame
from snapnav.errors import InputError
from snapnav.sim.dynamics import BoatPhysics, Water
from snapnav.sim.sensors import Gyro, RGBDSensor, SensorConfig

GYRO = math.radians(0.5)  # σ of the simulated gyro's noise a tick (rad/s)


def _rms(rows: np.ndarray) -> float:
    return float(np.sqrt(np.mean(rows[:, 2] ** 2)))


@pytest.mark.parametrize("thrusts", [True, False], ids=["thrusts", "cmd_vel"])
def test_a_gyro_turns_the_bow_into_a_strong_cross_wind_in_time(thrusts: bool) -> None:
    """3 m/s of gusting cross wind with its waves, 60 s from the path, three gust seeds. The
    simulated catamaran turns at about an eighth of the rate the default model's thrusts are
    computed for (its yaw drag is four times the model's, and the wind's moment turns it
    downwind): without a gyro it drifts 1.5 m before its bow is into the wind."""
    for seed in (1, 2, 3):
        kw = {"physics": BoatPhysics(seed=seed), "thrusts": thrusts, "noise": 0.01, "seed": seed}
        plain, _, _ = run(Water.windy(3.0), 0.0, 60.0, **kw)  # type: ignore[arg-type]
        gyro, arb, _ = run(Water.windy(3.0), 0.0, 60.0, gyro_sigma=GYRO, **kw)  # type: ignore[arg-type]
        # measured: thrusts 0.32 / 0.32 / 0.38 m against 0.56 / 0.40 / 0.81 m;
        # cmd_vel 0.26 / 0.27 / 0.38 m against 0.33 / 0.29 / 0.49 m
        assert _rms(gyro) < 0.42
        assert _rms(gyro) < 0.95 * _rms(plain)
        assert np.abs(gyro[:, 2]).max() < 1.0
        assert isinstance(arb.robot, BoatStage)
        assert arb.robot.yaw_moment_integral_nm > 0.0  # it learnt the moment the model lacks


@pytest.mark.parametrize("start_y", [-1.0, 1.0])
def test_with_a_gyro_the_boat_comes_back_from_beside_the_path_without_overshooting(
    start_y: float,
) -> None:
    """Calm water, 1 m beside the path: the late yaw response that made the boat overshoot to
    the other side by 0.38–0.39 m (and still 0.21–0.22 m off after 50 s) is mostly gone."""
    plain, _, _ = run(Water.calm(), start_y, 60.0, noise=0.01)
    gyro, _, _ = run(Water.calm(), start_y, 60.0, noise=0.01, gyro_sigma=GYRO)
    late = gyro[:, 0] > 50.0
    assert np.abs(gyro[late, 2]).max() < 0.06  # measured 0.03 (0.22 without)
    assert np.abs(gyro[late, 2]).max() < 0.5 * np.abs(plain[late, 2]).max()
    overshoot = -gyro[:, 2] * math.copysign(1.0, start_y)
    assert overshoot.max() < 0.2  # measured 0.14
    assert overshoot.max() < 0.5 * (-plain[:, 2] * math.copysign(1.0, start_y)).max()


def test_a_heavy_lagging_boat_with_a_gyro_still_returns_to_its_line() -> None:
    """Masses × 2, drag × 0.5, thrusts lagging 1 s, commanded through the twist: the integral
    (time constant 2 s) stays slower than the lag (measured late max 0.19 m, 0.25 without)."""
    for start_y in (-1.0, 1.0):
        rows, _, _ = run(Water.calm(), start_y, 60.0, heavy_boat(), thrusts=False, noise=0.01,
                         gyro_sigma=GYRO)  # fmt: skip
        late = rows[:, 0] > 50.0
        assert np.abs(rows[late, 2]).max() < 0.3
        assert _rms(rows) < 0.55  # measured 0.40 (0.46 without)


def test_a_stop_clears_the_integral_and_a_missing_rate_holds_it() -> None:
    st_ = BoatStage()
    for _ in range(30):  # the boat is asked to turn and does not: the integral grows
        st_.observe_yaw_rate(0.0)
        st_.command(0.3, 0.3, 0.1)
    learnt = st_.yaw_moment_integral_nm
    assert learnt > 0.0
    for bad in (None, math.nan, math.inf):  # no usable rate: held, the model's estimate used
        st_.observe_yaw_rate(bad)
        st_.command(0.3, 0.3, 0.1)
        assert st_.yaw_moment_integral_nm == learnt
    st_.observe_yaw_rate(0.0)
    rc = st_.command(0.0, 0.0, 0.1)  # a stop: never hold a rate on the integral's behalf
    assert st_.yaw_moment_integral_nm == 0.0
    assert np.all(np.isfinite(rc.actuators))
    st_.observe_yaw_rate(0.0)
    st_.reset()
    assert st_.yaw_moment_integral_nm == 0.0


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-2.0, 2.0),  # vx
            st.floats(-3.0, 3.0),  # ωz
            st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True)),  # gyro
            st.floats(0.0, 1.0),  # dt
        ),
        min_size=1,
        max_size=60,
    )
)
def test_any_gyro_reading_gives_finite_thrusts_within_limits(
    ticks: list[tuple[float, float, float | None, float]],
) -> None:
    st_ = BoatStage()
    m = st_.model
    most = (m.max_thrust_n + m.max_reverse_thrust_n) * m.thruster_separation_m / 2.0
    for vx, wz, rate, dt in ticks:
        st_.observe_yaw_rate(rate)
        rc = st_.command(vx, wz, dt)
        assert np.all(np.isfinite(rc.actuators))
        assert np.all(rc.actuators <= m.max_thrust_n + 1e-9)
        assert np.all(rc.actuators >= -m.max_reverse_thrust_n - 1e-9)
        assert abs(st_.yaw_moment_integral_nm) <= most + 1e-9


def test_a_frame_takes_a_real_yaw_rate_or_none() -> None:
    img = np.zeros((4, 4), np.uint8)
    assert Frame(img, 0.0, yaw_rate_radps=0.25).yaw_rate_radps == 0.25
    assert Frame(img, 0.0, yaw_rate_radps=np.float32(0.5)).yaw_rate_radps == 0.5
    assert Frame(img, 0.0, yaw_rate_radps=math.nan).yaw_rate_radps is None
    assert Frame(img, 0.0).yaw_rate_radps is None
    for bad in ("0.1", True, [0.1]):
        with pytest.raises(InputError, match="yaw_rate_radps"):
            Frame(img, 0.0, yaw_rate_radps=bad)  # type: ignore[arg-type]


def test_the_simulated_gyro_is_off_by_default_and_near_the_true_rate_when_on() -> None:
    cam = kinect_camera()
    rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
    z = np.full(rgb.shape[:2], 2.0, np.float32)
    off = RGBDSensor(cam, SensorConfig())
    assert off.measure(rgb, z, 0.0, yaw_rate=0.3).yaw_rate_radps is None
    on = RGBDSensor(cam, SensorConfig(gyro=Gyro(enabled=True)))
    on.reset()
    rates = [on.measure(rgb, z, 0.1 * k, yaw_rate=0.3).yaw_rate_radps for k in range(50)]
    assert all(r is not None for r in rates)
    err = np.array(rates, dtype=np.float64) - 0.3
    assert abs(err.mean()) < math.radians(1.0)  # the bias: σ 0.2°/s
    assert 0.2 * GYRO < err.std() < 2.0 * GYRO
    with pytest.raises(InputError, match=r"Gyro\.sigma_radps"):
        Gyro(sigma_radps=-1.0)


def test_the_navigator_hands_the_gyro_to_the_boat_stage_while_teaching() -> None:
    """With ``arbiter.boat.gyro`` a boat taught with a gyro turns at the rates it records: the
    stage's integral learns while teaching, from the frame's rate or the argument's (a
    :class:`View` has none). Without it (the default) the rate is not used."""
    from snapnav import MapMetadata, TaughtPath
    from snapnav.core.navigator import Navigator, NavigatorConfig
    from snapnav.sim.scenarios import half_resolution

    cam = half_resolution(half_resolution(kinect_camera()))  # 160×120: the images do not matter
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (cam.height, cam.width), dtype=np.uint8)
    base = NavigatorConfig(robot="boat")
    on = dataclasses.replace(base.arbiter, boat=dataclasses.replace(base.arbiter.boat, gyro=True))
    nav = Navigator(cam, dataclasses.replace(base, arbiter=on))
    stage = nav.arbiter.robot
    assert isinstance(stage, BoatStage)
    nav.start_teach(TaughtPath(MapMetadata(camera=cam, variant="dense")), 0.0)
    turn = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.2])
    for k in range(5):  # the operator asks for 0.2 rad/s; the gyro says the boat does not turn
        nav.teach_step(Frame(image, 0.1 * (k + 1), yaw_rate_radps=0.0), turn)
    assert stage.yaw_moment_integral_nm > 0.0
    learnt = stage.yaw_moment_integral_nm
    nav.teach_step(Frame(image, 0.6), turn, yaw_rate_radps=0.2)  # the argument's rate: on target
    assert stage.yaw_moment_integral_nm == pytest.approx(learnt)
    with pytest.raises(InputError, match="yaw_rate_radps"):
        nav.teach_step(Frame(image, 0.7), turn, yaw_rate_radps="fast")  # type: ignore[arg-type]
    off = Navigator(cam, base)  # the default: the rate is not used
    off.start_teach(TaughtPath(MapMetadata(camera=cam, variant="dense")), 0.0)
    for k in range(5):
        off.teach_step(Frame(image, 0.1 * (k + 1), yaw_rate_radps=0.0), turn)
    assert isinstance(off.arbiter.robot, BoatStage)
    assert off.arbiter.robot.yaw_moment_integral_nm == 0.0


def test_a_bad_yaw_rate_into_the_arbiter_is_a_clear_error_and_a_nan_one_is_none() -> None:
    from snapnav.core.arbiter import ArbiterInput, ArbiterMode

    assert ArbiterInput(0.0, ArbiterMode.STOP, yaw_rate_radps=math.nan).yaw_rate_radps is None
    assert ArbiterInput(0.0, ArbiterMode.STOP, yaw_rate_radps=np.float64(0.1)).yaw_rate_radps == 0.1
    for bad in ("0.1", True, np.zeros(2)):
        with pytest.raises(InputError, match=r"ArbiterInput\.yaw_rate_radps"):
            ArbiterInput(0.0, ArbiterMode.STOP, yaw_rate_radps=bad)  # type: ignore[arg-type]
