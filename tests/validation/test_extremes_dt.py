"""The stability matrix (extremes_common), time step: fixed dt from 0.01 to 10 x critical_dt
at every zeta, on a wall and for an equal pair (refused above 1, or run with
``allow_unstable``), and the energy of a long run within its O(dt^2) bound."""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from extremes_common import (
    KN_W,
    KS_W,
    RATIOS,
    ZETAS,
    Cell,
    G,
    M,
    R,
    Run,
    constants,
    dt_for,
    matrix_test,
    pair_impact,
    rebound_check,
    rebound_like_pair,
    wall_impact,
)

import cem_core
from cem_core.errors import CaseError


def _cells() -> list[Cell]:
    cells = []
    for zeta in ZETAS:
        quick = zeta in (0.0, 1.0)
        for ratio in RATIOS:
            rid = f"dt{ratio:g}-zeta{zeta:g}"
            build = functools.partial(wall_impact, zeta=zeta, ratio=ratio)
            if ratio < 1.0:
                cells.append(
                    Cell(f"{rid}", "dt", build, "stable", rebound_check(zeta), quick=quick)
                )
                continue
            cells.append(
                Cell(
                    f"{rid}-refused",
                    "dt",
                    build,
                    "error",
                    errors=(CaseError,),
                    field="dt",
                    contains=("critical_dt",),
                    quick=quick,
                )
            )
            cells.append(
                Cell(
                    f"{rid}-allow_unstable",
                    "dt",
                    functools.partial(wall_impact, zeta=zeta, ratio=ratio, allow=True),
                    "either",
                    rebound_check(zeta),
                    quick=quick,
                    note="allow_unstable: accurate, or a typed NumericalError",
                )
            )
    for zeta in (0.0, 1.0):  # the same fixed steps for an equal pair (element-element class)
        for ratio in RATIOS[:4]:
            cells.append(
                Cell(
                    f"dt{ratio:g}-zeta{zeta:g}-pair",
                    "dt",
                    functools.partial(pair_impact, zeta=zeta, ratio=ratio),
                    "stable",
                    rebound_like_pair(zeta),
                    quick=ratio >= 0.1,
                )
            )
    return cells


CELLS = _cells()
test_matrix = matrix_test(CELLS)


def _long(steps: int, ratio: float = 0.25) -> dict[str, Any]:
    """Normal motion only, zeta = 0: a disc on a wall under gravity, released from half its
    static overlap, oscillates in its contact (never leaves)."""
    d_s = (M * G / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)
    doc = {
        "name": "long",
        "dt": "auto",
        "duration": 1.0,
        "gravity": [0.0, -G],
        "elements": [{"x": 0.0, "y": R - 0.5 * d_s, "r": R}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(KN_W, KS_W, 0.0),
        },
        "output": {"every": max(1, steps // 2000), "frames": False},
    }
    dt = dt_for(doc, ratio)
    doc.update(dt=dt, duration=steps * dt)
    return doc


def _max_energy_error(ratio: float, steps: int, tmp: Path) -> tuple[float, float, Run]:
    doc = _long(steps, ratio)
    path = tmp / f"long-{ratio:g}-{steps}.h5"
    cem_core.run(doc, path)
    run = Run(doc, path, None)
    bal = run.obs("energy", "balance_error")
    scale = float((run.obs("energy", "kinetic") + run.obs("energy", "elastic")).max())
    return float(np.abs(bal).max()), scale, run


@pytest.mark.parametrize(
    "steps",
    [pytest.param(100_000, id="1e5"), pytest.param(1_000_000, id="1e6", marks=pytest.mark.slow)],
)
def test_long_run_energy_stays_within_the_dt2_bound(steps: int, tmp_path: Path) -> None:
    """Leapfrog on a law that derives from U (normal motion, zeta = 0): the energy error is
    bounded by C dt^2 and does not grow. The bound is measured on 1e4 steps at dt and 2 dt (the
    ratio must be 4 +- 1: second order) and is below (omega dt)^2 / 4 of the energy, omega the
    stiffest contact frequency (at 1.5 delta_s); the long run must stay within 2 x the short
    run's error: no drift."""
    e1, scale, run1 = _max_energy_error(0.25, 10_000, tmp_path)
    e2, _, _ = _max_energy_error(0.5, 5_000, tmp_path)
    assert 3.0 <= e2 / e1 <= 5.0, (e1, e2)
    d_s = (M * G / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)
    omega = math.sqrt(KN_W * 2.0 * math.sqrt(2.0 * R * 1.5 * d_s) / M)
    assert e1 <= (omega * float(run1.provenance["dt"])) ** 2 / 4.0 * scale
    e_long, _, run = _max_energy_error(0.25, steps, tmp_path)
    assert run.provenance["steps"] == steps
    assert not run.nonfinite
    assert e_long <= 2.0 * e1, f"drift: {e_long:.3g} erg/cm over {steps} steps, bound {2 * e1:.3g}"
