"""From a validated Case to the arrays of a Simulation: elements, walls, constants, loads.

Checks that need the expanded scene live here and raise CaseError naming the field:
elements starting deep inside a wall, and references to elements that do not exist. The
model never imports the engine: the check of elements deep inside each other needs the
neighbour search and is :func:`cem_core.checks.check_overlaps`, which a run makes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from cem_core.arrays import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED, Loads, Walls
from cem_core.case import Case, ContactConstants
from cem_core.contact.layout import (
    N_PARAMS,
    P_C,
    VARIANT_CONSISTENT,
    VARIANT_PAPER,
    pack_params,
)
from cem_core.errors import CaseError
from cem_core.generators import expand
from cem_core.ordering import inverse


@dataclass
class Scene:
    x: np.ndarray
    v: np.ndarray
    alpha: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    species: np.ndarray
    materials: list[str]
    walls: Walls
    pp: np.ndarray
    pw: np.ndarray
    loads: Loads
    cons_mask: np.ndarray
    cons_vel: np.ndarray
    variant: int

    @property
    def mass(self) -> np.ndarray:
        return self.density * math.pi * self.radius**2

    def reordered(self, order: np.ndarray) -> Scene:
        """The same scene with its elements renumbered: new element k is old order[k]; the
        loads follow their elements."""
        rank = inverse(order)
        loads = self.loads
        return replace(
            self,
            x=self.x[order],
            v=self.v[order],
            alpha=self.alpha[order],
            omega=self.omega[order],
            radius=self.radius[order],
            density=self.density[order],
            species=self.species[order],
            loads=Loads(rank[loads.element], loads.force, loads.t0, loads.ramp),
            cons_mask=self.cons_mask[order],
            cons_vel=self.cons_vel[order],
        )


def params_row(c: ContactConstants, cohesion: bool = True) -> np.ndarray:
    """The parameter row of one pair class, packed from its fields by the columns' names
    (:data:`cem_core.contact.layout.PARAMS`); without ``cohesion``, c = 0."""
    row = pack_params(c.model_dump())
    if not cohesion:
        row[P_C] = 0.0
    return row


def param_tables(
    case: Case, materials: list[str], cohesion: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """pp [S, S, N_PARAMS] for element pairs and pw [S, W, N_PARAMS] for element-wall
    contacts."""
    s = len(materials)
    pp = np.tile(params_row(case.contacts.element_element, cohesion), (s, s, 1))
    for mp in case.contacts.pairs:
        a, b = (materials.index(m) for m in mp.materials)
        pp[a, b] = pp[b, a] = params_row(mp, cohesion)
    pw = np.zeros((s, len(case.walls), N_PARAMS))
    for w, wall in enumerate(case.walls):
        c = case.contacts.walls.get(wall.name, case.contacts.element_wall)
        assert c is not None
        pw[:, w] = params_row(c, cohesion)
    return pp, pw


def build_walls(case: Case) -> Walls:
    n = len(case.walls)
    a = np.zeros((n, 2))
    normal = np.zeros((n, 2))
    tangent = np.zeros((n, 2))
    length = np.full(n, np.inf)
    for k, w in enumerate(case.walls):
        a[k] = w.point
        if w.end is not None:
            t = np.subtract(w.end, w.point)
            length[k] = float(np.hypot(*t))
            tangent[k] = t / length[k]
            normal[k] = (-tangent[k, 1], tangent[k, 0])  # elements on the left
        else:
            nn = np.asarray(w.normal, dtype=float)
            normal[k] = nn / np.hypot(*nn)
            tangent[k] = (normal[k, 1], -normal[k, 0])
            a[k] = w.point
    vel = np.array([w.velocity for w in case.walls], dtype=float).reshape(n, 2)
    active = np.array([1 if w.active else 0 for w in case.walls], dtype=np.int64)
    return Walls([w.name for w in case.walls], a, normal, tangent, length, vel, active)


def _check_walls(x: np.ndarray, r: np.ndarray, walls: Walls) -> None:
    for w in range(len(walls)):
        if not walls.active[w]:
            continue
        rel = x - walls.a[w]
        h = rel @ walls.normal[w]
        s = rel @ walls.tangent[w]
        along = np.isinf(walls.length[w]) | ((s >= 0.0) & (s <= walls.length[w]))
        deep = along & (h > -r) & (r - h > 0.5 * r)
        if deep.any():
            i = int(np.argmax(deep))
            raise CaseError(
                [
                    {
                        "field": f"elements[{i}]",
                        "message": f"starts deep inside wall {walls.names[w]!r} (overlap "
                        f"{r[i] - h[i]:.4g} cm > half its radius); move it to an overlap "
                        f"below {0.5 * r[i]:.4g} cm",
                    }
                ]
            )


def build_scene(case: Case) -> Scene:
    """Arrays of the case's scene, checked."""
    try:
        elems = expand(case.elements)
    except CaseError:
        raise
    except ValueError as exc:  # e.g. a generator whose positions overflow
        raise CaseError([{"field": "elements", "message": f"cannot generate: {exc}"}]) from None
    materials = list(case.materials)
    for k, e in enumerate(elems):
        if e.material not in case.materials:
            raise CaseError(
                [
                    {
                        "field": f"elements[{k}].material",
                        "message": f"unknown material {e.material!r}; known: {materials}",
                    }
                ]
            )
    n = len(elems)
    x = np.array([[e.x, e.y] for e in elems], dtype=float)
    r = np.array([e.r for e in elems], dtype=float)
    species = np.array([materials.index(e.material) for e in elems], dtype=np.int64)
    density = np.array([case.materials[m].density for m in materials])[species]
    walls = build_walls(case)
    _check_walls(x, r, walls)
    pp, pw = param_tables(case, materials)
    for k, ld in enumerate(case.loads):
        if ld.element >= n:
            raise CaseError([{"field": f"loads[{k}].element", "message": f"must be < {n}"}])
    loads = Loads(
        np.array([ld.element for ld in case.loads], dtype=np.int64),
        np.array([[*ld.force, ld.torque] for ld in case.loads], dtype=float).reshape(-1, 3),
        np.array([ld.start for ld in case.loads], dtype=float),
        np.array([ld.ramp for ld in case.loads], dtype=float),
    )
    mask = np.zeros(n, np.int64)
    vel = np.zeros((n, 3))
    bits = {"x": FIX_X, "y": FIX_Y, "rotation": FIX_ROT}
    for k, c in enumerate(case.constraints):
        for e in c.elements:
            if not 0 <= e < n:
                raise CaseError(
                    [
                        {
                            "field": f"constraints[{k}].elements",
                            "message": f"{e} is not in 0..{n - 1}",
                        }
                    ]
                )
            for f in c.fix:
                mask[e] |= bits[f]
            if c.velocity is not None:
                mask[e] |= PRESCRIBED
                vel[e] = c.velocity
    return Scene(
        x=x,
        v=np.array([[e.vx, e.vy] for e in elems], dtype=float),
        alpha=np.array([e.alpha for e in elems], dtype=float),
        omega=np.array([e.omega for e in elems], dtype=float),
        radius=r,
        density=density,
        species=species,
        materials=materials,
        walls=walls,
        pp=pp,
        pw=pw,
        loads=loads,
        cons_mask=mask,
        cons_vel=vel,
        variant=VARIANT_CONSISTENT if case.law == "energy-consistent" else VARIANT_PAPER,
    )
