"""``snapnav teach --bag``, ``evaluate``, ``config`` and ``convert``: the recorded-run workflow.

- ``snapnav teach --bag RUN --image-topic T [--depth-topic D] [--cmd-topic C] [--joy-topic J]
  [--camera-info-topic I] [--config cfg.yaml] --out MAP`` builds a map from a recorded ROS 1 or
  ROS 2 bag with the Navigator's teach mode, exactly as on the robot.
- ``snapnav evaluate --map MAP --bag RUN [--out DIR]`` replays a recorded run against a map
  offline and writes the localization curve (magnitudes from sampled frames to every node) and
  the homing magnitudes along the run as PNG plots and CSV. The map is opened read-only.
- ``snapnav config --default [--out FILE]`` writes the complete, commented default configuration;
  ``snapnav config --check FILE`` validates one: it parses the file and then builds and runs
  everything it configures on a test frame (:func:`snapnav.config.check.check_settings`).
- ``snapnav convert SRC DST [--topic T]`` converts a bag between ROS 2 and ROS 1 with the
  destination's message definitions (:func:`snapnav.io.bags.convert_bag`), so that
  ``rosbag play`` of a converted ROS 2 bag feeds a ROS 1 node its CameraInfo.

Exit codes: 0 done, 1 a documented error (one line, ``error: …``), 2 a usage error (an option
out of range, neither or both of ``--default`` and ``--check``). A teach run that stores no node
leaves no map behind and exits 1.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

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
    typer.secho(f"error: {' '.join(str(message).split())}", fg=typer.colors.RED, err=True)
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
    experience: Annotated[
        str | None,
        typer.Option(
            "--experience",
            help="Add the run to the existing map --out as this experience (the path driven "
            "again under another light or season) instead of creating a map.",
        ),
    ] = None,
) -> None:
    """Build a map from a recorded run (ROS 1 .bag or ROS 2 bag directory), or add the run to
    an existing map as an experience."""
    try:
        settings = _settings(config)
        topics = _topics(image_topic, depth_topic, camera_info_topic, cmd_topic, joy_topic, None)
        if experience is not None:
            from snapnav.offline.experience import record_experience

            done = record_experience(bag, out, experience, topics, settings,
                                     depth_tolerance_s=depth_tolerance)  # fmt: skip
            typer.echo(
                f"experience {experience!r}: {done['recorded']} of {done['nodes']} nodes "
                f"recorded from {done['frames']} frames ({done['localized_frames']} placed on "
                f"the path, median {done['median_inliers']:.0f} inliers) → {out}"
            )
            return
        from snapnav.offline.teach import teach_from_bag

        summary = teach_from_bag(bag, out, topics, settings, depth_tolerance_s=depth_tolerance)
    except SnapnavError as exc:
        raise _fail(str(exc)) from None
    except OSError as exc:
        raise _fail(f"{exc.strerror or exc}: {exc.filename or out}") from None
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
        int, typer.Option("--curve-frames", min=1, help="Frames with a full localization curve.")
    ] = 30,
    window: Annotated[int, typer.Option("--window", min=0, help="Tracking window, ± nodes.")] = 5,
    every: Annotated[
        int, typer.Option("--every", min=1, help="Use every N-th frame along the run.")
    ] = 1,
    depth_tolerance: ToleranceOpt = 0.05,
) -> None:
    """Replay a recorded run against a map offline: localization curve and homing magnitudes."""
    out_dir = out or Path(f"evaluate_{bag.stem}")
    try:
        settings = _settings(config)
        topics = _topics(image_topic, depth_topic, None, None, None, pose_topic)
        from snapnav.offline.evaluate import evaluate_run

        summary = evaluate_run(
            map_path, bag, out_dir, topics, settings, curve_frames=curve_frames, window=window,
            every=every, depth_tolerance_s=depth_tolerance,
        )  # fmt: skip
    except SnapnavError as exc:
        raise _fail(str(exc)) from None
    except OSError as exc:
        raise _fail(f"{exc.strerror or exc}: {exc.filename or out_dir}") from None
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
    """Write the default configuration or check one (docs/config.md).

    ``--check`` parses the file, then builds the navigator, robot model and detector it
    configures and runs them on a test frame: "valid" means it runs.
    """
    from snapnav.config import dump_config, read_config
    from snapnav.config.check import check_settings

    if default == (check is not None):
        raise typer.BadParameter("give exactly one of --default or --check FILE")
    try:
        if check is not None:
            settings = read_config(check)
            notes = check_settings(settings)
            camera = "from CameraInfo" if settings.camera is None else "given"
            typer.echo(f"{check}: valid (camera {camera}; {'; '.join(notes)})")
            return
        if out is not None and out.exists():
            raise SnapnavError(f"{out} exists already")
        text = dump_config(path=out)
    except SnapnavError as exc:
        raise _fail(f"{check}: {exc}" if check is not None and str(check) not in str(exc)
                    else str(exc)) from None  # fmt: skip
    except OSError as exc:
        raise _fail(f"cannot write {out}: {exc.strerror or exc}") from None
    if out is None:
        typer.echo(text, nl=False)
    else:
        typer.echo(f"wrote {out}")


def convert_command(
    src: Annotated[Path, typer.Argument(help="The bag to convert (ROS 1 .bag or ROS 2 dir).")],
    dst: Annotated[Path, typer.Argument(help="The bag to write: .bag is ROS 1, else ROS 2.")],
    topic: Annotated[
        list[str] | None, typer.Option("--topic", help="Convert only this topic (repeatable).")
    ] = None,
) -> None:
    """Convert a bag between ROS 2 and ROS 1 with the destination's message definitions (so
    rosbag play and rospy accept CameraInfo)."""
    from snapnav.io.bags import convert_bag

    try:
        convert_bag(src, dst, topic or ())
    except SnapnavError as exc:
        raise _fail(str(exc)) from None
    typer.echo(f"wrote {dst}")


def register(app: typer.Typer) -> None:
    """Add ``teach``, ``evaluate``, ``config`` and ``convert`` to the ``snapnav`` command."""
    app.command("convert")(convert_command)
    app.command("teach")(teach_command)
    app.command("evaluate")(evaluate_command)
    app.command("config")(config_command)
