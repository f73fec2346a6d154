"""The study commands: ``cem converge`` (a quantity against the time step, on the user's own
case) and ``cem sweep`` (the product of grids over case fields), registered on the ``cem``
app next to the core commands. Every input is checked before anything runs: a problem is
one line naming the field, exit 2 (docs/STUDIES.md)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Annotated, Any

import typer

from cem_core.commands import CaseArg, SetOpt
from cem_core.compiling import compile_notice
from cem_core.console import err
from cem_core.converge import parse_tol, plan_ladders, run_converge
from cem_core.errors import EXIT_INVALID, CaseError
from cem_core.loader import load_case
from cem_core.members import Outcome
from cem_core.strength import NOT_REACHED
from cem_core.sweep import MAX_MEMBERS, plan, run_sweep

__all__ = ["register"]

JobsOpt = Annotated[
    int | None,
    typer.Option(
        "--jobs", "-j", min=1, help="worker processes running members at once [default: cores]"
    ),
]


def _refuse(exc: CaseError) -> typer.Exit:
    """A CaseError as one line per entry, ``field: message``; exit 2."""
    for entry in exc.errors:
        err(f"{entry['field']}: {entry['message']}")
    return typer.Exit(EXIT_INVALID)


def _jobs(jobs: int | None) -> int:
    return jobs if jobs is not None else max(1, len(os.sched_getaffinity(0)))


def _progress(total: int, quiet: bool) -> Any:
    count = [0]

    def done(o: Outcome) -> None:
        count[0] += 1
        if not quiet:
            tail = f": {o.cause}" if o.cause else ""
            err(f"  [{count[0]}/{total}] run {o.index} {o.status} ({o.wall_s:.2f} s){tail}")

    return done


def _num(v: float | None, fmt: str = ".5g") -> str:
    return "-" if v is None else format(v, fmt)


# -- cem converge ---------------------------------------------------------------------------
def _verdict_lines(name: str, v: dict[str, Any], tol: float) -> list[str]:
    lines = [f"{name} (reference: the {v['reference']} ladder)"]
    if not v["converged"]:
        return [*lines, f"  does not converge: {v['reason']}"]
    if v["order"] is not None:
        orders = ", ".join(_num(p, ".3g") for p in v["orders"])
        lines.append(f"  observed order {v['order']:.3g} (each triple of rungs: {orders})")
    lines.append(
        f"  Richardson estimate {v['estimate']:.6g} ± {v['band']:.3g} "
        f"({100 * v['relative_band']:.3g} %)"
    )
    if v["reason"]:
        lines.append(f"  note: {v['reason']}")
    best = v["cheapest"]
    if best is not None:
        setting = f"dt = {_num(best['dt'], '.4g')} s ({best['integration']})"
        if "dt_safety" in best:
            setting = f"dt_safety = {best['dt_safety']:.4g}, {setting}"
        lines.append(
            f"  cheapest under {100 * tol:g} %: {setting}, error "
            f"{100 * best['relative_error']:.3g} % + band, {best['cpu_s']:.3g} CPU s"
        )
    else:
        need = v["needed_dt"]
        tail = (
            f"; from the observed order, dt ≈ {need:.3g} s would be"
            if need
            else "; the band itself is wider than the tolerance: add finer rungs"
        )
        lines.append(f"  no rung is under {100 * tol:g} % with its band{tail}")
    return lines


def converge_lines(report: dict[str, Any]) -> list[str]:
    """The terminal table of a converge report."""
    names = list(report["quantities"])
    lines = [f"converge {report['case']}: {', '.join(names)}; tol {100 * report['tol']:g} %"]
    for lad in report["ladders"]:
        knob = lad["knob"]
        lines.append(f"ladder {knob} x 2^-k, integration {lad['integration']}")
        head = f"  {'rung':>4} {knob:>10} {'dt [s]':>10} {'CPU s':>8} {'el-steps':>10}  "
        lines.append(head + "  ".join(f"{n:>14}" for n in names) + "  status")
        for row in lad["rows"]:
            values = "  ".join(f"{_num(row['values'].get(n)):>14}" for n in names)
            status = row["status"] + (f": {row['cause']}" if row["cause"] else "")
            lines.append(
                f"  {row['rung']:>4} {row[knob]:>10.4g} {_num(row['dt'], '.4g'):>10} "
                f"{row['cpu_s']:>8.3g} {row['element_steps']:>10}  {values}  {status}"
            )
    for name, v in report["quantities"].items():
        lines += _verdict_lines(name, v, report["tol"])
    return lines


def converge_command(
    case: CaseArg,
    quantity: Annotated[
        list[str],
        typer.Option(
            "--quantity",
            "-Q",
            metavar="NAME",
            help="what to converge: peak_load, peak_height, peak_travel, energy_balance, "
            "breaks, restitution, element[K].x, energy.TERM, wall.NAME.force_y.max, ... "
            "(docs/STUDIES.md). Repeatable.",
        ),
    ],
    tol: Annotated[str, typer.Option(help="the error to reach: 1% or 0.01")] = "1%",
    rungs: Annotated[int, typer.Option(help="rungs of the ladder, each half the last's dt")] = 4,
    coarsest: Annotated[
        float | None,
        typer.Option(
            help="the first rung: dt_safety for dt auto [default 1], else dt [s] [default the "
            "case's]"
        ),
    ] = None,
    jobs: JobsOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "-o", "--out", file_okay=False, help="keep the rungs' files and the report here"
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
    plot: Annotated[
        bool, typer.Option("--plot", help="write error against cost (log-log) as PNG")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress lines")] = False,
) -> None:
    """Run CASE at a ladder of time steps and report each quantity's value per rung, the
    observed order, a Richardson estimate with its band, each rung's cost and the cheapest
    setting under --tol; or why the ladder does not converge."""
    try:
        fraction = parse_tol(tol)
    except CaseError as exc:
        raise _refuse(exc) from None
    try:
        total = rungs * len(plan_ladders(load_case(case, list(set_ or [])), rungs, coarsest))
    except CaseError as exc:
        raise _refuse(exc) from None
    n_jobs = _jobs(jobs)
    with tempfile.TemporaryDirectory(prefix="cem-converge-") as scratch:
        root = out if out is not None else Path(scratch)
        with compile_notice(err, bar=not quiet):
            try:
                report = run_converge(
                    case,
                    quantity,
                    root,
                    tol=fraction,
                    rungs=rungs,
                    coarsest=coarsest,
                    base=list(set_ or []),
                    jobs=n_jobs,
                    done=_progress(total, quiet),
                )
            except CaseError as exc:
                raise _refuse(exc) from None
        figure = None
        if plot:
            from cem_core.study_plots import converge_figure

            target = (out or Path.cwd()) / f"{report['case']}-converge.png"
            figure = converge_figure(report, target)
    if out is None:  # the rungs' files went with the scratch directory
        for lad in report["ladders"]:
            for row in lad["rows"]:
                row["file"] = None
    typer.echo(json.dumps(report, indent=2) if as_json else "\n".join(converge_lines(report)))
    if figure is not None:
        err(f"wrote {figure}")


# -- cem sweep ------------------------------------------------------------------------------
def sweep_lines(table: dict[str, Any], root: Path) -> list[str]:
    rows = table["members"]
    fields = list(table["grids"])
    ok = sum(r["status"] == "complete" for r in rows)
    lines = [f"sweep {table['case']}: {len(rows)} members, {ok} complete"]
    lines.append(
        "  "
        + "  ".join(f"{f.rsplit('.', 1)[-1]:>14}" for f in fields)
        + f"  {'peak P [dyn/cm]':>15} {'CPU s':>7}  status"
    )
    for r in rows:
        status = r["status"] + (f": {r['cause']}" if r["cause"] else "")
        # a largest P that P has not fallen from is no peak, as cem run says
        if r["peak_load"] is not None and r["peak_reached"] is False:
            status += f" (peak not reached: {NOT_REACHED})"
        lines.append(
            "  "
            + "  ".join(f"{json.dumps(r[f]):>14}" for f in fields)
            + f"  {_num(r['peak_load'], '.5g'):>15} {r['cpu_s']:>7.3g}  {status}"
        )
    lines.append(f"table   {root / 'sweep.csv'}, {root / 'sweep.json'}")
    if table["overlay"]:
        lines.append(f"overlay {root / table['overlay']}")
    return lines


def sweep_command(
    case: CaseArg,
    set_grid: Annotated[
        list[str],
        typer.Option(
            "--set-grid",
            metavar="FIELD=V1,V2,...",
            help="a grid over one case field (dotted path as for --set; each value JSON, else "
            "a string). Repeatable: the sweep is the product of the grids.",
        ),
    ],
    out: Annotated[
        Path, typer.Option("-o", "--out", file_okay=False, help="a new or empty directory")
    ],
    jobs: JobsOpt = None,
    set_: SetOpt = None,
    max_members: Annotated[
        int, typer.Option(min=1, help="refuse a larger product of grids")
    ] = MAX_MEMBERS,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress lines")] = False,
) -> None:
    """Run the product of the grids over CASE, each member a full run with its own HDF5 file,
    then write one table (CSV and JSON) and an overlay of the members' P-H curves."""
    try:
        checked = plan(case, set_grid, list(set_ or []), max_members)
    except CaseError as exc:
        raise _refuse(exc) from None
    if out.exists() and any(out.iterdir()):
        raise _refuse(CaseError([{"field": "--out", "message": f"{out} is not empty"}]))
    n_jobs = _jobs(jobs)
    if not quiet:
        err(f"sweep: {len(checked.members)} members on {n_jobs} worker processes")
    with compile_notice(err, bar=not quiet):
        table = run_sweep(checked, out, n_jobs, _progress(len(checked.members), quiet))
    typer.echo("\n".join(sweep_lines(table, out)))


def register(app: typer.Typer) -> None:
    """Add ``converge`` and ``sweep`` to ``app`` (a second call does nothing)."""
    if any(c.name == "converge" for c in app.registered_commands):
        return
    app.command("converge")(converge_command)
    app.command("sweep")(sweep_command)
