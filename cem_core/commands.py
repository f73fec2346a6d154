"""The core ``cem`` commands: ``run``, ``example``, ``schema``, ``info``, ``check-dt``,
``warmup`` (``plot`` is :mod:`cem_core.plot_commands`).

Each command translates its arguments into calls on the public API of :mod:`cem_core` and
the API's errors into exit codes (:mod:`cem_core.cli`)::

    CaseError       -> 2   every entry printed as "field: message", no traceback
    NumericalError  -> 3   the cause and the remedy; the file keeps status "failed"
    Ctrl-C          -> 130 the run stops after its current chunk; status "cancelled"

Tables and summaries go to stdout, progress and errors to stderr, so ``cem example NAME >
case.json`` and ``cem info OUT.h5 --json | jq`` work.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Annotated, Any

import numpy as np
import typer
from tqdm import tqdm

from cem_core import lineage, plot_commands, results
from cem_core.case import Case
from cem_core.checks import check_overlaps
from cem_core.compiling import compile_notice
from cem_core.console import err
from cem_core.errors import (
    EXIT_INVALID,
    EXIT_NUMERICAL,
    EXIT_OTHER,
    CaseError,
    NumericalError,
    ResultFileError,
    RunCancelled,
)
from cem_core.examples import example_case, list_examples
from cem_core.io import paths
from cem_core.jit import threading_layer
from cem_core.loader import load_case
from cem_core.reference import case_reference, case_schema
from cem_core.results import Breaks, PHCurve, Series
from cem_core.runner import run
from cem_core.scene import build_scene
from cem_core.strength import NOT_REACHED, peak_reached
from cem_core.summary import RunSummary
from cem_core.timestep import choose_dt, critical_dt, impact_speed
from cem_core.units import cgs_to_si
from cem_core.warmup import warmup

__all__ = ["EXIT_INTERRUPTED", "register"]

EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell convention

CaseArg = Annotated[
    str,
    typer.Argument(
        metavar="CASE",
        help="a case file (.json, .yaml/.yml, .toml), JSON text, or an example name "
        "(cem example --list); the format is docs/CASE.md (cem schema)",
    ),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="override a case field by dotted path, e.g. contacts.element_wall.cohesion=0 or "
        "elements[0].vy=-2; VALUE is JSON (else a string). Repeatable.",
    ),
]
H5Arg = Annotated[
    Path,
    typer.Argument(
        exists=True, dir_okay=False, metavar="OUT.h5", help="a result file written by cem run"
    ),
]


def _invalid(exc: CaseError, what: str = "invalid case") -> typer.Exit:
    """Print every entry of a CaseError, one whole line each (what, field, message);
    return the exit to raise."""
    for entry in exc.errors:
        err(f"{what}: {entry['field']}: {entry['message']}")
    return typer.Exit(EXIT_INVALID)


def _load(case: str, overrides: list[str] | None) -> Case:
    try:
        return load_case(case, overrides=list(overrides or []))
    except CaseError as exc:
        raise _invalid(exc) from None


# -- cem run ------------------------------------------------------------------------------
class _Interrupt:
    """SIGINT sets a flag that the runner polls between chunks (``should_stop``).

    A second Ctrl-C raises KeyboardInterrupt at once. Outside the main thread (where no
    handler can be installed) the flag simply never rises.
    """

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def __enter__(self) -> _Interrupt:
        try:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:
            self._previous = None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        err("\ninterrupt: stopping after the current chunk (Ctrl-C again to abort now)")

    def __call__(self) -> bool:
        return self.requested


class _Progress:
    """tqdm bar on stderr driven by ``progress(step, total)``; created at the first call.

    Shown only when stderr is a terminal (tqdm's ``disable=None``), so logs stay clean.
    """

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.bar: tqdm | None = None

    def __call__(self, step: int, total: int) -> None:
        if self.bar is None:
            self.bar = tqdm(
                total=total,
                unit="step",
                file=sys.stderr,
                dynamic_ncols=True,
                disable=True if self.quiet else None,
                mininterval=0.5,
                leave=False,
            )
        self.bar.update(step - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def finish(self, why: str) -> None:
        """End the bar of a run that ended well and keep it on screen: full, and, for a run
        that a stop rule ended before its duration, saying so (its total was duration/dt)."""
        if self.bar is not None:
            if self.bar.n < self.bar.total:
                self.bar.total = self.bar.n
                self.bar.set_postfix_str(f"stopped by {why}", refresh=False)
            self.bar.leave = True
            self.close()


def _energy_line(s: RunSummary) -> str:
    if s.energy_balance_error is None or s.energy_balance_relative is None:
        return f"  energy      {s.energy_balance} (output.energy is off)"
    return (
        f"  energy      balance error {s.energy_balance_error:.4g} erg/cm "
        f"({100.0 * s.energy_balance_relative:.3g} % of the energy scale): {s.energy_balance} "
        f"(tolerance {100.0 * s.energy_tolerance:.3g} %)"
    )


def strength_lines(figures: dict[str, Any], indent: str = "") -> list[str]:
    """The specimen test's lines (docs/RESULTS.md): UCS, its strain, E50 over the specimen,
    and the broken contacts by mode (for a specimen test, or where any broke); none for what
    ``figures`` lacks."""
    lines = []
    if figures.get("ucs") is not None:
        e50 = figures["e50"]
        what = "UCS" if figures.get("peak_reached", True) else "peak not reached: sigma"
        lines.append(
            f"{indent}strength    {what} {figures['ucs']:.5g} dyn/cm^2 at strain "
            f"{figures['strain_at_peak']:.4g}, E50 "
            + ("-" if e50 is None else f"{e50:.5g} dyn/cm^2")
            + f" (sigma = P / {figures['specimen_width']:.4g} cm, "
            f"strain = dH / {figures['specimen_height']:.4g} cm)"
        )
    broken = figures.get("broken_contacts") or {}
    if broken and (any(broken.values()) or figures.get("ucs") is not None):
        if "contacts" in broken:
            modes = ", ".join(f"{k} {v}" for k, v in broken.items() if k != "contacts")
            what = f"{broken['contacts']} element pairs ({modes})"
        else:  # the tension tally alone: slip is counted only in the break log
            what = f"{broken['tension']} element pairs in tension (no break log)"
        lines.append(f"{indent}broken      {what}")
    return lines


def summary_lines(
    name: str, s: RunSummary, compiling: float = 0.0, elapsed: float = 0.0
) -> list[str]:
    """The short report ``cem run`` prints after a run; ``compiling`` [s] is the time spent
    compiling kernels (a first run of its scene) within the ``elapsed`` [s] of the whole
    call, setup included, of which the run's ``wall_time_s`` is the stepping."""
    # a cold run's wall time is mostly compiling: say so, or it reads as the run's speed;
    # some kernels compile while the scene is set up, before wall_time_s starts
    wall = f"{s.wall_time_s:.3g} s"
    if compiling > 0.0:
        wall += f" stepping, {elapsed:.3g} s in all ({compiling:.3g} s of it compiling kernels)"
    lines = [
        f"{name}: {s.status} ({s.message})",
        f"  steps       {s.steps}  (t = {s.time:.6g} s, {s.n_elements} elements, "
        f"stages: {', '.join(s.stages) or '-'})",
        f"  wall time   {wall}",
        f"  dt          {s.dt:.4g} s   critical_dt {s.critical_dt:.4g} s   "
        f"margin {s.dt_margin:.3g}",
        _energy_line(s),
    ]
    if s.energy_terms:
        booked = ", ".join(f"{k} {v:.4g}" for k, v in s.energy_terms.items())
        lines.append(f"  booked      {booked} erg/cm")
    if s.energy_note:
        lines.append(f"  remainder   {s.energy_note}")
    if s.preparation is not None:
        p = s.preparation
        lines.append(
            f"  specimen    coordination {p['coordination']:.3g}, area fraction "
            f"{p['area_fraction']:.3g}, kinetic/elastic {p['kinetic_ratio']:.2g} at bonding"
        )
    if s.peak_load is not None and s.peak_reached:
        lines.append(
            f"  peak P      {s.peak_load:.5g} dyn/cm at H = {s.peak_height:.5g} cm, after "
            f"{s.peak_travel:.4g} cm of travel; P then fell to {s.final_load_ratio:.2f} of it"
        )
    elif s.peak_load is not None:
        lines.append(
            f"  peak P      not reached ({NOT_REACHED}): largest {s.peak_load:.5g} dyn/cm, after "
            f"{s.peak_travel:.4g} cm of travel; at the end {s.final_load_ratio:.2f} of it"
        )
    lines += strength_lines(s.to_dict(), "  ")  # RunSummary.peak_reached: P fell past it
    out = Path(s.out_path)
    lines.append(f"  output      {out} (+ {out.with_suffix('.xmf').name})")
    return lines


def run_command(
    case: CaseArg,
    out: Annotated[
        Path,
        typer.Option(
            "-o", "--out", dir_okay=False, help="the H5MD result file to write (plus OUT.xmf)"
        ),
    ],
    set_: SetOpt = None,
    threads: Annotated[int | None, typer.Option(min=1, help="numba threads (sets threads)")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress bar")] = False,
    allow_unstable: Annotated[
        bool,
        typer.Option(
            "--allow-unstable",
            help="run even with dt above critical_dt (recorded in the provenance and the "
            "file's warnings; the other guards stay on)",
        ),
    ] = False,
    from_: Annotated[
        Path | None,
        typer.Option(
            "--from",
            exists=True,
            dir_okay=False,
            metavar="FILE",
            help="continue the run of FILE (a result file) from the state it stopped in; "
            "CASE must be its case, changed at most in duration, stop, guards, "
            "allow_unstable, threads, name and seed (docs/RESULTS.md, Restart); OUT then "
            "holds the run from there on",
        ),
    ] = None,
) -> None:
    """Run a case to an H5MD file with a progress bar; Ctrl-C stops it cleanly."""
    overrides = list(set_ or []) + ([f"threads={threads}"] if threads is not None else [])
    overrides += ["allow_unstable=true"] if allow_unstable else []
    parsed = _load(case, overrides)
    progress = _Progress(quiet)
    started = time.perf_counter()
    with _Interrupt() as stop, compile_notice(err, bar=not quiet) as notice:
        try:
            summary = run(parsed, out, progress=progress, should_stop=stop, start_from=from_)
        except CaseError as exc:  # e.g. dt above the stable limit
            progress.close()
            raise _invalid(exc) from None
        except NumericalError as exc:
            progress.close()
            err(f"numerical failure: {exc}")
            err(f"{out}: status failed; the samples written so far are kept")
            raise typer.Exit(EXIT_NUMERICAL) from None
        except (RunCancelled, KeyboardInterrupt) as exc:
            progress.close()
            err(f"{exc or 'interrupted'}; {out} keeps the samples written so far")
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except OSError as exc:
            progress.close()
            err(f"cannot write {out}: {exc}")
            raise typer.Exit(EXIT_OTHER) from None
        progress.finish(summary.message)
    elapsed = time.perf_counter() - started
    typer.echo("\n".join(summary_lines(parsed.name, summary, notice.seconds, elapsed)))


# -- cem example ------------------------------------------------------------------------
def example_command(
    name: Annotated[str | None, typer.Argument(help="the example to print")] = None,
    list_: Annotated[bool, typer.Option("--list", "-l", help="list the examples")] = False,
    si: Annotated[bool, typer.Option("--si", help='in SI units ("units": "si")')] = False,
) -> None:
    """Print an example case (the paper's experiments) as JSON, or list them."""
    if list_ or name is None:
        typer.echo("\n".join(list_examples()))
        return
    if name not in list_examples():
        known = ", ".join(list_examples())
        raise _invalid(
            CaseError(
                [{"field": "example", "message": f"unknown example {name!r}; known: {known}"}]
            )
        )
    doc = cgs_to_si(load_case(example_case(name))) if si else example_case(name)
    typer.echo(json.dumps(doc, indent=2))


# -- cem schema -------------------------------------------------------------------------
def schema_command(
    markdown: Annotated[
        bool, typer.Option("--markdown", help="the reference as Markdown (docs/CASE.md)")
    ] = False,
) -> None:
    """Print the case's JSON Schema: every field with its type, limits, unit and default."""
    if markdown:
        typer.echo(case_reference(), nl=False)
    else:
        typer.echo(json.dumps(case_schema(), indent=2, ensure_ascii=False))


# -- cem info ---------------------------------------------------------------------------
def _peak(ph: PHCurve | None) -> dict[str, float] | None:
    if ph is None or not len(ph.load):
        return None
    k = int(np.argmax(ph.load))
    return {
        "load": float(ph.load[k]),
        "height": float(ph.height[k]),
        "time": float(ph.time[k]),
        "reached": peak_reached(ph.load[k:], ph.load[k]),
    }


def _events(breaks: Breaks | None) -> dict[str, int]:
    if breaks is None:
        return {}
    names, mode = breaks.mode_names, breaks.mode
    counts = {names[m]: int(np.sum(mode == m)) for m in range(len(names))}
    pairs = np.stack([breaks.i, breaks.j], axis=1) if len(mode) else np.zeros((0, 2))
    counts["contacts"] = len(np.unique(pairs, axis=0)) if len(pairs) else 0
    return counts


def _last_tallies(tallies: dict[str, Series]) -> dict[str, int]:
    """Each contact tally at the last sample, in the order paths.CONTACT_TALLIES declares
    them (a file's group lists them by name)."""
    rank = {name: k for k, name in enumerate(paths.CONTACT_TALLIES)}
    names = sorted(tallies, key=lambda name: rank.get(name, len(rank)))
    return {name: int(tallies[name].value[-1]) for name in names if len(tallies[name])}


def read_info(path: Path) -> dict[str, Any]:
    """What ``cem info`` reports, as a dict (also its ``--json`` output); for a continued
    run's file, its P-H peak, breaks and strength are the whole run's (cem_core.lineage)."""
    line = lineage.lineage(path)
    with results.open(path) as res:
        times = res.frame_times()
        return {
            "file": str(path),
            "case": res.case().get("name", ""),
            "status": res.status,
            "message": res.message,
            "elements": res.n_elements,
            "frames": len(times),
            "time_span": [float(times[0]), float(times[-1])] if len(times) else None,
            "provenance": dict(sorted(res.provenance().items())),
            "ph_peak": _peak(lineage.ph(line)),
            "events": _events(lineage.breaks(line)),
            "contacts": _last_tallies(res.contacts()),
            "strength": lineage.strength(path, line),
        }


def info_lines(info: dict[str, Any]) -> list[str]:
    span = info["time_span"]
    lines = [
        f"file        {info['file']}",
        f"case        {info['case']}",
        f"status      {info['status']}" + (f" ({info['message']})" if info["message"] else ""),
        f"elements    {info['elements']}",
        f"frames      {info['frames']}"
        + (f"  (t = {span[0]:.6g} .. {span[1]:.6g} s)" if span else ""),
    ]
    peak = info["ph_peak"]
    if peak is not None:
        # a largest P that P has not fallen from is no peak, as cem run says
        lines.append(
            ("P-H peak    " if peak["reached"] else f"P-H peak    not reached ({NOT_REACHED}): ")
            + f"P = {peak['load']:.5g} dyn/cm at H = {peak['height']:.5g} cm "
            f"(t = {peak['time']:.6g} s)"
        )
    ev = info["events"]
    if ev:
        modes = ", ".join(f"{k} {v}" for k, v in ev.items() if k != "contacts")
        lines.append(f"breaks      {modes}  ({ev['contacts']} contacts)")
    tallies = info.get("contacts") or {}
    if tallies:
        last = ", ".join(f"{k} {v}" for k, v in tallies.items())
        lines.append(f"contacts    {last}  (at the last sample)")
    lines += strength_lines(info["strength"])
    if info["provenance"]:
        lines.append("provenance")
        lines += [f"  {k:<16} {v}" for k, v in info["provenance"].items()]
    return lines


def info_command(
    path: H5Arg,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
) -> None:
    """Summarise a result file: status, size, time span, provenance, P-H peak, breaks."""
    try:
        info = read_info(path)
    except ResultFileError as exc:
        err(str(exc))
        raise typer.Exit(EXIT_INVALID) from None
    typer.echo(json.dumps(info, indent=2) if as_json else "\n".join(info_lines(info)))


# -- cem check-dt -----------------------------------------------------------------------
def check_dt_command(case: CaseArg, set_: SetOpt = None) -> None:
    """Print the critical time step of a case, its dt and the margin; exit 2 if unstable."""
    parsed = _load(case, set_)
    try:
        scene = build_scene(parsed)
        check_overlaps(scene)
        crit = critical_dt(parsed, scene)
    except CaseError as exc:
        raise _invalid(exc) from None
    dt = parsed.dt_safety * crit if parsed.dt == "auto" else float(parsed.dt)
    how = f"auto = {parsed.dt_safety:g} x critical_dt" if parsed.dt == "auto" else "fixed"
    typer.echo(f"critical_dt  {crit:.6g} s  (impact speed {impact_speed(parsed, scene):.4g} cm/s)")
    typer.echo(f"dt           {dt:.6g} s  ({how})")
    typer.echo(f"margin       {crit / dt:.4g}  (critical_dt / dt; stable when >= 1)")
    try:
        choose_dt(parsed, scene)
    except CaseError as exc:
        raise _invalid(exc, "unstable time step") from None
    if dt > crit:
        err("warning: dt is above the stable limit (allowed by allow_unstable: true)")


# -- cem warmup -------------------------------------------------------------------------
def warmup_command(
    cases: Annotated[
        list[str] | None,
        typer.Argument(help="example names or case files (default: every example)"),
    ] = None,
    threads: Annotated[
        int, typer.Option(min=1, help="also compile the builds of runs with this many threads")
    ] = 1,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Compile (or load from the cache) what the stages of the examples, or of CASES, use, so
    that their first run starts at once."""
    started = time.perf_counter()
    docs = None if not cases else [_load(c, []) for c in cases]
    if docs is not None and threads > 1:
        docs += [d.model_copy(update={"threads": threads}) for d in docs]

    def report(name: str, seconds: float) -> None:
        if not quiet:
            err(f"  {name:<28} {seconds:7.2f} s")

    with compile_notice(err, bar=not quiet):
        try:
            builds = warmup(threads, docs, report)
        except (CaseError, NumericalError) as exc:
            err(f"warmup failed: {exc}")
            raise typer.Exit(EXIT_OTHER) from None
    typer.echo(
        f"warmup: {builds} step builds ready in {time.perf_counter() - started:.2f} s; "
        f"numba threading layer {threading_layer()}"
    )


def register(app: typer.Typer) -> None:
    """Add the core commands to ``app``, ``plot`` among them (a second call does nothing)."""
    plot_commands.register(app)
    if any(c.name == "run" for c in app.registered_commands):
        return
    app.command("run")(run_command)
    app.command("example")(example_command)
    app.command("schema")(schema_command)
    app.command("info")(info_command)
    app.command("check-dt")(check_dt_command)
    app.command("warmup")(warmup_command)
