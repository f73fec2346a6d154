"""The stability matrix (extremes_common), dt auto at the extremes: stable wherever a stable
dt exists (bonded pairs of k_n 1e3 to 1e12, contacts begun at a float-noise overlap)."""

from __future__ import annotations

import math
from typing import Any

from extremes_common import (
    PERIOD_TOL,
    Check,
    M,
    Metric,
    R,
    Run,
    constants,
    matrix_test,
    pair_impact,
    period,
    rebound_like_pair,
    sweep,
)


def _bonded_pair(kn: float, c: float = 1e12, d0: float = 0.01) -> dict[str, Any]:
    """Two discs bonded at overlap d0 and released (zeta = 0): with c large the bond never
    breaks and the pair oscillates linearly about d0/3 (§4c), omega^2 = k_n b0 / m_eff."""
    m_eff = 0.5 * M
    b0 = 2.0 * math.sqrt(2.0 * (0.5 * R) * d0)
    period = 2.0 * math.pi / math.sqrt(kn * b0 / m_eff)
    return {
        "name": "bonded-pair",
        "dt": "auto",
        "duration": 4.0 * period,
        "elements": [{"x": 0.0, "y": 0.0, "r": R}, {"x": 2 * R - d0, "y": 0.0, "r": R}],
        "contacts": {"element_element": constants(kn, 0.25 * kn, 0.0, c=c)},
        "output": {"every": 1},
    }


def bonded_pair_check(kn: float, d0: float = 0.01) -> Check:
    m_eff = 0.5 * M
    b0 = 2.0 * math.sqrt(2.0 * (0.5 * R) * d0)

    def check(run: Run) -> list[Metric]:
        x = run.el("position")[:, :, 0]
        delta = 2 * R - (x[:, 1] - x[:, 0])
        return [
            Metric(
                "period",
                period(run.el_time(), delta),
                2.0 * math.pi / math.sqrt(kn * b0 / m_eff),
                PERIOD_TOL,
                "rel",
            ),
            Metric("min overlap / d0", float(delta.min()) / d0, -1.0 / 3.0, 0.03 * 2.0 / 3.0),
        ]

    return check


def _grazing(d0: float, zeta: float = 1.0) -> dict[str, Any]:
    """A pair approaching at 1 cm/s whose contact began at a float-noise overlap d0 (as
    touching elements of a generated lattice do); zeta = 1."""
    doc = pair_impact(zeta=zeta)
    doc["elements"][0]["x"] = -R
    doc["elements"][1]["x"] = R - d0
    return doc


CELLS = sweep(
    "dt auto", "auto-bonded-pair-kn{:.0e}", (1e3, 1e7, 1e12), _bonded_pair, bonded_pair_check
) + sweep(
    "dt auto",
    "auto-grazing-{:g}",
    (1e-14, 1e-10),
    _grazing,
    lambda d0: rebound_like_pair(1.0),
    note="contact began at a float-noise overlap",
)
test_matrix = matrix_test(CELLS)
