"""The ``snapnav`` command line (typer + rich).

Each command lives in its own module under :mod:`snapnav.cli` with a ``register(app)``
function; this module only assembles them, importing each lazily so that ``snapnav --help`` stays
fast and one command's heavy dependencies (MuJoCo, rosbags) never slow another down.
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    name="snapnav",
    help="Visual teach-and-repeat navigation for ground robots and boats.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

#: Modules under snapnav.cli that register commands, in help order.
COMMAND_MODULES: tuple[str, ...] = ("home", "inspect", "demo", "sim", "monitor", "bagtools")


def _register_all() -> None:
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"snapnav.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"snapnav.cli.{name}":
                continue  # not built in this version
            raise
        module.register(app)


def main() -> None:
    """Entry point of the ``snapnav`` console script."""
    _register_all()
    app()
