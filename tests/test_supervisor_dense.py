"""Dense repeat (thesis 5.2.2): playback with the recorded stamps, lag pause and resume, end.

Most tests here exercise the thesis's hold-and-resume playback (``playback="pause"``); the ones
at the end the default playback rate that homing slows down smoothly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.supervisor import (
    DenseConfig,
    Drive,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
    SupervisorStep,
    Trigger,
)
from synthetic_world import homing_fail, homing_ok, scripted_path

T0 = 100.0  # playback starts here; frames come half a period after each node's time
FWD = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0)


def start(n: int = 30, playback: str = "pause", **dense: float) -> Supervisor:
    config = DenseConfig(playback=playback, **dense)  # type: ignore[arg-type]
    sup = Supervisor("dense", SupervisorConfig(dense=config))
    sup.start_repeat(T0, scripted_path(n, 0.1, FWD), localize=False)
    sup.update(T0, homing_ok(0.01))  # the playback clock starts at the first tick
    return sup


def tick(
    sup: Supervisor, t: float, m: float = 0.01, twist: tuple[float, ...] | None = None
) -> SupervisorStep:
    target = sup.target(t)
    step = sup.update(t, homing_ok(m, twist))
    assert target is None or target.index == step.node_index or step.node_index is None
    return step


def frame(k: int) -> float:
    return T0 + 0.1 * k + 0.05


def test_start_without_localization_is_repeating_at_node_zero() -> None:
    sup = Supervisor("dense")
    events = sup.start_repeat(0.0, scripted_path(5), localize=False)
    assert sup.state is SupervisorState.REPEATING
    assert events[0].trigger is Trigger.START_REPEAT
    t = sup.target(0.01)
    assert t is not None
    assert t.index == 0
    assert t.from_map


def test_playback_advances_with_the_recorded_stamps() -> None:
    sup = start()
    indices = [tick(sup, frame(k)).node_index for k in range(10)]
    assert indices == list(range(10))


def test_playback_follows_uneven_stamps_like_a_video() -> None:
    from snapnav import kinect_camera
    from snapnav.core.path import MapMetadata, TaughtPath
    from synthetic_world import tiny_view

    path = TaughtPath(MapMetadata(camera=kinect_camera()))
    for s in (0.0, 0.1, 0.5, 0.6):
        path.append(tiny_view(), s, FWD)
    sup = Supervisor("dense")
    sup.start_repeat(9.0, path, localize=False)
    assert tick(sup, 10.0).node_index == 0  # the clock starts at the first tick, not at the start
    seen = [tick(sup, 10.0 + t).node_index for t in (0.05, 0.15, 0.3, 0.45, 0.55, 0.65)]
    assert seen == [0, 1, 1, 1, 2, 3]


def test_recorded_command_is_the_feed_forward() -> None:
    path = scripted_path(5, 0.1, FWD)
    sup = Supervisor("dense")
    sup.start_repeat(T0, path, localize=False)
    tick(sup, T0)
    step = tick(sup, frame(2))
    assert step.drive is Drive.DENSE
    np.testing.assert_allclose(step.recorded_twist, FWD)


def test_lag_pauses_and_catching_up_resumes_with_the_clock_shifted() -> None:
    sup = start(pause_magnitude=0.25, resume_magnitude=0.15)
    for k in range(5):
        tick(sup, frame(k))
    step = tick(sup, frame(5), m=0.4)  # far behind, homing says "forward" like the command
    assert step.state is SupervisorState.PAUSED
    assert step.held
    assert step.events[0].trigger is Trigger.LAGGING
    np.testing.assert_allclose(step.recorded_twist, FWD)  # still driving node 5's command
    # held: the node stays while the robot catches up, also between the two thresholds
    for k, m in zip(
        range(6, 16), [0.4, 0.35, 0.3, 0.24, 0.2, 0.18, 0.16, 0.16, 0.16, 0.16], strict=False
    ):
        step = tick(sup, frame(k), m=m)
        assert step.state is SupervisorState.PAUSED
        assert step.node_index == 5
    step = tick(sup, frame(16), m=0.1)
    assert step.state is SupervisorState.REPEATING
    assert step.events[0].trigger is Trigger.CAUGHT_UP
    # paused from frame 5 to frame 16 (1.1 s): the video resumes at node 5, not at node 16
    assert tick(sup, frame(17)).node_index == 6


def test_a_large_magnitude_against_the_recorded_direction_does_not_pause() -> None:
    sup = start(pause_magnitude=0.25)
    tick(sup, frame(0))
    ahead = tick(sup, frame(1), m=0.5, twist=(-0.5, 0, 0, 0, 0, 0))  # robot ahead: go back
    assert ahead.state is SupervisorState.REPEATING
    beside = tick(sup, frame(2), m=0.5, twist=(0, 0.5, 0, 0, 0, 0))  # beside the path
    assert beside.state is SupervisorState.REPEATING
    behind = tick(sup, frame(3), m=0.5, twist=(0.4, 0.3, 0, 0, 0, 0))
    assert behind.state is SupervisorState.PAUSED


def test_a_small_magnitude_in_the_recorded_direction_does_not_pause() -> None:
    sup = start(pause_magnitude=0.25)
    step = tick(sup, frame(0), m=0.2, twist=(0.2, 0, 0, 0, 0, 0))
    assert step.state is SupervisorState.REPEATING


def test_a_failed_homing_has_no_direction_and_does_not_pause() -> None:
    sup = start()
    step = sup.update(frame(0), homing_fail())
    assert step.state is SupervisorState.REPEATING


def test_turning_in_place_lag_counts_the_weighted_yaw() -> None:
    path = scripted_path(10, 0.1, (0.0, 0, 0, 0, 0, 0.5))
    config = DenseConfig(pause_magnitude=0.25, playback="pause")
    sup = Supervisor("dense", SupervisorConfig(dense=config))
    sup.start_repeat(T0, path, localize=False)
    step = tick(sup, frame(0), m=0.4, twist=(0, 0, 0, 0, 0, 0.8))
    assert step.state is SupervisorState.PAUSED


def test_a_pause_that_never_catches_up_ends_lost() -> None:
    sup = start(pause_timeout_s=1.0)
    tick(sup, frame(0), m=0.5)
    assert sup.state is SupervisorState.PAUSED
    for k in range(1, 12):
        step = tick(sup, frame(k), m=0.5)
    assert step.state is SupervisorState.LOST
    assert step.events[-1].trigger is Trigger.PAUSE_TIMEOUT
    assert step.drive is Drive.STOP


def test_homing_failing_for_too_long_ends_lost() -> None:
    sup = Supervisor("dense", SupervisorConfig(lost_after_s=0.5))
    sup.start_repeat(T0, scripted_path(30), localize=False)
    for k in range(5):
        assert sup.update(frame(k), homing_fail()).state is SupervisorState.REPEATING
    tick(sup, frame(5))  # one good homing resets the timer
    states = [sup.update(frame(k), homing_fail()).state for k in range(6, 12)]
    assert states[:5] == [SupervisorState.REPEATING] * 5
    assert states[5] is SupervisorState.LOST
    assert "homing failed" in sup.log.last()[0].reason


def test_end_of_playback_homes_on_the_last_node_then_finishes() -> None:
    sup = start(n=5, finish_magnitude=0.05)
    for k in range(5):
        tick(sup, frame(k), m=0.2)
    step = tick(sup, frame(6), m=0.2)  # past the last stamp: settling, no feed-forward
    assert step.state is SupervisorState.REPEATING
    assert step.node_index == 4
    np.testing.assert_allclose(step.recorded_twist, 0.0)
    step = tick(sup, frame(7), m=0.03)
    assert step.state is SupervisorState.FINISHED
    assert step.events[0].trigger is Trigger.END_OF_PATH
    assert step.drive is Drive.STOP
    assert sup.target(frame(8)) is None


def test_a_finish_hold_needs_the_magnitude_low_for_that_long_not_a_pass() -> None:
    """``finish_hold_s``: a boat coasting past its last node is near it for a frame or two; the
    run finishes only once the magnitude has stayed below ``finish_magnitude`` that long."""
    sup = start(n=5, finish_magnitude=0.05, finish_hold_s=0.3, finish_timeout_s=5.0)
    for k in range(6):
        tick(sup, frame(k), m=0.2)
    # passing the node: one frame below, then above again (the default finishes on the first)
    assert tick(sup, frame(6), m=0.03).state is SupervisorState.REPEATING
    assert tick(sup, frame(7), m=0.2).state is SupervisorState.REPEATING
    states = [tick(sup, frame(k), m=0.03).state for k in range(8, 13)]
    assert states[:3] == [SupervisorState.REPEATING] * 3  # 0, 0.1 and 0.2 s below
    assert SupervisorState.FINISHED in states[3:]
    assert "for 0.3 s" in sup.log.last()[0].reason


def test_settling_on_the_last_node_times_out_into_finished() -> None:
    sup = start(n=3, finish_magnitude=0.01, finish_timeout_s=0.5)
    states = [tick(sup, frame(k), m=0.2).state for k in range(12)]
    assert states[-1] is SupervisorState.FINISHED
    assert "timed out" in sup.log.last()[0].reason


def test_node_changed_flags_each_new_node_once() -> None:
    sup = start()
    flags = [tick(sup, T0 + t).node_changed for t in (0.01, 0.05, 0.11, 0.15, 0.21)]
    assert flags == [False, False, True, False, True]  # node 0 was flagged by start()'s tick


@pytest.mark.parametrize("field", ["pause_magnitude", "finish_magnitude"])
def test_config_rejects_non_positive_thresholds(field: str) -> None:
    from snapnav.errors import ConfigError

    with pytest.raises(ConfigError):
        DenseConfig(**{field: 0.0})  # type: ignore[arg-type]


def test_resume_above_pause_is_rejected() -> None:
    from snapnav.errors import ConfigError

    with pytest.raises(ConfigError, match="resume"):
        DenseConfig(pause_magnitude=0.2, resume_magnitude=0.3)


def test_beside_the_path_is_not_behind_it_along_command_lag() -> None:
    """A diff-drive robot started beside the path keeps a large sideways magnitude that it cannot
    remove without driving on: the thesis's magnitude rule pauses it for good, the along-command
    lag (the default) does not pause it at all."""
    sideways = (0.1, 0.35, 0.0, 0.0, 0.0, 0.0)  # mostly "go left", a little "go forward"
    m = float(np.hypot(0.1, 0.35))
    thesis = start(pause_magnitude=0.25, resume_magnitude=0.15, lag_measure="magnitude",
                   pause_timeout_s=1.0)  # type: ignore[arg-type]  # fmt: skip
    default = start(pause_magnitude=0.25, resume_magnitude=0.15, pause_timeout_s=1.0)
    states_thesis, states_default = [], []
    for k in range(20):
        states_thesis.append(tick(thesis, frame(k), m=m, twist=sideways).state)
        states_default.append(tick(default, frame(k), m=m, twist=sideways).state)
    assert SupervisorState.PAUSED in states_thesis
    assert states_thesis[-1] is SupervisorState.LOST
    assert set(states_default) == {SupervisorState.REPEATING}


def test_along_command_lag_still_pauses_a_robot_behind() -> None:
    sup = start(pause_magnitude=0.25, resume_magnitude=0.15)
    behind = tick(sup, frame(0), m=0.5, twist=(0.45, 0.2, 0, 0, 0, 0))  # lag 0.45 > 0.25
    assert behind.state is SupervisorState.PAUSED
    # caught up along the path while a sideways error remains: resumes
    step = tick(sup, frame(1), m=0.3, twist=(0.05, 0.3, 0, 0, 0, 0))
    assert step.state is SupervisorState.REPEATING


def test_lag_measure_validated() -> None:
    from snapnav.errors import ConfigError

    with pytest.raises(ConfigError, match="lag_measure"):
        DenseConfig(lag_measure="sideways")  # type: ignore[arg-type]


# -- the playback rate (default) ---------------------------------------------------------------


def test_rate_playback_slows_smoothly_when_behind_and_scales_the_feed_forward() -> None:
    sup = start(playback="rate", rate_change_per_s=0.5)
    rates, fwd = [], []
    for k in range(10):
        step = tick(sup, frame(k), m=0.4, twist=(0.4, 0, 0, 0, 0, 0))  # 0.4 m behind its node
        rates.append(step.playback_rate)
        fwd.append(step.recorded_twist[0])
    assert step.state is SupervisorState.REPEATING  # no pause: the rate came down instead
    assert np.all(np.diff(rates[:6]) < 0.0)
    assert rates[-1] < 0.8
    assert np.all(np.abs(np.diff(rates)) <= 0.5 * 0.1 + 1e-9)  # rate limited, no step
    np.testing.assert_allclose(fwd, 0.3 * np.array(rates))


def test_rate_playback_inside_the_band_runs_at_the_taught_speed() -> None:
    sup = start(playback="rate")
    for k in range(20):
        step = tick(sup, frame(k), m=0.05, twist=(0.05, 0, 0, 0, 0, 0))
    assert step.playback_rate == 1.0
    assert step.node_index == 19  # the video runs on the clock


def test_rate_playback_reaches_zero_then_pauses_and_resumes() -> None:
    sup = start(playback="rate", rate_change_per_s=2.0, pause_timeout_s=5.0)
    states = [tick(sup, frame(k), m=1.0, twist=(1.0, 0, 0, 0, 0, 0)).state for k in range(10)]
    assert states[-1] is SupervisorState.PAUSED
    node = sup.target(frame(10))
    assert node is not None
    for k in range(10, 20):  # caught up: the rate rises again
        step = tick(sup, frame(k), m=0.01)
    assert step.state is SupervisorState.REPEATING
    assert step.playback_rate == 1.0
    assert any(e.trigger is Trigger.CAUGHT_UP for e in sup.log)


def test_rate_playback_passes_the_reference_lead() -> None:
    sup = start(playback="rate")
    step = tick(sup, frame(3))  # 0.05 s after node 3 became current, at 0.3 m/s
    assert step.node_index == 3
    assert step.reference_lead_m == pytest.approx(0.015)


def _ramp_path(n: int) -> object:
    """A dense path whose recorded speed rises 1 cm/s per node (node i: vx = 0.01·i), turning at
    0.1 rad/s throughout."""
    from snapnav import MapMetadata, TaughtPath
    from synthetic_world import kinect_camera, tiny_view

    path = TaughtPath(MapMetadata(camera=kinect_camera(), variant="dense"))
    for i in range(n):
        path.append(tiny_view(seed=i), 0.1 * i, (0.01 * i, 0.0, 0.0, 0.0, 0.0, 0.1))
    return path


@pytest.mark.parametrize("playback", ["pause", "rate"])
def test_a_surge_lead_takes_the_recorded_speed_that_far_ahead(playback: str) -> None:
    """set_surge_lead(L): the feed-forward's vx is the recorded speed L ahead on the path (0
    beyond its end), its yaw rate that of the node itself; L = 0, NaN or < 0 leaves the
    recorded command as it is."""
    n = 30
    sup = Supervisor("dense", SupervisorConfig(dense=DenseConfig(playback=playback)))  # type: ignore[arg-type]
    sup.start_repeat(T0, _ramp_path(n), localize=False)  # type: ignore[arg-type]
    sup.update(T0, homing_ok(0.01))
    seen: list[tuple[int, float, float, float]] = []
    for k in range(1, n - 1):
        lead = 0.5 if k % 2 else (math.nan, -1.0, 0.0)[k % 3]
        sup.set_surge_lead(lead)
        step = tick(sup, frame(k))
        if step.node_index is None or step.recorded_twist is None:
            continue
        seen.append((step.node_index, lead, *step.recorded_twist[[0, 5]]))
    assert len(seen) > 20
    for node, lead, vx, wz in seen:
        rate = wz / 0.1  # the playback rate scales the whole command (1 without the rate mode)
        assert rate == pytest.approx(1.0, abs=0.3)
        # the node whose time the playback reaches 0.5 s from now: 0.5·rate of path time ahead
        ahead = node + math.ceil(round(5.0 * rate, 9)) if lead == 0.5 else node
        want = 0.01 * ahead * rate if ahead < n else 0.0
        assert vx == pytest.approx(want, abs=1e-9)
    assert any(node + 5 >= n and lead == 0.5 for node, lead, _, _ in seen)  # past the end: 0
