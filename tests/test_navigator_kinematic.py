"""Closed loop on ground truth: teach a gently curved path in a synthetic world, repeat it.

The world is random 3D points in a short corridor seen through a Kinect-like camera
(:mod:`synthetic_world`); the robot is a unicycle integrated under the commanded (vx, ωz). The
Navigator runs the real matcher, homing, supervisor and arbiter. Assertions are on the robot's
true pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

import snapnav
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath, Variant
from snapnav.core.supervisor import SparseConfig, SupervisorConfig, SupervisorState
from synthetic_world import PointWorld, Unicycle, distance_to_polyline

DT = 0.1


def operator(t: float) -> tuple[float, float]:
    """A gentle left curve: 1 s straight, 5 s at 0.06 rad/s, 2 s straight, at 0.3 m/s."""
    if t < 1.0:
        return 0.3, 0.0
    if t < 6.0:
        return 0.3, 0.06
    if t < 8.0:
        return 0.3, 0.0
    return 0.0, 0.0


@dataclass
class Taught:
    path: TaughtPath
    poses: np.ndarray  # (N×3) true pose at every teach frame
    world: PointWorld


def teach(variant: Variant, config: NavigatorConfig | None = None) -> Taught:
    cam = snapnav.kinect_camera()
    world = PointWorld(cam)
    nav = Navigator(cam, config or NavigatorConfig(variant=variant))
    path = TaughtPath(MapMetadata(camera=cam, variant=variant))
    robot = Unicycle()
    nav.start_teach(path)
    poses = []
    for k in range(86):
        t = k * DT
        vx, wz = operator(t)
        out = nav.teach_step(world.view(*robot.pose, stamp=t), (vx, 0, 0, 0, 0, wz))
        poses.append(robot.pose)
        robot.move(out.command.twist_robot[0], out.command.twist_robot[5], DT)
    nav.stop_teach()
    return Taught(path, np.array(poses), world)


@dataclass
class Run:
    state: SupervisorState
    lateral_m: float  # final distance across the taught path's last heading
    along_m: float  # final distance along it (positive: beyond the end)
    ticks: int
    lateral_trace: list[float]


def lateral_to_path(x: float, y: float, poses: np.ndarray) -> float:
    """Unsigned distance from (x, y) to the taught polyline, extended 1 m along its last heading
    (so that running past the end does not count as a lateral error)."""
    xe, ye, the = poses[-1]
    line = np.vstack((poses[:, :2], [xe + math.cos(the), ye + math.sin(the)]))
    return distance_to_polyline(x, y, line)[0]


def repeat(
    taught: Taught,
    variant: Variant,
    start: tuple[float, float, float],
    config: NavigatorConfig | None = None,
    localize: bool = False,
    max_ticks: int = 600,
) -> Run:
    nav = Navigator(taught.path.metadata.camera, config or NavigatorConfig(variant=variant))
    robot = Unicycle(*start)
    nav.start_repeat(taught.path, localize=localize)
    trace = []
    state = nav.state
    k = 0
    for k in range(max_ticks):
        out = nav.step(taught.world.view(*robot.pose, stamp=50.0 + k * DT))
        c = out.command.twist_robot
        robot.move(c[0], c[5], DT)
        trace.append(lateral_to_path(robot.x, robot.y, taught.poses))
        state = out.state
        if state in (SupervisorState.FINISHED, SupervisorState.LOST):
            break
    xe, ye, the = taught.poses[-1]
    dx, dy = robot.x - xe, robot.y - ye
    along = dx * math.cos(the) + dy * math.sin(the)
    lateral = -dx * math.sin(the) + dy * math.cos(the)
    return Run(state, abs(lateral), along, k + 1, trace)


@pytest.fixture(scope="module")
def dense_path() -> Taught:
    return teach("dense")


@pytest.fixture(scope="module")
def sparse_path() -> Taught:
    return teach("sparse")


def test_teach_records_dense_every_frame_and_sparse_few_nodes(
    dense_path: Taught, sparse_path: Taught
) -> None:
    assert len(dense_path.path) == 86
    assert 4 <= len(sparse_path.path) <= 12
    # the taught path is the intended curve: 2.4 m forward, turned 0.3 rad to the left
    assert dense_path.poses[-1][2] == pytest.approx(0.3, abs=0.01)
    assert dense_path.poses[-1][1] > 0.3


def test_dense_repeat_from_a_lateral_offset_converges_onto_the_path(dense_path: Taught) -> None:
    run = repeat(dense_path, "dense", (0.0, 0.2, 0.0))
    assert run.state is SupervisorState.FINISHED
    assert run.lateral_trace[0] > 0.18
    assert max(run.lateral_trace[-20:]) < 0.05  # on the path over the last two seconds
    assert run.lateral_m < 0.05
    assert abs(run.along_m) < 0.1  # and at its end


def test_dense_repeat_from_the_other_side(dense_path: Taught) -> None:
    run = repeat(dense_path, "dense", (0.0, -0.2, 0.0))
    assert run.state is SupervisorState.FINISHED
    assert run.lateral_m < 0.05
    assert abs(run.along_m) < 0.1


def test_sparse_repeat_from_a_lateral_offset_reaches_the_end_closer_to_the_path(
    sparse_path: Taught,
) -> None:
    run = repeat(sparse_path, "sparse", (0.0, 0.2, 0.0))
    assert run.state is SupervisorState.FINISHED
    # sparse corrects a lateral offset slowly (thesis 7.1.1), but it does correct it
    assert run.lateral_m < 0.15
    assert run.lateral_m < 0.7 * 0.2
    assert abs(run.along_m) < 0.25


def test_dense_localized_start_mid_path_passes_the_double_check(dense_path: Taught) -> None:
    k = 30
    x, y, th = dense_path.poses[k]
    run = repeat(dense_path, "dense", (x, y + 0.05, th), localize=True)
    assert run.state is SupervisorState.FINISHED
    assert run.lateral_m < 0.05


def test_sparse_threshold_arrival_also_completes(sparse_path: Taught) -> None:
    cfg = NavigatorConfig(
        variant="sparse", supervisor=SupervisorConfig(sparse=SparseConfig(arrival="threshold"))
    )
    run = repeat(sparse_path, "sparse", (0.0, 0.2, 0.0), config=cfg)
    assert run.state is SupervisorState.FINISHED
    assert run.lateral_m < 0.15
