"""The remote commands of ``cem``: ``submit``, ``jobs``, ``status``, ``cancel``, ``fetch``.

They are attached to the ``cem`` application through the ``cem.cli`` entry point
(:func:`register`). ``--url`` and ``--token`` default to ``$CEM_URL`` and ``$CEM_TOKEN``.
Exit codes are those of ``cem run``: 0 ok, 2 invalid input (a bad case file or ``--set``, or
the server's 422/413/400), 3 the job failed for a numerical cause, 1 anything else.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from cem_client import errors
from cem_client._sync import CemClient
from cem_client.models import Job

__all__ = ["register"]

EXIT_OK, EXIT_OTHER, EXIT_INVALID, EXIT_NUMERICAL = 0, 1, 2, 3
# Prefixes of a failed job's ``failure`` cause (cem_core.errors.NumericalError.cause).
NUMERICAL_CAUSES = ("numerical", "unstable", "non_finite", "energy", "history", "rotation")

Url = Annotated[str, typer.Option("--url", envvar="CEM_URL", help="Server URL ($CEM_URL).")]
Token = Annotated[
    str | None, typer.Option("--token", envvar="CEM_TOKEN", help="Bearer token ($CEM_TOKEN).")
]
AsJson = Annotated[bool, typer.Option("--json", help="Print the statusInfo JSON.")]

# Tests swap this for a factory that injects a transport.
make_client: Callable[..., CemClient] = CemClient


class UsageError(Exception):
    """Invalid input on the command line (exit 2)."""


def _exit_code(exc: BaseException) -> int:
    if isinstance(exc, UsageError | errors.InvalidCase | errors.BadRequest):
        return EXIT_INVALID
    if isinstance(exc, errors.PayloadTooLarge | OSError | ValueError | KeyError):
        return EXIT_INVALID
    if isinstance(exc, errors.JobFailed):
        return _failure_exit_code(exc)
    return EXIT_OTHER


def _failure_exit_code(exc: errors.JobFailed) -> int:
    """From the job's ``failure`` cause (or, from another server, the problem's words)."""
    cause = exc.job.failure
    if cause is None and exc.problem is not None:
        cause = (exc.problem.model_extra or {}).get("failure")
    if cause:
        if cause.startswith("invalid_case"):
            return EXIT_INVALID
        return EXIT_NUMERICAL if cause.startswith(NUMERICAL_CAUSES) else EXIT_OTHER
    words = json.dumps(exc.problem.model_dump() if exc.problem else None)
    return EXIT_NUMERICAL if any(c in words for c in NUMERICAL_CAUSES) else EXIT_OTHER


def _guarded(fn: Callable[..., None]) -> Callable[..., None]:
    """Turn the client's errors into one line on stderr and the exit code of ``cem run``."""

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> None:
        try:
            fn(*args, **kwargs)
        except (errors.CemClientError, UsageError, OSError, ValueError, KeyError) as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(_exit_code(exc)) from None

    return run


def load_case(ref: str, overrides: list[str]) -> dict[str, Any]:
    """The case to submit, read by ``cem run``'s own loader: a case file (JSON, YAML or
    TOML), JSON text or an example name, with ``--set`` applied. ``cem_core`` is imported
    here, not at import time: these commands run inside ``cem``, which is ``cem_core``'s own
    command line. Its CaseError is a ValueError: one line and exit 2."""
    from cem_core.loader import apply_overrides, read_document

    return apply_overrides(read_document(ref), overrides)


def _line(job: Job) -> str:
    created = job.created.isoformat(timespec="seconds") if job.created else "-"
    progress = f"{job.progress or 0:>3}%"
    return f"{job.job_id}  {job.status:<10}  {progress}  {created}  {job.message or ''}".rstrip()


def submit(
    case: Annotated[
        str,
        typer.Argument(
            help="A case file (.json, .yaml/.yml, .toml), JSON text or an example name."
        ),
    ],
    url: Url,
    token: Token = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="Override a field: KEY=VALUE (repeatable).")
    ] = None,
    wait: Annotated[bool, typer.Option("--wait", help="Wait for the job, with progress.")] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "-o", "--out", help="Download the trajectory here, and OUT.xmf beside it (waits)."
        ),
    ] = None,
    timeout: Annotated[float | None, typer.Option(help="Give up waiting after [s].")] = None,
) -> None:
    """Submit a case to a CEM server; print the job id."""
    body = load_case(case, set_ or [])
    with make_client(url, token=token) as cem:
        job = cem.submit(body)
        typer.echo(job.job_id)
        if wait or out is not None:
            job = cem.wait(job.job_id, timeout=timeout, progress=True)
            typer.echo(_line(job), err=True)
        if out is not None:
            _echo_saved(cem.download_trajectory(job.job_id, out), err=True)


def _echo_saved(paths: tuple[Path, Path | None], err: bool = False) -> None:
    """The trajectory's path, and its sidecar's (or why there is none)."""
    h5, xmf = paths
    typer.echo(str(h5), err=err)
    typer.echo(str(xmf) if xmf else "(the server has no XDMF sidecar)", err=err)


def jobs(
    url: Url,
    token: Token = None,
    status: Annotated[list[str] | None, typer.Option(help="Only jobs in this status.")] = None,
    limit: Annotated[int, typer.Option(help="Show at most this many.")] = 50,
    as_json: AsJson = False,
) -> None:
    """List jobs, newest first."""
    with make_client(url, token=token) as cem:
        for n, job in enumerate(cem.jobs(status=status or None, limit=min(limit, 100))):
            if n >= limit:
                break
            typer.echo(job.model_dump_json(by_alias=True) if as_json else _line(job))


def status(
    job_id: Annotated[str, typer.Argument(help="Job id.")],
    url: Url,
    token: Token = None,
    as_json: AsJson = False,
) -> None:
    """Show one job's status."""
    with make_client(url, token=token) as cem:
        job = cem.get(job_id)
    typer.echo(job.model_dump_json(by_alias=True, indent=2) if as_json else _line(job))


def cancel(
    job_id: Annotated[str, typer.Argument(help="Job id.")], url: Url, token: Token = None
) -> None:
    """Dismiss a job: cancel it if it runs, delete its results if it is finished."""
    with make_client(url, token=token) as cem:
        typer.echo(_line(cem.cancel(job_id)))


def fetch(
    job_id: Annotated[str, typer.Argument(help="Job id.")],
    url: Url,
    out: Annotated[Path | None, typer.Option("-o", "--out", help="File or folder.")] = None,
    token: Token = None,
    output: Annotated[
        str, typer.Option(help="trajectory, trajectory-xdmf, ph-curve, events or summary.")
    ] = "trajectory",
) -> None:
    """Download one output of a finished job (resumes, verifies sha256); the trajectory
    comes with its XDMF sidecar beside it, OUT.xmf, which names it as saved (ParaView)."""
    with make_client(url, token=token) as cem:
        if output == "trajectory":
            _echo_saved(cem.download_trajectory(job_id, out))
        else:
            typer.echo(str(cem.download(job_id, output, out)))


def register(app: typer.Typer) -> None:
    """Add the remote commands to ``app`` (the ``cem.cli`` entry point)."""
    for fn in (submit, jobs, status, cancel, fetch):
        app.command(fn.__name__)(_guarded(fn))
