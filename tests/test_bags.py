"""Bags without ROS: a run written as a ROS 1 / ROS 2 bag and read back as frames and commands."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snapnav.core.camera import DepthModel, kinect_camera
from snapnav.core.frame import Frame
from snapnav.errors import BagError
from snapnav.io.bags import (
    OperatorCommand,
    PoseSample,
    RunBagWriter,
    RunReader,
    RunTopics,
    as_pose_matrix,
    matrix_to_quaternion,
    quaternion_to_matrix,
    write_run_bag,
)
from snapnav.io.messages import JoyMapping, seconds_to_sec_nsec, to_image_fields

CAM = kinect_camera().with_(width=64, height=48, cx=31.5, cy=23.5, fx=60.0, fy=60.0)


def synthetic_frames(n: int = 6, t0: float = 10.0, dt: float = 0.1) -> list[Frame]:
    rng = np.random.default_rng(1)
    frames = []
    for i in range(n):
        image = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
        depth = np.full((48, 64), 1.0 + 0.1 * i, np.float32)
        depth[0, 0] = np.nan  # a missing measurement
        frames.append(Frame(image=image, stamp=t0 + dt * i, depth=depth))
    return frames


@pytest.mark.parametrize("name", ["run_ros2", "run.bag", "run_mcap"])
def test_round_trip(tmp_path: Path, name: str) -> None:
    frames = synthetic_frames()
    commands = [(f.stamp - 0.01, [0.2, 0, 0, 0, 0, 0.05 * i]) for i, f in enumerate(frames)]
    poses = [(f.stamp, (0.02 * i, 0.01, 0.1 * i)) for i, f in enumerate(frames)]
    storage: Any = "mcap" if "mcap" in name else "sqlite3"
    counts = write_run_bag(tmp_path / name, frames, commands, poses, CAM, storage=storage)
    assert counts == {"image": 6, "depth": 6, "camera_info": 6, "cmd": 6, "pose": 6}
    with RunReader(tmp_path / name) as run:
        cam = run.camera(T_robot_camera=CAM.T_robot_camera, depth=CAM.depth)
        events = list(run.events())
    assert cam is not None
    assert cam.to_dict() == CAM.to_dict()
    got_frames = [e for e in events if isinstance(e, Frame)]
    got_cmds = [e for e in events if isinstance(e, OperatorCommand)]
    got_poses = [e for e in events if isinstance(e, PoseSample)]
    assert [f.stamp for f in got_frames] == pytest.approx([f.stamp for f in frames], abs=1e-9)
    for a, b in zip(got_frames, frames, strict=True):
        np.testing.assert_array_equal(a.image, b.image)
        assert a.depth is not None
        assert b.depth is not None
        np.testing.assert_allclose(a.depth[1:, 1:], b.depth[1:, 1:])
        assert a.depth[0, 0] == 0.0  # missing stays missing (0 m is below every depth range)
    assert len(got_cmds) == 6
    np.testing.assert_allclose(got_cmds[3].twist, [0.2, 0, 0, 0, 0, 0.15])  # type: ignore[arg-type]
    assert got_poses[4].xy_yaw == pytest.approx((0.08, 0.01, 0.4))
    stamps = [e.stamp for e in events]  # the stream is in time order
    assert stamps == sorted(stamps)


def test_depth_pairing_tolerance_and_size(tmp_path: Path) -> None:
    frames = synthetic_frames(4)
    path = tmp_path / "run"
    with RunBagWriter(path, CAM) as w:
        for i, f in enumerate(frames):
            w.write_frame(Frame(image=f.image, stamp=f.stamp))  # images only
            if i == 0:
                continue  # frame 0 gets no depth at all
            offset = 0.02 if i != 2 else 0.07  # frame 2's depth is too far off in time
            w.write_depth(f.stamp + offset, np.full((48, 64), float(i), np.float32))
        late = frames[-1].stamp + 0.3
        w.write_frame(Frame(image=frames[0].image, stamp=late))
        w.write_depth(late, np.ones((10, 10), np.float32))  # not registered to the image
    with RunReader(path, depth_tolerance_s=0.05) as run:
        got = list(run.frames())
        stats = run.stats
    assert [f.depth is not None for f in got] == [False, True, False, True, False]
    assert got[1].depth is not None
    assert float(got[1].depth[0, 0]) == 1.0
    assert stats.depth_size_mismatch == 1
    assert stats.frames_with_depth == 2


def test_ros1_rgb8_joy_and_out_of_order_frames(tmp_path: Path) -> None:
    """A foreign ROS 1 bag: rgb8 images, a Joy topic, a repeated image stamp."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    Image, Joy = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/Joy"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[..., 0] = 255  # pure red
    f = to_image_fields(rgb, "rgb8")
    path = tmp_path / "foreign.bag"

    def header(t: float) -> Any:
        sec, nsec = seconds_to_sec_nsec(t)
        return Header(seq=0, stamp=Time(sec=sec, nanosec=nsec), frame_id="cam")

    with Writer(path) as w:
        ci = w.add_connection("/usb_cam/image_raw", Image.__msgtype__, typestore=ts)
        cj = w.add_connection("/joy", Joy.__msgtype__, typestore=ts)
        for t in (1.0, 1.1, 1.1, 1.2):
            msg = Image(header=header(t), height=4, width=6, encoding="rgb8", is_bigendian=0,
                        step=f.step, data=np.frombuffer(f.data, np.uint8))  # fmt: skip
            w.write(ci, round(t * 1e9), ts.serialize_ros1(msg, Image.__msgtype__))
        for t, button in ((1.05, 1), (1.15, 0)):
            joy = Joy(header=header(t), axes=np.array([0.0, 1.0], np.float32),
                      buttons=np.array([0, 0, 0, 0, button], np.int32))  # fmt: skip
            w.write(cj, round(t * 1e9), ts.serialize_ros1(joy, Joy.__msgtype__))
    topics = RunTopics(image="/usb_cam/image_raw", depth=None, camera_info=None, cmd=None,
                       joy="/joy", pose=None)  # fmt: skip
    with RunReader(path, topics, joy=JoyMapping(scale_linear_mps=0.3)) as run:
        events = list(run.events())
        assert run.camera() is None
        assert run.stats.frames_out_of_order == 1
    frames = [e for e in events if isinstance(e, Frame)]
    assert len(frames) == 3
    np.testing.assert_array_equal(frames[0].image[0, 0], [0, 0, 255])  # BGR now
    cmds = [e for e in events if isinstance(e, OperatorCommand)]
    assert cmds[0].twist is not None
    assert cmds[0].twist[0] == pytest.approx(0.3)
    assert cmds[1].twist is None  # dead-man released
    assert [type(e).__name__ for e in events] == [
        "Frame", "OperatorCommand", "Frame", "OperatorCommand", "Frame",
    ]  # fmt: skip


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        RunReader(tmp_path / "nope").open()
    path = tmp_path / "run"
    write_run_bag(path, synthetic_frames(2), camera=CAM)
    with pytest.raises(BagError, match=r"image topic '/cam' is not in bag .*/camera/rgb/image_raw"):
        RunReader(path, RunTopics(image="/cam")).open()
    with pytest.raises(BagError, match="carries sensor_msgs/msg/CameraInfo, expected"):
        RunReader(path, RunTopics(image="/camera/rgb/camera_info")).open()
    with pytest.raises(BagError, match="cmd topic '/cmd_vel' is not in bag"):
        RunReader(path, strict=True).open()
    with RunReader(path) as run:  # not strict: absent optional streams are noted
        assert any("cmd topic" in note for note in run.stats.notes)
    with pytest.raises(BagError, match="exists already"):
        write_run_bag(path, [])
    with pytest.raises(BagError, match="not open"):
        list(RunReader(path).events())


def test_uint16_depth_is_written_in_metres(tmp_path: Path) -> None:
    cam = CAM.with_(depth=DepthModel(scale=0.001))
    depth_mm = np.full((48, 64), 1500, np.uint16)
    frame = Frame(image=np.zeros((48, 64), np.uint8), stamp=1.0, depth=depth_mm)
    write_run_bag(tmp_path / "run", [frame], camera=cam, depth_encoding="16UC1")
    with RunReader(tmp_path / "run") as run:
        (got,) = list(run.frames())
    assert got.depth is not None
    np.testing.assert_allclose(got.depth, 1.5)
    assert got.image.ndim == 2


def test_pose_helpers() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = quaternion_to_matrix(*q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        back = np.array(matrix_to_quaternion(R))
        assert np.allclose(back, q) or np.allclose(back, -q)
    T = as_pose_matrix((1.0, 2.0, math.pi / 2))
    np.testing.assert_allclose(T[:2, :2], [[0, -1], [1, 0]], atol=1e-12)
    assert PoseSample(0.0, T).xy_yaw == pytest.approx((1.0, 2.0, math.pi / 2))
    with pytest.raises(ValueError, match="pose must be"):
        as_pose_matrix((1.0, 2.0))


# -- a synthetic run: a textured wall approached by a forward-looking camera --------------
def wall_texture(seed: int = 0, size: int = 1200) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((size, size), 128, np.uint8)
    for _ in range(900):
        c = (int(rng.integers(0, size)), int(rng.integers(0, size)))
        r, colour = int(rng.integers(4, 30)), int(rng.integers(0, 256))
        if rng.random() < 0.5:
            cv2.circle(img, c, r, colour, -1)
        else:
            cv2.rectangle(img, c, (c[0] + r, c[1] + r), colour, -1)
    return cv2.GaussianBlur(img, (3, 3), 0)


WALL_CAM = kinect_camera().with_(width=320, height=240, cx=159.5, cy=119.5, fx=300.0, fy=300.0)


def wall_view(texture: np.ndarray, z_m: float, x_m: float = 0.0) -> np.ndarray:
    """The image of a fronto-parallel wall ``z_m`` ahead, camera ``x_m`` to the side."""
    import cv2

    px_per_m = 200.0  # texture resolution on the wall
    s = WALL_CAM.fx / (z_m * px_per_m)
    cx, cy = texture.shape[1] / 2 + x_m * px_per_m, texture.shape[0] / 2
    M = np.array([[s, 0, WALL_CAM.cx - s * cx], [0, s, WALL_CAM.cy - s * cy]])
    return cv2.warpAffine(texture, M, (WALL_CAM.width, WALL_CAM.height), flags=cv2.INTER_AREA)


def synthetic_run(
    n: int = 24, speed_mps: float = 0.2, t0: float = 5.0, dt: float = 0.25, x_m: float = 0.0
) -> tuple[list[Frame], list[tuple[float, list[float]]], list[tuple[float, tuple[float, ...]]]]:
    """Frames, operator commands and planar ground-truth poses of driving towards a wall."""
    texture = wall_texture()
    frames, commands, poses = [], [], []
    for i in range(n):
        t = t0 + dt * i
        z = 5.0 - speed_mps * dt * i
        frames.append(Frame(image=wall_view(texture, z, x_m), stamp=t,
                            depth=np.full((240, 320), z, np.float32)))  # fmt: skip
        commands.append((t - 0.01, [speed_mps, 0.0, 0.0, 0.0, 0.0, 0.0]))
        poses.append((t, (5.0 - z, -x_m, 0.0)))
    return frames, commands, poses


def test_evaluate_localizes_a_run_and_leaves_the_map_alone(tmp_path: Path) -> None:
    import csv
    import hashlib
    import json
    from types import SimpleNamespace

    from snapnav.config import Settings
    from snapnav.core.features import FeatureConfig
    from snapnav.core.homing import HomingConfig, VisualHoming
    from snapnav.core.path import MapMetadata
    from snapnav.io.pathmap import PathMap
    from snapnav.offline.evaluate import evaluate_run

    homing_cfg = HomingConfig(features=FeatureConfig(max_features=300))
    frames, commands, _poses = synthetic_run(n=16)
    # a map of every 3rd frame of the taught run (built directly: no Navigator needed)
    homing = VisualHoming(WALL_CAM, homing_cfg)
    map_path = tmp_path / "wall.snapmap"
    meta = MapMetadata(camera=WALL_CAM, feature_type=homing_cfg.features.type)
    with PathMap.create(map_path, meta) as m:
        for f in frames[::3]:
            m.append(homing.describe(f.image, f.depth), stamp=f.stamp, command_twist=commands[0][1])
    digest = hashlib.sha256(map_path.read_bytes()).hexdigest()
    # the repeat run: the same approach 5 cm to the side, recorded as a bag
    rframes, rcommands, rposes = synthetic_run(n=16, x_m=0.05, t0=50.0)
    bag = tmp_path / "repeat"
    write_run_bag(bag, rframes, rcommands, rposes, WALL_CAM)
    settings = Settings(camera=None, navigator=SimpleNamespace(homing=homing_cfg))
    out = tmp_path / "eval"
    topics = RunTopics(pose="/ground_truth/pose")
    summary = evaluate_run(map_path, bag, out, topics, settings, curve_frames=4, window=2)
    assert hashlib.sha256(map_path.read_bytes()).hexdigest() == digest  # read-only
    assert summary["frames"] == 16
    assert summary["localized_fraction"] > 0.9
    for name in ("localization_curve.csv", "localization_curve.png", "homing_along_run.csv",
                 "homing_along_run.png", "localization_best.csv", "summary.json"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    with (out / "homing_along_run.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    nodes = [int(r["node"]) for r in rows]
    assert nodes[0] == 0
    assert nodes[-1] == 5  # the last frame is the last node's place
    assert all(b >= a for a, b in itertools.pairwise(nodes))  # moves along the path
    assert float(rows[3]["x"]) == pytest.approx(0.15)  # ground truth joined by stamp
    with (out / "localization_curve.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 4 * 6  # 4 sampled frames × 6 nodes
    assert json.loads((out / "summary.json").read_text())["nodes"] == 6


def cli() -> Any:
    import typer

    from snapnav.cli.bagtools import register

    app = typer.Typer()
    register(app)
    return app


def test_cli_teach_from_bag_then_evaluate(tmp_path: Path) -> None:
    """The bag round trip: a run written as a bag, taught from, evaluated against."""
    pytest.importorskip("snapnav.core.navigator")
    from typer.testing import CliRunner

    from snapnav.io.pathmap import PathMap

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(
        "variant: sparse\nhoming: {features: {max_features: 300}}\n"
        "camera: {fx: 300, fy: 300, cx: 159.5, cy: 119.5, width: 320, height: 240}\n"
    )
    frames, commands, poses = synthetic_run(n=24)
    teach_bag = tmp_path / "teach.bag"  # a ROS 1 bag
    write_run_bag(teach_bag, frames, commands, poses, WALL_CAM)
    runner = CliRunner()
    map_path = tmp_path / "wall.snapmap"
    result = runner.invoke(cli(), [
        "teach", "--bag", str(teach_bag), "--image-topic", "/camera/rgb/image_raw",
        "--depth-topic", "/camera/depth/image_raw", "--cmd-topic", "/cmd_vel",
        "--camera-info-topic", "/camera/rgb/camera_info", "--config", str(cfg),
        "--out", str(map_path),
    ])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "taught" in result.output
    with PathMap.open(map_path) as m:
        n_nodes = len(m)
        assert n_nodes >= 2
        assert m.metadata.variant == "sparse"
        recorded = [m.command(i)[0] for i in range(n_nodes)]  # the operator's, rate limited
        assert max(recorded) == pytest.approx(0.2, abs=0.02)
    again = runner.invoke(cli(), ["teach", "--bag", str(teach_bag), "--out", str(map_path)])
    assert again.exit_code == 1
    assert "exists already" in again.output

    rframes, rcommands, rposes = synthetic_run(n=24, x_m=0.05, t0=40.0)
    repeat_bag = tmp_path / "repeat"  # a ROS 2 bag
    write_run_bag(repeat_bag, rframes, rcommands, rposes, WALL_CAM)
    out = tmp_path / "eval"
    result = runner.invoke(cli(), [
        "evaluate", "--map", str(map_path), "--bag", str(repeat_bag), "--out", str(out),
        "--depth-topic", "/camera/depth/image_raw", "--pose-topic", "/ground_truth/pose",
        "--config", str(cfg), "--curve-frames", "3", "--every", "2",
    ])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "localized" in result.output
    assert (out / "homing_along_run.png").stat().st_size > 0
    assert (out / "localization_curve.png").stat().st_size > 0
    bad = runner.invoke(cli(), ["evaluate", "--map", str(tmp_path / "no.snapmap"),
                                "--bag", str(repeat_bag), "--out", str(out)])  # fmt: skip
    assert bad.exit_code == 1


def test_cli_config_default_and_check(tmp_path: Path) -> None:
    pytest.importorskip("snapnav.core.navigator")
    from typer.testing import CliRunner

    runner = CliRunner()
    target = tmp_path / "snapnav.yaml"
    result = runner.invoke(cli(), ["config", "--default", "--out", str(target)])
    assert result.exit_code == 0, result.output
    assert "arbiter:" in target.read_text()
    ok = runner.invoke(cli(), ["config", "--check", str(target)])
    assert ok.exit_code == 0
    assert "valid" in ok.output
    target.write_text("arbiter: {limits: {max_vx: 1}}\n")
    bad = runner.invoke(cli(), ["config", "--check", str(target)])
    assert bad.exit_code == 1
    assert "arbiter.limits.max_vx: unknown key (did you mean 'max_vx_mps'?)" in bad.output
    assert runner.invoke(cli(), ["config"]).exit_code == 2  # a usage error


def test_a_clock_from_zero_is_written_as_valid_ros_time(tmp_path: Path) -> None:
    """ROS time zero means "no time" (rosbag play drops it): a simulated clock is shifted."""
    from snapnav.errors import BagError
    from snapnav.io.bags import RunBagWriter, RunReader, RunTopics

    frames, commands, poses = synthetic_run(n=3, t0=0.0, dt=0.1)
    bag = tmp_path / "sim.bag"
    write_run_bag(bag, frames, commands, poses, WALL_CAM)  # commands at -0.01 s: still valid
    with RunReader(bag, RunTopics()) as reader:
        stamps = [f.stamp for f in reader.frames()]
    assert stamps == pytest.approx([1.0, 1.1, 1.2])
    with RunBagWriter(tmp_path / "late.bag", WALL_CAM) as w:
        w.write_frame(frames[1])  # 0.1 s: the clock starts at 1 s from here
        with pytest.raises(BagError, match="after zero"):
            w.write_command(-2.0, [0.0] * 6)
    with RunBagWriter(tmp_path / "real.bag", WALL_CAM) as w:
        w.write_image(1.7e9, frames[0].image)  # a real clock is written as it is
        assert w.time_offset_s == 0.0


def test_snapnav_convert_writes_ros1_definitions(tmp_path: Path) -> None:
    """A ROS 2 run bag converted to ROS 1 carries the Noetic CameraInfo (MD5 c9a58c…), which
    rospy accepts, and keeps the camera."""
    import typer
    from rosbags.rosbag1 import Reader
    from typer.testing import CliRunner

    from snapnav.cli.bagtools import register
    from snapnav.io.bags import RunReader, RunTopics

    frames, commands, poses = synthetic_run(n=3)
    write_run_bag(tmp_path / "ros2", frames, commands, poses, WALL_CAM)
    app = typer.Typer(add_completion=False)
    register(app)
    dst = tmp_path / "run.bag"
    result = CliRunner().invoke(app, ["convert", str(tmp_path / "ros2"), str(dst)])
    assert result.exit_code == 0, result.output
    with Reader(dst) as r:
        digests = {c.msgtype: c.digest for c in r.connections}
    assert digests["sensor_msgs/msg/CameraInfo"] == "c9a58c1b0b154e0e6da7578cb991d214"
    with RunReader(dst, RunTopics()) as reader:
        camera = reader.camera()
    assert camera is not None
    assert (camera.fx, camera.cx, camera.width) == (WALL_CAM.fx, WALL_CAM.cx, WALL_CAM.width)
    again = CliRunner().invoke(app, ["convert", str(tmp_path / "ros2"), str(dst)])
    assert again.exit_code == 1
    assert "exists already" in again.output
