"""The stability matrix (extremes_common), cohesion: c from 0 to 1e12 in the bonded pull-off
of §4c."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from extremes_common import (
    KN_W,
    Check,
    Metric,
    R,
    Run,
    constants,
    matrix_test,
    sweep,
)


def _pull(c: float, kn: float = KN_W, d0: float = 0.01) -> dict[str, Any]:
    """§4c on a wall: a fixed disc bonded at overlap d0, the wall retreating at 1 cm/s."""
    travel = d0 + (2.0 * c / kn if c / kn < 0.01 else 0.02) + 0.002
    return {
        "name": "pull-off",
        "dt": "auto",
        "duration": travel,
        "elements": [{"x": 0.0, "y": R - d0, "r": R}],
        "walls": [
            {"name": "wall", "point": [0.0, 0.0], "normal": [0.0, 1.0], "velocity": [0.0, -1.0]}
        ],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(kn, 0.25 * kn, 0.0, c=c),
        },
        "constraints": [{"elements": [0], "fix": ["x", "y", "rotation"]}],
        "output": {"every": 1},
    }


def pull_check(c: float, kn: float = KN_W, d0: float = 0.01) -> Check:
    """Tension carried by the bond against §4c (r* = r for a wall). The force of a sample is
    computed at the start of its step, when the wall was one step (v dt) closer."""
    a0 = math.sqrt(2.0 * R * d0)

    def check(run: Run) -> list[Metric]:
        t = run.obs_time("walls/wall", "force")
        dt = float(run.provenance["dt"])
        delta = d0 - (t - dt) * 1.0  # overlap at which each sample's force was computed
        tension = run.obs("walls/wall", "force")[:, 1]  # > 0: the bond pulls the wall up
        out = []
        if c / kn < 0.01:  # breaks: peak (4/3) c sqrt(r c / k_n) at delta = -c/(2 k_n)
            out.append(
                Metric(
                    "peak tension",
                    tension.max(),
                    4.0 / 3.0 * c * math.sqrt(R * c / kn),
                    1e-3,
                    "rel",
                )
                if c > 1.0
                else Metric(
                    "peak tension / (k_n a0 d0)", tension.max() / (kn * a0 * d0), 0.0, 1e-12, "max"
                )
            )
            held = delta[tension > 0.0]
            last = float(held.min()) if len(held) else 0.0
            out.append(Metric("separation delta", last, -c / kn, dt * 1.0 + 1e-12))
        else:  # never breaks: the linear branch F = -2 a0 k_n (delta - d0/3)
            sel = delta < 0.0
            ref = -2.0 * a0 * kn * (delta[sel] - d0 / 3.0)
            out.append(
                Metric(
                    "max |F - F_linear| / F_linear",
                    float(np.abs(tension[sel] / ref - 1.0).max()),
                    0.0,
                    1e-6,
                    "max",
                )
            )
        return out

    return check


CELLS = sweep("c", "c{:g}-pull", (0.0, 1e-6, 1e5, 1e12), _pull, pull_check)
test_matrix = matrix_test(CELLS)
