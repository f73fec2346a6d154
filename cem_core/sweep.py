"""A parameter sweep: the product of grids over case fields, each member a full run with its
own result file, then one table of the overrides and each member's summary numbers.

A grid is ``field=v1,v2,...`` (``field`` a dotted path as for ``--set``; each value JSON, else
a string; commas inside brackets or quotes do not split). Every member is validated before
any runs (:func:`plan`): an unknown field, a value of the wrong type, an empty grid or more
members than the limit is a CaseError naming the field.

Output directory::

    DIR/members/mNNN.h5 (+ .xmf)   each member's result file
    DIR/sweep.csv, DIR/sweep.json  the table: member, the grid's values, status, cause,
                                   cost and summary numbers (TABLE_COLUMNS)
    DIR/overlay.png                the members' P-H curves on one axes (cases with a ph probe)
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cem_core.errors import CaseError
from cem_core.loader import load_case, read_document
from cem_core.members import Member, Outcome, run_members

__all__ = [
    "MAX_MEMBERS",
    "TABLE_COLUMNS",
    "Grid",
    "Plan",
    "expand",
    "member_label",
    "parse_grid",
    "plan",
    "run_sweep",
    "sweep_members",
    "sweep_table",
]

MAX_MEMBERS = 64
"""The largest sweep run without raising ``--max-members`` [-]."""

TABLE_COLUMNS = (
    "status",
    "cause",
    "cpu_s",
    "wall_s",
    "element_steps",
    "steps",
    "run_dt",
    "peak_load",
    "peak_height",
    "peak_travel",
    "peak_reached",
    "final_load_ratio",
    "energy_balance_relative",
    "breaks",
    "file",
)
"""The columns of the table after the member number and the grid's fields (``run_dt``: the
step the run took [s], also for dt auto; cost and peak as in cem_core.members and RunSummary)."""


@dataclass(frozen=True)
class Grid:
    """One ``--set-grid``: a field and its values as written (each a ``--set`` value)."""

    field: str
    values: list[str]


def _split(text: str) -> list[str]:
    """Split at commas outside brackets, braces and double quotes."""
    parts, depth, quoted, start = [], 0, False, 0
    for k, ch in enumerate(text):
        if ch == '"' and (k == 0 or text[k - 1] != "\\"):
            quoted = not quoted
        elif not quoted and ch in "[{":
            depth += 1
        elif not quoted and ch in "]}":
            depth -= 1
        elif not quoted and depth == 0 and ch == ",":
            parts.append(text[start:k])
            start = k + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_grid(item: str) -> Grid:
    """``field=v1,v2`` as a Grid; CaseError when it is not of that form or is empty."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise CaseError([{"field": item, "message": "a grid must read field=v1,v2,..."}])
    values = [v for v in _split(raw) if v]
    if not values:
        raise CaseError([{"field": key, "message": "the grid is empty: give at least one value"}])
    return Grid(key, values)


@dataclass(frozen=True)
class Plan:
    """A checked sweep: the case document, the base overrides and every member's."""

    doc: dict[str, Any]
    base: list[str]
    grids: list[Grid]
    members: list[list[str]]  # each member's overrides after the base ones
    name: str


def _size_text(grids: list[Grid]) -> str:
    return " x ".join(str(len(g.values)) for g in grids)


def plan(
    case: Any, grids: list[str], base: list[str] | None = None, max_members: int = MAX_MEMBERS
) -> Plan:
    """Parse and check a sweep before anything runs; CaseError names the field at fault."""
    if not grids:
        raise CaseError([{"field": "--set-grid", "message": "give at least one grid"}])
    return expand(case, [parse_grid(g) for g in grids], base, max_members)


def expand(
    case: Any,
    grids: list[Grid],
    base: list[str] | None = None,
    max_members: int = MAX_MEMBERS,
    label: str = "--set-grid",
    limit: str = "--max-members",
) -> Plan:
    """Check parsed grids over ``case`` and expand their product; CaseError names the field
    at fault (``label`` names the grids in messages, ``limit`` the member limit)."""
    if not grids:
        raise CaseError([{"field": label, "message": "give at least one grid"}])
    doc = read_document(case) if isinstance(case, str | Path) else json.loads(json.dumps(case))
    base = list(base or [])
    fields = [g.field for g in grids]
    for g in grids:
        if not g.values:
            raise CaseError(
                [{"field": g.field, "message": "the grid is empty: give at least one value"}]
            )
        if fields.count(g.field) > 1:
            raise CaseError(
                [{"field": g.field, "message": "has two grids; give one with all values"}]
            )
    size = math.prod(len(g.values) for g in grids)
    if size > max_members:
        raise CaseError(
            [
                {
                    "field": label,
                    "message": f"the grid has {size} members ({_size_text(grids)}), more "
                    f"than the limit of {max_members} ({limit})",
                }
            ]
        )
    name = load_case(doc, overrides=base).name
    for g in grids:  # each value on its own first, so the message names its grid
        for v in g.values:
            _check(doc, [*base, f"{g.field}={v}"], f"{label} {g.field}")
    members = [
        [f"{g.field}={v}" for g, v in zip(grids, combo, strict=True)]
        for combo in itertools.product(*(g.values for g in grids))
    ]
    for m in members:
        _check(doc, [*base, *m], f"{label} {', '.join(fields)}")
    return Plan(doc, base, grids, members, name)


def _check(doc: dict[str, Any], overrides: list[str], grid: str) -> None:
    try:
        load_case(doc, overrides=overrides)
    except CaseError as exc:
        entries = [{"field": e["field"], "message": f"{e['message']} ({grid})"} for e in exc.errors]
        raise CaseError(entries) from None


def _parsed(value: str) -> Any:
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def _row(p: Plan, o: Outcome, file: str | None) -> dict[str, Any]:
    s = o.summary or {}
    row: dict[str, Any] = {"member": o.index}
    for item in p.members[o.index]:
        key, _, value = item.partition("=")
        row[key] = _parsed(value)
    numbers = {
        "status": o.status,
        "cause": o.cause,
        "cpu_s": o.cpu_s,
        "wall_s": o.wall_s,
        "element_steps": o.element_steps,
        "run_dt": s.get("dt"),
        "breaks": None if o.values.get("breaks") is None else int(o.values["breaks"]),
        "file": file,
    }
    row.update({c: numbers[c] if c in numbers else s.get(c) for c in TABLE_COLUMNS})
    return row


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: "" if v is None else v for k, v in r.items()} for r in rows)
    return buf.getvalue()


def member_label(p: Plan, index: int) -> str:
    """``cohesion=5e4, dt=2.5e-5``: each override by its field's last name."""
    parts = (item.partition("=") for item in p.members[index])
    return ", ".join(f"{key.rsplit('.', 1)[-1]}={value}" for key, _, value in parts)


def overlay(p: Plan, outcomes: list[Outcome], out: Path) -> Path | None:
    """The members' P-H curves on one axes, each labelled by its values; None when the case
    has no ph probe or no member wrote a file."""
    if load_case(p.doc, overrides=p.base).ph is None:
        return None
    files = [(Path(o.out), o) for o in outcomes if Path(o.out).exists()]
    if not files:
        return None
    from cem_core import plot

    labels = [
        member_label(p, o.index) + ("" if o.status == "complete" else f" ({o.status})")
        for _, o in files
    ]
    return plot.ph_curves([f for f, _ in files], out, labels=labels)


def sweep_members(p: Plan, root: Path) -> list[Member]:
    """The runs of ``p``: each member's overrides and its result file under ``root``."""
    width = max(3, len(str(len(p.members) - 1)))
    return [
        Member(k, p.doc, [*p.base, *m], str(root / "members" / f"m{k:0{width}d}.h5"), ["breaks"])
        for k, m in enumerate(p.members)
    ]


def _local_file(o: Outcome, root: Path) -> str | None:
    return os.path.relpath(o.out, root) if Path(o.out).exists() else None


def sweep_table(
    p: Plan,
    outcomes: list[Outcome],
    root: Path,
    jobs: int,
    file_of: Callable[[Outcome], str | None] | None = None,
) -> dict[str, Any]:
    """Write the table (sweep.csv, sweep.json) and the overlay of ``outcomes`` into
    ``root``; returns the table. ``file_of`` gives a member's file column (default: its
    result file relative to ``root``)."""
    rows = [
        _row(p, o, file_of(o) if file_of is not None else _local_file(o, root)) for o in outcomes
    ]
    figure = overlay(p, outcomes, root / "overlay.png")
    table = {
        "case": p.name,
        "base": p.base,
        "grids": {g.field: [_parsed(v) for v in g.values] for g in p.grids},
        "jobs": jobs,
        "members": rows,
        "overlay": None if figure is None else figure.name,
    }
    _write_atomic(root / "sweep.csv", _csv(rows))
    _write_atomic(root / "sweep.json", json.dumps(table, indent=2))
    return table


def run_sweep(
    p: Plan, root: Path, jobs: int, done: Callable[[Outcome], None] | None = None
) -> dict[str, Any]:
    """Run every member of ``p`` into ``root`` and write the table and the overlay; returns
    the table as written to sweep.json."""
    (root / "members").mkdir(parents=True, exist_ok=True)
    outcomes = run_members(sweep_members(p, root), jobs, done)
    return sweep_table(p, outcomes, root, jobs)
