"""The stability matrix (extremes_common), initial overlaps: released from 0.01 r to r/2
(beyond, refused), and coincident centres (refused)."""

from __future__ import annotations

import functools
import math
from typing import Any

from extremes_common import (
    RHO,
    TOL_E,
    Cell,
    Check,
    Metric,
    R,
    Run,
    constants,
    elastic_energy,
    matrix_test,
)

from cem_core.errors import CaseError

R_EXACT = 0.0625  # 1/16: r/2 overlaps are exact in binary, so "r/2" means r/2


def _released(frac: float, *, wall: bool = False, kn: float = 1e7) -> dict[str, Any]:
    """A pair (or a disc on a wall) released at rest from overlap frac x r, zeta = 0, c = 0."""
    r = R_EXACT
    d0 = frac * r
    wall_c = constants(kn, 0.25 * kn, 0.0)
    if wall:
        els = [{"x": 0.0, "y": r - d0, "r": r}]
        m_eff, r_star = RHO * math.pi * r * r, r
    else:
        els = [{"x": 0.0, "y": 0.0, "r": r}, {"x": 2 * r - d0, "y": 0.0, "r": r}]
        m_eff, r_star = 0.5 * RHO * math.pi * r * r, 0.5 * r
    v = math.sqrt(2.0 * elastic_energy(kn, r_star, d0) / m_eff)
    doc: dict[str, Any] = {
        "name": "released",
        "dt": "auto",
        "duration": 20.0 * d0 / v,
        "elements": els,
        "contacts": {"element_element": constants(kn, 0.25 * kn, 0.0)},
        "output": {"every": 1},
    }
    if wall:
        doc["walls"] = [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}]
        doc["contacts"]["element_wall"] = wall_c
    return doc


def released_check(frac: float, *, wall: bool = False, kn: float = 1e7) -> Check:
    """The stored energy U(delta0) comes out as kinetic energy, within TOL_E of U(delta0)."""
    r = R_EXACT
    d0 = frac * r
    m_eff, r_star = (RHO * math.pi * r * r, r) if wall else (0.5 * RHO * math.pi * r * r, 0.5 * r)
    v_ref = math.sqrt(2.0 * elastic_energy(kn, r_star, d0) / m_eff)

    def check(run: Run) -> list[Metric]:
        v = run.el("velocity")[-1]
        speed = v[0, 1] if wall else v[1, 0] - v[0, 0]
        if run.obs("contacts", "count")[-1] != 0:
            raise ValueError("still in contact at the end")
        return [Metric("E_kin / U(delta0)", (speed / v_ref) ** 2, 1.0, TOL_E)]

    return check


def _cells() -> list[Cell]:
    cells: list[Cell] = []
    # initial overlap
    for frac in (0.01, 0.1, 0.5):
        for wall in (False, True):
            where = "wall" if wall else "pair"
            cells.append(
                Cell(
                    f"overlap{frac:g}r-{where}",
                    "overlap",
                    functools.partial(_released, frac, wall=wall),
                    "stable",
                    released_check(frac, wall=wall),
                )
            )
    for frac, wall in ((0.51, False), (0.51, True), (1.0, True)):
        where = "wall" if wall else "pair"
        note = "centre exactly on the wall" if frac == 1.0 else ""
        cells.append(
            Cell(
                f"overlap{frac:g}r-{where}",
                "overlap",
                functools.partial(_released, frac, wall=wall),
                "error",
                errors=(CaseError,),
                field="elements",
                note=note,
            )
        )
    for r2 in (R, 0.01):
        cells.append(
            Cell(
                f"coincident-r2={r2:g}",
                "overlap",
                lambda r2=r2: {
                    "dt": 1e-6,
                    "duration": 1e-4,
                    "elements": [{"x": 0.0, "y": 0.0, "r": R}, {"x": 0.0, "y": 0.0, "r": r2}],
                    "contacts": {"element_element": constants(1e7, 2.5e6, 1.0)},
                },
                "error",
                errors=(CaseError,),
                field="elements",
            )
        )
    return cells


CELLS = _cells()
test_matrix = matrix_test(CELLS)
