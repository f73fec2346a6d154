"""``cem serve`` and ``cem token create|revoke``, registered through the ``cem.cli`` entry point."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["register"]

token_app = typer.Typer(help="Manage the bearer tokens of a data directory.", no_args_is_help=True)
DataDir = Annotated[
    Path | None,
    typer.Option(
        "--data-dir", help="Service data directory [default: $CEM_DATA_DIR or ./cem-data]."
    ),
]


def _data_dir(data_dir: Path | None) -> Path:
    from cem_service.settings import Settings

    return data_dir or Settings.from_env().data_dir


def serve(
    host: Annotated[
        str | None,
        typer.Option(help="Address to bind; non-loopback needs a token [default: 127.0.0.1]."),
    ] = None,
    port: Annotated[int | None, typer.Option(help="TCP port [default: 8000].")] = None,
    data_dir: DataDir = None,
    workers: Annotated[int | None, typer.Option(help="Concurrent jobs [default: 1].")] = None,
    executor: Annotated[str | None, typer.Option(help="local | dask [default: local]")] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Dask scheduler address or scheduler file (default: a LocalCluster)."),
    ] = None,
    log_level: Annotated[str, typer.Option(help="uvicorn log level.")] = "info",
) -> None:
    """Start the job service (OGC API - Processes) on a durable SQLite job table.

    Every setting can also come from the environment as CEM_<NAME> (CEM_MAX_ATTEMPTS,
    CEM_LIMIT_MEMORY_BYTES, ...: see cem_service.settings); options override it."""
    import uvicorn

    from cem_service.api.app import BindRefused, auth_mode, check_bind, create_app
    from cem_service.db import Database
    from cem_service.settings import Settings, SettingsError
    from cem_service.tokens import TokenStore

    if executor not in (None, "local", "dask"):
        raise typer.BadParameter("--executor must be 'local' or 'dask'")
    try:
        settings = Settings.from_env(
            host=host,
            port=port,
            data_dir=data_dir,
            workers=workers,
            executor=executor,
            scheduler=scheduler,
        )
    except SettingsError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    try:
        tokens = TokenStore(Database(settings.db_path))
        check_bind(settings, tokens)
        auth_mode(settings, tokens)
    except BindRefused as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level=log_level,
        timeout_graceful_shutdown=10,
    )


@token_app.command("create")
def token_create(
    owner: Annotated[str, typer.Option(help="Owner name: jobs belong to it.")],
    data_dir: DataDir = None,
    label: Annotated[str, typer.Option(help="A note stored with the token.")] = "",
) -> None:
    """Make a bearer token for OWNER and print it (it is stored only as a sha256)."""
    from cem_service.db import Database
    from cem_service.tokens import TokenStore

    try:
        db = Database(_data_dir(data_dir) / "jobs.sqlite3")
        token = TokenStore(db).create(owner=owner, label=label)
    except ValueError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    typer.echo(token)


@token_app.command("revoke")
def token_revoke(
    owner: Annotated[str, typer.Option(help="Revoke every token of this owner.")],
    data_dir: DataDir = None,
) -> None:
    """Revoke all tokens of OWNER."""
    from cem_service.db import Database
    from cem_service.tokens import TokenStore

    n = TokenStore(Database(_data_dir(data_dir) / "jobs.sqlite3")).revoke_owner(owner)
    typer.echo(f"revoked {n} token(s) of {owner}")


def register(app: typer.Typer) -> None:
    """Add ``serve`` and ``token`` to the ``cem`` command line."""
    app.command("serve")(serve)
    app.add_typer(token_app, name="token")
