"""``cem converge``: how wrong a quantity of the user's own case is at each cost.

The case runs at a ladder of time steps, each rung half the step of the one before: with
``dt: "auto"`` at dt_safety = s0, s0/2, s0/4, ... (s0 = 1 unless given), with a fixed dt at
dt, dt/2, dt/4, ... A case with sampled integration also runs the same ladder with exact
integration: the exact ladder's extrapolation is then the reference of both, so each
sampled rung's error includes what sampling costs. For each quantity
(:mod:`cem_core.quantities`) :func:`cem_core.ladder.analyse` gives the observed order, the
Richardson estimate and its band; the cheapest rung whose error plus the band is within
``tol`` of the estimate is the setting to use. A ladder that does not converge says why
and gives no estimate.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cem_core.case import Case
from cem_core.errors import CaseError
from cem_core.ladder import Analysis, analyse, needed_step, relative_scale
from cem_core.loader import load_case, read_document
from cem_core.members import Member, Outcome, run_members
from cem_core.quantities import check_quantity

__all__ = [
    "MAX_RUNGS",
    "MIN_RUNGS",
    "ConvergePlan",
    "Ladder",
    "converge_report",
    "parse_tol",
    "plan_converge",
    "plan_ladders",
    "run_converge",
]

MIN_RUNGS, MAX_RUNGS = 3, 10
"""Rungs of a ladder: three give one order and one estimate; past ten the finest step is
1/512 of the coarsest, and costs 512 times as much [-]."""


AGREE = 0.5
"""Rungs whose differences stay within this fraction of the tolerance agree: a quantity that
jitters there (a peak sampled between steps) is converged for the user's purpose [-]."""


def parse_tol(text: str) -> float:
    """``1%`` or ``0.01`` as the fraction 0.01; CaseError (field ``--tol``) otherwise."""
    raw = text.strip()
    try:
        value = float(raw[:-1]) / 100.0 if raw.endswith("%") else float(raw)
    except ValueError:
        value = math.nan
    if not (0.0 < value < 1.0):
        raise CaseError(
            [
                {
                    "field": "--tol",
                    "message": f"expected a percentage above 0 and below 100 (1%) or a "
                    f"fraction (0.01); got {text!r}",
                }
            ]
        )
    return value


@dataclass(frozen=True)
class Ladder:
    """One ladder: its integration, how its rungs are set (``dt_safety`` or ``dt``) and
    each rung's overrides."""

    integration: str  # "exact" or "sampled:N"
    knob: str
    settings: list[float]

    def overrides(self, k: int) -> list[str]:
        extra = ["integration=exact"] if self.integration == "exact" else []
        if self.knob == "dt_safety":
            return [*extra, 'dt="auto"', f"dt_safety={self.settings[k]!r}"]
        return [*extra, f"dt={self.settings[k]!r}"]


def _integration(case: Case) -> str:
    return "exact" if case.integration == "exact" else f"sampled:{case.integration_points}"


def plan_ladders(case: Case, rungs: int, coarsest: float | None) -> list[Ladder]:
    """The case's ladder, and the exact one too when the case integrates by sampling."""
    if not MIN_RUNGS <= rungs <= MAX_RUNGS:
        raise CaseError(
            [{"field": "--rungs", "message": f"must be {MIN_RUNGS} to {MAX_RUNGS}; got {rungs}"}]
        )
    if case.dt == "auto":
        knob, top = "dt_safety", 1.0 if coarsest is None else coarsest
        if not 0.0 < top <= 1.0:
            raise CaseError(
                [{"field": "--coarsest", "message": f"a dt_safety in (0, 1]; got {top:g}"}]
            )
    else:
        knob, top = "dt", float(case.dt) if coarsest is None else coarsest
        if not top > 0.0:
            raise CaseError([{"field": "--coarsest", "message": f"a dt > 0 s; got {top:g}"}])
    settings = [top / 2.0**k for k in range(rungs)]
    own = Ladder(_integration(case), knob, settings)
    return [own] if own.integration == "exact" else [own, Ladder("exact", knob, settings)]


def _rung_rows(ladder: Ladder, outcomes: list[Outcome]) -> list[dict[str, Any]]:
    rows = []
    for k, o in enumerate(outcomes):
        s = o.summary or {}
        rows.append(
            {
                "rung": k,
                ladder.knob: ladder.settings[k],
                "dt": s.get("dt"),
                "critical_dt": s.get("critical_dt"),
                "status": o.status,
                "cause": o.cause,
                "cpu_s": o.cpu_s,
                "wall_s": o.wall_s,
                "element_steps": o.element_steps,
                "values": o.values,
                "file": o.out,
            }
        )
    return rows


def _steps(ladder: Ladder, rows: list[dict[str, Any]]) -> list[float]:
    """The step size of each rung [s]: the run's dt; for a rung that did not run, the
    setting scaled from a rung that did (the ladder halves dt either way)."""
    ran = next((r for r in rows if r["dt"] is not None), None)
    if ran is None:
        return [float(s) for s in ladder.settings]  # no dt known: the settings' own scale
    scale = ran["dt"] / ladder.settings[ran["rung"]]
    pairs = zip(rows, ladder.settings, strict=True)
    return [r["dt"] if r["dt"] is not None else scale * s for r, s in pairs]


def _cheapest(
    ladders: list[dict[str, Any]], name: str, estimate: float, band: float, tol: float
) -> dict[str, Any] | None:
    best = None
    for lad in ladders:
        for row, err in zip(lad["rows"], lad["errors"][name], strict=True):
            if err is None or err + band > tol * relative_scale(estimate, [estimate]):
                continue
            if best is None or row["cpu_s"] < best["cpu_s"]:
                best = {
                    "integration": lad["integration"],
                    "rung": row["rung"],
                    lad["knob"]: row[lad["knob"]],
                    "dt": row["dt"],
                    "cpu_s": row["cpu_s"],
                    "element_steps": row["element_steps"],
                    "error": err,
                    "relative_error": err / relative_scale(estimate, [estimate]),
                }
    return best


def _analyse(h: list[float], values: list[float | None], causes: list[str], tol: float) -> Analysis:
    """The ladder's analysis; differences within AGREE x the tolerance of the finest value
    count as agreement."""
    finest = next((v for v in reversed(values) if v is not None), None)
    agree = 0.0 if finest is None else AGREE * tol * relative_scale(finest, values)
    return analyse(h, values, causes, agree)


def _report_quantity(ladders: list[dict[str, Any]], name: str, tol: float) -> dict[str, Any]:
    """The verdict on quantity ``name``: the reference ladder's analysis (the exact one),
    every rung's error against its estimate, and the cheapest rung under ``tol``."""
    ref = ladders[-1]
    a: Analysis = ref["analysis"][name]
    out: dict[str, Any] = {"reference": ref["integration"], **a.to_dict()}
    for lad in ladders:
        if not a.converged or a.estimate is None:
            lad["errors"][name] = [None] * len(lad["rows"])
            continue
        values = [r["values"].get(name) for r in lad["rows"]]
        lad["errors"][name] = [None if v is None else abs(v - a.estimate) for v in values]
    if not a.converged or a.estimate is None or a.band is None:
        out.update(cheapest=None, needed_dt=None)
        return out
    scale = relative_scale(a.estimate, [a.estimate])
    out["relative_band"] = a.band / scale
    out["cheapest"] = _cheapest(ladders, name, a.estimate, a.band, tol)
    finest = a.used[-1]
    err = ref["errors"][name][finest]
    out["needed_dt"] = (
        None
        if out["cheapest"] is not None or err is None
        else needed_step(ref["h"][finest], err, a.order, max(tol * scale - a.band, 0.0))
    )
    return out


@dataclass(frozen=True)
class ConvergePlan:
    """A checked ladder study: the case's name, its quantities, its ladders and every rung
    as a Member (index ``ladder * rungs + rung``), in the order to run them."""

    name: str
    quantities: list[str]
    rungs: int
    ladders: list[Ladder]
    members: list[Member]


def plan_converge(
    case: Any,
    quantities: list[str],
    root: Path,
    *,
    rungs: int = 4,
    coarsest: float | None = None,
    base: list[str] | None = None,
) -> ConvergePlan:
    """Check a converge study before anything runs (CaseError names the field); the rungs'
    result files go under ``root``/rungs."""
    doc = read_document(case) if isinstance(case, str | Path) else json.loads(json.dumps(case))
    base = list(base or [])
    parsed = load_case(doc, overrides=base)
    if not quantities:
        raise CaseError([{"field": "quantity", "message": "give at least one --quantity"}])
    for q in quantities:
        check_quantity(q, parsed)
    ladders = plan_ladders(parsed, rungs, coarsest)
    members: list[Member] = []
    for li, lad in enumerate(ladders):
        for k in range(rungs):
            overrides = [*base, *lad.overrides(k)]
            load_case(doc, overrides=overrides)  # a rung's case is valid before any runs
            out = root / "rungs" / f"{lad.integration.replace(':', '')}-{k}.h5"
            members.append(Member(li * rungs + k, doc, overrides, str(out), list(quantities)))
    # the finest rungs cost most: start them first so that the workers end together
    order = sorted(members, key=lambda m: -(m.index % rungs))
    return ConvergePlan(parsed.name, list(quantities), rungs, ladders, order)


def converge_report(
    plan: ConvergePlan, outcomes: list[Outcome], tol: float, jobs: int
) -> dict[str, Any]:
    """Analyse the rungs' ``outcomes`` (any order, one per member of ``plan``): the report
    of ``cem converge``."""
    by_index = {o.index: o for o in outcomes}
    rungs, quantities = plan.rungs, plan.quantities
    report_ladders = []
    for li, lad in enumerate(plan.ladders):
        got = [by_index[li * rungs + k] for k in range(rungs)]
        rows = _rung_rows(lad, got)
        h = _steps(lad, rows)
        causes = [r["cause"] or r["status"] for r in rows]
        analysis = {
            q: _analyse(h, [r["values"].get(q) for r in rows], causes, tol) for q in quantities
        }
        report_ladders.append(
            {
                "integration": lad.integration,
                "knob": lad.knob,
                "rows": rows,
                "h": h,
                "analysis": analysis,
                "errors": {},
            }
        )
    verdicts = {q: _report_quantity(report_ladders, q, tol) for q in quantities}
    for lad in report_ladders:
        lad["analysis"] = {q: a.to_dict() for q, a in lad["analysis"].items()}
    return {
        "case": plan.name,
        "tol": tol,
        "rungs": rungs,
        "jobs": jobs,
        "ladders": report_ladders,
        "quantities": verdicts,
    }


def run_converge(
    case: Any,
    quantities: list[str],
    root: Path,
    *,
    tol: float = 0.01,
    rungs: int = 4,
    coarsest: float | None = None,
    base: list[str] | None = None,
    jobs: int = 1,
    done: Callable[[Outcome], None] | None = None,
) -> dict[str, Any]:
    """Run the ladders of ``case`` into ``root`` and analyse ``quantities``; returns the
    report (also written to ``root``/converge.json)."""
    plan = plan_converge(case, quantities, root, rungs=rungs, coarsest=coarsest, base=base)
    report = converge_report(plan, run_members(plan.members, jobs, done), tol, jobs)
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / "converge.json.part"
    tmp.write_text(json.dumps(report, indent=2), encoding="utf-8")
    tmp.replace(root / "converge.json")
    return report
