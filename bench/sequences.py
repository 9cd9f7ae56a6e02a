"""Rendered benchmark frames: a taught drive, a closed-loop repeat of it and offset pairs.

The frames a benchmark times should be the frames a robot sees: rendered by the simulator
(``snapnav.sim``) along a taught path, with parallax, measured depth (a Kinect: 0.5–4 m, noisy)
and the inlier ratios of a real repeat. One :class:`Sequence` holds, for one scenario:

- ``teach``: every frame of the teach drive (the scripted operator, dense teach: every frame a
  node) with the robot's true pose and the operator's joystick twist;
- ``repeat``: every frame of a closed-loop dense repeat started beside the path (``START``), with
  the true pose and the node the navigator homed to;
- ``pairs``: for nodes spread along the path, a frame rendered from a pose behind and beside the
  node's, turned a few degrees (``PAIR_OFFSETS``), and the node's true pose relative to it —
  the twist a homing should point along.

Rendering takes minutes (``office`` at 30 Hz: 1,300 teach and 1,300 repeat frames), so sequences
are cached under ``bench/cache/`` (ignored by git) with the commit they were rendered at;
``--fresh`` renders again.

    .venv/bin/python bench/sequences.py            # render (or load) the sequences, print stats
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.frame import Frame
from snapnav.core.path import TaughtPath
from snapnav.sim import runner
from snapnav.sim.operator import Operator
from snapnav.sim.poses import Pose2D, wrap_angle
from snapnav.sim.procedural.scenario import procedural_scenario
from snapnav.sim.procedural.variation import Variation
from snapnav.sim.scenarios import Scenario, office
from snapnav.sim.simulation import Simulation

CACHE = Path(__file__).resolve().parent / "cache" / "sequences"
#: Bumped whenever what a cached sequence holds changes.
CACHE_VERSION = 1

#: Where the recorded repeat starts, from the teach start: (lateral m, heading rad).
START = {"office@30Hz": (0.15, math.radians(5.0)), "proc:hall:1": (-0.15, math.radians(-5.0))}
#: Ranges of the pair offsets from a node's pose: backwards (m), sideways (m), heading (rad).
PAIR_OFFSETS = {"back_m": (0.0, 0.3), "lateral_m": (-0.15, 0.15), "heading_rad": (-0.09, 0.09)}
FloatArray = NDArray[np.float64]


def scenarios() -> dict[str, Scenario]:
    """The benchmark scenarios: the office at a Kinect's 30 Hz (1 cm between dense nodes), and
    a procedural hall (walls beyond the depth range) in the reference variation (10 Hz)."""
    return {
        "office@30Hz": office().with_(camera_hz=30.0, name="office@30Hz"),
        "proc:hall:1": procedural_scenario("hall", 1, Variation.fixed(), half_resolution=False),
    }


@dataclass
class Drive:
    """The frames of one drive with the robot's true pose (x, y, yaw) at each capture."""

    images: list[NDArray[np.uint8]] = field(default_factory=list)
    depths: list[NDArray[np.float32]] = field(default_factory=list)
    stamps: list[float] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)
    #: teach: the operator's joystick twist (6,); repeat: zeros
    joystick: list[NDArray[np.float64]] = field(default_factory=list)
    #: repeat: the node the navigator homed to at this frame (-1: none, e.g. localizing)
    nodes: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.images)

    def frame(self, k: int, stamp: float | None = None) -> Frame:
        s = self.stamps[k] if stamp is None else stamp
        return Frame(self.images[k], s, self.depths[k])


@dataclass
class Pair:
    """A frame from ``pose`` and the taught ``node`` it should home to; ``truth`` is the node's
    pose in the robot frame at ``pose``: (forward m, left m, yaw rad)."""

    node: int
    image: NDArray[np.uint8]
    depth: NDArray[np.float32]
    pose: tuple[float, float, float]
    truth: tuple[float, float, float]


@dataclass
class Sequence:
    name: str
    scenario: Scenario
    teach: Drive
    repeat: Drive
    pairs: list[Pair]
    meta: dict[str, Any]

    @property
    def camera(self) -> CameraModel:
        return self.scenario.camera

    def inlier_share(self) -> dict[str, float]:
        """Share of the repeat's homings' matches RANSAC kept (as recorded while rendering)."""
        a = np.asarray(self.meta.get("repeat_inlier_share", []), dtype=np.float64)
        if a.size == 0:
            return {}
        return {"median": float(np.median(a)), "p10": float(np.percentile(a, 10)),
                "p90": float(np.percentile(a, 90))}  # fmt: skip


def relative_pose(frm: tuple[float, float, float], to: tuple[float, float, float]) -> FloatArray:
    """``to`` in the robot frame at ``frm``: (forward, left, yaw difference)."""
    dx, dy = to[0] - frm[0], to[1] - frm[1]
    c, s = math.cos(frm[2]), math.sin(frm[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(to[2] - frm[2])])


def teach_path(seq: Sequence, factory: Callable[[], Any]) -> TaughtPath:
    """The path a navigator from ``factory`` learns from the recorded teach frames (the
    joystick as recorded): the map for the benchmark's own configuration."""
    from snapnav.core.path import MapMetadata

    nav = factory()
    cam = seq.camera
    path = TaughtPath(MapMetadata(camera=cam, variant="dense", robot="diff_drive", name=seq.name))
    nav.start_teach(path)
    for k in range(len(seq.teach)):
        nav.teach_step(seq.teach.frame(k), seq.teach.joystick[k])
    nav.stop_teach()
    return path


# -- rendering ---------------------------------------------------------------------------------


def render(name: str, scenario: Scenario, n_pairs: int, seed: int = 0) -> Sequence:
    """Teach ``scenario`` (dense), repeat it from ``START[name]`` in closed loop, render pairs."""
    t0 = time.perf_counter()
    teach, repeat = Drive(), Drive()
    operator = Operator(scenario.script)
    shares: list[float] = []

    def on_teach(nav: Any, step: Any, frame: Frame, pose: Pose2D) -> Any:
        teach.images.append(frame.image)
        teach.depths.append(np.asarray(frame.depth, np.float32))
        teach.stamps.append(frame.stamp)
        teach.poses.append((pose.x, pose.y, pose.yaw))
        teach.joystick.append(np.asarray(operator.command(frame.stamp), np.float64))
        teach.nodes.append(-1)
        return step

    def on_repeat(nav: Any, step: Any, frame: Frame, pose: Pose2D) -> Any:
        repeat.images.append(frame.image)
        repeat.depths.append(np.asarray(frame.depth, np.float32))
        repeat.stamps.append(frame.stamp)
        repeat.poses.append((pose.x, pose.y, pose.yaw))
        repeat.joystick.append(np.zeros(6))
        h = getattr(step, "homing", None)
        node = getattr(step, "node_index", None)
        ok = h is not None and h.ok and node is not None and getattr(step, "from_map", True)
        repeat.nodes.append(int(node) if ok else -1)
        if ok and h.n_matches:
            shares.append(h.n_inliers / h.n_matches)
        return step

    lat, head = START[name]
    with Simulation(scenario) as sim:
        taught = runner.teach(sim, ["dense"], monitor=on_teach)
        t_teach = time.perf_counter() - t0
        path = taught.paths["dense"]
        node_poses = taught.node_poses["dense"]
        result = runner.repeat(
            sim, path, taught.path_poses(), "dense", runner.repeat_start(scenario, lat, head),
            runner.time_limit(scenario, taught.duration_s), monitor=on_repeat,
        )  # fmt: skip
        t_repeat = time.perf_counter() - t0 - t_teach
        pairs = _render_pairs(sim, node_poses, n_pairs, seed)
    meta = {
        "scenario": name,
        "camera_hz": scenario.camera_hz,
        "size": [scenario.camera.width, scenario.camera.height],
        "teach_frames": len(teach),
        "nodes": len(path),
        "repeat_frames": len(repeat),
        "repeat_start": [lat, head],
        "repeat_final_state": result.log.states[-1],
        "repeat_lateral_rms_m": result.metrics.lateral_rms_m,
        "repeat_inlier_share": shares,
        "node_poses": [list(p) for p in node_poses],
        "pair_offsets": PAIR_OFFSETS,
        "render_s": {"teach": t_teach, "repeat": t_repeat},
        "cache_version": CACHE_VERSION,
    }
    return Sequence(name, scenario, teach, repeat, pairs, meta)


def _render_pairs(
    sim: Simulation, node_poses: list[tuple[float, float, float]], n: int, seed: int
) -> list[Pair]:
    rng = np.random.default_rng(seed)
    last = len(node_poses) - 1
    nodes = np.linspace(10, last - 10, n).round().astype(int)
    out: list[Pair] = []
    for k, node in enumerate(nodes):
        target = node_poses[int(node)]
        back = rng.uniform(*PAIR_OFFSETS["back_m"])
        side = rng.uniform(*PAIR_OFFSETS["lateral_m"])
        turn = rng.uniform(*PAIR_OFFSETS["heading_rad"])
        pose = Pose2D(*target).offset(lateral_m=side, heading_rad=turn, forward_m=-back)
        sim.place(pose)
        frame = sim.capture(1000.0 + k)
        here = (pose.x, pose.y, pose.yaw)
        truth = relative_pose(here, target)
        out.append(Pair(int(node), frame.image, np.asarray(frame.depth, np.float32), here,
                        (float(truth[0]), float(truth[1]), float(truth[2]))))  # fmt: skip
    return out


# -- cache ---------------------------------------------------------------------------------------


def _pack(images: list[NDArray[Any]]) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
    """Images losslessly compressed into one byte buffer and the offsets of each."""
    blobs = [zlib.compress(np.ascontiguousarray(a).tobytes(), 1) for a in images]
    offsets = np.cumsum([0] + [len(b) for b in blobs]).astype(np.int64)
    return np.frombuffer(b"".join(blobs), np.uint8), offsets


def _unpack(
    buf: NDArray[np.uint8], offsets: NDArray[np.int64], shape: tuple[int, ...], dtype: Any
) -> Iterator[NDArray[Any]]:
    raw = buf.tobytes()
    for a, b in itertools.pairwise(offsets):
        yield np.frombuffer(zlib.decompress(raw[a:b]), dtype).reshape(shape).copy()


def save(seq: Sequence, directory: Path = CACHE) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {}
    for label, drive in (("teach", seq.teach), ("repeat", seq.repeat)):
        arrays[f"{label}_img"], arrays[f"{label}_img_off"] = _pack(drive.images)
        arrays[f"{label}_dep"], arrays[f"{label}_dep_off"] = _pack(drive.depths)
        arrays[f"{label}_stamps"] = np.asarray(drive.stamps)
        arrays[f"{label}_poses"] = np.asarray(drive.poses).reshape(-1, 3)
        arrays[f"{label}_joy"] = np.asarray(drive.joystick).reshape(-1, 6)
        arrays[f"{label}_nodes"] = np.asarray(drive.nodes, np.int64)
    arrays["pair_img"], arrays["pair_img_off"] = _pack([p.image for p in seq.pairs])
    arrays["pair_dep"], arrays["pair_dep_off"] = _pack([p.depth for p in seq.pairs])
    arrays["pair_nodes"] = np.asarray([p.node for p in seq.pairs], np.int64)
    arrays["pair_poses"] = np.asarray([p.pose for p in seq.pairs]).reshape(-1, 3)
    arrays["pair_truth"] = np.asarray([p.truth for p in seq.pairs]).reshape(-1, 3)
    arrays["meta"] = np.frombuffer(json.dumps(seq.meta).encode(), np.uint8)
    file = directory / f"{seq.name.replace(':', '_')}.npz"
    tmp = file.with_suffix(".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(file)
    return file


def load(name: str, directory: Path = CACHE) -> Sequence | None:
    file = directory / f"{name.replace(':', '_')}.npz"
    if not file.exists():
        return None
    z = np.load(file)
    meta = json.loads(z["meta"].tobytes().decode())
    if meta.get("cache_version") != CACHE_VERSION:
        return None
    sc = scenarios()[name]
    h, w = sc.camera.height, sc.camera.width
    drives = {}
    for label in ("teach", "repeat"):
        d = Drive(
            images=list(_unpack(z[f"{label}_img"], z[f"{label}_img_off"], (h, w, 3), np.uint8)),
            depths=list(_unpack(z[f"{label}_dep"], z[f"{label}_dep_off"], (h, w), np.float32)),
            stamps=[float(s) for s in z[f"{label}_stamps"]],
            poses=[tuple(map(float, p)) for p in z[f"{label}_poses"]],  # type: ignore[misc]
            joystick=list(z[f"{label}_joy"]),
            nodes=[int(n) for n in z[f"{label}_nodes"]],
        )
        drives[label] = d
    imgs = _unpack(z["pair_img"], z["pair_img_off"], (h, w, 3), np.uint8)
    deps = _unpack(z["pair_dep"], z["pair_dep_off"], (h, w), np.float32)
    pairs = [
        Pair(int(n), im, dp, tuple(map(float, p)), tuple(map(float, t)))  # type: ignore[arg-type]
        for n, im, dp, p, t in zip(
            z["pair_nodes"], imgs, deps, z["pair_poses"], z["pair_truth"], strict=True
        )
    ]
    return Sequence(name, sc, drives["teach"], drives["repeat"], pairs, meta)


def get(name: str, fresh: bool = False, n_pairs: int = 60) -> Sequence:
    """The sequence ``name`` from the cache, rendered (and cached) when missing or ``fresh``."""
    from provenance import git_commit

    seq = None if fresh else load(name)
    if seq is None or len(seq.pairs) < n_pairs:
        seq = render(name, scenarios()[name], n_pairs)
        seq.meta["rendered_at_commit"] = git_commit()
        save(seq)
    return seq


def describe_sequence(seq: Sequence) -> dict[str, Any]:
    """What a results file records about the frames it timed."""
    m = seq.meta
    return {
        "scenario": seq.name, "size": m["size"], "camera_hz": m["camera_hz"],
        "teach_frames": m["teach_frames"], "repeat_frames": m["repeat_frames"],
        "repeat_start_lateral_m_heading_rad": m["repeat_start"],
        "repeat_final_state": m["repeat_final_state"],
        "repeat_lateral_rms_m": m["repeat_lateral_rms_m"],
        "repeat_inlier_share": seq.inlier_share(), "pairs": len(seq.pairs),
        "pair_offsets": m["pair_offsets"], "rendered_at_commit": m.get("rendered_at_commit"),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fresh", action="store_true", help="render again even when cached")
    ap.add_argument("--pairs", type=int, default=60)
    args = ap.parse_args(argv)
    for name in scenarios():
        seq = get(name, args.fresh, args.pairs)
        print(json.dumps(describe_sequence(seq), indent=1))
    return 0


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    raise SystemExit(main())
