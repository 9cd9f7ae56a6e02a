"""``snapnav sim SCENARIO``: teach and repeat one simulated scenario and write its report.

    snapnav sim office --variant dense --offset 0.3,10deg --out runs/office
    snapnav sim harbor --wind 3 --waves 0.25
    snapnav sim twin_walls

Scenarios: ``office``, ``twin_walls``, ``harbor``, ``harbor_short``, ``mini``
(:mod:`snapnav.sim.scenarios`).
``--offset LAT,HEADING`` moves the repeat start LAT metres to the left and turns it by HEADING
(radians, or degrees with a ``deg`` suffix); it may be given several times. ``--obstacle
crossing|standing`` puts a person on the path during the repeats (``office``, ``mini``;
:mod:`snapnav.sim.obstacles`); the table then shows the ground-truth minimum clearance and the
stops for it.

The report directory is created and checked for writing before the run starts, so a bad
``--out`` fails at once, not after the simulation. Exit codes: 0 done, 1 a documented error
(one line ``error: …``), 2 a usage error (an unknown variant or robot, a malformed offset).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer

from snapnav.cli.monitor import HostOption, PortOption, TokenOption, monitor_server, runner_hook
from snapnav.core.path import ROBOT_TYPES, VARIANTS
from snapnav.errors import SnapnavError


def parse_offset(text: str) -> tuple[float, float]:
    """``"0.3,10deg"`` → (0.3, 0.1745…); ``"-0.2,0.1"`` → (−0.2, 0.1) (heading in radians)."""
    try:
        lat_s, head_s = (p.strip() for p in text.split(","))
        head = math.radians(float(head_s[:-3])) if head_s.lower().endswith("deg") else float(head_s)
        return float(lat_s), head
    except ValueError:
        raise typer.BadParameter(
            f"expected LAT,HEADING such as 0.3,10deg or 0.3,0.17 — got {text!r}"
        ) from None


@contextmanager
def progress_bar(enabled: bool = True) -> Iterator[Any]:
    """A rich progress bar fed by the runner's ``progress(label, t, total)`` callback."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    if not enabled:
        yield None
        return
    bar = Progress(
        TextColumn("[bold]{task.description:<28}"), BarColumn(),
        TextColumn("{task.fields[sim]:>7} sim"), TimeElapsedColumn(),
    )  # fmt: skip
    tasks: dict[str, Any] = {}
    last: list[str] = []

    def update(label: str, t: float, total: float) -> None:
        if label not in tasks:
            if last:
                bar.update(tasks[last[-1]], completed=bar.tasks[tasks[last[-1]]].total)
            tasks[label] = bar.add_task(label, total=max(total, 1e-6), sim="0.0 s")
            last.append(label)
        bar.update(tasks[label], completed=min(t, total), sim=f"{t:.1f} s")

    with bar:
        yield update
        if last:
            bar.update(tasks[last[-1]], completed=bar.tasks[tasks[last[-1]]].total)


def run(
    scenario_name: str,
    variants: Sequence[str],
    offsets: Sequence[tuple[float, float]],
    out: Path,
    robot: str | None = None,
    wind_mps: float | None = None,
    waves_m: float | None = None,
    show_progress: bool = True,
    title: str | None = None,
    record: Path | None = None,
    monitor: Any = None,
    obstacle: str | None = None,
    appearance: str | None = None,
    experience: str | None = None,
    another_light: str | None = None,
    compass: bool = False,
    auto_experience: bool = False,
) -> tuple[Path, dict[str, Any], float]:
    """Run a scenario and write its report; returns (report path, summary, wall seconds).
    ``auto_experience``: every repeat records the nodes its path serves only weakly as a new
    experience (``ExperienceConfig.auto``), so each repeat homes to what the ones before it
    recorded."""
    from snapnav.report.simulation import write_report
    from snapnav.sim.dynamics import Water
    from snapnav.sim.runner import auto_experience_navigator, default_navigator, run_scenario
    from snapnav.sim.scenarios import boat_camera, ground_camera, make_scenario, with_obstacle

    sc = make_scenario(scenario_name)
    if compass:  # a heading sensor on both runs (sim/sensors.py), fused by homing
        from dataclasses import replace

        from snapnav.sim.sensors import Compass

        sc = sc.with_(sensor=replace(sc.sensor, compass=Compass(enabled=True)))
    if obstacle is not None:
        sc = with_obstacle(sc, obstacle)
    if appearance is not None:
        from snapnav.sim.appearance import appearance_preset

        sc = sc.with_(repeat_appearance=appearance_preset(appearance))
    if robot is not None and robot != sc.robot:
        cam = boat_camera() if robot == "boat" else ground_camera()
        sc = sc.with_(robot=robot, camera=cam)
    if wind_mps is not None or waves_m is not None:
        base = Water.windy(wind_mps if wind_mps is not None else 0.0)
        sc = sc.with_(
            water=Water(
                wind_mps=base.wind_mps, gust_sigma=base.gust_sigma if wind_mps else 0.0,
                wave_height_m=waves_m if waves_m is not None else 0.0,
                wave_direction_rad=base.wave_direction_rad,
            )
        )  # fmt: skip
    recorder = None
    if record is not None:
        from snapnav.sim.recording import BagRecorder

        recorder = BagRecorder(record, sc.camera, 1.0 / sc.camera_hz)
    start = time.perf_counter()
    with progress_bar(show_progress) as update:
        result = run_scenario(
            sc,
            tuple(variants),  # type: ignore[arg-type]  # checked by the command
            offsets,
            progress=update,
            recorder=recorder,
            monitor=monitor,
            experience=experience,
            another_light=None if another_light is None else _preset(another_light),
            factory=auto_experience_navigator if auto_experience else default_navigator,
        )
    report = write_report(result, out, title=title)
    return report, result.summary(), time.perf_counter() - start


def _preset(name: str) -> Any:
    from snapnav.sim.appearance import appearance_preset

    return appearance_preset(name)


def writable_directory(out: Path) -> None:
    """Create ``out`` if needed and prove it can be written (a probe file, deleted at once)."""
    import tempfile

    if out.exists() and not out.is_dir():
        raise SnapnavError(f"{out} exists and is not a directory; --out names a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise SnapnavError(f"cannot write the report to {out}: {exc.strerror or exc}") from exc


def _table(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{summary['scenario']} ({summary['robot']})")
    for col in ("run", "completed", "state", "lat RMS cm", "lat max cm", "final cm", "progress"):
        t.add_column(col, justify="right")
    person = any(math.isfinite(r.get("obstacle", {}).get("min_clearance_m", math.nan))
                 for r in summary["repeats"])  # fmt: skip
    if person:
        t.add_column("clearance cm", justify="right")
        t.add_column("stops", justify="right")
    for r in summary["repeats"]:
        row = [
            r["label"], "yes" if r["completed"] else "no", r["final_state"].lower(),
            f"{100 * r['lateral_rms_m']:.1f}", f"{100 * r['lateral_max_m']:.1f}",
            f"{100 * r['final_position_error_m']:.1f}", f"{100 * r['progress_fraction']:.0f} %",
        ]  # fmt: skip
        if person:
            o = r.get("obstacle", {})
            row += [f"{100 * o.get('min_clearance_m', math.nan):.0f}", str(o.get("stops", 0))]
        t.add_row(*row)
    Console().print(t)


def register(app: typer.Typer) -> None:
    """Add ``snapnav sim`` to the command line."""

    @app.command("sim")
    def sim(
        scenario: Annotated[
            str,
            typer.Argument(
                help="office, twin_walls, harbor, harbor_short, mini or proc:KIND:SEED[:fixed]."
            ),
        ],
        variant: Annotated[
            list[str] | None,
            typer.Option("--variant", help="sparse or dense (repeatable; default both)."),
        ] = None,
        robot: Annotated[
            str | None,
            typer.Option("--robot", help="diff_drive or boat (default: the scenario's)."),
        ] = None,
        offset: Annotated[
            list[str] | None,
            typer.Option("--offset", help="Repeat start offset LAT,HEADING (m, rad or …deg)."),
        ] = None,
        out: Annotated[Path, typer.Option("--out", help="Report directory.")] = Path("snapnav-sim"),
        wind: Annotated[
            float | None, typer.Option("--wind", help="Boat: wind speed in m/s (towards −y).")
        ] = None,
        waves: Annotated[
            float | None, typer.Option("--waves", help="Boat: wave height in m.")
        ] = None,
        obstacle: Annotated[
            str | None,
            typer.Option(
                "--obstacle",
                help="A person on the path during the repeats: crossing or standing "
                "(office, mini).",
            ),
        ] = None,
        quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
        record: Annotated[
            Path | None,
            typer.Option(
                "--record",
                help="Also write the run (images, depth, camera info, commands, true poses) "
                "as a ROS 2 bag here (a ROS 1 bag if it ends in .bag).",
            ),
        ] = None,
        appearance: Annotated[
            str | None,
            typer.Option(
                "--appearance",
                help="Repeat under another light or season: same, bright, dark, dusk, gamma, "
                "hunting, shadows, season, or several joined by '+' (dusk+season; "
                "docs/simulator.md).",
            ),
        ] = None,
        experience: Annotated[
            str | None,
            typer.Option(
                "--experience",
                help="First repeat once recording this experience of the path (under "
                "--appearance), then repeat homing to it (docs/appearance.md).",
            ),
        ] = None,
        auto_experience: Annotated[
            bool,
            typer.Option(
                "--auto-experience",
                help="Every repeat records the nodes where the path's views are weak as a new "
                "experience auto-N, and homes to those of the repeats before (docs/appearance.md).",
            ),
        ] = False,
        compass: Annotated[
            bool,
            typer.Option(
                "--compass",
                help="A compass / IMU heading on both runs (σ 1° a frame, bias σ 1° a run), "
                "fused with the image's (docs/boat.md).",
            ),
        ] = False,
        monitor: Annotated[
            bool, typer.Option("--monitor", help="Serve the live monitor page while it runs.")
        ] = False,
        monitor_host: HostOption = "127.0.0.1",
        monitor_port: PortOption = 8090,
        token: TokenOption = None,
    ) -> None:
        """Teach and repeat a simulated scenario; write plots, metrics and report.html."""
        variants = variant or ["dense", "sparse"]
        for v in variants:
            if v not in VARIANTS:
                raise typer.BadParameter(f"--variant must be sparse or dense, got {v!r}")
        if robot is not None and robot not in ROBOT_TYPES:
            raise typer.BadParameter(f"--robot must be diff_drive or boat, got {robot!r}")
        offsets = [parse_offset(o) for o in offset] if offset else [(0.0, 0.0)]
        if obstacle is not None and obstacle not in ("crossing", "standing"):
            raise typer.BadParameter(f"--obstacle must be crossing or standing, got {obstacle!r}")
        try:
            from snapnav.sim.scenarios import make_scenario, with_obstacle

            sc = make_scenario(scenario)  # an unknown name fails before anything is written
            if obstacle is not None:
                with_obstacle(sc, obstacle)  # … and so does a world without an obstacle spot
            if appearance is not None:
                from snapnav.sim.appearance import appearance_preset

                appearance_preset(appearance)  # so does an unknown appearance
            if experience is not None:
                from snapnav.core.path import check_experience_name

                check_experience_name(experience)  # and a name a map cannot keep
            writable_directory(out)
            with monitor_server(monitor, monitor_host, monitor_port, token) as hub:
                report, summary, wall = run(
                    scenario, variants, offsets, out, robot, wind, waves, not quiet,
                    record=record, monitor=runner_hook(hub), obstacle=obstacle,
                    appearance=appearance, experience=experience, compass=compass,
                    auto_experience=auto_experience,
                )  # fmt: skip
        except SnapnavError as exc:
            typer.echo(f"error: {' '.join(str(exc).split())}", err=True)
            raise typer.Exit(1) from None
        except OSError as exc:
            typer.echo(f"error: {exc.strerror or exc}: {exc.filename or out}", err=True)
            raise typer.Exit(1) from None
        _table(summary)
        typer.echo(f"report: {report}  ({wall:.0f} s)")
        if record is not None:
            typer.echo(f"recorded run: {record}")
