"""The stability matrix (extremes_common), impact speed: up to 1e3 cm/s on a wall and between
two discs; beyond half a radius of overlap the case is refused or stopped."""

from __future__ import annotations

import functools

from extremes_common import (
    KN_W,
    Cell,
    M,
    R,
    delta_max,
    impact_cell,
    matrix_test,
    pair_check,
    pair_impact,
)

from cem_core.errors import CaseError, NumericalError


def _cells() -> list[Cell]:
    cells: list[Cell] = []
    # impact speed up to 1e3 cm/s, on a wall (k_n = 2e7 and 1e12) and between two discs
    for kn in (KN_W, 1e12):
        for v in (1.0, 10.0, 100.0, 1000.0):
            for zeta in (0.0, 1.0):
                cells.append(
                    impact_cell(
                        "speed",
                        f"v{v:g}-kn{kn:.0e}-zeta{zeta:g}",
                        kn=kn,
                        v=v,
                        zeta=zeta,
                        quick=zeta == 0.0 and v in (1.0, 1000.0),
                    )
                )
    for kn, v in ((1e7, 1000.0), (1e12, 1000.0), (1e3, 1000.0)):
        m_eff, rs = 0.5 * M, 0.5 * R
        build = functools.partial(pair_impact, kn=kn, v=v)
        cid = f"pair-v{v:g}-kn{kn:.0e}"
        if delta_max(kn, m_eff, rs, v) > 0.5 * R:
            cells.append(
                Cell(
                    cid,
                    "speed",
                    build,
                    "error",
                    errors=(CaseError, NumericalError),
                    note=f"delta_max = {delta_max(kn, m_eff, rs, v):.3g} cm > r/2",
                )
            )
        else:
            cells.append(Cell(cid, "speed", build, "stable", pair_check(kn, R, v)))
    return cells


CELLS = _cells()
test_matrix = matrix_test(CELLS)
