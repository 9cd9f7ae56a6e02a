"""The ROS node: the middleware-free adapter (always run) and the real rospy node on a loopback
rosmaster (``-m ros``; skipped when Debian's rospy is not installed)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from snapnav.arbiter.config import ArbiterConfig, LimitsConfig
from snapnav.camera import kinect_camera
from snapnav.config import Settings
from snapnav.ros.adapter import AdapterParams, Mode, NavigatorAdapter
from snapnav.ros.convert import JoyMapping, camera_info_fields, seconds_to_sec_nsec, to_image_fields

CAM = kinect_camera().with_(width=64, height=48, cx=31.5, cy=23.5, fx=60.0, fy=60.0)
AUTONOMY = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.1])


# -- the adapter, without ROS -------------------------------------------------------------------
class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class StandInNavigator:
    """Records calls; commands AUTONOMY when repeating, the operator's twist when teaching."""

    def __init__(self, camera: Any, config: Any) -> None:
        self.camera, self.config = camera, config
        self.calls: list[tuple[str, Any]] = []
        self.store: Any = None

    def start_teach(self, store: Any) -> None:
        self.store = store
        self.calls.append(("start_teach", store))

    def teach_step(self, frame: Any, operator: Any) -> Any:
        self.calls.append(("teach_step", operator))
        self.store.nodes += 1
        twist = operator if operator is not None else np.zeros(6)
        return SimpleNamespace(command=SimpleNamespace(twist_robot=twist), state="teach",
                               node_index=self.store.nodes - 1, homing=None)  # fmt: skip

    def stop_teach(self) -> None:
        self.calls.append(("stop_teach", None))

    def start_repeat(self, path: Any, localize: bool = True) -> None:
        self.calls.append(("start_repeat", localize))

    def step(self, frame: Any, operator: Any = None) -> Any:
        self.calls.append(("step", operator))
        twist = operator if operator is not None else AUTONOMY
        return SimpleNamespace(command=SimpleNamespace(twist_robot=twist), state="following",
                               node_index=2, homing=SimpleNamespace(magnitude=0.25))  # fmt: skip


class StandInStore:
    def __init__(self) -> None:
        self.nodes = 0
        self.closed = False
        self.metadata = SimpleNamespace(camera=CAM)

    def __len__(self) -> int:
        return self.nodes

    def close(self) -> None:
        self.closed = True


class Stores:
    def __init__(self) -> None:
        self.made: list[StandInStore] = []

    def create(self, path: Path, navigator: Any, camera: Any) -> StandInStore:
        self.made.append(StandInStore())
        return self.made[-1]

    def open(self, path: Path) -> StandInStore:
        self.made.append(StandInStore())
        return self.made[-1]


def header(t: float) -> SimpleNamespace:
    sec, nsec = seconds_to_sec_nsec(t)
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nsec))


def image_msg(t: float, shape: tuple[int, int] = (48, 64)) -> SimpleNamespace:
    f = to_image_fields(np.zeros(shape, np.uint8))
    return SimpleNamespace(header=header(t), **f.as_kwargs())


def joy_msg(forward: float, held: bool) -> SimpleNamespace:
    return SimpleNamespace(axes=[0.0, forward], buttons=[0, 0, 0, 0, int(held)])


def make_adapter(tmp_path: Path, camera: Any = CAM, **params: Any) -> Any:
    clock = Clock()
    navs: list[StandInNavigator] = []

    def factory(cam: Any, cfg: Any) -> StandInNavigator:
        navs.append(StandInNavigator(cam, cfg))
        return navs[-1]

    settings = Settings(
        camera=camera,
        navigator=SimpleNamespace(arbiter=ArbiterConfig(limits=LimitsConfig(max_vx_mps=0.4))),
        joy=JoyMapping(scale_linear_mps=1.0, deadband=0.0),
    )
    adapter = NavigatorAdapter(
        settings, AdapterParams(map_path=str(tmp_path / "m.snapmap"), **params), clock=clock,
        navigator_factory=factory, map_store=Stores(),
    )  # fmt: skip
    return adapter, clock, navs


def test_idle_forwards_the_operator_clipped(tmp_path: Path) -> None:
    adapter, clock, _ = make_adapter(tmp_path)
    assert adapter.tick().twist.tolist() == [0.0] * 6
    adapter.on_joy(joy_msg(1.0, held=True))
    out = adapter.tick()
    assert out.source == "operator"
    assert out.twist[0] == pytest.approx(0.4)  # 1.0 m/s clipped to the arbiter's max_vx_mps
    adapter.on_joy(joy_msg(1.0, held=False))  # dead-man released: stop at once
    assert adapter.tick().twist[0] == 0.0
    adapter.on_operator_twist(
        SimpleNamespace(
            linear=SimpleNamespace(x=0.2, y=0, z=0), angular=SimpleNamespace(x=0, y=0, z=-0.3)
        )
    )
    assert adapter.tick().twist[[0, 5]].tolist() == pytest.approx([0.2, -0.3])
    clock.t += 0.6  # older than operator_timeout_s
    assert adapter.tick().twist[0] == 0.0


def test_repeat_watchdog_and_operator_priority(tmp_path: Path) -> None:
    adapter, clock, navs = make_adapter(tmp_path)
    ok, message = adapter.start_repeat(localize=True)
    assert ok, message
    assert navs[0].calls[0] == ("start_repeat", True)
    adapter.on_image(image_msg(1.0))
    out = adapter.tick()
    assert out.source == "navigator"
    np.testing.assert_array_equal(out.twist, AUTONOMY)
    assert (out.state, out.node_index, out.magnitude) == ("following", 2, 0.25)
    clock.t += 0.2
    assert adapter.tick().source == "hold"  # between frames: the last command
    clock.t += 0.4  # 0.6 s without an image
    out = adapter.tick()
    assert out.source == "watchdog"
    assert out.twist.tolist() == [0.0] * 6
    assert adapter.stats.watchdog_trips == 1
    adapter.on_joy(joy_msg(0.5, held=True))  # the operator can still drive without images
    assert adapter.tick().source == "operator"
    adapter.on_image(image_msg(1.7))
    out = adapter.tick()  # the operator's fresh command goes to the navigator's arbiter
    assert navs[0].calls[-1][0] == "step"
    assert navs[0].calls[-1][1][0] == pytest.approx(0.5)
    adapter.on_image(image_msg(1.8))
    adapter.tick()
    assert navs[0].calls[-1] == ("step", None)  # fresh only once
    adapter.on_image(image_msg(1.8))  # a repeated stamp is dropped
    adapter.tick()
    assert adapter.stats.frames_dropped_stamp == 1
    ok, _ = adapter.stop()
    assert ok
    assert adapter.mode is Mode.IDLE


def test_teach_service_rules(tmp_path: Path) -> None:
    adapter, _, navs = make_adapter(tmp_path, camera=None)
    ok, message = adapter.start_teach()
    assert not ok
    assert "no camera model" in message
    info = SimpleNamespace(**camera_info_fields(CAM))
    adapter.on_camera_info(info)
    assert adapter.camera is not None
    assert adapter.camera.fx == CAM.fx
    ok, message = adapter.start_teach()
    assert ok, message
    assert not adapter.start_repeat()[0]  # one thing at a time
    adapter.on_joy(joy_msg(0.2, held=True))
    for t in (1.0, 1.1, 1.2):
        adapter.on_image(image_msg(t))
        adapter.tick()
    ok, message = adapter.stop_teach()
    assert ok
    assert "has 3 nodes" in message
    assert [c[0] for c in navs[0].calls] == ["start_teach"] + ["teach_step"] * 3 + ["stop_teach"]
    assert not adapter.stop_teach()[0]
    (tmp_path / "m.snapmap").write_text("")
    ok, message = adapter.start_teach()
    assert not ok
    assert "exists already" in message


def test_bad_images_do_not_stop_the_loop(tmp_path: Path) -> None:
    adapter, _, _ = make_adapter(tmp_path)
    adapter.start_repeat()
    bad = image_msg(1.0)
    bad.encoding = "yuv422"
    adapter.on_image(bad)
    out = adapter.tick()
    assert out.source == "error"
    assert out.twist.tolist() == [0.0] * 6
    assert "unsupported image encoding" in out.log[0]
    depth = SimpleNamespace(header=header(2.0), **to_image_fields(np.ones((48, 64), np.float32))
                            .as_kwargs())  # fmt: skip
    adapter.on_depth(depth)
    adapter.on_image(image_msg(2.01))
    assert adapter.tick().source == "navigator"
