"""Specimen preparation: isotropic compaction, rest, and the bonding instant.

The paper packs its uniaxial specimen and bonds it into a self-standing state (sec. 3.2,
Fig. 9(1)) without saying how (A24). A case's ``preparation`` does it the way a dense random
packing is made in DEM practice (docs/MODEL.md, "Specimen preparation"):

1. ``compact``: cohesion and friction off, no gravity; the box's left, right and top walls
   move in at ``strain_rate`` until the elements fill ``area_fraction`` of the box;
2. ``rest``: the walls stand still, gravity acts (``settle``), until the kinetic energy is
   below ``rest`` x the elastic energy of the contacts;
3. the bonding instant: every contact record starts afresh from the geometry at rest
   (:meth:`cem_core.dynamics.system.Simulation.restart_records`), so the bonds of the stages
   that follow form at quasi-static overlaps and hold no shear from the compaction.

:func:`figures` measures the packing at the bonding instant; the run's summary and the file's
``/parameters/preparation`` report them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cem_core.case import Case, Contacts, Stage, Stop, WallChange
from cem_core.contact.layout import R_B
from cem_core.dynamics.books import E_ELASTIC, E_KIN, E_ROT
from cem_core.dynamics.system import Simulation, Walls
from cem_core.errors import CaseError

_SIDES = ("left", "right", "base", "top")
_NORMALS = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))


@dataclass(frozen=True)
class Box:
    """Indices of the four walls of an axis-aligned box (left, right, base, top)."""

    left: int
    right: int
    base: int
    top: int

    def size(self, walls: Walls) -> tuple[float, float]:
        """(width, height) [cm] of the box now."""
        a = walls.a
        return float(a[self.right, 0] - a[self.left, 0]), float(a[self.top, 1] - a[self.base, 1])

    def area_fraction(self, walls: Walls, radius: np.ndarray) -> float:
        """Area of the elements over the box's area [-]."""
        w, h = self.size(walls)
        return float(math.pi * np.sum(radius**2) / (w * h)) if w > 0 and h > 0 else math.inf


def _error(field: str, message: str) -> CaseError:
    return CaseError([{"field": field, "message": message}])


def box_of(case: Case, walls: Walls, x: np.ndarray, radius: np.ndarray) -> Box:
    """The preparation's box, checked against the scene; raises CaseError naming the field."""
    prep = case.preparation
    assert prep is not None
    idx = [walls.names.index(n) for n in prep.box]
    for side, k, normal in zip(_SIDES, idx, _NORMALS, strict=True):
        if not math.isinf(walls.length[k]) or not np.allclose(walls.normal[k], normal):
            raise _error(
                "preparation.box",
                f"the {side} wall {walls.names[k]!r} must be a line with normal {normal}",
            )
    box = Box(*idx)
    w, h = box.size(walls)
    if w <= 0.0 or h <= 0.0:
        raise _error("preparation.box", f"the walls enclose no area ({w:.4g} x {h:.4g} cm)")
    a = walls.a
    inside = (
        (x[:, 0] - radius >= a[box.left, 0] - 1e-12)
        & (x[:, 0] + radius <= a[box.right, 0] + 1e-12)
        & (x[:, 1] - radius >= a[box.base, 1] - 1e-12)
        & (x[:, 1] + radius <= a[box.top, 1] + 1e-12)
    )
    if not inside.all():
        k = int(np.argmin(inside))
        raise _error("preparation.box", f"element {k} is not inside the box")
    start = box.area_fraction(walls, radius)
    if start >= prep.area_fraction:
        raise _error(
            "preparation.area_fraction",
            f"the elements already fill {start:.3g} of the box: give a target above it or a "
            "larger box",
        )
    return box


def frictionless(contacts: Contacts) -> Contacts:
    """The case's contact constants with mu = 0 and c = 0 everywhere (compaction)."""

    def off(c: object) -> object:
        return c.model_copy(update={"mu": 0.0, "cohesion": 0.0})  # type: ignore[attr-defined]

    return contacts.model_copy(
        update={
            "element_element": off(contacts.element_element),
            "element_wall": None if contacts.element_wall is None else off(contacts.element_wall),
            "pairs": [off(p) for p in contacts.pairs],
            "walls": {k: off(c) for k, c in contacts.walls.items()},
        }
    )


def wall_speeds(case: Case, walls: Walls, box: Box) -> dict[str, tuple[float, float]]:
    """Velocities [cm/s] of the moving walls during compaction: the box's width and height
    shrink at ``strain_rate``, the base stays put."""
    prep = case.preparation
    assert prep is not None
    w, h = box.size(walls)
    rate = prep.strain_rate
    names = walls.names
    return {
        names[box.left]: (0.5 * rate * w, 0.0),
        names[box.right]: (-0.5 * rate * w, 0.0),
        names[box.top]: (0.0, -rate * h),
    }


def stages(case: Case, walls: Walls, box: Box) -> list[Stage]:
    """The ``compact`` and ``rest`` stages that run before the case's own."""
    prep = case.preparation
    assert prep is not None
    loose = {"cohesion": False, "contacts": frictionless(case.contacts)}
    moving = {n: WallChange(velocity=v) for n, v in wall_speeds(case, walls, box).items()}
    return [
        Stage(
            name="compact",
            duration=prep.duration,
            walls=moving,
            gravity=(0.0, 0.0),
            stop=Stop(area_fraction=prep.area_fraction),
            **loose,
        ),
        Stage(
            name="rest",
            duration=prep.duration,
            gravity=None if prep.settle else (0.0, 0.0),
            stop=Stop(kinetic_ratio=prep.rest, kinetic_ratio_for=prep.rest_for),
            **loose,
        ),
    ]


def figures(sim: Simulation, box: Box) -> dict[str, float]:
    """The packing at the bonding instant.

    coordination: element-element contacts per element [-]; rattlers: fraction of elements
    with fewer than 2 of them; area_fraction: the elements' area over the box's [-];
    kinetic_ratio: kinetic (translation and rotation) over elastic energy [-];
    max_overlap: the largest overlap over the smaller radius [-]; mean_stress: the box
    walls' mean normal load per length [dyn/cm^2]; width, height [cm].
    """
    p = sim.pairs
    touching = p.res[:, R_B] > 0.0
    i, j = p.a[touching], p.b[touching]
    n = len(sim.radius)
    per = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    d = np.hypot(*(sim.x[j] - sim.x[i]).T)
    overlap = (sim.radius[i] + sim.radius[j] - d) / np.minimum(sim.radius[i], sim.radius[j])
    w, h = box.size(sim.walls)
    load = sim.walls.load
    e = sim.energy
    elastic = float(e[E_ELASTIC])
    return {
        "coordination": float(2.0 * len(i) / n),
        "rattlers": float(np.mean(per < 2)),
        "area_fraction": box.area_fraction(sim.walls, sim.radius),
        "kinetic_ratio": float(e[E_KIN] + e[E_ROT]) / elastic if elastic > 0 else math.inf,
        "max_overlap": float(overlap.max()) if len(overlap) else 0.0,
        "mean_stress": float(
            0.25 * (abs(load[box.left]) + abs(load[box.right])) / h
            + 0.25 * (abs(load[box.base]) + abs(load[box.top])) / w
        ),
        "width": w,
        "height": h,
    }
