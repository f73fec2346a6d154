"""A checkpoint's laid-out arrays, their columns recorded by name and read back by name.

The rows of the contact tables (``hist``, ``spill``, ``res``, ``fc``) and of the contact
constants (``pp``, ``pw``) are laid out by :mod:`cem_core.contact.layout`, the energy books
and the step's tally (``energy``, ``tally``) by :mod:`cem_core.dynamics.books`: a column's
position is the sum of the widths declared before it, so a version that declares one more
column moves the others. A checkpoint therefore records, on each such dataset, the name of
each float of its rows that holds data (:func:`slot_names`; the padding to whole cache
lines has none), and a continued run takes each column this version lays out from the
stored column of its name (:func:`to_layout`):

- the same names in the same places: the stored arrays as they are, bit for bit;
- the same names elsewhere: moved into this version's places (padding zero);
- a stored name this version does not know, or a name it needs that the file lacks: a
  CaseError naming ``from`` and the column. The one column a file may lack is an interval
  slot of ``spill`` (region III's beyond its first, C₀'s) that none of its rows holds: a
  slot beyond a row's count is never read, and the checkpoint keeps it zero
  (:func:`spill_defined`), so a version with room for more intervals continues exactly;
- no names (a file written before they were recorded): read as this version's layout when
  its widths are this version's, else the CaseError.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from cem_core.contact.layout import (
    FLAG_HAS_C0,
    FORCES,
    H_FLAGS,
    H_NIII,
    HISTORY,
    N_FC,
    N_HIST,
    N_PARAMS,
    N_RES,
    N_SPILL,
    PARAMS,
    RESULTS,
    S_C0,
    S_III,
    S_NC0,
    SPILL,
    Column,
)
from cem_core.dynamics.books import ENERGY, N_ENERGY, N_TALLY, TALLY
from cem_core.errors import CaseError

__all__ = ["SLOTS", "TABLES", "slot_names", "spill_defined", "to_layout"]

TABLES = ("pairs", "wall_rows")
"""The contact tables a checkpoint holds: element pairs, element-wall rows."""


def slot_names(columns: Iterable[Column]) -> tuple[str, ...]:
    """The name of each float of a row of ``columns`` that holds data, in order: a column
    of width 1 by its name, one of several floats as ``name[k]``."""
    return tuple(
        c.name if c.width == 1 else f"{c.name}[{k}]" for c in columns for k in range(c.width)
    )


_ROWS = {
    "hist": (HISTORY, N_HIST),
    "spill": (SPILL, N_SPILL),
    "res": (RESULTS, N_RES),
    "fc": (FORCES, N_FC),
}
_LAID_OUT = {
    **{f"{t}/{r}": row for t in TABLES for r, row in _ROWS.items()},
    "pp": (PARAMS, N_PARAMS),
    "pw": (PARAMS, N_PARAMS),
    "energy": (ENERGY, N_ENERGY),
    "tally": (TALLY, N_TALLY),
}

SLOTS = {path: slot_names(columns) for path, (columns, _) in _LAID_OUT.items()}
"""The data columns' names of each laid-out dataset of a checkpoint, by its path under
/checkpoint: of a row of the tables' arrays, of the last axis of ``pp`` and ``pw``, of
``energy`` and ``tally``."""


def spill_defined(hist: np.ndarray, spill: np.ndarray) -> np.ndarray:
    """Where the ``spill`` rows of a table whose records are ``hist`` hold data (a bool
    array of spill's shape): the intervals of region III beyond its first, where it has more
    than one; C₀'s count and intervals, where it has one. A kernel reads nothing else of
    them (cem_core.dynamics.tables.carry)."""
    cols = np.arange(spill.shape[1])[None, :]
    has_c0 = ((hist[:, H_FLAGS].astype(np.int64) & FLAG_HAS_C0) != 0)[:, None]
    n_c0 = np.where(has_c0[:, 0], spill[:, S_NC0], 0.0)[:, None]
    return (cols < S_III + 2.0 * (hist[:, H_NIII, None] - 1.0)) | (
        has_c0 & ((cols == S_NC0) | ((cols >= S_C0) & (cols < S_C0 + 2.0 * n_c0)))
    )


def _refused(source: str | Path, message: str) -> CaseError:
    return CaseError([{"field": "from", "message": f"{source}: {message}"}])


_OTHER = "the file was written by another version of cem"


def _placed(
    path: str, stored: np.ndarray, names: Sequence[str] | None, source: str | Path
) -> tuple[np.ndarray, list[int]]:
    """``stored`` with its columns in this version's places, and the places of the columns
    the file lacks (left zero)."""
    slots, width = SLOTS[path], _LAID_OUT[path][1]
    where = f"/checkpoint/{path}"
    if names is None:
        if stored.shape[-1] != width:
            raise _refused(
                source,
                f"{where} has {stored.shape[-1]} columns and no column names, where this "
                f"version lays out {width}: {_OTHER}",
            )
        return stored, []
    if len(names) > stored.shape[-1]:
        raise _refused(source, f"{where} names {len(names)} columns but has {stored.shape[-1]}")
    if tuple(names) == slots and stored.shape[-1] == width:
        return stored, []
    at: dict[str, int] = {}
    for k, name in enumerate(names):
        if name in at:
            raise _refused(source, f"{where} names the column {name!r} twice")
        if name not in slots:
            raise _refused(
                source, f"{where} holds the column {name!r}, which this version lacks: {_OTHER}"
            )
        at[name] = k
    placed = np.zeros((*stored.shape[:-1], width), dtype=stored.dtype)
    missing = []
    for k, name in enumerate(slots):
        if name in at:
            placed[..., k] = stored[..., at[name]]
        else:
            missing.append(k)
    return placed, missing


def to_layout(
    arrays: Mapping[str, np.ndarray], names: Mapping[str, Sequence[str]], source: str | Path
) -> dict[str, np.ndarray]:
    """``arrays`` (a checkpoint's, by path under /checkpoint) with each laid-out one in this
    version's layout, its stored columns taken by ``names`` (the datasets' column names, by
    path; a dataset without any is of a file written before they were recorded); a CaseError
    naming ``from`` for a file ``source`` in a layout this version cannot take exactly."""
    out = dict(arrays)
    lacking: dict[str, list[int]] = {}
    for path in SLOTS:
        if path not in arrays:
            raise _refused(source, f"/checkpoint/{path} is missing")
        out[path], lacking[path] = _placed(path, arrays[path], names.get(path), source)
    for path, missing in lacking.items():
        if missing and not path.endswith("/spill"):
            name = SLOTS[path][missing[0]]
            raise _refused(
                source, f"/checkpoint/{path} lacks the column {name!r} this version needs: {_OTHER}"
            )
    for t in TABLES:  # a spill slot no row holds reads as the zero the checkpoint keeps there
        missing = lacking[f"{t}/spill"]
        held = spill_defined(out[f"{t}/hist"], out[f"{t}/spill"])[:, missing].any(axis=0)
        if held.any():
            name = SLOTS[f"{t}/spill"][missing[int(np.argmax(held))]]
            raise _refused(
                source,
                f"/checkpoint/{t}/spill lacks the column {name!r}, which its rows hold: {_OTHER}",
            )
    return out
