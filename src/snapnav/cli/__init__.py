"""The ``snapnav`` command line (typer + rich).

Each command lives in its own module under :mod:`snapnav.cli` with a ``register(app)``
function; this module only assembles them, importing each lazily so that ``snapnav --help`` stays
fast and one command's heavy dependencies (MuJoCo, rosbags) never slow another down.

Every failure ends in one line on stderr and a documented exit code (``docs/reliability.md``):

- **2** — a usage error (unknown option, a value out of range, a missing argument): click's
  message on one line, ``snapnav CMD: error: … (see --help)``; for ``inspect``, ``home`` and
  ``repair`` also an input file that is not what the command needs (not a map, not an image);
- **1** — a documented error while running (:class:`snapnav.errors.SnapnavError`, an
  operating-system error such as a full disk); ``home`` also when homing fails;
- **0** — success. No command ends in a traceback.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from typing import Any

import typer
from typer._click.exceptions import ClickException, NoArgsIsHelpError, UsageError
from typer.core import TyperGroup
from typer.exceptions import Abort

from snapnav.errors import SnapnavError

#: Exit codes of every command (see the module docstring).
EXIT_FAILED = 1
EXIT_USAGE = 2


def one_line(text: str) -> str:
    """``text`` with its whitespace (newlines included) collapsed: one line for stderr."""
    return " ".join(str(text).split())


class _OneLineErrors(TyperGroup):
    """The ``snapnav`` group: usage errors and escaped documented errors become one line."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, windows_expand_args, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, False, windows_expand_args, **extra)
        except NoArgsIsHelpError as exc:
            exc.show()  # the help text, as click prints it
            sys.exit(exc.exit_code)
        except UsageError as exc:  # typer vendors click: its own classes
            where = exc.ctx.command_path if exc.ctx is not None else "snapnav"
            _echo_error(where, f"{exc.format_message()} (see {where} --help)")
            sys.exit(EXIT_USAGE)
        except ClickException as exc:
            _echo_error("snapnav", exc.format_message())
            sys.exit(exc.exit_code)
        except Abort:
            _echo_error("snapnav", "aborted")
            sys.exit(EXIT_FAILED)
        except SnapnavError as exc:  # a command that did not catch its own: still one line
            _echo_error("snapnav", str(exc))
            sys.exit(EXIT_FAILED)
        except OSError as exc:
            what = f"{exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else "")
            _echo_error("snapnav", what)
            sys.exit(EXIT_FAILED)
        sys.exit(rv if isinstance(rv, int) else 0)


def _echo_error(where: str, message: str) -> None:
    typer.echo(f"{where}: error: {one_line(message)}", err=True)


app = typer.Typer(
    name="snapnav",
    help="Visual teach-and-repeat navigation for ground robots and boats.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=_OneLineErrors,
)

#: Modules under snapnav.cli that register commands, in help order.
COMMAND_MODULES: tuple[str, ...] = (
    "home", "inspect", "repair", "demo", "sim", "monitor", "bagtools",
)  # fmt: skip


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
