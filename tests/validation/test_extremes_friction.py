"""The stability matrix (extremes_common), friction: mu from 0 to 10 on the incline of §4e."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from extremes_common import (
    KN_W,
    KS_W,
    Check,
    G,
    M,
    Metric,
    R,
    Run,
    constants,
    matrix_test,
    sweep,
)


def _incline(mu: float, angle: float = 45.0) -> dict[str, Any]:
    """§4e on a 45 degree incline (gravity tilted): rotation locked, c = 0, zeta = 1; the disc
    starts at its static overlap. Down-slope acceleration g (sin a - mu cos a)+."""
    a = math.radians(angle)
    k = 4.0 / 3.0 * KN_W * math.sqrt(2.0 * R)
    d_s = (M * G * math.cos(a) / k) ** (2.0 / 3.0)
    return {
        "name": f"incline-mu{mu:g}",
        "dt": "auto",
        "duration": 0.2,  # 9000 steps: past the guard's checks at steps 1000, 2000, ...
        "gravity": [G * math.sin(a), -G * math.cos(a)],
        "elements": [{"x": 0.0, "y": R - d_s, "r": R}],
        "walls": [{"name": "wall", "point": [-100.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 1.0),
            "element_wall": constants(KN_W, KS_W, 1.0, mu=mu),
        },
        "constraints": [{"elements": [0], "fix": ["rotation"]}],
        "output": {"every": 50},
    }


def incline_check(mu: float, angle: float = 45.0) -> Check:
    a = math.radians(angle)
    acc = max(0.0, G * (math.sin(a) - mu * math.cos(a)))
    d_s = (M * G * math.cos(a) / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)

    def check(run: Run) -> list[Metric]:
        t = run.el_time("velocity")
        vx = run.el("velocity")[:, 0, 0]
        half = len(t) // 2  # after the elastic pre-slip
        measured = float(np.polyfit(t[half:], vx[half:], 1)[0])
        out = [Metric("down-slope acceleration", measured, acc, 1e-3 * G)]
        if acc == 0.0:  # sticks: the elastic deflection m g sin(a) / (k_s b), edges slipping
            b = 2.0 * math.sqrt(2.0 * R * d_s)
            elastic = M * G * math.sin(a) / (KS_W * b)
            out.append(
                Metric(
                    "|x_end| / elastic deflection",
                    abs(run.el("position")[-1, 0, 0]) / elastic,
                    0.0,
                    2.0,
                    "max",
                )
            )
        return out

    return check


CELLS = sweep("mu", "mu{:g}-incline", (0.0, 0.89, 10.0), _incline, incline_check)
test_matrix = matrix_test(CELLS)
