"""critical_dt: the largest stable time step, from the contact stiffnesses (CEM_MODEL.md §4b).

Two limits, and the smaller one counts:

* Linear: leapfrog with the lagged dashpot of eq. (4) is stable iff omega dt < Omega_c(zeta)
  = 2 (sqrt(1 + zeta^2) - zeta), with omega^2 = sum of tangent stiffnesses k_n b over an
  element's contacts divided by its mass (and the shear-rotation mode 3 k_s b / m of a disc).
* First step: region I is classified on f, damping included, and b(t - dt) is tiny at the
  first contact step, so eta ~ b^-1/2 widens region I to delta_eff = delta + eta v / k_n.
  The step is unstable when its impulse K delta_eff^{3/2} dt exceeds the momentum m v.
  This is what sets the paper's ~1e-4 s limit for the rebound case.
"""

from __future__ import annotations

import math

import numpy as np

from cem_core.contact.layout import P_KN, P_KS, P_ZETA_N, R_B


def omega_c(zeta: float) -> float:
    """Stability bound on omega dt for leapfrog with a lagged dashpot of level zeta."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


def impact_overlap(kn: float, r_star: float, m_eff: float, v: float) -> float:
    """delta_max [cm] of a normal impact at speed v [cm/s] (CEM_MODEL.md §4a)."""
    return (15.0 * m_eff * v * v / (16.0 * kn * math.sqrt(2.0 * r_star))) ** 0.4


def first_step_limit(kn: float, zeta: float, m: float, r_star: float, v: float) -> float:
    """dt [s] at which the first contact step's impulse equals m v (delta_1 = v dt / 2)."""
    K = 4.0 / 3.0 * kn * math.sqrt(2.0 * r_star)

    def excess(dt: float) -> float:
        d1 = 0.5 * v * dt
        b1 = 2.0 * math.sqrt(2.0 * r_star * d1)
        eta = zeta * 2.0 * math.sqrt(m * kn / b1)
        return K * (d1 + eta * v / kn) ** 1.5 * dt - m * v

    lo, hi = 1e-14, 1.0
    if excess(hi) < 0.0:
        return hi
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if excess(mid) > 0.0:
            hi = mid
        else:
            lo = mid
        if hi / lo < 1.0 + 1e-10:
            break
    return lo


def pair_class_limit(
    kn: float, ks: float, zeta: float, m_small: float, m_eff: float, r_star: float, v: float
) -> float:
    """critical dt [s] of one contact class at approach speed v [cm/s]."""
    b_max = 2.0 * math.sqrt(2.0 * r_star * impact_overlap(kn, r_star, m_eff, v))
    omega = math.sqrt(max(kn, 3.0 * ks) * b_max / m_small)
    return min(omega_c(zeta) / omega, first_step_limit(kn, zeta, m_small, r_star, v))


def static_limit(
    radius: np.ndarray,
    mass: np.ndarray,
    species: np.ndarray,
    pp: np.ndarray,
    pw: np.ndarray,
    n_walls: int,
    v: float,
) -> float:
    """critical dt [s] of a scene before it runs: the worst class of contact at speed v."""
    best = math.inf
    for s in np.unique(species):
        sel = species == s
        r = float(radius[sel].min())
        m = float(mass[sel].min())
        for s2 in np.unique(species):
            r2 = float(radius[species == s2].min())
            m2 = float(mass[species == s2].min())
            if len(radius) < 2:
                break
            prm = pp[s, s2]
            best = min(
                best,
                pair_class_limit(
                    prm[P_KN],
                    prm[P_KS],
                    prm[P_ZETA_N],
                    min(m, m2),
                    m * m2 / (m + m2),
                    r * r2 / (r + r2),
                    v,
                ),
            )
        for w in range(n_walls):
            prm = pw[s, w]
            best = min(best, pair_class_limit(prm[P_KN], prm[P_KS], prm[P_ZETA_N], m, m, r, v))
    return best


def running_limit(sim: object) -> float:
    """critical dt [s] from the current contact widths b: the linear limit as contacts stiffen."""
    n = len(sim.radius)  # type: ignore[attr-defined]
    k_sum = np.zeros(n)
    zeta = 0.0
    for table, params, other in ((sim.pairs, sim.pp, True), (sim.wall_rows, sim.pw, False)):  # type: ignore[attr-defined]
        if not len(table.a):
            continue
        b = table.res[:, R_B]
        on = b > 0.0
        if not on.any():
            continue
        a, bb = table.a[on], table.b[on]
        prm = params[sim.species[a], sim.species[bb] if other else bb]  # type: ignore[attr-defined]
        k = np.maximum(prm[:, P_KN], 3.0 * prm[:, P_KS]) * b[on]
        np.add.at(k_sum, a, k)
        if other:
            np.add.at(k_sum, bb, k)
        zeta = max(zeta, float(prm[:, P_ZETA_N].max()))
    omega = math.sqrt(float((k_sum / sim.mass).max())) if n else 0.0  # type: ignore[attr-defined]
    return omega_c(zeta) / omega if omega > 0.0 else math.inf
