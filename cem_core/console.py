"""What the ``cem`` commands print for the user on standard error (messages, not results)."""

from __future__ import annotations

import typer


def err(text: str) -> None:
    """Print ``text`` on standard error, so that standard output holds only results."""
    typer.echo(text, err=True)
