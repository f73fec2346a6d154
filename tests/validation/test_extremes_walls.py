"""The stability matrix (extremes_common), walls: at rest exactly on a wall and at a
segment's ends, and sliding off an end."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from extremes_common import (
    KN_W,
    KS_W,
    Cell,
    G,
    M,
    Metric,
    R,
    Run,
    constants,
    matrix_test,
)


def _resting(x: float, *, segment: bool, zeta: float = 1.0, overlap: float = 0.0) -> dict[str, Any]:
    """A disc at rest exactly touching a wall (gap = r - overlap), under gravity; on a
    segment [0, 1] x {0} its centre is exactly above x (0 and 1 are the segment's ends)."""
    wall: dict[str, Any] = {"name": "wall", "point": [0.0, 0.0]}
    if segment:
        wall["end"] = [1.0, 0.0]
    else:
        wall["normal"] = [0.0, 1.0]
    return {
        "name": "resting",
        "dt": "auto",
        "duration": 0.05,
        "gravity": [0.0, -G],
        "elements": [{"x": x, "y": R - overlap, "r": R}],
        "walls": [wall],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, zeta),
            "element_wall": constants(KN_W, KS_W, zeta, mu=0.89),
        },
        "output": {"every": 50},
    }


def resting_check(run: Run) -> list[Metric]:
    """Settled: the wall carries m g, at the static overlap of F = K delta^{3/2} (§4e)."""
    k = 4.0 / 3.0 * KN_W * math.sqrt(2.0 * R)
    d_s = (M * G / k) ** (2.0 / 3.0)
    return [
        Metric("P / (m g)", -run.obs("walls/wall", "force")[-1, 1] / (M * G), 1.0, 1e-4),
        Metric("overlap / delta_s", (R - run.el("position")[-1, 0, 1]) / d_s, 1.0, 0.01),
    ]


def _slides_off() -> dict[str, Any]:
    """A disc sliding (mu = 0) along a segment at 10 cm/s, past its end (C5: no end caps)."""
    doc = _resting(0.9, segment=True)
    k = 4.0 / 3.0 * KN_W * math.sqrt(2.0 * R)
    doc["elements"][0].update(y=R - (M * G / k) ** (2.0 / 3.0), vx=10.0)
    doc["contacts"]["element_wall"]["mu"] = 0.0
    doc["duration"] = 0.03
    doc["output"] = {"every": 10}
    return doc


def slides_off_check(run: Run) -> list[Metric]:
    """Once the foot passes the end the disc falls freely: dv_y/dt = -g, v_x = 10."""
    t = run.el_time("velocity")
    x = run.el("position")[:, 0, 0]
    vel = run.el("velocity")[:, 0]
    off = (x > 1.0 + 2 * R) & (t > 0.0)  # well past the end
    acc = float(np.polyfit(t[off], vel[off, 1], 1)[0])
    return [
        Metric("a_y after the end", acc, -G, 1e-9 * G),
        Metric("v_x", float(vel[-1, 0]), 10.0, 1e-9),
    ]


def _cells() -> list[Cell]:
    cells: list[Cell] = []
    # walls: exactly on a wall, exactly at a segment's ends, sliding off an end
    cells.append(
        Cell(
            "on-wall",
            "wall",
            functools.partial(_resting, 0.0, segment=False),
            "stable",
            resting_check,
        )
    )
    cells.append(
        Cell(
            "on-wall-float-touch",
            "wall",
            functools.partial(_resting, 0.0, segment=False, overlap=1e-14),
            "stable",
            resting_check,
            note="at rest on a wall at a float-noise overlap of 1e-14 cm, zeta = 1",
        )
    )
    for x in (0.0, 1.0):
        cells.append(
            Cell(
                f"segment-end-x{x:g}",
                "wall",
                functools.partial(_resting, x, segment=True),
                "stable",
                resting_check,
            )
        )
    cells.append(Cell("segment-slide-off", "wall", _slides_off, "stable", slides_off_check))
    return cells


CELLS = _cells()
test_matrix = matrix_test(CELLS)
