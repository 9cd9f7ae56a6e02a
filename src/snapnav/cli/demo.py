"""``snapnav demo``: teach and repeat in the simulated office, sparse and dense, and write a report.

    snapnav demo --out snapnav-demo      # then open snapnav-demo/report.html

A scripted operator drives the ≈13 m U-shaped path once; the dense and the sparse navigator learn
it from the same frames and each repeats it on its own in closed loop (MuJoCo rendering, Kinect-
like sensor, differential-drive dynamics with wheel slip); then the dense one repeats it once
more at dusk (1 EV darker, warm light from the left, γ 1.4: the ``dusk`` appearance preset), the
light changed since the path was taught. About 3 minutes on 2 cores.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from snapnav.cli.monitor import HostOption, PortOption, TokenOption, monitor_server, runner_hook
from snapnav.cli.sim import _table, run
from snapnav.errors import SnapnavError


def register(app: typer.Typer) -> None:
    """Add ``snapnav demo`` to the command line."""

    @app.command("demo")
    def demo(
        out: Annotated[Path, typer.Option("--out", help="Report directory.")] = Path(
            "snapnav-demo"
        ),
        quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
        monitor: Annotated[
            bool, typer.Option("--monitor", help="Serve the live monitor page while it runs.")
        ] = False,
        monitor_host: HostOption = "127.0.0.1",
        monitor_port: PortOption = 8090,
        token: TokenOption = None,
    ) -> None:
        """Teach and repeat in a simulated office (sparse and dense, and dense again at dusk);
        write report.html."""
        try:
            with monitor_server(monitor, monitor_host, monitor_port, token) as hub:
                report, summary, wall = run(
                    "office", ["dense", "sparse"], [(0.0, 0.0)], out, show_progress=not quiet,
                    title="snapnav demo: teach and repeat in a simulated office",
                    monitor=runner_hook(hub), another_light="dusk",
                )  # fmt: skip
        except SnapnavError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from exc
        _table(summary)
        typer.echo(f"report: {report}  ({wall:.0f} s)")
