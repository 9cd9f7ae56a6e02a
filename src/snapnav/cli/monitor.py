"""``snapnav monitor [SCENARIO]``: the live page over an interactive simulated robot, and the
``--monitor`` options that ``snapnav sim`` and ``snapnav demo`` share.

    snapnav monitor                      # http://127.0.0.1:8090/ : teach, repeat, stop
    snapnav monitor office --variant sparse --port 8091
    snapnav monitor --host 0.0.0.0       # other machines: a token is generated and printed
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Annotated, Any

import typer

from snapnav.core.path import VARIANTS
from snapnav.errors import SnapnavError

HostOption = Annotated[
    str,
    typer.Option(
        "--monitor-host",
        help="Interface the monitor page binds (default loopback only; any other needs a token).",
    ),
]
PortOption = Annotated[int, typer.Option("--monitor-port", help="Port of the monitor page.")]
TokenOption = Annotated[
    str | None,
    typer.Option("--token", help="Token the page and every request must carry (8-128 chars)."),
]


@contextlib.contextmanager
def monitor_server(
    enabled: bool, host: str, port: int, token: str | None, image_hz: float = 10.0
) -> Iterator[Any]:
    """A running hub and server (None when not ``enabled``); prints the page's address."""
    if not enabled:
        yield None
        return
    from snapnav.monitor import MonitorHub, serve

    hub = MonitorHub(image_hz=image_hz)
    server = serve(hub, host, port, token)
    typer.echo(f"monitor: {server.url}")
    if server.token and not token:
        typer.echo(f"monitor token (generated): {server.token}")
    try:
        yield hub
    finally:
        server.close()


def runner_hook(hub: Any) -> Any:
    """The simulator runner's step hook for ``hub`` (None for None)."""
    if hub is None:
        return None
    from snapnav.monitor.loop import RunnerMonitor

    return RunnerMonitor(hub)


def register(app: typer.Typer) -> None:
    """Add ``snapnav monitor`` to the command line."""

    @app.command("monitor")
    def monitor(
        scenario: Annotated[
            str, typer.Argument(help="Simulated world: mini (default), office, twin_walls, harbor.")
        ] = "mini",
        variant: Annotated[str, typer.Option("--variant", help="dense or sparse.")] = "dense",
        host: Annotated[
            str, typer.Option("--host", help="Interface to bind (default loopback only).")
        ] = "127.0.0.1",
        port: Annotated[int, typer.Option("--port", help="Port of the page.")] = 8090,
        token: TokenOption = None,
        fast: Annotated[
            bool, typer.Option("--fast", help="Run as fast as possible, not in real time.")
        ] = False,
        max_seconds: Annotated[
            float, typer.Option("--max-seconds", help="End after this much sim time.")
        ] = math.inf,
    ) -> None:
        """Serve the live monitor over a simulated robot: teach, repeat and stop from the page."""
        if variant not in VARIANTS:
            raise typer.BadParameter(f"--variant must be sparse or dense, got {variant!r}")
        try:
            from snapnav.monitor.session import SimSession
            from snapnav.sim.scenarios import make_scenario
            from snapnav.sim.simulation import limit_matcher_threads

            sc = make_scenario(scenario)
            limit_matcher_threads(1)
            with monitor_server(True, host, port, token) as hub:
                session = SimSession(sc, hub, variant, realtime=not fast, max_s=max_seconds)
                typer.echo("press start teach on the page; Ctrl-C ends")
                with contextlib.suppress(KeyboardInterrupt):
                    session.run()
        except SnapnavError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from exc
