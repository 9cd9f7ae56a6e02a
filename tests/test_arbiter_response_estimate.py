"""The boat's response identified online (``core/arbiter/response_estimate.py``) and the boat law
scheduled on it, in closed loop against the simulated boat's ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from boat_world import heavy_boat, run
from snapnav.core.arbiter.boat_tracking import boat_timing
from snapnav.core.arbiter.config import BoatControlConfig
from snapnav.core.arbiter.response_estimate import ResponseEstimate
from snapnav.errors import ConfigError
from snapnav.sim.dynamics import Water


def drive(
    tau_s: float,
    seconds: float = 80.0,
    gain: float = 1.0,
    lag_s: float = 0.0,
    bias: float = 0.0,
    noise: float = 0.005,
    command: str = "square",
    seed: int = 0,
) -> ResponseEstimate:
    """A first-order channel (time constant τ, steady-state gain K, an optional first-order lag
    before it, a constant disturbance) at 10 Hz, its error against a path that turns on its own,
    measured with noise."""
    rng = np.random.default_rng(seed)
    est = ResponseEstimate()
    r = lagged = error = 0.0
    dt = 0.1
    for k in range(int(seconds / dt)):
        t = k * dt
        if command == "square":
            c = 0.2 if (k // 70) % 2 else -0.2
        elif command == "constant":
            c = 0.2
        else:
            c = 0.15 * math.sin(2 * math.pi * t / 17.0) + 0.03 * rng.normal()
        path = 0.05 * math.sin(2 * math.pi * t / 31.0)
        lagged += (c - lagged) * (-math.expm1(-dt / lag_s) if lag_s > 0 else 1.0)
        r += (gain * lagged - r) * -math.expm1(-dt / tau_s)
        error += (r + bias - path) * dt
        est.update(c, path, dt, error + noise * rng.normal(), t + dt)
    return est


@pytest.mark.parametrize("tau_s", [0.5, 2.0, 8.0])
@pytest.mark.parametrize("command", ["square", "random"])
def test_the_time_constant_of_a_first_order_response_is_found(tau_s: float, command: str) -> None:
    est = drive(tau_s, command=command)
    assert est.value == pytest.approx(tau_s, rel=0.2)


def test_a_constant_disturbance_and_a_lower_gain_do_not_move_the_estimate() -> None:
    # the wind's yaw moment turns every model alike; a boat turning at half the commanded rate
    # is a gain, not a slower response (a slower loop would be the wrong remedy)
    est = drive(2.0, bias=0.03, gain=0.5)
    assert est.value == pytest.approx(2.0, rel=0.2)
    i = int(np.argmin(est.variances()))
    assert est.gains()[i] == pytest.approx(0.5, rel=0.2)


def test_a_lag_before_the_response_never_reads_as_a_faster_one() -> None:
    # a first-order model of a lagged response: slower (here the grid's slowest, 16 s, with a
    # higher gain), never faster — the loop is then scheduled cautiously
    assert drive(8.0, lag_s=1.0).value >= drive(8.0).value


def test_without_excitation_nothing_is_claimed() -> None:
    # a constant command tells every τ the same story once the start has passed
    est = ResponseEstimate(min_data_s=4.0)
    for k in range(400):
        t = 0.1 * k
        est.update(0.2, 0.2, 0.1, 0.0, t)  # the boat turns with the path: the error stays 0
    assert math.isnan(est.value)


def test_a_response_that_moves_against_the_command_is_not_a_time_constant() -> None:
    est = drive(2.0, gain=-1.0)
    assert math.isnan(est.value)


def test_the_estimate_moves_at_most_a_doubling_per_doubling_time() -> None:
    est = drive(0.5, seconds=40.0)
    before = est.value
    # the same channel now 8× slower: the estimate follows, but not at once
    r, error, dt, t0 = 0.0, 0.0, 0.1, 40.0
    history = []
    for k in range(200):
        c = 0.2 if (k // 70) % 2 else -0.2
        r += (c - r) * -math.expm1(-dt / 4.0)
        error += r * dt
        est.update(c, 0.0, dt, error, t0 + (k + 1) * dt)
        history.append(est.value)
    ratios = np.exp(np.abs(np.diff(np.log([before, *history]))))
    assert ratios.max() <= 2.0 ** (dt / est.doubling_s) + 1e-9
    assert est.value > 2.0 * before


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=True, allow_infinity=True, width=32),
            st.floats(allow_nan=True, allow_infinity=True, width=32),
            st.one_of(st.floats(min_value=-1.0, max_value=1.0), st.just(math.nan)),
            st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True, width=32)),
        ),
        max_size=120,
    )
)
def test_any_input_leaves_the_estimate_nan_or_within_the_candidates(rows: list) -> None:
    est = ResponseEstimate(min_data_s=0.5, window_s=0.3, memory_s=1.0)
    for k, (c, p, dt, e) in enumerate(rows):
        est.update(c, p, dt, e, 0.1 * k)
        v = est.value
        assert math.isnan(v) or 0.25 <= v <= 16.0


def test_restarting_the_window_ignores_a_jump_of_the_error() -> None:
    est = drive(2.0, seconds=60.0)
    learnt = est.value
    est.restart_window()
    est.update(0.2, 0.0, 0.1, 5.0, 60.1)  # a new target node: the error jumps
    for k in range(40):
        est.update(0.2, 0.0, 0.1, 5.0 + 0.02 * k, 60.2 + 0.1 * k)
    assert est.value == pytest.approx(learnt, rel=0.5)


def test_the_timing_uses_the_slower_of_configured_and_measured_within_the_bound() -> None:
    cfg = BoatControlConfig()
    base = boat_timing(0.1, cfg)
    assert boat_timing(0.1, cfg, yaw_response_s=0.2).heading_s == base.heading_s
    slow = boat_timing(0.1, cfg, yaw_response_s=6.0)
    assert slow.heading_s == pytest.approx(2.0 * (0.1 + 6.0 + 0.1))
    assert slow.along_s == base.along_s  # the along-track loop keeps the configured response
    capped = boat_timing(0.1, cfg, yaw_response_s=100.0)
    assert capped.heading_s == pytest.approx(2.0 * (0.1 + cfg.max_response_s + 0.1))
    with pytest.raises(ConfigError):
        BoatControlConfig(measure_response="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        BoatControlConfig(max_response_boost=-1.0)


MEASURED = BoatControlConfig(measure_response=True)
CONFIGURED = BoatControlConfig(measure_response=False)  # response_s trusted


def test_the_response_is_measured_by_default() -> None:
    assert BoatControlConfig().measure_response is True
    assert BoatControlConfig() == MEASURED


def test_a_slow_boat_holds_its_heading_when_its_response_is_measured() -> None:
    """Masses × 2, drag × 0.5, thrusts lagging 1 s, commanded through the twist only: scheduled
    on the configured 0.5 s response (``measure_response=False``) its heading swings ever
    wider; with its response measured (the default) it returns from 1 m beside the path and
    stays there."""
    t_end = 150.0
    rows, arb, _ = run(Water.calm(), 1.0, t_end, heavy_boat(), thrusts=False, config=MEASURED)
    t, y, yaw = rows[:, 0], rows[:, 2], rows[:, 3]
    late = t > 100.0
    assert np.abs(y[late]).max() < 0.5
    assert np.degrees(np.abs(yaw[late])).max() < 5.0
    assert arb.response_s[0] > 4.0  # its yaw responds in ≈ 8 s + the 1 s lag
    # its speed lags too (measured 9.2 s): the feed-forward's speed is to be taken that much
    # ahead, less the configured response, within max_response_s
    surge = arb.response_s[1]
    assert surge > 4 * MEASURED.response_s
    want = min(surge, MEASURED.max_response_s) - MEASURED.response_s
    assert arb.surge_lead_s == pytest.approx(want)
    rows, plain_arb, _ = run(
        Water.calm(), 1.0, t_end, heavy_boat(), thrusts=False, config=CONFIGURED
    )
    assert plain_arb.surge_lead_s > 1.0  # the lead is on without it too (measured 3.7 s)
    no_lead = BoatControlConfig(surge_lead=False)
    _, off_arb, _ = run(Water.calm(), 1.0, 20.0, heavy_boat(), thrusts=False, config=no_lead)
    assert off_arb.surge_lead_s == 0.0
    assert np.degrees(np.abs(rows[rows[:, 0] > 100.0, 3])).max() > 30.0  # measured 152°


def test_the_nominal_boat_is_not_compensated_and_keeps_its_tuning() -> None:
    rows, arb, _ = run(Water.calm(), 1.0, 150.0, config=MEASURED)
    tau = arb.response_s[0]
    assert math.isnan(tau) or tau < 4 * MEASURED.response_s  # not slow: nothing changes
    assert arb.surge_lead_s == 0.0  # its speed responds in ≈ 1.1 s: no lead either
    plain, _, _ = run(Water.calm(), 1.0, 150.0, config=CONFIGURED)
    np.testing.assert_allclose(rows, plain)


def test_a_bow_turned_by_gusts_is_not_taken_for_a_slow_boat() -> None:
    """The nominal boat in 3 m/s of gusting cross wind (the case of ``bench/boat_response.py``
    that went wrong: seed 1): the wind turns the bow more than the commands do, and the yaw
    models fit a 16 s response beside a surge that responds in 0.8 s. Believed, that drove the
    boat 8 m off its line (settled RMS 8.0 m); the yaw is believed at most ``YAW_PER_SURGE`` ×
    the surge, so the boat holds its line as with ``measure_response`` off."""
    from snapnav.core.arbiter.arbiter import YAW_PER_SURGE
    from snapnav.sim.dynamics import BoatPhysics

    rng = np.random.default_rng(1001)
    d = -math.pi / 2 + float(rng.uniform(-1.0, 1.0)) * math.pi / 6
    gusts = Water(wind_mps=(3.0 * math.cos(d), 3.0 * math.sin(d)), gust_sigma=0.2, gust_tau_s=3.0)
    kw = {"physics": BoatPhysics(seed=11), "noise": 0.01, "seed": 1}
    rows, arb, _ = run(gusts, 0.0, 150.0, config=MEASURED, **kw)  # type: ignore[arg-type]
    yaw_s, surge_s = arb.response_s
    assert yaw_s > 4 * MEASURED.response_s  # the models were fooled …
    assert yaw_s > YAW_PER_SURGE * surge_s  # … far beyond the surge's response
    plain, _, _ = run(gusts, 0.0, 150.0, config=CONFIGURED, **kw)  # type: ignore[arg-type]
    late = rows[:, 0] > 100.0
    rms, rms_plain = (float(np.sqrt(np.mean(r[late, 2] ** 2))) for r in (rows, plain))
    assert rms < rms_plain + 0.05  # … and the boat holds its line as with it off
