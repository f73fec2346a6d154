"""The stability matrix (extremes_common), rotations approaching pi/2: a spun disc, and a
bond twisted to 1.40 rad (held) and 1.50 rad (stopped by theta_max)."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from extremes_common import (
    KN_W,
    KS_W,
    Cell,
    Check,
    G,
    M,
    Metric,
    R,
    Run,
    constants,
    matrix_test,
    twisted_bond,
)

from cem_core.errors import RotationTooLarge


def _spin(w0: float) -> dict[str, Any]:
    """§4e: a disc spun on a frictionless wall (mu = c = zeta = 0) rocks like a pendulum."""
    d_s = (M * G / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)
    return {
        "name": "spin",
        "dt": "auto",
        "duration": 0.2,  # > 1000 steps: the energy guard looks at it at least once
        "gravity": [0.0, -G],
        "elements": [{"x": 0.0, "y": R - d_s, "r": R, "omega": w0}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(KN_W, KS_W, 0.0),
        },
        "output": {"every": 1},
    }


def spin_check(w0: float) -> Check:
    """I theta'' = -m g r sin(theta): amplitude from 1 - cos(a) = I w0^2 / (2 m g r) and the
    first reversal of omega at T/4 = K(sin(a/2)) / sqrt(2 g / r); 1 %. The rigid pendulum
    (F_n = m g, r' = r) is the small-rotation reading of §4e: at w0 = 30 (a = 0.19 rad) its
    neglected O(theta^2) coupling to the normal motion is 0.1 %, at w0 = 100 (0.65 rad) 1 %."""
    amp = math.acos(1.0 - (0.5 * R * R) * w0 * w0 / (2.0 * G * R))
    k = math.sin(0.5 * amp)
    kk, ak, bk = 0.0, 1.0, math.sqrt(1.0 - k * k)  # K(k) by the arithmetic-geometric mean
    for _ in range(30):
        ak, bk = 0.5 * (ak + bk), math.sqrt(ak * bk)
    kk = math.pi / (2.0 * ak)
    quarter = kk / math.sqrt(2.0 * G / R)

    def check(run: Run) -> list[Metric]:
        t = run.el_time("angular_velocity")
        om = run.el("angular_velocity")[:, 0]
        k0 = int(np.flatnonzero(om <= 0.0)[0])
        t_rev = t[k0 - 1] + om[k0 - 1] * (t[k0] - t[k0 - 1]) / (om[k0 - 1] - om[k0])
        theta = run.el("orientation")[:, 0]
        return [
            Metric("amplitude", float(np.abs(theta).max()), amp, 0.01, "rel"),
            Metric("first reversal", float(t_rev), quarter, 0.01, "rel"),
        ]

    return check


def twisted_check(theta_end: float) -> Check:
    def check(run: Run) -> list[Metric]:
        return [
            Metric("theta at the end", float(run.el("orientation")[-1, 0]), theta_end, 1e-9, "rel")
        ]

    return check


def _cells() -> list[Cell]:
    cells: list[Cell] = []
    # rotations approaching pi/2 (theta_max = 1.45 rad by default)
    cells.append(
        Cell("spin-w30", "rotation", functools.partial(_spin, 30.0), "stable", spin_check(30.0))
    )
    cells.append(
        Cell(
            "twist-1.40rad",
            "rotation",
            functools.partial(twisted_bond, 1.40),
            "stable",
            twisted_check(1.40),
        )
    )
    cells.append(
        Cell(
            "twist-1.50rad",
            "rotation",
            functools.partial(twisted_bond, 1.50),
            "error",
            errors=(RotationTooLarge,),
        )
    )
    return cells


CELLS = _cells()
test_matrix = matrix_test(CELLS)
