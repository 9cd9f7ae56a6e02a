"""The Navigator façade: wiring, the boundary (bad stamps, bad images), teach stores, views."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import snapnav
from snapnav.core.features import FeatureConfig
from snapnav.core.frame import Frame
from snapnav.core.homing import HomingConfig
from snapnav.core.navigator import Navigator, NavigatorConfig, NavigatorStep
from snapnav.core.path import MapMetadata, Node, TaughtPath
from snapnav.core.supervisor import Drive, SupervisorState, Trigger
from snapnav.core.view import View
from snapnav.errors import ConfigError, InputError, StateError
from synthetic_world import PointWorld, Unicycle

CAM = snapnav.kinect_camera()
FWD = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0)


def taught_path(n: int = 30, variant: str = "dense") -> tuple[TaughtPath, PointWorld]:
    world = PointWorld(CAM)
    nav = Navigator(CAM, NavigatorConfig(variant=variant))  # type: ignore[arg-type]
    path = TaughtPath(MapMetadata(camera=CAM, variant=variant))  # type: ignore[arg-type]
    robot = Unicycle()
    nav.start_teach(path)
    for k in range(n):
        out = nav.teach_step(world.view(*robot.pose, stamp=0.1 * k), FWD)
        robot.move(out.command.twist_robot[0], out.command.twist_robot[5], 0.1)
    nav.stop_teach()
    return path, world


class CountingPath:
    """A PathLike that counts view reads (snapshot views must come from the map, once)."""

    def __init__(self, path: TaughtPath) -> None:
        self.inner = path
        self.reads: dict[int, int] = {}

    @property
    def metadata(self) -> MapMetadata:
        return self.inner.metadata

    def __len__(self) -> int:
        return len(self.inner)

    def node(self, index: int) -> Node:
        return self.inner.node(index)

    def view(self, index: int) -> View:
        self.reads[index] = self.reads.get(index, 0) + 1
        return self.inner.view(index)

    def command(self, index: int) -> Any:
        return self.inner.command(index)

    def stamp(self, index: int) -> float:
        return self.inner.stamp(index)


def textured(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (60, 80), dtype=np.uint8)
    return np.kron(small, np.ones((8, 8), dtype=np.uint8))


def test_dense_teach_stores_every_frame_with_the_command_sent() -> None:
    path, _ = taught_path(20)
    assert len(path) == 20
    np.testing.assert_allclose(path.command(5), FWD, atol=1e-9)
    assert path.stamp(19) == pytest.approx(1.9)


def test_teach_from_images_stores_views_and_thumbnails() -> None:
    nav = Navigator(CAM, NavigatorConfig(variant="dense", thumbnail_px=(40, 30)))
    path = TaughtPath(MapMetadata(camera=CAM))
    nav.start_teach(path)
    step = nav.teach_step(Frame(textured(0), 0.0), FWD)
    assert step.stored_node == 0
    assert step.drive is Drive.TEACH
    assert step.command.source == "operator"
    assert path.view(0).n > 10
    thumb = path.node(0).thumbnail
    assert thumb is not None
    assert thumb.shape == (30, 40)
    assert nav.stop_teach() == 1


def test_teach_into_a_pathmap(tmp_path: Any) -> None:
    from snapnav.io.pathmap import PathMap

    world = PointWorld(CAM)
    store = PathMap.create(tmp_path / "t.snapmap", MapMetadata(camera=CAM))
    nav = Navigator(CAM)
    nav.start_teach(store)
    for k in range(5):
        nav.teach_step(world.view(0.03 * k, 0.0, 0.0, stamp=0.1 * k), FWD)
    assert nav.stop_teach() == 5
    store.close()
    reopened = PathMap.open(tmp_path / "t.snapmap")
    assert len(reopened) == 5
    reopened.close()


def test_a_frame_with_a_repeated_or_earlier_stamp_gets_a_stop_command() -> None:
    path, world = taught_path()
    nav = Navigator(CAM)
    nav.start_repeat(path, localize=False)
    nav.step(world.view(0, 0, 0, stamp=10.0))
    moving = nav.step(world.view(0.01, 0, 0, stamp=10.1))
    assert moving.command.source == "autonomy"
    for stamp in (10.1, 10.05, math.nan):
        out = nav.step(world.view(0.02, 0, 0, stamp=stamp))
        assert not out.command.twist_robot.any()
        assert not out.command.actuators.any()
        assert out.command.source == "stop"
        assert out.events[0].trigger is Trigger.FRAME_REJECTED
        assert out.state is SupervisorState.REPEATING  # not a crash, not a transition
    out = nav.step(world.view(0.03, 0, 0, stamp=10.2))  # the next good frame goes on
    assert out.command.source == "autonomy"


def test_a_bad_image_is_a_failed_homing_tick_not_an_exception() -> None:
    path, world = taught_path()
    nav = Navigator(CAM, NavigatorConfig(variant="dense"))
    nav.start_repeat(path, localize=False)
    nav.step(world.view(0, 0, 0, stamp=1.0))
    bad = Frame(np.zeros((10, 10, 7), np.uint8), 1.1)  # 7 channels: describe rejects it
    out = nav.step(bad)
    assert out.homing is not None
    assert not out.homing.ok
    assert "image not usable" in out.homing.detail
    assert out.events[0].trigger is Trigger.DESCRIBE_FAILED
    assert np.all(np.isfinite(out.command.twist_robot))


def test_homing_lost_after_featureless_images_stops_the_run() -> None:
    nav = Navigator(CAM, NavigatorConfig(variant="sparse", thumbnail_px=None))
    path = TaughtPath(MapMetadata(camera=CAM, variant="sparse"))
    nav.start_teach(path)
    nav.teach_step(Frame(textured(0), 0.0), FWD)
    nav.stop_teach()
    nav.start_repeat(path, localize=False)
    out: NavigatorStep | None = None
    for k in range(40):
        out = nav.step(Frame(np.zeros((480, 640), np.uint8), 1.0 + 0.1 * k))  # lens cap on
        if out.state is SupervisorState.LOST:
            break
    assert out is not None
    assert out.state is SupervisorState.LOST
    assert "homing failed" in out.events[-1].reason
    assert out.command.source == "stop"


def test_snapshot_views_are_read_from_the_map_once() -> None:
    path, world = taught_path(30)
    counting = CountingPath(path)
    nav = Navigator(CAM)
    nav.start_repeat(counting, localize=True)
    robot = Unicycle()
    for k in range(25):
        out = nav.step(world.view(*robot.pose, stamp=0.1 * k))
        robot.move(out.command.twist_robot[0], out.command.twist_robot[5], 0.1)
    assert counting.reads
    assert max(counting.reads.values()) == 1


def test_localize_alone_changes_no_state() -> None:
    path, world = taught_path(30)
    nav = Navigator(CAM)
    result = nav.localize(world.view(0.3, 0.0, 0.0, stamp=0.0), path)
    assert result.ok
    assert result.index is not None
    assert abs(result.index - 10) <= 3  # 0.3 m at 0.3 m/s and 10 Hz
    assert nav.state is SupervisorState.IDLE
    assert not nav.localize(Frame(np.zeros((5, 5, 7), np.uint8), 0.0)).ok


def test_start_repeat_localizes_on_the_first_frame() -> None:
    path, world = taught_path(30)
    nav = Navigator(CAM)
    nav.start_repeat(path)
    out = nav.step(world.view(0.45, 0.0, 0.0, stamp=3.0))
    assert out.localization is not None
    assert out.state is SupervisorState.REPEATING
    assert out.node_index is not None
    assert abs(out.node_index - 15) <= 3
    assert out.events[0].trigger is Trigger.START_LOCALIZE
    assert out.command.source == "stop"  # the localization frame itself does not move


def test_boat_robot_sends_thrusts() -> None:
    path, world = taught_path(10)
    nav = Navigator(CAM, NavigatorConfig(robot="boat"))
    assert nav.robot.actuator_names == ("thrust_left_N", "thrust_right_N")
    nav.start_repeat(path, localize=False)
    out = nav.step(world.view(0, 0, 0, stamp=0.0))
    assert out.command.actuators.shape == (2,)


def test_wrong_calls_raise_state_errors() -> None:
    path, world = taught_path(5)
    nav = Navigator(CAM)
    with pytest.raises(StateError):
        nav.localize(world.view(0, 0, 0, stamp=0.0))  # no path yet
    nav.start_teach(TaughtPath(MapMetadata(camera=CAM)))
    with pytest.raises(StateError):
        nav.step(world.view(0, 0, 0, stamp=0.0))
    nav.stop()
    with pytest.raises(InputError):
        nav.start_repeat(TaughtPath(MapMetadata(camera=CAM)))
    with pytest.raises(InputError):
        nav.start_teach(object())  # type: ignore[arg-type]
    nav.start_repeat(path, localize=False)
    with pytest.raises(StateError):
        nav.start_repeat(path)
    with pytest.raises(InputError, match="stamp"):
        nav.step(world.view(0, 0, 0))  # a View without its stamp


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError):
        NavigatorConfig(variant="medium")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        NavigatorConfig(robot="tank")  # type: ignore[arg-type]


def test_repeating_a_path_taught_with_other_features_uses_the_paths_detector() -> None:
    """A map names its detector in every view; frames described with another one could never
    match it, so a navigator configured with another detector repeats the path with the path's
    (and warns) instead of driving on failed homings."""
    path = TaughtPath(MapMetadata(camera=CAM, variant="dense", feature_type="brisk"))
    teach_cfg = HomingConfig(features=FeatureConfig(type="brisk"))
    teacher = Navigator(CAM, NavigatorConfig(variant="dense", homing=teach_cfg))
    teacher.start_teach(path)
    for k in range(3):
        teacher.teach_step(Frame(np.roll(textured(), 4 * k, axis=1), 0.1 * k), FWD)
    teacher.stop_teach()
    assert path.view(0).feature_type == "brisk"
    homing = HomingConfig(features=FeatureConfig(type="orb_upright"))
    nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=homing))
    with pytest.warns(UserWarning, match=r"taught with 'brisk' features.*'orb_upright'"):
        nav.start_repeat(path, localize=False)
    assert nav.homing.config.features.type == "brisk"
    step = nav.step(Frame(np.roll(textured(), 4, axis=1), 1.0))
    assert step.homing is not None
    assert step.homing.ok


@pytest.mark.parametrize("hz", [30.0, 10.0])
def test_the_beliefs_homings_are_spread_over_the_frames_of_a_fast_camera(hz: float) -> None:
    """Each observation of the belief homes the frame to about nine nodes. At 30 Hz a frame
    does at most two of them (``track_homings_per_s`` = 60), at 10 Hz three
    (``track_homings_per_frame``), so no frame's step grows by the whole observation. The
    belief still gets every node's score, in one update, and the repeat (closed loop) stays on
    the path."""
    path, world = taught_path(60)
    nav = Navigator(CAM)
    counts: list[int] = []
    observed: list[int] = []
    home, observe = nav.homing.home, nav.supervisor.observe

    def counting_home(*args: Any, **kwargs: Any) -> Any:
        counts[-1] += 1
        return home(*args, **kwargs)

    def recording_observe(stamp: float, nodes: Any, *rest: Any, **kwargs: Any) -> None:
        observed.append(len(nodes))
        observe(stamp, nodes, *rest, **kwargs)

    nav.start_repeat(path)
    nav.homing.home = counting_home  # type: ignore[method-assign]
    nav.supervisor.observe = recording_observe  # type: ignore[method-assign]
    robot = Unicycle(y=0.03)
    for k in range(int(4.0 * hz)):
        counts.append(0)
        out = nav.step(world.view(*robot.pose, stamp=10.0 + k / hz))
        if out.localization is not None:
            counts[-1] = 0  # a localization homes to every node: not the tracking's share
        if k > 0 and out.state is SupervisorState.REPEATING:
            robot.move(out.command.twist_robot[0], out.command.twist_robot[5], 1.0 / hz)
    assert len(observed) >= 5
    assert min(observed) >= 4  # the tracked nodes around the modes, all scored together
    share = 2 if hz > 20.0 else 3  # min(3, ⌊60/s · Δt⌋)
    assert max(counts) <= 1 + share + 1  # the target homing, the share, at most one more
    assert max(counts) >= share  # (a frame that did its full share)
    assert abs(robot.pose[1]) < 0.03  # ground truth: it converged onto the path (y = 0)
