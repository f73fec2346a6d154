"""Admission of a study (``cem-sweep``, ``cem-converge``): its members, checked and priced
before anything runs.

The grids and ladders are cem_core's own (:func:`cem_core.sweep.expand`,
:func:`cem_core.converge.plan_converge`), so a study is refused for the same reasons as
``cem sweep`` and ``cem converge`` refuse it; each member is then admitted as an ordinary
case (:func:`cem_service.admission.admit`), and the quota counts every member's cost: the
sum over the members must fit ``max_element_steps`` and ``max_output_bytes``, and the
members ``max_study_members``. Errors name the request's fields (``inputs.grids.FIELD``,
``inputs.case.FIELD``, ``inputs.quantities`` ...). No HTTP here.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cem_service.admission import QuotaExceeded, admit, precheck
from cem_service.settings import Settings

__all__ = [
    "CONVERGE",
    "STUDIES",
    "SWEEP",
    "StudyPlan",
    "converge_plan",
    "plan_study",
    "sweep_plan",
]

SWEEP, CONVERGE = "cem-sweep", "cem-converge"
STUDIES = (SWEEP, CONVERGE)
RUNGS_ROOT = Path("rungs")  # converge's rung files, relative: a service member has its own


@dataclass(frozen=True)
class StudyPlan:
    """What to commit: the members' cases and costs in the order to run them (``index``:
    each one's member number) and the study's total cost."""

    members: list[tuple[int, dict[str, Any], dict[str, Any]]]
    cost: dict[str, Any]


def _error(field: str, message: str) -> Any:
    from cem_core.errors import CaseError

    return CaseError([{"field": field, "message": message}])


def set_text(value: Any) -> str:
    """A JSON grid value as the ``--set`` text that reads back as it: a string as itself
    unless it would read as JSON (``"5"``), anything else as JSON."""
    if isinstance(value, str):
        try:
            json.loads(value)
        except ValueError:
            return value
    return json.dumps(value)


def _renamed(exc: Any, rename: Any) -> Any:
    from cem_core.errors import CaseError

    return CaseError([{**e, "field": rename(e["field"])} for e in exc.errors])


def _admit_members(
    members: list[tuple[int, dict[str, Any]]], settings: Settings, label: Any
) -> StudyPlan:
    """Admit each member as a case, then the sum of their costs."""
    from cem_core.errors import CaseError

    admitted = []
    for index, case in members:
        try:
            cost = admit(case, settings)
        except QuotaExceeded as exc:
            raise QuotaExceeded(
                exc.limit,
                exc.allowed,
                exc.requested,
                f"member {index} ({label(index)}): {exc}",
            ) from None
        except CaseError as exc:
            raise _renamed(exc, lambda f, i=index: f"members[{i}].{f}") from None
        admitted.append((index, case, cost))
    total = {
        key: sum(int(c.get(key, 0)) for _, _, c in admitted)
        for key in ("element_steps", "output_bytes")
    }
    for key, limit in (
        ("element_steps", settings.max_element_steps),
        ("output_bytes", settings.max_output_bytes),
    ):
        if total[key] > limit:
            raise QuotaExceeded(
                f"max_{key}",
                limit,
                total[key],
                f"the study's {len(admitted)} members need {total[key]} {key.replace('_', '-')}"
                f" in all, more than the server's max_{key} = {limit}",
            )
    return StudyPlan(admitted, {**total, "members": len(admitted)})


def _unreadable(exc: ValueError, field: str) -> Any:
    """A ValueError of cem_core that is not a CaseError (a path ``a[x]`` that is no index)
    as the CaseError naming ``field``."""
    from cem_core.errors import CaseError

    if isinstance(exc, CaseError):
        return exc
    return _error(field, f"not a field path of the case: {exc}")


def _resolved(doc: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    from cem_core.loader import apply_overrides

    try:
        return apply_overrides(json.loads(json.dumps(doc)), overrides)
    except ValueError as exc:
        raise _unreadable(exc, overrides[-1].partition("=")[0] if overrides else "case") from None


def sweep_plan(inputs: dict[str, Any], settings: Settings) -> Any:
    """cem_core's sweep Plan of ``inputs`` (``case``, ``grids`` {field: [values]}, ``set``);
    CaseError naming the request's fields, QuotaExceeded for too many members."""
    from cem_core.sweep import Grid, expand

    grids = inputs.get("grids") or {}
    base = list(inputs.get("set") or [])
    size = math.prod(len(v) for v in grids.values()) if grids else 0
    if size > settings.max_study_members:
        shape = " x ".join(str(len(v)) for v in grids.values())
        raise QuotaExceeded(
            "max_study_members",
            settings.max_study_members,
            size,
            f"the grid has {size} members ({shape}), more than the server's "
            f"max_study_members = {settings.max_study_members}",
        )
    parsed = [Grid(field, [set_text(v) for v in values]) for field, values in grids.items()]
    base_keys = {item.partition("=")[0] for item in base}

    def rename(field: str) -> str:
        if field.startswith("inputs."):
            return field
        if field == "grid":  # the grids as a whole: none, or too many members
            return "inputs.grids"
        if field in grids:
            return f"inputs.grids.{field}"
        if field in base_keys or field in base:
            return "inputs.set"
        return f"inputs.case.{field}"

    try:
        return expand(
            inputs["case"],
            parsed,
            base,
            settings.max_study_members,
            label="grid",
            limit="max_study_members",
        )
    except ValueError as exc:
        raise _renamed(_unreadable(exc, "inputs.grids"), rename) from None


def _prechecked(inputs: dict[str, Any], settings: Settings, grids: dict[str, list[Any]]) -> None:
    """:func:`precheck` of the case with its ``set``, and with each grid value on its own,
    before cem_core reads anything: no override may make a member read a server file."""
    from cem_core.errors import CaseError

    base = list(inputs.get("set") or [])
    try:
        try:
            doc = _resolved(inputs["case"], base)
        except CaseError as exc:
            raise _renamed(exc, lambda _f: "inputs.set") from None
        precheck(doc, settings)
        for field, values in grids.items():
            for v in values:
                try:
                    precheck(_resolved(doc, [f"{field}={set_text(v)}"]), settings)
                except CaseError as exc:
                    raise _renamed(exc, lambda _f, g=field: f"inputs.grids.{g}") from None
    except CaseError as exc:
        if any(e["field"].startswith("inputs.") for e in exc.errors):
            raise
        raise _renamed(exc, lambda f: f"inputs.case.{f}") from None


def _sweep_members(inputs: dict[str, Any], settings: Settings) -> StudyPlan:
    from cem_core.sweep import member_label

    _prechecked(inputs, settings, inputs.get("grids") or {})
    p = sweep_plan(inputs, settings)
    members = [(k, _resolved(p.doc, [*p.base, *m])) for k, m in enumerate(p.members)]
    return _admit_members(members, settings, lambda k: member_label(p, k))


_CONVERGE_FIELDS = {
    "quantity": "inputs.quantities",
    "--tol": "inputs.tol",
    "--rungs": "inputs.rungs",
    "--coarsest": "inputs.coarsest",
}


def tol_of(inputs: dict[str, Any]) -> float:
    """``inputs.tol`` (``"1%"`` or a fraction; default 1 %) as a fraction."""
    from cem_core.converge import parse_tol

    raw = inputs.get("tol")
    return parse_tol("1%" if raw is None else str(raw))


def converge_plan(inputs: dict[str, Any]) -> Any:
    """cem_core's ConvergePlan of ``inputs`` (``case``, ``quantities``, ``tol``, ``rungs``,
    ``coarsest``, ``set``); CaseError naming the request's fields."""
    from cem_core.converge import plan_converge

    base = list(inputs.get("set") or [])
    base_keys = {item.partition("=")[0] for item in base}

    def rename(field: str) -> str:
        if field in _CONVERGE_FIELDS:
            return _CONVERGE_FIELDS[field]
        if field in base_keys or field in base:
            return "inputs.set"
        return f"inputs.case.{field}"

    try:
        tol_of(inputs)
        return plan_converge(
            inputs["case"],
            list(inputs.get("quantities") or []),
            RUNGS_ROOT,
            rungs=int(inputs.get("rungs", 4)),
            coarsest=inputs.get("coarsest"),
            base=base,
        )
    except ValueError as exc:
        raise _renamed(_unreadable(exc, "inputs.set"), rename) from None


def _converge_members(inputs: dict[str, Any], settings: Settings) -> StudyPlan:
    _prechecked(inputs, settings, {})
    p = converge_plan(inputs)
    if len(p.members) > settings.max_study_members:
        raise QuotaExceeded(
            "max_study_members",
            settings.max_study_members,
            len(p.members),
            f"the ladders have {len(p.members)} rungs in all, more than the server's "
            f"max_study_members = {settings.max_study_members}",
        )
    members = [(m.index, _resolved(m.doc, m.overrides)) for m in p.members]
    by_index = {m.index: m for m in p.members}
    return _admit_members(
        members, settings, lambda k: " ".join(by_index[k].overrides[len(inputs.get("set") or []) :])
    )


def plan_study(process_id: str, inputs: dict[str, Any], settings: Settings) -> StudyPlan:
    """Check and price the study ``process_id`` of ``inputs`` (CaseError, QuotaExceeded)."""
    if not isinstance(inputs.get("case"), dict):
        raise _error("inputs.case", "must be a case document (an object)")
    if process_id == SWEEP:
        return _sweep_members(inputs, settings)
    return _converge_members(inputs, settings)
