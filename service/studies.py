"""Finishing a study once every member job has ended: the table or the report, from the
members' files, with cem_core's own code (:func:`cem_core.sweep.sweep_table`,
:func:`cem_core.converge.converge_report`), so that it reads as ``cem sweep`` and
``cem converge`` write it.

Each member becomes the :class:`cem_core.members.Outcome` a local run would give: its status
(``complete`` ..., ``failed``, ``invalid`` for a case refused when its scene was built,
``dismissed``), its cause (the job's message), its cost (the CPU and wall seconds of the run
that the worker recorded in ``summary.json``, and elements x steps) and its quantities,
measured from its trajectory. A member's ``file`` is the link to its trajectory; the
``members`` output lists each member job with its attempts and links.

The files are written into ``work/<study>.<attempt>/out`` and renamed into
``results/<study>/<attempt>`` before the fenced ``finish``: a study interrupted here (a
server that died) is finished again, from the table, by the next supervisor.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
from pathlib import Path
from typing import Any

from cem_service.api.views import public_message, status_info
from cem_service.outputs import STUDY_OUTPUTS, manifest
from cem_service.settings import Settings
from cem_service.store import JobRecord, JobStore
from cem_service.study_plans import SWEEP, converge_plan, sweep_plan, tol_of

__all__ = ["finish_study", "member_outcome"]

log = logging.getLogger("cem_service.studies")


def member_outcome(job: JobRecord, quantities: list[str], results_dir: Path) -> Any:
    """The Outcome of member ``job`` as cem_core.members reports a local run (``out``: its
    trajectory, under ``results_dir``/<job>/<attempt>, which only a successful one has)."""
    from cem_core.members import Outcome
    from cem_core.quantities import measure

    index = int(job.member or 0)
    # only a successful member keeps its files (a failed attempt's are deleted)
    path = Path(job.result_dir or results_dir / job.id / str(job.attempt)) / "trajectory.h5"
    if job.status != "successful" or not path.is_file():
        status = {"dismissed": "dismissed"}.get(
            job.status, "invalid" if job.failure == "invalid_case" else "failed"
        )
        outcome = Outcome(index, status, public_message(job), str(path))
        outcome.values = dict.fromkeys(quantities)
        return outcome
    summary = json.loads((path.parent / "summary.json").read_text())
    run, cost = summary["run"], summary.get("job", {})
    outcome = Outcome(
        index,
        str(run.get("status", "complete")),
        "",
        str(path),
        cpu_s=float(cost.get("cpu_s", 0.0)),
        wall_s=float(cost.get("wall_s", 0.0)),
        element_steps=int(run.get("n_elements", 0)) * int(run.get("steps", 0)),
        summary=run,
    )
    values = measure(path, quantities) if quantities else {}
    # a run that did not complete is no measurement of the quantity (as cem_core.members)
    outcome.values = values if outcome.status == "complete" else dict.fromkeys(values)
    return outcome


def _link(job: JobRecord) -> str | None:
    return f"/jobs/{job.id}/results/trajectory" if job.status == "successful" else None


def _members_doc(store: JobStore, members: list[JobRecord]) -> list[dict[str, Any]]:
    out = []
    for m in members:
        info = status_info(m)
        info["member"] = m.member
        info["attempts"] = [
            {k: a[k] for k in ("attempt", "outcome", "detail", "ran_on")}
            for a in store.attempts(m.id)
        ]
        info["results"] = f"/jobs/{m.id}/results" if m.status == "successful" else None
        out.append(info)
    return out


def _write_study(
    settings: Settings, parent: JobRecord, members: list[JobRecord], out: Path, jobs: int
) -> str:
    """Write the study's files into ``out``; returns its message and its complete count."""
    inputs = parent.case
    by_index = {int(m.member or 0): m for m in members}
    if parent.process_id == SWEEP:
        from cem_core.sweep import sweep_table

        # the plan as admitted, whatever the server's member limit is now
        limit = max(settings.max_study_members, len(members))
        p = sweep_plan(inputs, dataclasses.replace(settings, max_study_members=limit))
        outcomes = [
            member_outcome(by_index[k], ["breaks"], settings.results_dir)
            for k in range(len(p.members))
        ]
        sweep_table(p, outcomes, out, jobs, file_of=lambda o: _link(by_index[o.index]))
        ok = sum(o.status == "complete" for o in outcomes)
        return f"sweep of {len(outcomes)} members: {ok} complete"
    from cem_core.converge import converge_report
    from cem_core.study_plots import converge_figure

    cp = converge_plan(inputs)
    outcomes = [
        member_outcome(by_index[m.index], cp.quantities, settings.results_dir) for m in cp.members
    ]
    report = converge_report(cp, outcomes, tol_of(inputs), jobs)
    for li, lad in enumerate(report["ladders"]):
        for row in lad["rows"]:
            row["file"] = _link(by_index[li * cp.rungs + row["rung"]])
    (out / "converge.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
    converge_figure(report, out / "converge.png")
    verdicts = report["quantities"].values()
    converged = sum(bool(v["converged"]) for v in verdicts)
    ok = sum(o.status == "complete" for o in outcomes)
    return (
        f"converge of {len(outcomes)} rungs ({ok} complete): {converged} of "
        f"{len(verdicts)} quantities converged"
    )


def finish_study(
    settings: Settings, store: JobStore, job_id: str, attempt: int, worker: str, jobs: int
) -> str | None:
    """Write and commit the results of study ``job_id`` (its members all ended) as its
    ``attempt`` under the lease ``worker``; returns the new status (None: lost the fence)."""
    parent = store.get(job_id)
    if parent is None:
        return None
    members = store.members_of(job_id)
    work = settings.work_dir / f"{job_id}.{attempt}"
    out = work / "out"
    result_dir = settings.results_dir / job_id / str(attempt)
    shutil.rmtree(settings.results_dir / job_id, ignore_errors=True)  # earlier, unfinished
    shutil.rmtree(work, ignore_errors=True)
    fence = {"job_id": job_id, "attempt": attempt, "worker": worker}
    try:
        out.mkdir(parents=True)
        message = _write_study(settings, parent, members, out, jobs)
        (out / "members.json").write_text(json.dumps(_members_doc(store, members), indent=1))
        files = manifest(out, STUDY_OUTPUTS)
        result_dir.parent.mkdir(parents=True, exist_ok=True)
        os.replace(out, result_dir)
    except Exception as exc:  # the study's own failure: reported, the server goes on
        log.exception("study %s: cannot write its results", job_id)
        shutil.rmtree(work, ignore_errors=True)
        won = store.finish(
            **fence,
            status="failed",
            failure="study_error",
            message=f"study_error: {type(exc).__name__}: {exc}"[:500],
        )
        return "failed" if won else None
    shutil.rmtree(work, ignore_errors=True)
    won = store.finish(
        **fence,
        status="successful",
        message=message,
        manifest=files,
        result_dir=str(result_dir.resolve()),
    )
    if not won:
        shutil.rmtree(result_dir, ignore_errors=True)
    return "successful" if won else None
