"""Force chains of a frame: the normal force of every contact, computed from the positions.

A result file holds no per-contact data, so the forces are computed for the chosen frame
with the core's own contact geometry (:func:`cem_core.contact.pair.pair_coefficients`,
:func:`~cem_core.contact.pair.wall_coefficients`, eqs. (1)-(3)): each overlap's normal
displacement u_n(x) with no rotation since the contact formed (theta = 0), and

    F_n = kn * integral of u_n(x) over {x : u_n(x) >= 0}   [dyn/cm]

the elastic normal force of eq. (4) over the compressed width. What a frame cannot give is
left out: the contact's history (theta, the shear spring, region III), the dashpots and
tension in bonds, so contacts pulled apart carry no line. docs/RESULTS.md says so.
"""

from __future__ import annotations

import numpy as np

from cem_core.arrays import Walls
from cem_core.contact.layout import P_KN
from cem_core.contact.pair import pair_coefficients, wall_coefficients
from cem_core.contact.roots import quadratic_roots
from cem_core.dynamics.neighbours import touching_pairs

__all__ = ["normal_forces"]


def _compressed(A0: float, A1: float, A2: float) -> float:
    """Integral [cm^2] of A0 + A1 x + A2 x^2 (A2 < 0) over where it is positive."""
    ok, x1, x2 = quadratic_roots(A0, A1, A2)
    if not ok:
        return 0.0
    return A0 * (x2 - x1) + A1 * (x2**2 - x1**2) / 2.0 + A2 * (x2**3 - x1**3) / 3.0


def normal_forces(
    x: np.ndarray,
    r: np.ndarray,
    species: np.ndarray,
    pp: np.ndarray,
    walls: Walls,
    pw: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(segments [K][2][2] cm, F_n [K] dyn/cm): a segment from centre to centre for each
    element pair in contact, and from the centre to the wall for each element on an active
    wall, with its normal force (module docstring). ``pp`` [S,S,6] and ``pw`` [S,W,6] are
    the parameter tables (:func:`cem_core.scene.param_tables`)."""
    segments, forces = [], []
    pi, pj = touching_pairs(x, r)
    for i, j in zip(pi.tolist(), pj.tolist(), strict=True):
        delta = r[i] + r[j] - float(np.hypot(*(x[j] - x[i])))
        (A0, A1, A2, _, _), _, _ = pair_coefficients(delta, 0.0, 0.0, r[i], r[j])
        forces.append(pp[species[i], species[j], P_KN] * _compressed(A0, A1, A2))
        segments.append((x[i], x[j]))
    for w in np.flatnonzero(walls.active):
        rel = x - walls.a[w]
        h, s = rel @ walls.normal[w], rel @ walls.tangent[w]
        on = (
            (h > 0.0)
            & (h < r)
            & (np.isinf(walls.length[w]) | ((s >= 0.0) & (s <= walls.length[w])))
        )
        for i in np.flatnonzero(on).tolist():
            (A0, A1, A2, _, _), _ = wall_coefficients(r[i] - h[i], 0.0, r[i], 0.0)
            forces.append(pw[species[i], w, P_KN] * _compressed(A0, A1, A2))
            segments.append((x[i], x[i] - h[i] * walls.normal[w]))
    if not forces:
        return np.zeros((0, 2, 2)), np.zeros(0)
    return np.asarray(segments, dtype=float), np.asarray(forces, dtype=float)
