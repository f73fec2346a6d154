"""The stability matrix (extremes_common), stiffness: k_n from 1e3 to 1e12 in a wall impact,
k_s / k_n from 0.01 to 10 in a sheared bond."""

from __future__ import annotations

import math
from typing import Any

from extremes_common import (
    KN_W,
    PERIOD_TOL,
    Check,
    M,
    Metric,
    R,
    Run,
    constants,
    impact_cell,
    matrix_test,
    period,
    sweep,
)


def _sliding_bond(ks_ratio: float, kn: float = KN_W) -> dict[str, Any]:
    """A disc bonded to a wall (c = 1e12, zeta = 0, rotation locked) by an initial overlap
    delta0 = 1e-4 and given a tangential velocity: two linear oscillators, normal about
    delta0/3 with K_n = k_n b and tangential with K_s = k_s b, b = 2 sqrt(2 r delta0)."""
    d0 = 1e-4
    b = 2.0 * math.sqrt(2.0 * R * d0)
    t_s = 2.0 * math.pi / math.sqrt(kn * ks_ratio * b / M)
    t_n = 2.0 * math.pi / math.sqrt(kn * b / M)
    return {
        "name": "sliding-bond",
        "dt": "auto",
        "duration": 3.0 * max(t_s, t_n),
        "elements": [{"x": 0.0, "y": R - d0, "r": R, "vx": 0.01}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(kn, kn * ks_ratio, 0.0, mu=0.0, c=1e12),
        },
        "constraints": [{"elements": [0], "fix": ["rotation"]}],
        "output": {"every": 1},
    }


def sliding_bond_check(ks_ratio: float, kn: float = KN_W) -> Check:
    d0 = 1e-4
    b = 2.0 * math.sqrt(2.0 * R * d0)

    def check(run: Run) -> list[Metric]:
        t = run.el_time()
        pos = run.el("position")[:, 0]
        return [
            Metric(
                "T_s",
                period(t, pos[:, 0]),
                2 * math.pi / math.sqrt(kn * ks_ratio * b / M),
                PERIOD_TOL,
                "rel",
            ),
            Metric(
                "T_n", period(t, pos[:, 1]), 2 * math.pi / math.sqrt(kn * b / M), PERIOD_TOL, "rel"
            ),
        ]

    return check


CELLS = [
    impact_cell(
        "kn",
        f"kn{kn:.0e}-zeta{zeta:g}",
        kn=kn,
        v=1.0,
        zeta=zeta,
        quick=kn in (1e3, 1e12) or zeta == 0.0,
    )
    for kn in (1e3, 1e5, 1e7, 1e9, 1e12)
    for zeta in (0.0, 1.0)
] + sweep(
    "ks/kn",
    "ks-kn{:g}",
    (0.01, 0.25, 1.0, 10.0),
    _sliding_bond,
    sliding_bond_check,
    quick=lambda ratio: ratio in (0.01, 10.0),
)
test_matrix = matrix_test(CELLS)
