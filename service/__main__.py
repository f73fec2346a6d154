"""``python -m cem_service serve|token ...``: the service commands without the core CLI."""

from __future__ import annotations

import typer

from cem_service.cli import register


def main() -> None:
    app = typer.Typer(
        name="cem_service",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )
    register(app)
    app()


if __name__ == "__main__":
    main()
