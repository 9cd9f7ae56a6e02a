"""The ROS node: the middleware-free adapter (always run) and the real rospy node on a loopback
rosmaster (``-m ros``; skipped when Debian's rospy is not installed)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from snapnav.config import Settings
from snapnav.core.arbiter.config import ArbiterConfig, LimitsConfig
from snapnav.core.camera import kinect_camera
from snapnav.io.messages import JoyMapping, camera_info_fields, seconds_to_sec_nsec, to_image_fields
from snapnav.ros.adapter import AdapterParams, Mode, NavigatorAdapter

CAM = kinect_camera().with_(width=64, height=48, cx=31.5, cy=23.5, fx=60.0, fy=60.0)
WALL_CAMERA = kinect_camera().with_(width=320, height=240, cx=159.5, cy=119.5, fx=300.0, fy=300.0)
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

    def idle(self, stamp: float, operator: Any = None) -> Any:
        self.calls.append(("idle", operator))
        twist = operator if operator is not None else np.zeros(6)  # a stop, ramped by the node
        return SimpleNamespace(command=SimpleNamespace(twist_robot=twist), state="following",
                               node_index=None, homing=None)  # fmt: skip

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
    """An adapter on a hand-driven clock; no depth camera unless ``sync_roles`` says so."""
    params.setdefault("sync_roles", ())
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


def _ticks(adapter: Any, clock: Clock, n: int, dt: float = 0.1) -> list[Any]:
    outs = []
    for _ in range(n):
        clock.t += dt
        outs.append(adapter.tick())
    return outs


def _within_limits(
    outs: list[Any], dt: float = 0.1, a_max: float = 0.5, start: float = 0.0
) -> bool:
    """Whether vx changes by at most a_max·dt per tick, from ``start``."""
    vx = [start] + [o.twist[0] for o in outs]
    return all(abs(b - a) <= a_max * dt + 1e-9 for a, b in itertools.pairwise(vx))


def test_idle_forwards_the_operator_within_the_limits(tmp_path: Path) -> None:
    adapter, clock, _ = make_adapter(tmp_path)
    assert adapter.tick().twist.tolist() == [0.0] * 6
    adapter.on_joy(joy_msg(1.0, held=True))
    outs = []
    for _ in range(12):
        adapter.on_joy(joy_msg(1.0, held=True))
        outs += _ticks(adapter, clock, 1)
    assert {o.source for o in outs} == {"operator"}
    assert outs[0].twist[0] == pytest.approx(0.05)  # 0 -> 1 m/s at 0.5 m/s², not in one step
    assert outs[-1].twist[0] == pytest.approx(0.4)  # clipped to the arbiter's max_vx_mps
    assert _within_limits(outs)
    adapter.on_joy(joy_msg(1.0, held=False))  # dead-man released: ramp to zero at the limit
    down = _ticks(adapter, clock, 10)
    assert _within_limits(down, start=outs[-1].twist[0])
    assert [o.twist[0] for o in down][:2] == pytest.approx([0.35, 0.3])
    assert down[-1].twist.tolist() == [0.0] * 6
    adapter.on_operator_twist(
        SimpleNamespace(
            linear=SimpleNamespace(x=0.05, y=0, z=0), angular=SimpleNamespace(x=0, y=0, z=-0.1)
        )
    )
    clock.t += 0.1
    assert adapter.tick().twist[[0, 5]].tolist() == pytest.approx([0.05, -0.1])
    clock.t += 0.6  # older than operator_timeout_s
    assert adapter.tick().twist[0] == 0.0


def test_repeat_watchdog_ramps_and_operator_priority(tmp_path: Path) -> None:
    adapter, clock, navs = make_adapter(tmp_path)
    ok, message = adapter.start_repeat(localize=True)
    assert ok, message
    assert navs[0].calls[0] == ("start_repeat", True)
    outs = []
    for i in range(8):  # frames at 10 Hz: the command rises within the limits
        adapter.on_image(image_msg(1.0 + 0.1 * i))
        clock.t += 0.1
        outs.append(adapter.tick())
    assert {o.source for o in outs} == {"navigator"}
    assert _within_limits(outs)
    np.testing.assert_allclose(outs[-1].twist[[0, 5]], AUTONOMY[[0, 5]])
    assert (outs[-1].state, outs[-1].node_index, outs[-1].magnitude) == ("following", 2, 0.25)
    clock.t += 0.02
    assert adapter.tick().source == "hold"  # between frames: the last command
    gap = _ticks(adapter, clock, 10)  # the camera stalls: Navigator.idle, then the watchdog
    assert "idle" in {o.source for o in gap}
    assert [c for c in navs[0].calls if c[0] == "idle"]
    assert gap[-1].source == "watchdog"
    assert gap[-1].twist.tolist() == [0.0] * 6
    assert _within_limits(gap, start=outs[-1].twist[0])  # a ramp, never a step
    assert adapter.stats.watchdog_trips == 1
    adapter.on_joy(joy_msg(0.5, held=True))  # the operator can still drive without images
    assert adapter.tick().source == "operator"
    adapter.on_image(image_msg(3.0))
    clock.t += 0.1
    adapter.tick()  # the operator's fresh command goes to the navigator's arbiter
    assert navs[0].calls[-1][0] == "step"
    assert navs[0].calls[-1][1][0] == pytest.approx(0.5)
    adapter.on_image(image_msg(3.1))
    clock.t += 0.1
    adapter.tick()
    assert navs[0].calls[-1] == ("step", None)  # fresh only once
    frames = adapter.stats.frames
    adapter.on_image(image_msg(3.1))  # a repeated stamp is dropped
    adapter.tick()
    assert adapter.stats.frames == frames
    assert adapter.diagnostics().value("sync_superseded") == "1"
    ok, _ = adapter.stop()
    assert ok
    assert adapter.mode is Mode.IDLE


def test_a_command_every_tick_while_a_long_step_runs(tmp_path: Path) -> None:
    """Localizing blocks the Navigator for a second: the timer ramps to zero meanwhile."""
    import threading

    adapter, clock, navs = make_adapter(tmp_path, rate_hz=10.0)
    adapter.start_repeat(localize=True)
    for i in range(8):
        adapter.on_image(image_msg(1.0 + 0.1 * i))
        clock.t += 0.1
        adapter.tick()
    moving = adapter.tick().twist[0]
    assert moving > 0.25
    release, entered = threading.Event(), threading.Event()
    original = navs[0].step

    def slow_step(frame: Any, operator: Any = None) -> Any:
        entered.set()
        release.wait(10.0)
        return original(frame, operator)

    navs[0].step = slow_step
    adapter.on_image(image_msg(2.0))
    worker = threading.Thread(target=adapter.process, args=(1.0,))
    worker.start()
    assert entered.wait(10.0)
    ticks = []
    for _ in range(10):  # one second of ticks while the step runs
        clock.t += 0.1
        ticks.append(adapter.control_tick())
    release.set()
    worker.join(10.0)
    assert all(t is not None for t in ticks)  # a command every tick
    assert {t.source for t in ticks} <= {"hold", "busy"}
    assert ticks[-1].source == "busy"
    assert ticks[-1].twist.tolist() == [0.0] * 6
    assert _within_limits(ticks, start=moving)
    assert adapter.stats.busy_ticks == 10


def test_the_pipeline_steps_frames_described_on_the_other_thread(tmp_path: Path) -> None:
    adapter, clock, navs = make_adapter(tmp_path)
    adapter.start_repeat()
    navs[0].homing = SimpleNamespace(describe=lambda image, depth, stamp: ("view", stamp))
    seen: list[Any] = []
    original = navs[0].step

    def step(frame: Any, operator: Any = None) -> Any:
        seen.append(frame)
        return original(frame, operator)

    navs[0].step = step
    adapter.on_image(image_msg(1.0))
    assert adapter.describe_stage(0.0)  # the first stage: converted and described
    clock.t += 0.1
    out = adapter.process(0.0)
    assert out is not None
    assert out.source == "navigator"
    assert seen == [("view", 1.0)]  # the step got the view, not the image to describe again
    assert adapter.process(0.0) is None  # nothing else prepared
    bad = image_msg(1.1)
    bad.encoding = "yuv422"
    adapter.on_image(bad)
    assert adapter.describe_stage(0.0)
    clock.t += 0.1
    out = adapter.process(0.0)
    assert out is not None
    assert out.source == "error"
    assert "unsupported image encoding" in out.log[0]


def imu_msg(t: float, yaw: float, known: bool = True) -> SimpleNamespace:
    q = SimpleNamespace(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    cov = [0.01] * 9 if known else [-1.0] + [0.0] * 8
    return SimpleNamespace(header=header(t), orientation=q, orientation_covariance=cov)


def test_frames_take_the_heading_of_the_imu_message_nearest_their_stamp(tmp_path: Path) -> None:
    """An IMU at 100 Hz, a camera at 10 Hz, each with its own stamps: a frame carries the
    heading stamped nearest it (within imu_max_age_s), none when the IMU is silent or says it
    has no orientation."""
    adapter, clock, navs = make_adapter(tmp_path, imu_max_age_s=0.02)
    adapter.start_teach()
    frames: list[Any] = []
    navs[0].teach_step = lambda frame, op: (frames.append(frame), SimpleNamespace(  # type: ignore[method-assign]
        command=SimpleNamespace(twist_robot=np.zeros(6)), state="teach", node_index=0,
        homing=None))[1]  # fmt: skip
    for k in range(101):  # 1.000 … 2.000 s, yaw 0.5 + 0.1·t, one message out of order
        t = 1.0 + 0.01 * k
        adapter.on_imu(imu_msg(t, 0.5 + 0.1 * t))
    adapter.on_imu(imu_msg(3.0, 9.0, known=False))  # no orientation: counted, not kept
    for t in (1.503, 1.8, 2.5):
        adapter.on_image(image_msg(t))
        clock.t += 0.1
        adapter.process(0.0)
    headings = [f.heading_rad for f in frames]
    assert headings[0] == pytest.approx(0.5 + 0.1 * 1.50)
    assert headings[1] == pytest.approx(0.5 + 0.1 * 1.80)
    assert headings[2] is None  # the nearest IMU message is 0.5 s away
    d = dict(adapter.diagnostics().values)
    assert d["imu_messages"] == "102"
    assert d["imu_without_orientation"] == "1"
    assert d["frames_with_heading"] == "2"


def test_frames_and_the_repeat_step_take_the_yaw_rate_of_the_imu_message_nearest(
    tmp_path: Path,
) -> None:
    """An IMU at 100 Hz whose gyro turns at 0.1 + 0.2·t rad/s: a frame carries the yaw rate
    (``angular_velocity.z``) stamped nearest it, the repeat step gets it beside the view
    described on the other thread, and an IMU that says it has no angular velocity gives none."""
    adapter, clock, navs = make_adapter(tmp_path, imu_max_age_s=0.02)
    adapter.start_repeat()
    navs[0].homing = SimpleNamespace(describe=lambda image, depth, stamp, **kw: ("view", stamp))
    seen: list[Any] = []
    original = navs[0].step

    def step(frame: Any, operator: Any = None, **kw: Any) -> Any:
        seen.append(kw.get("yaw_rate_radps"))
        return original(frame, operator)

    navs[0].step = step  # type: ignore[method-assign]
    for k in range(101):  # 1.000 … 2.000 s
        t = 1.0 + 0.01 * k
        msg = imu_msg(t, 0.0)
        msg.angular_velocity = SimpleNamespace(x=0.0, y=0.0, z=0.1 + 0.2 * t)
        known = k < 90  # the last ten say they have no angular velocity
        msg.angular_velocity_covariance = [0.0] * 9 if known else [-1.0] + [0.0] * 8
        adapter.on_imu(msg)
    for t in (1.503, 1.8, 1.95, 2.5):
        adapter.on_image(image_msg(t))
        assert adapter.describe_stage(0.0)
        clock.t += 0.1
        assert adapter.process(0.0) is not None
    assert seen[0] == pytest.approx(0.1 + 0.2 * 1.50)
    assert seen[1] == pytest.approx(0.1 + 0.2 * 1.80)
    assert seen[2] is None  # the messages near it had no angular velocity
    assert seen[3] is None  # the nearest IMU message is 0.5 s away
    assert dict(adapter.diagnostics().values)["frames_with_yaw_rate"] == "2"


def test_frames_wait_for_their_depth(tmp_path: Path) -> None:
    """Image first, depth first, or no depth at all: each frame gets the depth of its stamp."""
    adapter, clock, _navs = make_adapter(tmp_path, sync_roles=("depth",))
    adapter.start_repeat()
    depth = to_image_fields(np.full((48, 64), 2.0, np.float32))

    def depth_msg(t: float) -> SimpleNamespace:
        return SimpleNamespace(header=header(t), **depth.as_kwargs())

    adapter.on_depth(depth_msg(0.5))  # the depth camera is there
    adapter.on_image(image_msg(1.0))  # image first: waits for its depth
    assert adapter.process(0.0) is None
    adapter.on_depth(depth_msg(1.0005))
    assert adapter.process(0.0) is not None
    adapter.on_depth(depth_msg(1.1))  # depth first
    adapter.on_image(image_msg(1.1))
    assert adapter.process(0.0) is not None
    adapter.on_image(image_msg(1.2))  # its depth never comes: used without after the wait
    assert adapter.process(0.0) is None
    adapter.on_depth(depth_msg(1.3))  # a later depth: the one of 1.2 cannot come any more
    assert adapter.process(0.0) is not None
    adapter.on_image(image_msg(1.4))
    clock.t += 0.2  # longer than sync_wait_s
    assert adapter.process(0.0) is not None
    assert adapter.stats.frames == 4
    assert adapter.stats.frames_with_depth == 2
    diag = adapter.diagnostics()
    assert diag.value("frames_without_depth_sync") == "2"
    assert diag.value("frames_with_depth") == "2"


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


# -- the rospy node on a real rosmaster (loopback) -------------------------------------------------
DIST_PACKAGES = "/usr/lib/python3/dist-packages"
VENV_PYTHON = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "python"


def _import_rospy() -> Any:
    import sys

    if DIST_PACKAGES not in sys.path:
        sys.path.append(DIST_PACKAGES)  # appended: the venv's NumPy and OpenCV stay first
    try:
        import rospy
    except ImportError:
        return None
    return rospy


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: Any, timeout_s: float = 10.0) -> None:
    import signal
    import subprocess

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)  # rospy's clean shutdown
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout_s)


@pytest.fixture(scope="module")
def ros_master(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A rosmaster on a free loopback port, and this process as a rospy node talking to it."""
    import os
    import shutil
    import subprocess
    import time
    import xmlrpc.client

    rospy = _import_rospy()
    if rospy is None:
        pytest.skip("rospy is not importable (Debian's python3-rospy is not installed)")
    rosmaster = shutil.which("rosmaster")
    if rosmaster is None:
        pytest.skip("rosmaster is not installed (Debian's python3-rosmaster)")
    home = tmp_path_factory.mktemp("ros_home")
    port = _free_port()
    env = {
        "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_HOSTNAME": "127.0.0.1",
        "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log"),
    }  # fmt: skip
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    log = (home / "rosmaster.log").open("w")
    master = subprocess.Popen(
        [rosmaster, "--core", "-p", str(port)], env={**os.environ, **env}, stdout=log,
        stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 15.0
        while True:
            try:
                xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"]).getPid("/probe")
                break
            except OSError:
                if time.monotonic() > deadline or master.poll() is not None:
                    raise RuntimeError("rosmaster did not come up") from None
                time.sleep(0.1)
        rospy.init_node("snapnav_test", anonymous=True, disable_signals=True)
        yield SimpleNamespace(rospy=rospy, env={**os.environ, **env}, home=home)
    finally:
        if rospy.core.is_initialized():
            rospy.signal_shutdown("tests done")
        _stop(master)
        log.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


NODE_CONFIG = """\
variant: sparse
homing: {features: {max_features: 300}}
camera: {fx: 300, fy: 300, cx: 159.5, cy: 119.5, width: 320, height: 240}
joy: {deadband: 0.0, scale_linear_mps: 0.3, scale_angular_radps: 0.5, deadman_button: 4}
"""


class Harness:
    """Publishers and recorders of the test side, and the node under test as a subprocess."""

    def __init__(self, master: Any, tmp_path: Path, **params: Any) -> None:
        import subprocess

        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist, TwistStamped
        from sensor_msgs.msg import CameraInfo, Image, Joy
        from std_msgs.msg import Float32, Int32, String

        self.rospy = rospy = master.rospy
        cfg = tmp_path / "snapnav.yaml"
        cfg.write_text(params.pop("config_text", NODE_CONFIG))
        self.map_path = params.pop("map_path", tmp_path / "node.snapmap")
        args = [f"_config:={cfg}", f"_map:={self.map_path}", "_rate_hz:=20.0",
                "_cmd_stamped_topic:=/snapnav/cmd_stamped"]  # fmt: skip
        args += [f"_{k}:={v}" for k, v in params.items()]
        self.log_path = tmp_path / "node.log"
        self._log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            [str(VENV_PYTHON), "-m", "snapnav.ros.ros1_node", "__name:=snapnav", *args],
            env=master.env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
        self.cmds: list[tuple[float, Any]] = []
        self.states: list[str] = []
        self.state_times: list[tuple[float, str]] = []  # (arrival, state)
        self.indices: list[int] = []
        self.magnitudes: list[float] = []
        self.stamped: list[tuple[float, float, float]] = []  # (node stamp, vx, wz)
        self.frame_stamps: list[float] = []  # of the frames the pump published
        self.diagnostics: list[dict[str, str]] = []
        self._subs = [
            rospy.Subscriber(
                "/snapnav/cmd_stamped",
                TwistStamped,
                lambda m: self.stamped.append(
                    (m.header.stamp.to_sec(), m.twist.linear.x, m.twist.angular.z)
                ),
            ),
            rospy.Subscriber(
                "/snapnav/diagnostics",
                DiagnosticArray,
                lambda m: self.diagnostics.append({kv.key: kv.value for kv in m.status[0].values}),
            ),
            rospy.Subscriber("/cmd_vel", Twist, lambda m: self.cmds.append((self.now(), m))),
            rospy.Subscriber("/snapnav/state", String, self._on_state),
            rospy.Subscriber("/snapnav/node_index", Int32, lambda m: self.indices.append(m.data)),
            rospy.Subscriber(
                "/snapnav/homing_magnitude", Float32, lambda m: self.magnitudes.append(m.data)
            ),
        ]
        self.image_pub = rospy.Publisher("/camera/rgb/image_raw", Image, queue_size=2)
        self.depth_pub = rospy.Publisher("/camera/depth/image_raw", Image, queue_size=2)
        self.info_pub = rospy.Publisher("/camera/rgb/camera_info", CameraInfo, queue_size=2)
        self.joy_pub = rospy.Publisher("/joy", Joy, queue_size=10)
        self.operator_pub = rospy.Publisher("/teleop/cmd_vel", Twist, queue_size=10)
        try:
            rospy.wait_for_service("/snapnav/start_teach", timeout=60.0)
            self.wait(lambda: self.image_pub.get_num_connections() > 0
                      and self.joy_pub.get_num_connections() > 0 and len(self.cmds) > 0,
                      15.0, "the node to connect")  # fmt: skip
        except Exception:
            self.close()
            raise

    def _on_state(self, msg: Any) -> None:
        self.state_times.append((self.now(), msg.data))
        self.states.append(msg.data)

    def now(self) -> float:
        return float(self.rospy.get_time())

    def wait(self, cond: Any, timeout_s: float, what: str) -> None:
        import time

        deadline = time.monotonic() + timeout_s
        while not cond():
            if self.proc.poll() is not None:
                raise AssertionError(f"the node exited while waiting for {what}:\n{self.log()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}:\n{self.log()}")
            time.sleep(0.02)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()[-4000:]

    def call(self, name: str, *args: Any) -> Any:
        from std_srvs.srv import SetBool, Trigger

        kind = SetBool if name == "start_repeat" else Trigger
        return self.rospy.ServiceProxy(f"/snapnav/{name}", kind)(*args)

    def publish_frame(self, frame: Any, order: str = "image_first") -> float:
        """Publish a frame as an RGB-D driver does: image, depth and camera info with one stamp
        (now), in ``order`` ("image_first" or "depth_first"); returns the stamp."""
        from sensor_msgs.msg import CameraInfo, Image

        stamp = self.rospy.Time.from_sec(self.now())
        msgs = []
        for array in (frame.image, frame.depth):
            f = to_image_fields(array)
            msg = Image(height=f.height, width=f.width, encoding=f.encoding,
                        is_bigendian=f.is_bigendian, step=f.step, data=f.data)  # fmt: skip
            msg.header.stamp = stamp
            msgs.append(msg)
        info = CameraInfo(**{k.upper() if len(k) == 1 else k: v
                             for k, v in camera_info_fields(WALL_CAMERA).items()})  # fmt: skip
        info.header.stamp = stamp
        image, depth = msgs
        if order == "image_first":
            self.image_pub.publish(image)
            self.depth_pub.publish(depth)
        else:
            self.depth_pub.publish(depth)
            self.image_pub.publish(image)
        self.info_pub.publish(info)
        return float(stamp.to_sec())

    def start_pump(self, frames: list[Any], period_s: float = 0.1, order: str = "image_first"
                   ) -> None:  # fmt: skip
        """Publish ``frames`` (stamped now, the last one repeated) from a thread until stopped;
        the node takes the newest, however slow its steps are."""
        import threading

        self._pumping = threading.Event()
        self._pumping.set()

        def pump() -> None:
            i = 0
            while self._pumping.is_set() and not self.rospy.is_shutdown():
                self.frame_stamps.append(self.publish_frame(frames[min(i, len(frames) - 1)], order))
                i += 1
                _sleep(period_s)

        self._pump = threading.Thread(target=pump, daemon=True)
        self._pump.start()

    def stop_pump(self) -> None:
        if getattr(self, "_pump", None) is not None:
            self._pumping.clear()
            self._pump.join(timeout=5.0)
            self._pump = None

    def joy(self, forward: float, turn: float, held: bool) -> None:
        from sensor_msgs.msg import Joy

        self.joy_pub.publish(Joy(axes=[turn, forward], buttons=[0, 0, 0, 0, int(held)]))

    def commands_since(self, t: float) -> list[Any]:
        return [m for (tt, m) in list(self.cmds) if tt >= t]

    def close(self) -> None:
        self.stop_pump()
        for sub in self._subs:
            sub.unregister()
        for pub in (self.image_pub, self.depth_pub, self.info_pub, self.joy_pub,
                    self.operator_pub):  # fmt: skip
            pub.unregister()
        _stop(self.proc)
        self._log.close()


@pytest.fixture
def harness(ros_master: Any, tmp_path: Path) -> Any:
    made: list[Harness] = []

    def start(**params: Any) -> Harness:
        made.append(Harness(ros_master, tmp_path, **params))
        return made[-1]

    yield start
    for h in made:
        h.close()
    for h in made:
        assert h.proc.poll() is not None  # every node the test started is stopped


def _sleep(s: float) -> None:
    import time

    time.sleep(s)


def _ramped(stamped: list[tuple[float, float, float]], a_mps2: float = 0.5,
            alpha_radps2: float = 2.0, max_dt_s: float = 0.5) -> bool:  # fmt: skip
    """Whether consecutive stamped commands change within the acceleration limits."""
    for (t0, v0, w0), (t1, v1, w1) in itertools.pairwise(stamped):
        dt = min(t1 - t0, max_dt_s)
        if abs(v1 - v0) > a_mps2 * dt + 1e-6 or abs(w1 - w0) > alpha_radps2 * dt + 1e-6:
            return False
    return True


def _nodes_without_depth(map_path: Path) -> tuple[int, int]:
    """(nodes whose every keypoint took the depth fallback, nodes) of a map."""
    from snapnav.io.pathmap import PathMap

    with PathMap.open(map_path) as m:
        kp, fb = m.keypoint_counts(), m.fallback_counts()
        return int(np.count_nonzero((fb == kp) & (kp > 0))), len(m)


@pytest.mark.ros
def test_ros1_operator_commands_ramp_when_idle(harness: Any) -> None:
    """No frames: the joystick's command rises and falls within the acceleration limits."""
    h = harness()
    t0 = h.now()

    def hold_stick() -> bool:
        h.joy(forward=1.0, turn=-0.5, held=True)
        return any(vx >= 0.3 - 1e-6 for t, vx, _ in h.stamped if t >= t0)

    h.wait(hold_stick, 10.0, "the operator's full speed")
    rising = [c for c in h.stamped if c[0] >= t0]
    # full stick × the joystick scales; the wait above accepts the ramp's last step within
    # 1e-6 of its target (a step of a·dt can land a rounding error short of it), so must this
    assert rising[-1][1:] == pytest.approx((0.3, -0.25), abs=1e-6)
    assert _ramped(rising)
    assert len([c for c in rising if 0.0 < c[1] < 0.3]) >= 5  # 0.6 s at 0.5 m/s², not a step
    h.joy(forward=1.0, turn=0.0, held=False)  # dead-man released: down to zero, as fast as allowed
    t1 = h.now()
    h.wait(lambda: any(c[1] == 0.0 for c in h.stamped if c[0] > t1), 10.0, "the stop")
    falling = [c for c in h.stamped if c[0] >= rising[-1][0]]
    assert _ramped(falling)
    assert any(0.0 < c[1] < 0.3 for c in falling)


@pytest.mark.ros
@pytest.mark.parametrize("order", ["image_first", "depth_first"])
def test_ros1_taught_nodes_have_their_depth(harness: Any, order: str) -> None:
    """A driver publishing image then depth (or depth then image) at 15 Hz: every node is
    stored with the depth taken with its image."""
    from test_bags import synthetic_run

    h = harness()
    response = h.call("start_teach")
    assert response.success, response.message
    from snapnav.core.frame import Frame

    frames, _, _ = synthetic_run(n=30, dt=0.1)  # the wall is beyond the depth range: nearer
    frames = [Frame(f.image, f.stamp, np.full_like(f.depth, 2.0)) for f in frames]
    for frame in frames:
        h.joy(forward=2.0 / 3.0, turn=0.0, held=True)
        h.publish_frame(frame, order)
        _sleep(1.0 / 15.0)
    h.wait(lambda: h.diagnostics and int(h.diagnostics[-1]["images"]) == len(frames), 10.0,
           "the node's count of images")  # fmt: skip
    response = h.call("stop_teach")
    assert response.success, response.message
    without, nodes = _nodes_without_depth(h.map_path)
    assert nodes >= 2
    assert without == 0, f"{without} of {nodes} nodes without depth ({order})"


@pytest.mark.ros
def test_ros1_teach_run_produces_a_map(harness: Any) -> None:
    from snapnav.io.pathmap import PathMap
    from test_bags import synthetic_run

    h = harness()
    response = h.call("start_teach")
    assert response.success, response.message
    frames, _, _ = synthetic_run(n=20)
    t0 = h.now()
    for frame in frames:
        h.joy(forward=2.0 / 3.0, turn=0.0, held=True)  # 0.2 m/s
        h.publish_frame(frame)
        _sleep(0.1)
    driven = [m.linear.x for m in h.commands_since(t0)]
    assert max(driven) == pytest.approx(0.2, abs=0.01)  # the operator drives while teaching
    response = h.call("stop_teach")
    assert response.success, response.message
    with PathMap.open(h.map_path) as m:
        assert len(m) >= 2
        assert m.metadata.variant == "sparse"
        assert max(m.command(i)[0] for i in range(len(m))) == pytest.approx(0.2, abs=0.02)
    assert "teach:teaching" in h.states
    again = h.call("start_teach")
    assert not again.success
    assert "exists already" in again.message


@pytest.mark.ros
def test_ros1_taught_nodes_carry_the_imu_heading_of_their_frame(harness: Any) -> None:
    """An IMU driver at 100 Hz (sensor_msgs/Imu, its own stamps, the heading turning 0.05
    rad/s and its gyro saying so), a camera at 10 Hz: every taught node stores the heading of
    its frame's stamp, and the frames carry the gyro's yaw rate (diagnostics)."""
    import threading

    from sensor_msgs.msg import Imu

    from snapnav.io.pathmap import PathMap
    from test_bags import synthetic_run

    h = harness(imu_topic="/imu/data")
    rospy = h.rospy
    imu_pub = rospy.Publisher("/imu/data", Imu, queue_size=50)
    h.wait(lambda: imu_pub.get_num_connections() > 0, 15.0, "the node to subscribe the IMU")
    t0 = h.now()

    def yaw(t: float) -> float:
        return 0.2 + 0.05 * (t - t0)

    running = threading.Event()
    running.set()

    def imu() -> None:
        while running.is_set() and not rospy.is_shutdown():
            msg = Imu()
            now = h.now()
            msg.header.stamp = rospy.Time.from_sec(now)
            msg.orientation.z, msg.orientation.w = math.sin(yaw(now) / 2), math.cos(yaw(now) / 2)
            msg.angular_velocity.z = 0.05  # the gyro: the yaw's rate
            imu_pub.publish(msg)
            _sleep(0.01)

    thread = threading.Thread(target=imu, daemon=True)
    thread.start()
    try:
        _sleep(0.3)
        response = h.call("start_teach")
        assert response.success, response.message
        for frame in synthetic_run(n=20)[0]:
            h.joy(forward=2.0 / 3.0, turn=0.0, held=True)
            h.publish_frame(frame)
            _sleep(0.1)
        response = h.call("stop_teach")
        assert response.success, response.message
    finally:
        running.clear()
        thread.join(timeout=5.0)
        imu_pub.unregister()
    h.wait(lambda: bool(h.diagnostics) and int(h.diagnostics[-1]["frames_with_yaw_rate"]) >= 2,
           10.0, "frames to carry the gyro's yaw rate")  # fmt: skip
    with PathMap.open(h.map_path) as m:
        assert m.format_version == 3
        views = m.views()
    assert len(views) >= 2
    for v in views:
        assert v.heading_rad is not None
        assert v.stamp is not None
        assert v.heading_rad == pytest.approx(yaw(v.stamp), abs=0.005)


def _map_taught_from_a_bag(tmp_path: Path) -> Path:
    """A map taught offline (``teach_from_bag``) from a synthetic 24-frame run towards a wall,
    with the node's configuration."""
    from snapnav.config import read_config
    from snapnav.io.bags import RunTopics, write_run_bag
    from snapnav.offline.teach import teach_from_bag
    from test_bags import WALL_CAM, synthetic_run

    teach_bag = tmp_path / "teach"
    frames, commands, poses = synthetic_run(n=24)
    write_run_bag(teach_bag, frames, commands, poses, WALL_CAM)
    cfg = tmp_path / "offline.yaml"
    cfg.write_text(NODE_CONFIG)
    map_path = tmp_path / "taught.snapmap"
    teach_from_bag(teach_bag, map_path, RunTopics(), read_config(cfg))
    return map_path


@pytest.mark.ros
def test_ros1_repeat_commands_operator_priority_and_watchdog(harness: Any, tmp_path: Path) -> None:
    from test_bags import synthetic_run

    map_path = _map_taught_from_a_bag(tmp_path)

    h = harness(map_path=map_path, image_timeout_s=0.5)
    response = h.call("start_repeat", True)
    assert response.success, response.message
    repeat, _, _ = synthetic_run(n=24, x_m=0.05)
    t0 = h.now()
    h.start_pump(repeat)
    # replayed frames do not follow the commands, so the robot is told to drive back and forth
    # towards the snapshots: autonomous (no operator) commands that are not zero
    h.wait(lambda: any(abs(m.linear.x) > 0.02 for m in h.commands_since(t0)), 30.0,
           "an autonomous command")  # fmt: skip
    assert any(s.startswith("repeat:repeating") for s in h.states), h.states
    h.wait(lambda: any(i >= 0 for i in h.indices), 10.0, "a node index")  # localized
    # index and magnitude come on two topics: one may arrive a moment after the other
    h.wait(lambda: any(math.isfinite(v) for v in h.magnitudes), 10.0, "a homing magnitude")

    def operator_seen() -> bool:  # operator priority while repeating (frames keep coming)
        h.joy(forward=-1.0 / 3.0, turn=1.0, held=True)  # -0.1 m/s, 0.5 rad/s
        cmds = h.commands_since(h.now() - 0.3)
        return bool(cmds) and all(
            m.linear.x == pytest.approx(-0.1) and m.angular.z == pytest.approx(0.5) for m in cmds
        )

    h.wait(operator_seen, 20.0, "the operator's command to override autonomy")
    h.joy(forward=0.0, turn=0.0, held=False)

    tripped = h.log().count("stopping the robot")
    h.stop_pump()  # the camera stops: the watchdog ramps the robot down to zero
    last_frame = max(h.frame_stamps)
    h.wait(lambda: h.log().count("stopping the robot") > tripped, 20.0, "the image watchdog")
    h.wait(lambda: any(c[0] > last_frame + 1.0 for c in h.stamped), 10.0, "commands after it")
    after = [c for c in h.stamped if c[0] > last_frame]
    ticks = [c for c in after if all(abs(c[0] - f) > 1e-6 for f in h.frame_stamps)]
    assert len(ticks) >= 10  # cmd_vel keeps coming, at the tick rate
    assert _ramped(ticks)  # down within the limits, never a step
    assert ticks[-1][1:] == (0.0, 0.0)


@pytest.mark.ros
def test_ros1_repeat_records_an_automatic_experience_of_a_blurred_run(
    harness: Any, tmp_path: Path
) -> None:
    """With ``experiences.auto`` the node repeats on its map opened writable and records, as
    experience ``auto-1``, the nodes a repeat through a blurred lens (σ 2 px: 26–61 inliers
    where the sharp run has 180–220) homes to only weakly."""
    import cv2

    from snapnav.core.frame import Frame
    from snapnav.io.pathmap import PathMap
    from test_bags import synthetic_run

    map_path = _map_taught_from_a_bag(tmp_path)
    before = map_path.read_bytes()
    with PathMap.open(map_path) as m:
        taught = len(m)
    repeat, _, _ = synthetic_run(n=24, x_m=0.05)
    blurred = [Frame(cv2.GaussianBlur(f.image, (0, 0), 2.0), f.stamp, f.depth) for f in repeat]
    h = harness(map_path=map_path, image_timeout_s=0.5,
                config_text=NODE_CONFIG + "experiences: {auto: true}\n")  # fmt: skip
    response = h.call("start_repeat", True)
    assert response.success, response.message
    assert "experience auto-1" in response.message
    h.start_pump(blurred)
    h.wait(lambda: any(i >= 0 for i in h.indices), 30.0, "a node index")  # localized
    h.wait(lambda: any(math.isfinite(v) for v in h.magnitudes), 10.0, "a homing magnitude")
    _sleep(2.0)  # frames homed to their nodes while repeating
    h.stop_pump()
    assert h.call("stop").success
    with PathMap.open(map_path) as m:
        assert m.experience_names() == ["auto-1"]
        recorded = [i for i in range(len(m)) if "auto-1" in m.experiences(i)]
        assert recorded, "no node recorded"
        assert len(m) == taught  # the taught nodes themselves unchanged
    assert map_path.read_bytes() != before


def _ros_tool(master: Any, *args: str, timeout_s: float = 60.0) -> Any:
    """Run a ROS command-line tool (rosbag, rosservice, rostopic) against the test master."""
    import shutil
    import subprocess

    tool = shutil.which(args[0])
    if tool is None:
        pytest.skip(f"{args[0]} is not installed (scripts/setup.sh installs it)")
    return subprocess.run([tool, *args[1:]], env=master.env, capture_output=True, text=True,
                          timeout=timeout_s, check=False)  # fmt: skip


#: A snapnav bag's camera topics (RunTopics' defaults), each with the node as subscriber
CAMERA_TOPICS = ("/camera/rgb/image_raw", "/camera/depth/image_raw", "/camera/rgb/camera_info")


def _images_seen(h: Harness, n: int) -> bool:
    return bool(h.diagnostics) and int(h.diagnostics[-1]["images"]) >= n


@pytest.mark.ros
def test_ros1_rosbag_play_of_a_snapnav_bag_teaches_the_node(
    harness: Any, ros_master: Any, tmp_path: Path
) -> None:
    """A simulated run (clock from zero) written by write_run_bag, played by the real rosbag
    play into a teaching node: every message arrives, the first included, and every node has
    its depth."""
    from snapnav.core.frame import Frame
    from snapnav.io.bags import write_run_bag
    from test_bags import synthetic_run

    frames, commands, poses = synthetic_run(n=30, t0=0.0, dt=1.0 / 15.0)
    frames = [Frame(f.image, f.stamp, np.full_like(f.depth, 2.0)) for f in frames]
    bag = tmp_path / "sim_run.bag"
    write_run_bag(bag, frames, commands, poses, WALL_CAMERA)
    h = harness()
    response = h.call("start_teach")
    assert response.success, response.message
    played = _ros_tool(
        ros_master,
        "rosbag",
        "play",
        "--wait-for-subscribers",
        str(bag),
        "--topics",
        *CAMERA_TOPICS,
        "/cmd_vel",
        "/cmd_vel:=/teleop/cmd_vel",
    )  # the recorded commands as the operator's
    assert played.returncode == 0, played.stderr
    assert "invalid" not in (played.stdout + played.stderr).lower()
    h.wait(lambda: _images_seen(h, len(frames)), 15.0, "every image of the bag")
    response = h.call("stop_teach")
    assert response.success, response.message
    without, nodes = _nodes_without_depth(h.map_path)
    assert nodes >= 2
    assert without == 0, f"{without} of {nodes} nodes without depth"


NO_CAMERA_CONFIG = "variant: sparse\nhoming: {features: {max_features: 300}}\n"


@pytest.mark.ros
def test_ros1_a_converted_ros2_bag_gives_the_node_its_camera(
    harness: Any, ros_master: Any, tmp_path: Path
) -> None:
    """A ROS 2 bag converted by snapnav convert, played by rosbag play: the node (no camera in
    its config) adopts the bag's CameraInfo, and rosservice starts teaching."""
    from snapnav.io.bags import convert_bag, write_run_bag
    from test_bags import synthetic_run

    frames, commands, poses = synthetic_run(n=8, dt=0.1)
    ros2 = tmp_path / "ros2_run"
    write_run_bag(ros2, frames, commands, poses, WALL_CAMERA)
    bag = convert_bag(ros2, tmp_path / "converted.bag")
    h = harness(config_text=NO_CAMERA_CONFIG)
    refused = _ros_tool(ros_master, "rosservice", "call", "/snapnav/start_teach")
    assert "no camera model" in refused.stdout, refused.stdout + refused.stderr
    played = _ros_tool(ros_master, "rosbag", "play", "--wait-for-subscribers", str(bag),
                       "--topics", *CAMERA_TOPICS)  # fmt: skip
    assert played.returncode == 0, played.stderr
    h.wait(lambda: _images_seen(h, len(frames)), 15.0, "the bag's images")
    started = _ros_tool(ros_master, "rosservice", "call", "/snapnav/start_teach")
    assert "success: True" in started.stdout, started.stdout + started.stderr
    state = _ros_tool(ros_master, "rostopic", "echo", "-n", "1", "/snapnav/state")
    assert "teach:" in state.stdout


LOCALIZE_CONFIG = """\
variant: sparse
homing: {features: {max_features: 1500}}
camera: {fx: 300, fy: 300, cx: 159.5, cy: 119.5, width: 320, height: 240}
"""


@pytest.mark.ros
def test_ros1_commands_keep_coming_while_localizing(harness: Any, tmp_path: Path) -> None:
    """Localizing on a 100-node map with many features blocks the steps for about a second:
    cmd_vel still goes out every tick (zero: the robot stands still meanwhile)."""
    from snapnav.config import map_metadata, read_config
    from snapnav.core.navigator import Navigator
    from snapnav.io.pathmap import PathMap
    from test_bags import synthetic_run

    cfg = tmp_path / "localize.yaml"
    cfg.write_text(LOCALIZE_CONFIG)
    settings = read_config(cfg)
    assert settings.camera is not None
    frames, _, _ = synthetic_run(n=100, dt=0.1, speed_mps=0.15)
    homing = Navigator(settings.camera, settings.navigator).homing
    map_path = tmp_path / "long.snapmap"
    with PathMap.create(map_path, map_metadata(settings.camera, settings.navigator)) as m:
        for f in frames:
            m.append(homing.describe(f.image, None, f.stamp), f.stamp, (0.1, 0, 0, 0, 0, 0))
    h = harness(map_path=map_path, config_text=LOCALIZE_CONFIG)
    response = h.call("start_repeat", True)
    assert response.success, response.message
    t0 = h.now()
    h.start_pump(frames[40:], period_s=0.1)
    h.wait(lambda: any(s.startswith("repeat:repeating") for s in h.states), 90.0, "localized")
    h.stop_pump()
    h.wait(lambda: bool(h.diagnostics) and int(h.diagnostics[-1]["busy_ticks"]) > 10, 10.0,
           "the diagnostics")  # fmt: skip
    # the timer's commands, stamped with the node clock (a frame's command has its image's)
    frame_stamps = np.array(h.frame_stamps)
    ticks = [c[0] for c in h.stamped
             if c[0] >= t0 and np.min(np.abs(frame_stamps - c[0])) > 1e-6]  # fmt: skip
    # enough of the timer's own commands to judge their gaps (a fixed count of more than 20
    # failed on a machine that localized in 0.95 s: the count below is relative to that time)
    assert len(ticks) >= 10
    # the old loop published nothing for as long as a step ran (about a second here)
    assert max(np.diff(ticks)) < 0.5
    # zero while localizing: every command stamped before the state said "repeating" (less the
    # state message's own way here); the repeat's first commands after it may move the robot
    t_rep = next(t for t, st in h.state_times if st.startswith("repeat:repeating"))
    localizing = [c for c in h.stamped if t0 <= c[0] < t_rep - 0.3]
    span = t_rep - 0.3 - t0  # how long localizing blocked the steps (machine-dependent)
    assert span > 0.5, f"localizing took {span:.2f} s: too short to show anything"
    # the harness's node ticks at 20 Hz (``_rate_hz:=20.0``): at least half of those ticks
    assert len(localizing) >= 0.5 * span * 20.0, (len(localizing), span)
    assert all(c[1:] == (0.0, 0.0) for c in localizing)


@pytest.mark.ros
def test_ros1_launch_file_by_path_remaps_and_sets_parameters(
    ros_master: Any, tmp_path: Path
) -> None:
    """roslaunch launch/snapnav.launch (no catkin package): a remapped camera topic, a
    parameter set on the command line, services callable with rosservice."""
    import shutil
    import subprocess
    import time
    import xmlrpc.client

    roslaunch = shutil.which("roslaunch")
    if roslaunch is None:
        pytest.skip("roslaunch is not installed (Debian's python3-roslaunch)")
    launch = Path(__file__).resolve().parents[1] / "launch" / "snapnav.launch"
    cfg = tmp_path / "snapnav.yaml"
    cfg.write_text(NODE_CONFIG)
    log = (tmp_path / "roslaunch.log").open("w")
    proc = subprocess.Popen(
        [roslaunch, str(launch), f"map:={tmp_path / 'm.snapmap'}", f"config:={cfg}",
         "image:=/usb_cam/image_raw", "rate_hz:=10", f"python:={VENV_PYTHON}"],
        env=ros_master.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    rospy = ros_master.rospy
    try:
        rospy.wait_for_service("/snapnav/start_teach", timeout=60.0)
        assert rospy.get_param("/snapnav/rate_hz") == 10
        master = xmlrpc.client.ServerProxy(ros_master.env["ROS_MASTER_URI"])
        deadline = time.monotonic() + 20.0
        while True:
            _, _, state = master.getSystemState("/probe")
            subscribers = dict((topic, nodes) for topic, nodes in state[1])
            if "/snapnav" in subscribers.get("/usb_cam/image_raw", []):
                break
            assert time.monotonic() < deadline, f"not remapped: {subscribers}"
            time.sleep(0.1)
        assert "/snapnav" not in subscribers.get("/camera/rgb/image_raw", [])
        called = _ros_tool(ros_master, "rosservice", "call", "/snapnav/stop")
        assert "success: True" in called.stdout, called.stdout + called.stderr
    finally:
        _stop(proc, timeout_s=20.0)
        log.close()
    assert proc.poll() is not None
