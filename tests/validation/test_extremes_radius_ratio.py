"""The stability matrix (extremes_common), radius ratio 20: one contact, and a small
packing."""

from __future__ import annotations

import functools
import math
from typing import Any

from extremes_common import (
    RHO,
    Cell,
    G,
    Metric,
    R,
    Run,
    constants,
    matrix_test,
    pair_check,
    pair_impact,
)


def _packing(kn: float = 1e7, zeta: float = 1.0) -> dict[str, Any]:
    """Radius ratio 20 in a small packing: a r = 1.6 disc on the floor, r = 0.08 discs on the
    floor beside it (touching the floor exactly), one dropped on its top; side walls; g."""
    big = 1.6
    els = [{"x": 0.0, "y": big, "r": big}]
    for side in (-1.0, 1.0):
        for k in range(13):
            els.append({"x": side * (0.75 + 0.17 * k), "y": R, "r": R})
    els.append({"x": 0.0, "y": 2 * big + R + 1e-3, "r": R})
    wall = constants(2.0 * kn, 0.5 * kn, zeta, mu=0.89)
    return {
        "name": "packing-ratio-20",
        "dt": "auto",
        "duration": 0.3,
        "gravity": [0.0, -G],
        "elements": els,
        "walls": [
            {"name": "floor", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
            {"name": "left", "point": [-3.0, 0.0], "normal": [1.0, 0.0]},
            {"name": "right", "point": [3.0, 0.0], "normal": [-1.0, 0.0]},
        ],
        "contacts": {
            "element_element": constants(kn, 0.25 * kn, zeta, mu=0.89),
            "element_wall": wall,
        },
        "output": {"every": 200},
    }


def packing_check(run: Run) -> list[Metric]:
    """At rest the walls carry the whole weight: sum of the wall forces' y = -W."""
    radius = run.get("particles/elements/radius")
    weight = float((RHO * math.pi * radius**2).sum() * G)
    fy = sum(run.obs(f"walls/{w}", "force")[-1, 1] for w in ("floor", "left", "right"))
    ke = run.obs("energy", "kinetic")[-1] + run.obs("energy", "rotational")[-1]
    return [
        Metric("sum F_y(walls) / W", fy / weight, -1.0, 1e-3),
        Metric("E_kin / (W r)", ke / (weight * R), 0.0, 1e-4, "max"),
    ]


def _cells() -> list[Cell]:
    cells: list[Cell] = []
    # radius ratio 20: one contact, and a small packing
    for r2 in (R, 20 * R):
        cells.append(
            Cell(
                f"ratio{r2 / R:g}-pair",
                "radius ratio",
                functools.partial(pair_impact, r2=r2),
                "stable",
                pair_check(1e7, r2, 1.0),
            )
        )
    cells.append(Cell("ratio20-packing", "radius ratio", _packing, "stable", packing_check))
    return cells


CELLS = _cells()
test_matrix = matrix_test(CELLS)
