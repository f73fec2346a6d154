"""The stability matrix (extremes_common), damping: zeta from 0 to 2 at dt auto (the time
step family has the fixed steps)."""

from __future__ import annotations

from extremes_common import (
    ZETAS,
    matrix_test,
    rebound_check,
    sweep,
    wall_impact,
)

CELLS = sweep(
    "zeta",
    "auto-zeta{:g}",
    ZETAS,
    lambda zeta: wall_impact(zeta=zeta),
    lambda zeta: rebound_check(zeta, peak=True),
)
test_matrix = matrix_test(CELLS)
