"""Continuing a run from the state its file holds (``cem run CASE --from FILE``).

A run that stops where it can go on (its duration or a stop rule ran out, it was cancelled,
or a guard stopped it between chunks) writes ``/checkpoint`` as it closes: everything the
next step reads, in the simulation's element numbering (the run's spatial order, kept as
``order``):

- the elements' x, v, alpha, omega and the clock (t [s], step), bit for bit;
- both contact tables as they stand, rows in their order, with every history, spill
  (regions of several intervals, C₀), result and force row, their domains, and the
  positions they were built at (``x_ref``, ``wall_ref``: the next neighbour rebuild falls
  where it would have);
- the walls (position, velocity, active, last force and load), gravity, the constants and
  the rotation lock of the running stage, whether tension is held only in C₀ (use_c0);
- the energy books (the accumulated terms and the balance's origin) and the last tallies;
- the loop's clocks: the running stage, the step it started at and its walls then (for
  its duration and wall_travel), the next stability check, the stages done and why the
  earlier ones ended; the P-H probe's origin and peak; the preparation's figures; the
  element pairs failed in tension so far (the tally ``failed``).

A continued run takes the case it is given, checks it against the file's (only
:data:`CHANGEABLE` may differ: they stop or guard a run, or label it, and never enter a
step), rebuilds the scene from it, puts the state in place and resumes at the checks after
the chunk it stopped at: the steps that follow are the same bits as the unsplit run's, at
any thread count. A run that failed inside a step (a non-finite state, a contact beyond
the law's range) leaves no checkpoint: its state is not one to continue from.

The contact tables' rows, the constants' rows, the energy books and the tally are recorded
with their columns' names and read back by name (:mod:`cem_core.restart_columns`): a file of
another version's layout is continued exactly or refused by the column, never misread.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cem_core.case import Case
from cem_core.dynamics.system import Simulation
from cem_core.dynamics.tables import ContactTable, RowStore, rows_array
from cem_core.errors import CaseError, ResultFileError
from cem_core.io.results import Results
from cem_core.loader import load_case
from cem_core.restart_columns import TABLES, spill_defined, to_layout

if TYPE_CHECKING:
    from cem_core.runner import _Loop

__all__ = ["CHANGEABLE", "Checkpoint", "capture", "check_case", "check_state", "load", "restore"]

CHANGEABLE = ("name", "duration", "stop", "guards", "allow_unstable", "threads", "seed")
"""The case fields a continued run may change; every other field must be the file's."""

_TABLE = ("a", "b", "hist", "spill", "res", "fc", "dom_start", "dom_split")
_SIM = ("x", "v", "alpha", "omega", "clock", "gravity", "cons_mask", "pp", "pw", "energy", "tally")
_WALLS = ("a", "velocity", "active", "force", "load")

Checkpoint = tuple[dict[str, np.ndarray], dict[str, Any]]
"""(arrays by path under /checkpoint, attributes), as :meth:`Results.checkpoint` reads them
(:func:`load`: with the laid-out arrays in this version's layout)."""


def _reasons_before(loop: _Loop) -> list[str]:
    """Why the stages before the running one ended: the running stage's own reason, if its
    stop rule fired, is given again when the continued run checks that rule."""
    running = f"stage {loop.stages[loop.stage_index].name}: "
    return [why for why in loop.reasons if not why.startswith(running)]


def capture(loop: _Loop) -> Checkpoint:
    """The state of ``loop`` at its last checks (:attr:`_Loop.resumable`), to be written
    as /checkpoint."""
    sim, rec = loop.sim, loop.rec
    arrays: dict[str, np.ndarray] = {"order": rec.order}
    arrays.update({name: getattr(sim, name) for name in _SIM})
    arrays.update({"x_ref": sim.x_ref, "wall_ref": sim.wall_ref})
    arrays.update({f"walls/{name}": getattr(sim.walls, name) for name in _WALLS})
    arrays["walls/origin"] = np.array(
        [loop.origin[n] for n in sim.walls.names], dtype=np.float64
    ).reshape(-1, 2)
    for table in TABLES:
        rows = getattr(sim, table)
        arrays.update({f"{table}/{name}": getattr(rows, name) for name in _TABLE})
        arrays[f"{table}/spill"] = _spill_in_use(rows)
    # what is not there yet is left out, not written as nan (a file holds no non-finite value)
    if rec.peak[0] > 0.0:
        arrays["peak"] = np.array(rec.peak, dtype=np.float64)
    if rec.ph_origin is not None:
        arrays["ph_origin"] = rec.ph_origin
    if rec.broken:
        arrays["broken"] = np.array(sorted(rec.broken), dtype=np.int64)
    b = rec.balance
    attrs: dict[str, Any] = {
        "step": sim.step,
        "time": sim.time,
        "dt": sim.dt,
        "stage": loop.stage_index,
        "stage_name": loop.stages[loop.stage_index].name,
        "stage_start": loop.stage_start,
        "next_check": loop.next_check,
        "rebuilds": sim.rebuilds,
        "use_c0": sim.use_c0,
        "log_events": rec.log_events,
        "balance_pe0": b.pe0,
        "balance_scale0": b.scale0,
        "done": json.dumps(loop.done),
        "reasons": json.dumps(_reasons_before(loop)),
        "figures": json.dumps(loop.figures),
        "still_since": json.dumps(loop.still_since),
    }
    if math.isfinite(rec.last_load):
        attrs["last_load"] = rec.last_load
    if b.e0 is not None:
        attrs["balance_origin"] = b.e0
    return arrays, attrs


def _spill_in_use(table: ContactTable) -> np.ndarray:
    """The table's spill rows where they hold data (:func:`spill_defined`), zeros
    elsewhere: the rest holds whatever the memory held, which no kernel reads, and the
    checkpoint keeps only what is defined."""
    return np.where(spill_defined(table.hist, table.spill), table.spill, 0.0)


def load(path: str | Path) -> tuple[dict[str, Any], Checkpoint, dict[str, float]]:
    """(the case document, the checkpoint in this version's layout, the specimen as loading
    started) of the result file ``path``; a file that does not hold a checkpoint, or holds
    one this version cannot take (cem_core.restart_columns), is a CaseError naming ``from``."""
    try:
        with Results(path) as res:
            state, doc, specimen = res.checkpoint(), res.case(), res.specimen()
            columns = res.checkpoint_columns()
            status, message = res.status, res.message
    except ResultFileError as exc:
        raise CaseError([{"field": "from", "message": str(exc)}]) from None
    if state is None:
        why = f"it ended {status}: {message}" if status != "running" else "it is still running"
        raise CaseError(
            [
                {
                    "field": "from",
                    "message": f"{path} holds no state to continue from ({why}); a run "
                    "that failed inside a step, or that a second Ctrl-C interrupted, "
                    "cannot be continued",
                }
            ]
        )
    arrays, attrs = state
    return doc, (to_layout(arrays, columns, path), attrs), specimen


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _differences(old: Any, new: Any, where: str) -> list[str]:
    """The dotted paths (loader style) at which two case documents differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new), key=str):
            path = f"{where}.{key}" if where else str(key)
            out += _differences(old.get(key), new.get(key), path)
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [
            p
            for k, (a, b) in enumerate(zip(old, new, strict=True))
            for p in _differences(a, b, f"{where}[{k}]")
        ]
    return [] if old == new else [where]


def _at(doc: Any, path: str) -> Any:
    """The value at a dotted path of :func:`_differences`."""
    node = doc
    for token in path.replace("]", "").split("."):
        name, *idx = token.split("[")
        node = node.get(name) if isinstance(node, dict) else None
        for i in idx:
            node = node[int(i)] if isinstance(node, list) and int(i) < len(node) else None
    return node


def check_case(stored: dict[str, Any], case: Case, source: str | Path) -> None:
    """A CaseError naming each field where ``case`` contradicts the case the run in
    ``source`` was started with (:data:`CHANGEABLE` excepted)."""
    try:
        old = load_case(stored).model_dump(mode="json")
    except CaseError:
        raise CaseError(
            [{"field": "from", "message": f"{source} holds a case this version cannot read"}]
        ) from None
    new = case.model_dump(mode="json")
    keys = sorted((set(old) | set(new)) - set(CHANGEABLE))
    paths = [p for k in keys for p in _differences(old.get(k), new.get(k), k)]
    if paths:
        raise CaseError(
            [
                {
                    "field": p,
                    "message": f"{_short(_at(new, p))} contradicts {_short(_at(old, p))} in "
                    f"{source}; a continued run may change only {', '.join(CHANGEABLE)}",
                }
                for p in paths[:10]
            ]
        )


def check_state(
    state: Checkpoint, sim: Simulation, order: np.ndarray, stages: list[str], total: int
) -> None:
    """A CaseError where the run built from the case cannot take ``state``: other elements,
    another dt, other stages (``stages``: the names of the run's, its preparation's first),
    or a duration that ends before the state's step (``total`` steps)."""
    arrays, attrs = state
    problems = []
    k = int(attrs["stage"])
    if k >= len(stages) or stages[k] != attrs["stage_name"]:
        problems.append(("stages", f"lack the stage {attrs['stage_name']!r} the run stopped in"))
    stored = arrays["order"]
    if stored.shape != order.shape or not np.array_equal(stored, order):
        problems.append(("elements", "are not the elements of the run it continues"))
    if attrs["dt"] != sim.dt:
        problems.append(
            ("dt", f"gives {sim.dt:.6g} s; the run it continues took {attrs['dt']:.6g} s")
        )
    if arrays["pp"].shape != sim.pp.shape or arrays["pw"].shape != sim.pw.shape:
        problems.append(("materials", "are not those of the run it continues"))
    if total <= attrs["step"]:
        problems.append(
            (
                "duration",
                f"ends at or before t = {attrs['time']:.6g} s, where the run it continues "
                "stopped; give a longer duration",
            )
        )
    if problems:
        raise CaseError([{"field": f, "message": m} for f, m in problems])


def _table(arrays: dict[str, np.ndarray], name: str, n_b: int) -> ContactTable:
    """Contact table ``name`` of a checkpoint, its rows in a store of their own."""
    rows = {f: arrays[f"{name}/{f}"] for f in _TABLE}
    k = len(rows["a"])
    store = RowStore(
        hist=rows_array(k, rows["hist"].shape[1], zero=False),
        spill=rows_array(k, rows["spill"].shape[1], zero=False),
        res=rows_array(k, rows["res"].shape[1], zero=False),
        fc=np.empty(rows["fc"].shape),
    )
    for f in ("hist", "spill", "res", "fc"):
        getattr(store, f)[:] = rows[f]
    return ContactTable(
        a=np.ascontiguousarray(rows["a"], np.int64),
        b=np.ascontiguousarray(rows["b"], np.int64),
        hist=store.hist,
        spill=store.spill,
        res=store.res,
        fc=store.fc,
        n_b=n_b,
        dom_start=np.ascontiguousarray(rows["dom_start"], np.int64),
        dom_split=np.ascontiguousarray(rows["dom_split"], np.int64),
        store=store,
    )


def restore(loop: _Loop, state: Checkpoint) -> None:
    """Put ``state`` (checked by :func:`check_state`) into ``loop``, built from the case
    as a new run: the loop resumes at the checks of the step the state was taken at."""
    arrays, attrs = state
    sim, rec = loop.sim, loop.rec
    for name in _SIM:
        np.copyto(getattr(sim, name), arrays[name])
    for name in _WALLS:
        np.copyto(getattr(sim.walls, name), arrays[f"walls/{name}"])
    sim.restore_tables(
        _table(arrays, "pairs", sim.pairs.n_b),
        _table(arrays, "wall_rows", sim.wall_rows.n_b),
        arrays["x_ref"],
        arrays["wall_ref"],
    )
    sim.use_c0 = bool(attrs["use_c0"])
    sim.rebuilds = int(attrs["rebuilds"])
    loop.stage_index, loop.stage_start = int(attrs["stage"]), int(attrs["stage_start"])
    loop.origin = {n: arrays["walls/origin"][w].copy() for w, n in enumerate(sim.walls.names)}
    loop.next_check = int(attrs["next_check"])
    loop.done, loop.reasons = json.loads(attrs["done"]), json.loads(attrs["reasons"])
    loop.reasons = _reasons_before(loop)  # files written before capture left it out
    loop.figures = json.loads(attrs["figures"])
    loop.still_since = json.loads(attrs["still_since"])
    loop.resumed = True
    if "peak" in arrays:
        rec.peak = tuple(float(p) for p in arrays["peak"])  # type: ignore[assignment]
    rec.last_load = float(attrs.get("last_load", math.nan))
    rec.ph_origin = arrays["ph_origin"].copy() if "ph_origin" in arrays else None
    if "broken" in arrays:
        rec.broken = {(int(i), int(j)) for i, j in arrays["broken"]}
    rec.log_events = bool(attrs["log_events"])
    b = rec.balance
    b.e0 = float(attrs["balance_origin"]) if "balance_origin" in attrs else None
    b.pe0, b.scale0 = float(attrs["balance_pe0"]), float(attrs["balance_scale0"])
