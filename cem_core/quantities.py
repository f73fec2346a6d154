"""The scalar quantities of a run that ``cem converge`` and ``cem sweep`` report, by name.

Each name is read from a result file through :class:`~cem_core.io.results.Results`, and
checked against the case before anything runs (:func:`check_quantity`: a quantity the run
will not record is a CaseError naming the field ``quantity``).

Named quantities (:data:`NAMED`)::

    peak_load        the P-H probe's largest load P [dyn/cm]
    peak_height      H at that peak [cm]
    peak_travel      the loading wall's travel at that peak [cm]
    energy_balance   |balance error| / energy scale at the end [-] (docs/ENERGY.md)
    breaks           points that failed in tension over the run (the break log) [-]
    restitution      -(v_end . v_0) / |v_0|^2 of element 0 [-]: V'/V of an impact

Any scalar of the results reader, by pattern (``.final`` is the default statistic)::

    element[K].x | .y | .vx | .vy | .alpha | .omega   element K at the last frame
                                                      [cm, cm/s, rad, rad/s]
    restitution[K]                                    as restitution, of element K
    energy.NAME[.final|.max|.min]                     an energy term [erg/cm]
    contacts.NAME[.final|.max|.min]                   a contact tally [-]
                                                      (cem_core.io.paths.CONTACT_TALLIES)
    wall.NAME.force_x | force_y | position_x | position_y [.final|.max|.min]
                                                      a wall's force [dyn/cm] or place [cm]
    provenance.KEY                                    dt, critical_dt, steps, rebuilds, ...
    preparation.KEY                                   the packing at the bonding instant
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cem_core.case import Case
from cem_core.dynamics.books import RECORDED
from cem_core.errors import CaseError
from cem_core.io import paths
from cem_core.io.results import Results, Series

__all__ = ["NAMED", "Quantity", "check_quantity", "measure", "parse_quantity"]

NAMED = {
    "peak_load": "the P-H probe's largest load P [dyn/cm]",
    "peak_height": "H at the P-H peak [cm]",
    "peak_travel": "the loading wall's travel at the P-H peak [cm]",
    "energy_balance": "|energy balance error| / energy scale at the end of the run [-]",
    "breaks": "points that failed in tension over the run (the break log) [-]",
    "restitution": "-(v_end . v_0)/|v_0|^2 of element 0: V'/V of an impact [-]",
}
"""The documented quantity names and what each is, with its unit."""

ENERGY_TERMS = (*(c.name for c in RECORDED), "balance_error")
CONTACT_TALLIES = tuple(paths.CONTACT_TALLIES)
ELEMENT_FIELDS = ("x", "y", "vx", "vy", "alpha", "omega")
WALL_FIELDS = ("force_x", "force_y", "position_x", "position_y")
STATISTICS = ("final", "max", "min")
PROVENANCE_KEYS = (
    "dt",
    "critical_dt",
    "dt_margin",
    "steps",
    "wall_time_s",
    "rebuilds",
    "energy_balance_relative",
)
PREPARATION_KEYS = (
    "coordination",
    "rattlers",
    "area_fraction",
    "kinetic_ratio",
    "max_overlap",
    "mean_stress",
    "width",
    "height",
)

_ELEMENT = re.compile(r"^element\[(\d+)\]\.(\w+)$")
_RESTITUTION = re.compile(r"^restitution(?:\[(\d+)\])?$")


class QuantityMissing(LookupError):
    """A result file does not hold the quantity (a run that failed before recording it)."""


@dataclass(frozen=True)
class Quantity:
    """A parsed quantity name: its ``kind`` (a NAMED name, or element, energy, contacts,
    wall, provenance, preparation), what it names (``key``: an element index, a term, a
    wall), the field of it and the statistic over the run."""

    name: str
    kind: str
    key: str = ""
    field: str = ""
    stat: str = "final"


def _bad(name: str, why: str) -> CaseError:
    return CaseError([{"field": "quantity", "message": f"{name!r}: {why}"}])


def _stat(name: str, parts: list[str], at: int) -> str:
    if len(parts) == at:
        return "final"
    if len(parts) == at + 1 and parts[at] in STATISTICS:
        return parts[at]
    raise _bad(name, f"ends in one of .{', .'.join(STATISTICS)} or nothing")


def parse_quantity(name: str) -> Quantity:
    """The Quantity a name stands for; CaseError (field ``quantity``) if it names none."""
    if m := _RESTITUTION.match(name):
        return Quantity(name, "restitution", m.group(1) or "0")
    if name in NAMED:
        return Quantity(name, name)
    if m := _ELEMENT.match(name):
        if m.group(2) not in ELEMENT_FIELDS:
            raise _bad(name, f"an element's field is one of {', '.join(ELEMENT_FIELDS)}")
        return Quantity(name, "element", m.group(1), m.group(2))
    head, _, rest = name.partition(".")
    parts = rest.split(".") if rest else []
    if head == "energy" and parts:
        if parts[0] not in ENERGY_TERMS:
            raise _bad(name, f"an energy term is one of {', '.join(ENERGY_TERMS)}")
        return Quantity(name, "energy", parts[0], stat=_stat(name, parts, 1))
    if head == "contacts" and parts:
        if parts[0] not in CONTACT_TALLIES:
            raise _bad(name, f"a contact tally is one of {', '.join(CONTACT_TALLIES)}")
        return Quantity(name, "contacts", parts[0], stat=_stat(name, parts, 1))
    if head == "wall" and len(parts) >= 2:
        if parts[1] not in WALL_FIELDS:
            raise _bad(name, f"a wall's field is one of {', '.join(WALL_FIELDS)}")
        return Quantity(name, "wall", parts[0], parts[1], _stat(name, parts, 2))
    if head in ("provenance", "preparation") and len(parts) == 1:
        keys = PROVENANCE_KEYS if head == "provenance" else PREPARATION_KEYS
        if parts[0] not in keys:
            raise _bad(name, f"a {head} scalar is one of {', '.join(keys)}")
        return Quantity(name, head, parts[0])
    raise _bad(
        name,
        f"not a quantity; named ones: {', '.join(NAMED)}; patterns: element[K].x, "
        "restitution[K], energy.TERM, contacts.TALLY, wall.NAME.force_y[.max], "
        "provenance.KEY, preparation.KEY (docs/STUDIES.md)",
    )


def _element_count(case: Case) -> int:
    if isinstance(case.elements, list):
        return len(case.elements)
    from cem_core.scene import build_scene  # a generator: lay the elements to count them

    return len(build_scene(case).radius)


def check_quantity(name: str, case: Case) -> Quantity:
    """The Quantity ``name``, checked to be one a run of ``case`` records; CaseError (field
    ``quantity``) naming what the case lacks."""
    q = parse_quantity(name)
    out = case.output
    needs = {
        "peak_load": (case.ph is not None, "the case has no ph probe"),
        "peak_height": (case.ph is not None, "the case has no ph probe"),
        "peak_travel": (case.ph is not None, "the case has no ph probe"),
        "energy_balance": (out.energy, "output.energy is off"),
        "energy": (out.energy, "output.energy is off"),
        "breaks": (out.events, "output.events is off"),
        "contacts": (out.contacts, "output.contacts is off"),
        "element": (out.frames, "output.frames is off"),
        "restitution": (out.frames, "output.frames is off"),
        "preparation": (case.preparation is not None, "the case has no preparation"),
    }
    ok, why = needs.get(q.kind, (True, ""))
    if not ok:
        raise _bad(name, f"the run will not record it: {why}")
    if q.kind == "wall" and q.key not in [w.name for w in case.walls]:
        raise _bad(name, f"the case has no wall {q.key!r}")
    if q.kind in ("element", "restitution"):
        k, n = int(q.key), _element_count(case)
        if k >= n:
            raise _bad(name, f"the case has {n} elements (0 to {n - 1})")
        if q.kind == "restitution" and isinstance(case.elements, list):
            e = case.elements[k]
            if e.vx == 0.0 and e.vy == 0.0:
                raise _bad(name, f"element {k} starts at rest: it has no impact speed")
    return q


def _statistic(series: Series | None, stat: str, column: int | None = None) -> float:
    if series is None or not len(series):
        raise QuantityMissing("not recorded")
    v = series.value if column is None else series.value[:, column]
    return float({"final": v[-1], "max": np.max(v), "min": np.min(v)}[stat])


def _peak(res: Results, which: str) -> float:
    ph = res.ph()
    if ph is None or not len(ph.load):
        raise QuantityMissing("no P-H samples")
    k = int(np.argmax(ph.load))
    if which == "peak_load":
        return float(ph.load[k])
    if which == "peak_height":
        return float(ph.height[k])
    if ph.travel is None:
        raise QuantityMissing("the file has no wall travel")
    return float(ph.travel[k])


def _element(res: Results, k: int, field: str) -> float:
    if res.n_frames == 0:
        raise QuantityMissing("no frames")
    frame = res.frame(-1)
    arrays = {
        "x": frame.position[:, 0],
        "y": frame.position[:, 1],
        "vx": frame.velocity[:, 0],
        "vy": frame.velocity[:, 1],
        "alpha": frame.orientation,
        "omega": frame.angular_velocity,
    }
    values = arrays[field]
    if values is None:
        raise QuantityMissing(f"the frames have no {field}")
    return float(values[k])


def _restitution(res: Results, k: int) -> float:
    if res.n_frames < 2:
        raise QuantityMissing("fewer than two frames")
    v0, v1 = res.frame(0).velocity[k], res.frame(-1).velocity[k]
    return float(-(v1 @ v0) / (v0 @ v0))


def _energy_balance(res: Results) -> float:
    relative = res.provenance().get("energy_balance_relative")
    if relative is None:
        raise QuantityMissing("the run booked no energy balance")
    return float(relative)


def _breaks(res: Results) -> float:
    b = res.breaks()
    if b is None:
        raise QuantityMissing("no break log")
    return float(np.sum(b.mode == b.mode_names.index("tension")))


def _wall(res: Results, q: Quantity) -> float:
    rec = res.wall(q.key)
    what, axis = q.field.rsplit("_", 1)
    series = rec.force if what == "force" else rec.position
    return _statistic(series, q.stat, "xy".index(axis))


def _attribute(values: dict[str, object], key: str) -> float:
    value = values.get(key)
    if not isinstance(value, int | float):
        raise QuantityMissing(f"no {key} in the file")
    return float(value)


_READERS: dict[str, Callable[[Results, Quantity], float]] = {
    "peak_load": lambda res, q: _peak(res, q.kind),
    "peak_height": lambda res, q: _peak(res, q.kind),
    "peak_travel": lambda res, q: _peak(res, q.kind),
    "energy_balance": lambda res, q: _energy_balance(res),
    "breaks": lambda res, q: _breaks(res),
    "restitution": lambda res, q: _restitution(res, int(q.key)),
    "element": lambda res, q: _element(res, int(q.key), q.field),
    "energy": lambda res, q: _statistic(res.energy().get(q.key), q.stat),
    "contacts": lambda res, q: _statistic(res.contacts().get(q.key), q.stat),
    "wall": _wall,
    "provenance": lambda res, q: _attribute(res.provenance(), q.key),
    "preparation": lambda res, q: _attribute(res.preparation(), q.key),
}


def measure(path: str | Path, names: list[str]) -> dict[str, float | None]:
    """Each quantity of ``names`` in the result file ``path`` (None where the file does not
    hold it, e.g. a run that failed first)."""
    out: dict[str, float | None] = {}
    with Results(path) as res:
        for name in names:
            q = parse_quantity(name)
            try:
                out[name] = _READERS[q.kind](res, q)
            except QuantityMissing:
                out[name] = None
    return out
