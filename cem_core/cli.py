"""The ``cem`` command line.

Core commands (``run``, ``example``, ``schema``, ``info``, ``check-dt``, ``plot``, ``warmup``)
live in :mod:`cem_core.commands`, the studies (``converge``, ``sweep``) in
:mod:`cem_core.study_commands`. Other parts of the distribution add their commands through the
``cem.cli`` entry-point group: each entry point is a ``register(app: typer.Typer) -> None``.
This keeps :mod:`cem_core` free of any import of the service or the client.

Exit codes (:mod:`cem_core.errors`): 0 ok, 2 invalid input (the message names the field), 3
numerical failure (the message names the cause and the remedy), 1 anything else.

Help is plain text (no rich markup), so that units and defaults in brackets, ``[s]``, stay in
it. ``cem --install-completion`` installs shell completion (bash, zsh, fish, PowerShell) and
``cem --show-completion`` prints the script; ``python -m cem`` is ``cem``.
"""

from __future__ import annotations

import sys
from importlib.metadata import entry_points
from typing import Annotated

import typer

from cem_core import __version__
from cem_core.errors import EXIT_INVALID, EXIT_NUMERICAL, EXIT_OK, EXIT_OTHER

__all__ = ["EXIT_INVALID", "EXIT_NUMERICAL", "EXIT_OK", "EXIT_OTHER", "app", "main", "run_app"]

app = typer.Typer(
    name="cem",
    help="Combined Element Method: run cases locally, serve them, or submit them remotely.",
    no_args_is_help=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)


def _version(show: bool) -> None:
    if show:
        typer.echo(f"cem {__version__}")
        raise typer.Exit(EXIT_OK)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", is_eager=True, callback=_version, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """The options of ``cem`` itself (the app's help describes it)."""


def _load_plugins() -> None:
    """Attach the commands of installed parts (service, client) found by entry point."""
    for ep in entry_points(group="cem.cli"):
        try:
            register = ep.load()
        except ImportError:
            # The part's optional dependencies are not installed (e.g. no fastapi):
            # its commands are simply absent.
            continue
        register(app)


def main() -> None:
    """Console-script entry point."""
    from cem_core import commands, study_commands  # the core commands of ``app``

    commands.register(app)
    study_commands.register(app)
    _load_plugins()
    sys.exit(run_app() or 0)


def run_app(args: list[str] | None = None) -> int | None:
    """Run ``app`` on ``args`` (default: the command line) and return its exit code. A
    command line that the parser itself refuses (an unknown option, a file that does not
    exist) is one line on stderr, as the commands' own checks are, not click's usage block."""
    args = sys.argv[1:] if args is None else args
    if not args:  # ``cem`` alone: its help, as no_args_is_help prints it
        return app(args, standalone_mode=True)
    try:
        return app(args, standalone_mode=False)
    except typer.Abort:  # Ctrl-C or end of input at a prompt
        typer.echo("aborted", err=True)
        return EXIT_OTHER
    except typer.TyperException as exc:  # the parser's (typer's click) own refusals
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        typer.echo(f"invalid arguments: {exc.format_message()}{hint}", err=True)
        return exc.exit_code
