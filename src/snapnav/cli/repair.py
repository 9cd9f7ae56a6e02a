"""``snapnav repair MAP``: make a map whole again after a crash (:meth:`PathMap.repair`).

Rolls back a write that was interrupted in rollback-journal mode (a hot ``MAP-journal``, left by
a kill inside ``PathMap.close``) and folds a killed teach run's ``MAP-wal`` log into the map, so
that it is one self-contained file that opens read-only anywhere. A map that needs nothing is
left as it was. Exit codes: 0 repaired or nothing to do, 2 not a usable map, 1 the repair
failed (a writer holds the map: its PID is named; a read-only location).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from snapnav.errors import MapError, MapWriteError

_EXIT_FAILED = 1
_EXIT_BAD_MAP = 2


def _fail(message: str, code: int) -> typer.Exit:
    typer.echo(f"snapnav repair: error: {' '.join(message.split())}", err=True)
    return typer.Exit(code)


def repair_command(
    map_file: Annotated[Path, typer.Argument(help="The path map file (.snapmap).")],
) -> None:
    """Roll back an interrupted write and fold a killed teach run's log into the map."""
    from snapnav.io.pathmap import PathMap

    try:
        report = PathMap.repair(map_file)
    except MapWriteError as exc:
        raise _fail(str(exc), _EXIT_FAILED) from None
    except MapError as exc:
        raise _fail(str(exc), _EXIT_BAD_MAP) from None
    done = [
        *(["rolled back an interrupted write (-journal)"] if report["journal"] else []),
        *(["folded the teach run's log (-wal) into the map"] if report["log"] else []),
    ]
    what = "; ".join(done) if done else "nothing to repair"
    typer.echo(f"{map_file}: {what}; {report['nodes']} nodes, one self-contained file")


def register(app: typer.Typer) -> None:
    """Add ``repair`` to the ``snapnav`` command line."""
    app.command("repair")(repair_command)
