"""``snapnav teach --bag``, ``snapnav evaluate`` and ``snapnav config``: the recorded-run workflow.

- ``snapnav teach --bag RUN --image-topic T [--depth-topic D] [--cmd-topic C] [--joy-topic J]
  [--camera-info-topic I] [--config cfg.yaml] --out MAP`` builds a map from a recorded ROS 1 or
  ROS 2 bag with the Navigator's teach mode, exactly as on the robot.
- ``snapnav evaluate --map MAP --bag RUN [--out DIR]`` replays a recorded run against a map
  offline and writes the localization curve (magnitudes from sampled frames to every node) and
  the homing magnitudes along the run as PNG plots and CSV. The map is opened read-only.
- ``snapnav config --default [--out FILE]`` writes the complete, commented default configuration;
  ``snapnav config --check FILE`` validates one.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from snapnav.errors import SnapnavError

BagArg = Annotated[Path, typer.Option("--bag", help="ROS 1 .bag file or ROS 2 bag directory.")]
ImageTopic = Annotated[str, typer.Option("--image-topic", help="sensor_msgs/Image topic.")]
DepthTopic = Annotated[
    str | None, typer.Option("--depth-topic", help="Depth image topic (16UC1 mm or 32FC1 m).")
]
CmdTopic = Annotated[
    str | None, typer.Option("--cmd-topic", help="Operator command topic (Twist/TwistStamped).")
]
JoyTopic = Annotated[str | None, typer.Option("--joy-topic", help="sensor_msgs/Joy topic.")]
InfoTopic = Annotated[
    str | None, typer.Option("--camera-info-topic", help="sensor_msgs/CameraInfo topic.")
]
PoseTopic = Annotated[
    str | None, typer.Option("--pose-topic", help="Ground-truth PoseStamped/Odometry topic.")
]
ConfigOpt = Annotated[
    Path | None, typer.Option("--config", help="snapnav YAML configuration (docs/config.md).")
]
ToleranceOpt = Annotated[
    float, typer.Option("--depth-tolerance", help="Max image/depth stamp difference, s.")
]


def _fail(message: str) -> typer.Exit:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    return typer.Exit(code=1)


def _settings(config: Path | None) -> Any:
    from snapnav.config import Settings, read_config

    if config is not None:
        return read_config(config)
    from snapnav.core.navigator import NavigatorConfig

    return Settings(camera=None, navigator=NavigatorConfig())


def _topics(
    image: str,
    depth: str | None,
    info: str | None,
    cmd: str | None,
    joy: str | None,
    pose: str | None,
) -> Any:
    from snapnav.io.bags import RunTopics

    return RunTopics(image=image, depth=depth, camera_info=info, cmd=cmd, joy=joy, pose=pose)


def _run_camera(run: Any, settings: Any) -> Any:
    """The camera of a run: intrinsics from the bag's CameraInfo (if any) with the config's
    pose on the robot and depth model; else the config's camera."""
    base = settings.camera
    T = base.T_robot_camera if base is not None else None
    depth = base.depth if base is not None else None
    camera = run.camera(T_robot_camera=T, depth=depth)
    if camera is None:
        camera = base
    if camera is None:
        raise SnapnavError(
            "no camera model: the bag has no CameraInfo on the given topic and the config has "
            "no camera (pass --camera-info-topic or put a camera section in --config)"
        )
    return camera


# -- teach ---------------------------------------------------------------------------------------
def teach_from_bag(
    bag: Path,
    out: Path,
    topics: Any,
    settings: Any,
    *,
    depth_tolerance_s: float = 0.05,
) -> dict[str, Any]:
    """Teach a map from a recorded run with the Navigator; returns a summary."""
    from snapnav.config import map_metadata
    from snapnav.core.frame import Frame
    from snapnav.core.navigator import Navigator
    from snapnav.io.bags import OperatorCommand, RunReader
    from snapnav.io.pathmap import PathMap

    if out.exists():
        raise SnapnavError(f"{out} exists already; a map is never overwritten")
    with RunReader(bag, topics, depth_tolerance_s=depth_tolerance_s, joy=settings.joy) as run:
        camera = _run_camera(run, settings)
        nav = Navigator(camera, settings.navigator)
        frames = 0
        operator = np.zeros(6)  # the command in effect: the latest, zero once released
        with PathMap.create(out, map_metadata(camera, settings.navigator, bag.name)) as store:
            nav.start_teach(store)
            for event in run.events():
                if isinstance(event, OperatorCommand):
                    operator = event.twist if event.twist is not None else np.zeros(6)
                elif isinstance(event, Frame):
                    nav.teach_step(event, operator)
                    frames += 1
            nav.stop_teach()
            nodes = len(store)
        stats = run.stats
    return {"map": str(out), "frames": frames, "nodes": nodes, "commands": stats.commands,
            "frames_with_depth": stats.frames_with_depth, "notes": stats.notes}  # fmt: skip


# -- evaluate ------------------------------------------------------------------------------------
@dataclasses.dataclass
class AlongRun:
    """One row of the homing-along-the-run table."""

    frame: int
    stamp: float
    node: int
    magnitude: float
    ok: bool
    n_inliers: int
    localized: bool
    x: float = math.nan
    y: float = math.nan
    yaw: float = math.nan


def _homing_for_map(pathmap: Any, settings: Any) -> Any:
    from snapnav.core.homing import HomingConfig, VisualHoming

    homing_cfg = getattr(settings.navigator, "homing", None) or HomingConfig()
    meta = pathmap.metadata
    features = dataclasses.replace(
        homing_cfg.features, type=meta.feature_type, params=dict(meta.feature_params)
    )  # the map's detector, whatever the config says: descriptors must be comparable
    return VisualHoming(meta.camera, dataclasses.replace(homing_cfg, features=features))


def evaluate_run(
    map_path: Path,
    bag: Path,
    out: Path,
    topics: Any,
    settings: Any,
    *,
    curve_frames: int = 30,
    window: int = 5,
    every: int = 1,
    depth_tolerance_s: float = 0.05,
) -> dict[str, Any]:
    """Replay a run against a map (opened read-only) and write CSV and PNG results to ``out``.

    - Localization curve: for ``curve_frames`` frames spread over the run, the homing magnitude
      to every node and the localized node (the supervisor's
      :func:`~snapnav.core.localize.curve.localize_magnitudes`).
    - Along the run: every ``every``-th frame is homed to the nodes within ± ``window`` of the
      previous best node (all nodes until the first localization, and again after a loss); the
      row records the best node and its magnitude, plus the ground-truth pose if the bag has one.
    """
    from snapnav.core.frame import Frame
    from snapnav.core.localize.curve import localize_magnitudes
    from snapnav.io.bags import PoseSample, RunReader
    from snapnav.io.pathmap import PathMap

    out.mkdir(parents=True, exist_ok=True)
    with PathMap.open(map_path) as pathmap:
        n_nodes = len(pathmap)
        # the localization rules of the map's variant (supervisor.sparse / supervisor.dense)
        supervisor = getattr(settings.navigator, "supervisor", None)
        variant_cfg = getattr(supervisor, pathmap.metadata.variant, None)
        loc_cfg = getattr(variant_cfg, "localization", None)
        if n_nodes == 0:
            raise SnapnavError(f"map {map_path} has no nodes")
        homing = _homing_for_map(pathmap, settings)
        views = [pathmap.view(i) for i in range(n_nodes)]
        with RunReader(bag, topics, depth_tolerance_s=depth_tolerance_s, joy=settings.joy) as run:
            frames: list[tuple[int, Frame]] = []
            poses: list[PoseSample] = []
            for event in run.events():
                if isinstance(event, Frame):
                    frames.append((len(frames), event))
                elif isinstance(event, PoseSample):
                    poses.append(event)
        if not frames:
            raise SnapnavError(f"no frames on {topics.image} in {bag}")
        pose_t = np.array([p.stamp for p in poses])

        def pose_at(t: float) -> tuple[float, float, float]:
            if not poses:
                return math.nan, math.nan, math.nan
            return poses[int(np.argmin(np.abs(pose_t - t)))].xy_yaw

        # the localization curve on frames spread over the run
        count = max(1, min(curve_frames, len(frames)))
        picks = sorted({round(float(x)) for x in np.linspace(0, len(frames) - 1, count)})
        curve_rows: list[tuple[int, float, int, float]] = []
        curves: list[np.ndarray] = []
        best_nodes: list[int] = []
        for k in picks:
            _, frame = frames[k]
            view = homing.describe(frame.image, frame.depth, stamp=frame.stamp)
            mags = np.array([homing.home(view, v).magnitude for v in views])
            curves.append(mags)
            result = localize_magnitudes(mags, loc_cfg) if loc_cfg else localize_magnitudes(mags)
            best_nodes.append(result.index if result.index is not None else -1)
            curve_rows.extend((k, frame.stamp, i, float(m)) for i, m in enumerate(mags))

        # homing along the run, tracking the best node within a window
        rows: list[AlongRun] = []
        best: int | None = None
        for k, frame in frames[:: max(1, every)]:
            view = homing.describe(frame.image, frame.depth, stamp=frame.stamp)
            lo, hi = (0, n_nodes) if best is None else (
                max(0, best - window), min(n_nodes, best + window + 1))  # fmt: skip
            results = [(i, homing.home(view, views[i])) for i in range(lo, hi)]
            i_best, r_best = min(results, key=lambda ir: ir[1].magnitude)
            localized = bool(r_best.ok)
            best = i_best if localized else None
            x, y, yaw = pose_at(frame.stamp)
            rows.append(AlongRun(k, frame.stamp, i_best if localized else -1, r_best.magnitude,
                                 r_best.ok, r_best.n_inliers, localized, x, y, yaw))  # fmt: skip

    _write_csv(out / "localization_curve.csv", ["frame", "stamp", "node", "magnitude"],
               curve_rows)  # fmt: skip
    _write_csv(
        out / "localization_best.csv", ["frame", "stamp", "best_node"],
        [(k, frames[k][1].stamp, b) for k, b in zip(picks, best_nodes, strict=True)],
    )  # fmt: skip
    fields = [f.name for f in dataclasses.fields(AlongRun)]
    _write_csv(out / "homing_along_run.csv", fields,
               [dataclasses.astuple(r) for r in rows])  # fmt: skip
    _plot_localization(out / "localization_curve.png", picks, np.array(curves), best_nodes)
    _plot_along_run(out / "homing_along_run.png", rows)
    finite = [r.magnitude for r in rows if math.isfinite(r.magnitude)]
    summary = {
        "map": str(map_path), "bag": str(bag), "nodes": n_nodes, "frames": len(frames),
        "curve_frames": len(picks), "rows": len(rows),
        "localized_fraction": sum(r.localized for r in rows) / max(1, len(rows)),
        "median_magnitude": float(np.median(finite)) if finite else math.inf,
        "outputs": sorted(p.name for p in out.iterdir()),
    }  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _write_csv(path: Path, header: list[str], rows: Any) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_localization(path: Path, picks: list[int], curves: np.ndarray, best: list[int]) -> None:
    plt = _plt()
    fig, (ax_curve, ax_map) = plt.subplots(1, 2, figsize=(11, 4))
    try:
        finite = np.where(np.isfinite(curves), curves, np.nan)
        ax_curve.plot(finite[0], marker=".", label=f"frame {picks[0]}")
        if len(picks) > 1:
            ax_curve.plot(finite[-1], marker=".", label=f"frame {picks[-1]}")
        ax_curve.set_xlabel("node")
        ax_curve.set_ylabel("homing magnitude (failed: not drawn)")
        ax_curve.set_title("localization curve")
        ax_curve.legend()
        with np.errstate(divide="ignore", invalid="ignore"):
            img = np.log10(finite)
        extent = (-0.5, curves.shape[1] - 0.5, -0.5, len(picks) - 0.5)
        im = ax_map.imshow(
            img, aspect="auto", origin="lower", interpolation="nearest", extent=extent
        )
        rows = [i for i, b in enumerate(best) if b >= 0]
        ax_map.plot([best[i] for i in rows], rows, "r.", label="localized node")
        ax_map.set_xlabel("node")
        ax_map.set_ylabel("sampled frame #")
        ax_map.set_title("log10 magnitude, frame × node")
        fig.colorbar(im, ax=ax_map)
        ax_map.legend(loc="upper left")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)


def _plot_along_run(path: Path, rows: list[AlongRun]) -> None:
    plt = _plt()
    fig, (ax_m, ax_n) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    try:
        t = np.array([r.stamp for r in rows])
        t = t - t[0] if t.size else t
        mags = np.array([r.magnitude if math.isfinite(r.magnitude) else np.nan for r in rows])
        ax_m.plot(t, mags, ".-")
        failed = [tt for tt, r in zip(t, rows, strict=True) if not r.ok]
        if failed:
            ax_m.plot(failed, np.zeros(len(failed)), "rx", label="homing failed")
            ax_m.legend()
        ax_m.set_ylabel("homing magnitude to best node")
        ax_n.step(t, [r.node for r in rows], where="post")
        ax_n.set_ylabel("best node (-1: lost)")
        ax_n.set_xlabel("time since first frame, s")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)


# -- the commands ----------------------------------------------------------------------------------
def teach_command(
    bag: BagArg,
    out: Annotated[Path, typer.Option("--out", help="The map file to create.")],
    image_topic: ImageTopic = "/camera/rgb/image_raw",
    depth_topic: DepthTopic = None,
    cmd_topic: CmdTopic = None,
    joy_topic: JoyTopic = None,
    camera_info_topic: InfoTopic = None,
    config: ConfigOpt = None,
    depth_tolerance: ToleranceOpt = 0.05,
) -> None:
    """Build a map from a recorded run (ROS 1 .bag or ROS 2 bag directory)."""
    try:
        settings = _settings(config)
        topics = _topics(image_topic, depth_topic, camera_info_topic, cmd_topic, joy_topic, None)
        summary = teach_from_bag(bag, out, topics, settings, depth_tolerance_s=depth_tolerance)
    except SnapnavError as exc:
        raise _fail(str(exc)) from exc
    for note in summary["notes"]:
        typer.echo(f"note: {note}")
    typer.echo(
        f"taught {summary['nodes']} nodes from {summary['frames']} frames "
        f"({summary['frames_with_depth']} with depth, {summary['commands']} commands) → {out}"
    )


def evaluate_command(
    map_path: Annotated[Path, typer.Option("--map", help="The map to evaluate against.")],
    bag: BagArg,
    out: Annotated[Path | None, typer.Option("--out", help="Output directory.")] = None,
    image_topic: ImageTopic = "/camera/rgb/image_raw",
    depth_topic: DepthTopic = None,
    pose_topic: PoseTopic = None,
    config: ConfigOpt = None,
    curve_frames: Annotated[
        int, typer.Option("--curve-frames", help="Frames with a full localization curve.")
    ] = 30,
    window: Annotated[int, typer.Option("--window", help="Tracking window, ± nodes.")] = 5,
    every: Annotated[int, typer.Option("--every", help="Use every N-th frame along the run.")] = 1,
    depth_tolerance: ToleranceOpt = 0.05,
) -> None:
    """Replay a recorded run against a map offline: localization curve and homing magnitudes."""
    out_dir = out or Path(f"evaluate_{bag.stem}")
    try:
        settings = _settings(config)
        topics = _topics(image_topic, depth_topic, None, None, None, pose_topic)
        summary = evaluate_run(
            map_path, bag, out_dir, topics, settings, curve_frames=curve_frames, window=window,
            every=every, depth_tolerance_s=depth_tolerance,
        )  # fmt: skip
    except SnapnavError as exc:
        raise _fail(str(exc)) from exc
    typer.echo(
        f"{summary['rows']} frames against {summary['nodes']} nodes: localized "
        f"{100 * summary['localized_fraction']:.0f}%, median magnitude "
        f"{summary['median_magnitude']:.3f} → {out_dir}/"
    )


def config_command(
    default: Annotated[
        bool, typer.Option("--default", help="Write the complete, commented default file.")
    ] = False,
    check: Annotated[
        Path | None, typer.Option("--check", help="Validate a configuration file.")
    ] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Write here (else stdout).")] = None,
) -> None:
    """Write the default configuration or check one (docs/config.md)."""
    from snapnav.config import dump_config, read_config

    if default == (check is not None):
        raise _fail("give exactly one of --default or --check FILE")
    try:
        if check is not None:
            settings = read_config(check)
            camera = "from CameraInfo" if settings.camera is None else "given"
            typer.echo(f"{check}: valid (camera {camera})")
            return
        if out is not None and out.exists():
            raise SnapnavError(f"{out} exists already")
        text = dump_config(path=out)
    except SnapnavError as exc:
        raise _fail(str(exc)) from exc
    if out is None:
        typer.echo(text, nl=False)
    else:
        typer.echo(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add ``teach``, ``evaluate`` and ``config`` to the ``snapnav`` command."""
    app.command("teach")(teach_command)
    app.command("evaluate")(evaluate_command)
    app.command("config")(config_command)
