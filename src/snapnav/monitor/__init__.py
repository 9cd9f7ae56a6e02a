"""The live monitor (an edge): a page on localhost that shows a running navigator and stops it.

:class:`~snapnav.monitor.hub.MonitorHub` is what a control loop shares with the page (one
``publish`` per step, ``commands()`` per tick, O(1) on the loop's thread);
:class:`~snapnav.monitor.server.MonitorServer` serves the page (aiohttp, a thread of its own);
:class:`~snapnav.monitor.loop.RunnerMonitor` hooks it into the simulator's runner and
:class:`~snapnav.monitor.session.SimSession` is the interactive simulated robot of
``snapnav monitor``. ``docs/monitor.md`` has what the page shows and the security model.
"""

from __future__ import annotations

from typing import Any

from snapnav.errors import import_extra
from snapnav.monitor.hub import COMMANDS, MonitorHub

__all__ = ["COMMANDS", "MonitorHub", "serve"]


def serve(
    hub: MonitorHub, host: str = "127.0.0.1", port: int = 8090, token: str | None = None
) -> Any:
    """Start a :class:`~snapnav.monitor.server.MonitorServer` for ``hub`` (needs the
    ``monitor`` extra); returns it running (``.url``, ``.token``, ``.close()``)."""
    import_extra("aiohttp", "monitor")
    from snapnav.monitor.server import MonitorServer

    return MonitorServer(hub, host, port, token).start()
