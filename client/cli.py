"""The remote commands of ``cem``: ``submit``, ``jobs``, ``status``, ``cancel``, ``fetch``,
and ``--url`` for the studies: ``cem sweep --url URL ...`` and ``cem converge --url URL ...``
run on the server and print the table the local command prints.

They are attached to the ``cem`` application through the ``cem.cli`` entry point
(:func:`register`). ``--url`` and ``--token`` default to ``$CEM_URL`` and ``$CEM_TOKEN``.
Exit codes are those of ``cem run``: 0 ok, 2 invalid input (a bad case file or ``--set``, or
the server's 422/413/400), 3 the job failed for a numerical cause, 1 anything else.
"""

from __future__ import annotations

import functools
import inspect
import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, get_type_hints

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
            # str() of a KeyError is the repr of its key: print the message as written
            text = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            typer.echo(f"error: {text}", err=True)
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


def _refused(entries: list[tuple[str, str]]) -> typer.Exit:
    """A refusal as the local study commands word it: ``field: message`` a line, exit 2."""
    for field, message in entries:
        typer.echo(f"{field}: {message}", err=True)
    return typer.Exit(EXIT_INVALID)


def _study_problem(exc: errors.APIStatusError) -> None:
    """The server's refusal of a study, one line per field it names."""
    fields = exc.problem.errors if exc.problem is not None else []
    if not fields:
        raise exc
    raise _refused([(e.field, e.message) for e in fields])


def remote_sweep(
    url: str,
    token: str | None,
    case: str,
    set_grid: list[str],
    out: Path,
    set_: list[str] | None = None,
    quiet: bool = False,
    **_local: Any,
) -> None:
    """``cem sweep --url``: the sweep on the server; its table, CSV and overlay saved in
    ``out`` and the table printed as ``cem sweep`` prints it."""
    from cem_core.errors import CaseError
    from cem_core.loader import read_document
    from cem_core.study_commands import sweep_lines
    from cem_core.sweep import parse_grid

    try:
        grids = {g.field: [_value(v) for v in g.values] for g in map(parse_grid, set_grid)}
    except CaseError as exc:
        raise _refused([(e["field"], e["message"]) for e in exc.errors]) from None
    if out.exists() and any(out.iterdir()):
        raise _refused([("--out", f"{out} is not empty")])
    with make_client(url, token=token) as cem:
        try:
            done = cem.sweep(read_document(case), grids, overrides=set_, progress=not quiet)
        except errors.InvalidCase as exc:
            _study_problem(exc)
        out.mkdir(parents=True, exist_ok=True)
        cem.download(done.job.job_id, "table", out / "sweep.json")
        manifest = cem.results.manifest(done.job.job_id)
        _save_alternate(cem, manifest["table"], "text/csv", out / "sweep.csv")
        if "overlay" in manifest:
            cem.download(done.job.job_id, "overlay", out / "overlay.png")
    typer.echo("\n".join(sweep_lines(done.result, out)))


def remote_converge(
    url: str,
    token: str | None,
    case: str,
    quantity: list[str],
    tol: str = "1%",
    rungs: int = 4,
    coarsest: float | None = None,
    set_: list[str] | None = None,
    out: Path | None = None,
    as_json: bool = False,
    plot: bool = False,
    quiet: bool = False,
    **_local: Any,
) -> None:
    """``cem converge --url``: the ladders on the server, the report printed as
    ``cem converge`` prints it (``--json``: the report), saved in ``out`` if given."""
    from cem_core.loader import read_document
    from cem_core.study_commands import converge_lines

    with make_client(url, token=token) as cem:
        try:
            done = cem.converge(
                read_document(case),
                quantity,
                tol=tol,
                rungs=rungs,
                coarsest=coarsest,
                overrides=set_,
                progress=not quiet,
            )
        except errors.InvalidCase as exc:
            _study_problem(exc)
        report = done.result
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            cem.download(done.job.job_id, "report", out / "converge.json")
        figure = None
        if plot:
            figure = (out or Path.cwd()) / f"{report['case']}-converge.png"
            cem.download(done.job.job_id, "plot", figure)
    typer.echo(json.dumps(report, indent=2) if as_json else "\n".join(converge_lines(report)))
    if figure is not None:
        typer.echo(f"wrote {figure}", err=True)


def _value(text: str) -> Any:
    """A grid value as ``--set`` reads it: JSON, else the string."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def _save_alternate(cem: CemClient, ref: Any, media: str, path: Path) -> None:
    """An output's other representation (the table's CSV), checked against its sha256."""
    import hashlib

    alt = next(a for a in ref.alternates if a.type == media)
    body = cem._request("GET", ref.href, headers={"Accept": media}).content
    if hashlib.sha256(body).hexdigest() != alt.sha256:
        raise errors.DownloadCorrupt(f"{path.name}: the sha256 does not match the manifest")
    path.write_bytes(body)


UrlOpt = Annotated[
    str | None,
    typer.Option(
        "--url", help="Run on this CEM server instead of here (the server runs the members)."
    ),
]


def with_remote(local: Callable[..., None], remote: Callable[..., None]) -> Callable[..., None]:
    """The local study command with ``--url`` and ``--token``: given ``--url``, ``remote``
    runs (``--jobs`` is then the server's, it is not sent), else the local command."""
    hints = get_type_hints(local, include_extras=True)
    params = [
        p.replace(annotation=hints[p.name]) for p in inspect.signature(local).parameters.values()
    ]
    extra = [
        inspect.Parameter("url", inspect.Parameter.KEYWORD_ONLY, default=None, annotation=UrlOpt),
        inspect.Parameter("token", inspect.Parameter.KEYWORD_ONLY, default=None, annotation=Token),
    ]
    guarded = _guarded(remote)

    @functools.wraps(local)
    def command(**kwargs: Any) -> None:
        url, token = kwargs.pop("url"), kwargs.pop("token")
        if url is None:
            local(**kwargs)
        else:
            guarded(url=url, token=token, **kwargs)

    command.__signature__ = inspect.Signature([*params, *extra])  # type: ignore[attr-defined]
    command.__annotations__ = {p.name: p.annotation for p in [*params, *extra]}
    return command


def register(app: typer.Typer) -> None:
    """Add the remote commands to ``app`` (the ``cem.cli`` entry point), and ``--url`` to
    the study commands."""
    from cem_core import study_commands

    for fn in (submit, jobs, status, cancel, fetch):
        app.command(fn.__name__)(_guarded(fn))
    study_commands.register(app)
    remotes = {"sweep": remote_sweep, "converge": remote_converge}
    for info in app.registered_commands:
        callback = info.callback
        if info.name in remotes and callback is not None and not hasattr(callback, "remote"):
            info.callback = with_remote(callback, remotes[info.name])
            info.callback.remote = remotes[info.name]  # type: ignore[attr-defined]
