"""critical_dt: the largest stable time step, from the contact stiffnesses (docs/MODEL.md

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
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from cem_core.arrays import Walls
from cem_core.contact.layout import H_BPREV, P_KN, P_KS, P_ZETA_N, R_B

if TYPE_CHECKING:  # the Simulation is the engine's; this module only reads its tables
    from cem_core.dynamics.system import Simulation


def omega_c(zeta: float) -> float:
    """Stability bound on omega dt for leapfrog with a lagged dashpot of level zeta."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


def impact_overlap(kn: float, r_star: float, m_eff: float, v: float) -> float:
    """delta_max [cm] of a normal impact at speed v [cm/s] (docs/MODEL.md"""
    return (15.0 * m_eff * v * v / (16.0 * kn * math.sqrt(2.0 * r_star))) ** 0.4


def first_step_limit(
    kn: float, zeta: float, m: float, r_star: float, v: float, m_eff: float | None = None
) -> float:
    """dt [s] at which the first contact step's impulse K delta_eff^{3/2} dt equals the
    momentum m_eff v (delta_1 = v dt / 2); eta of eq. (5) uses the smaller mass m."""
    K = 4.0 / 3.0 * kn * math.sqrt(2.0 * r_star)
    p = (m if m_eff is None else m_eff) * v

    def excess(dt: float) -> float:
        d1 = 0.5 * v * dt
        b1 = 2.0 * math.sqrt(2.0 * r_star * d1)
        eta = zeta * 2.0 * math.sqrt(m * kn / b1)
        return K * (d1 + eta * v / kn) ** 1.5 * dt - p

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


STEPS_PER_CONTACT = 4.0  # an impact must last at least this many steps (accuracy, zeta ~ 0)


def pair_class_limit(
    kn: float, ks: float, zeta: float, m_small: float, m_eff: float, r_star: float, v: float
) -> float:
    """critical dt [s] of one contact class at approach speed v [cm/s].

    The smallest of: the linear bound with the peak tangent stiffness k b_max of an impact
    on the reduced mass m_eff, the first-step limit, and the contact time
    t_c = 2.9433 delta_max / v (docs/MODEL.md over STEPS_PER_CONTACT. The last one
    matters without damping: the linear bound 7.5e-4 s of the rebound case at zeta = 0 is
    unstable in practice from about 4e-4 s (docs/MODEL.md, near t_c / 4.
    """
    delta_max = impact_overlap(kn, r_star, m_eff, v)
    b_max = 2.0 * math.sqrt(2.0 * r_star * delta_max)
    omega = math.sqrt(max(kn, 3.0 * ks) * b_max / m_eff)
    t_c = 2.9433 * delta_max / v
    return min(
        omega_c(zeta) / omega,
        first_step_limit(kn, zeta, m_small, r_star, v, m_eff),
        t_c / STEPS_PER_CONTACT,
    )


def _coupled_omega(a: np.ndarray, b: np.ndarray | None, k: np.ndarray, mass: np.ndarray) -> float:
    """sqrt(max_i sum_c k_c (1/m_i + 1/m_j)) over the contacts c = (a, b) of each element."""
    load = np.zeros(len(mass))
    inv = k / mass[a] if b is None else k * (1.0 / mass[a] + 1.0 / mass[b])
    np.add.at(load, a, inv)
    if b is not None:
        np.add.at(load, b, inv)
    return math.sqrt(float(load.max())) if len(mass) else 0.0


def _classes(
    radius: np.ndarray,
    mass: np.ndarray,
    species: np.ndarray,
    pp: np.ndarray,
    pw: np.ndarray,
    n_walls: int,
) -> Iterator[tuple[str, tuple[float, ...], float]]:
    """Each contact class as (label, (kn, ks, zeta_n, m_small, m_eff, r_star), r_min), with
    the smallest radius and mass of each species (the stiffest and lightest case)."""
    kinds = np.unique(species)
    for s in kinds:
        r, m = float(radius[species == s].min()), float(mass[species == s].min())
        if len(radius) > 1:
            for s2 in kinds:
                r2, m2 = float(radius[species == s2].min()), float(mass[species == s2].min())
                prm = pp[s, s2]
                yield (
                    f"element_element[{s},{s2}]",
                    (
                        prm[P_KN],
                        prm[P_KS],
                        prm[P_ZETA_N],
                        min(m, m2),
                        m * m2 / (m + m2),
                        r * r2 / (r + r2),
                    ),
                    min(r, r2),
                )
        for w in range(n_walls):
            prm = pw[s, w]
            yield f"element_wall[{s},{w}]", (prm[P_KN], prm[P_KS], prm[P_ZETA_N], m, m, r), r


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
    return min(
        (pair_class_limit(*c, v) for _, c, _ in _classes(radius, mass, species, pp, pw, n_walls)),
        default=math.inf,
    )


def impact_overlap_ratio(
    radius: np.ndarray,
    mass: np.ndarray,
    species: np.ndarray,
    pp: np.ndarray,
    pw: np.ndarray,
    n_walls: int,
    v: float,
) -> tuple[float, str]:
    """The largest delta_max / r_min of an impact at v [cm/s] over the classes, and which."""
    worst = (0.0, "")
    for label, (kn, _, _, _, m_eff, r_star), r_min in _classes(
        radius, mass, species, pp, pw, n_walls
    ):
        ratio = impact_overlap(kn, r_star, m_eff, v) / r_min
        worst = max(worst, (ratio, label))
    return worst


def initial_limit(
    x: np.ndarray,
    radius: np.ndarray,
    mass: np.ndarray,
    species: np.ndarray,
    pp: np.ndarray,
    pw: np.ndarray,
    walls: Walls,
) -> float:
    """Linear limit [s] of the overlaps present at the start (b0 = 2 sqrt(2 r* delta0))."""
    from cem_core.dynamics.neighbours import touching_pairs

    best = math.inf
    pi, pj = touching_pairs(x, radius)
    if len(pi):
        d = np.hypot(*(x[pj] - x[pi]).T)
        delta = radius[pi] + radius[pj] - d
        r_star = radius[pi] * radius[pj] / (radius[pi] + radius[pj])
        prm = pp[species[pi], species[pj]]
        k = np.maximum(prm[:, P_KN], 3.0 * prm[:, P_KS]) * 2.0 * np.sqrt(2.0 * r_star * delta)
        omega = _coupled_omega(pi, pj, k, mass)
        if omega > 0.0:
            best = omega_c(float(prm[:, P_ZETA_N].max())) / omega
    for w in range(len(walls.names)):
        h = (x - walls.a[w]) @ walls.normal[w]
        delta = radius - h
        on = (delta > 0.0) & (walls.active[w] != 0)
        if not on.any():
            continue
        prm = pw[species[on], w]
        k = (
            np.maximum(prm[:, P_KN], 3.0 * prm[:, P_KS])
            * 2.0
            * np.sqrt(2.0 * radius[on] * delta[on])
        )
        omega = _coupled_omega(np.flatnonzero(on), None, k, mass)
        if omega > 0.0:
            best = min(best, omega_c(float(prm[:, P_ZETA_N].max())) / omega)
    return best


def running_limit(sim: Simulation) -> float:
    """critical dt [s] from the current contact widths b: the linear limit as contacts stiffen.

    b of a row is max(b now, b(t - dt)): a neighbour rebuild leaves fresh result rows zero.
    """
    best = math.inf
    for table, params, pair in ((sim.pairs, sim.pp, True), (sim.wall_rows, sim.pw, False)):
        if not len(table.a):
            continue
        b = np.maximum(table.res[:, R_B], table.hist[:, H_BPREV])
        on = b > 0.0
        if not on.any():
            continue
        a, bb = table.a[on], table.b[on]
        prm = params[sim.species[a], sim.species[bb] if pair else bb]
        k = np.maximum(prm[:, P_KN], 3.0 * prm[:, P_KS]) * b[on]
        omega = _coupled_omega(a, bb if pair else None, k, sim.mass)
        if omega > 0.0:
            best = min(best, omega_c(float(prm[:, P_ZETA_N].max())) / omega)
    return best
