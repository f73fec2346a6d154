"""Friction, spinning and rolling on a wall (docs/MODEL.md

Element-wall constants kn = 2e7, ks = 0.5e7 (Table 2), g = 980, d = 0.16 cm. The disc starts
at the static overlap delta_s = (3 m g / (4 kn sqrt(2 r)))^{2/3} = 2.7732e-4 cm, where the first
contact step already carries F_n = m g. zeta = 0 (the §4e numbers were produced without
damping; with zeta_s = 1 the dashpot skips the elastic pre-slip entirely).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.contact.layout import N_PARAMS
from cem_core.dynamics.integrate import FIX_ROT
from cem_core.dynamics.system import Simulation, Walls
from tests.params import param_table

R = 0.08
G = 980.0
M_EL = 2.5 * math.pi * R * R
KN, KS = 2e7, 0.5e7
DELTA_S = (3 * M_EL * G / (4 * KN * math.sqrt(2 * R))) ** (2.0 / 3.0)


def _disc(*, v=(0.0, 0.0), omega=0.0, mu=0.89, c=0.0, dt=1e-6, mask=0, variant=0):
    walls = Walls(["base"], a=np.array([[-10.0, 0.0]]), normal=np.array([[0.0, 1.0]]),
                  tangent=np.array([[1.0, 0.0]]), length=np.array([np.inf]),
                  velocity=np.zeros((1, 2)), active=np.array([1]))  # fmt: skip
    pw = param_table(kn=KN, ks=KS, zeta_n=0.0, zeta_s=0.0, mu=mu, cohesion=c)
    return Simulation(x=np.array([[0.0, R - DELTA_S]]), v=np.array([v]),
                      omega=np.array([omega]), radius=np.array([R]), density=np.array([2.5]),
                      species=np.array([0]), pp=np.zeros((1, 1, N_PARAMS)), pw=pw, dt=dt,
                      walls=walls, gravity=(0.0, -G), cons_mask=np.array([mask]),
                      variant=variant)  # fmt: skip


def test_static_overlap():
    assert abs(DELTA_S - 2.7732e-4) <= 0.5e-8
    sim = _disc()
    assert sim.advance(2000) == 0
    # at rest on the wall: F_n = m g on the first step already, nothing moves
    assert abs(R - sim.x[0, 1] - DELTA_S) <= 1e-12 * DELTA_S
    assert sim.F[0, 1] == pytest.approx(M_EL * G, rel=1e-12)


def test_sliding_deceleration_is_mu_g():
    """Rotation locked, c = 0, mu = 0.89, v0 = 10: once k_s |u_s| >= mu k_n delta everywhere
    (after ~1e-3 cm of slip) every point is capped, F_s = mu F_n and a = -mu g = -872.2."""
    mu, v0 = 0.89, 10.0
    sim = _disc(v=(v0, 0.0), mu=mu, mask=FIX_ROT)
    x0 = sim.x[0, 0]
    assert sim.advance(1000) == 0  # 1 ms: pre-slip is over
    t1, v1 = sim.time, sim.v[0, 0]
    assert sim.advance(8000) == 0
    t2, v2 = sim.time, sim.v[0, 0]
    # F_n = m g exactly (no normal motion) and the cap is exact: round-off only
    assert (v2 - v1) / (t2 - t1) == pytest.approx(-mu * G, rel=1e-9)
    while sim.v[0, 0] > 0.0:
        assert sim.advance(1) == 0
    travel = sim.x[0, 0] - x0
    # v0^2/(2 mu g) = 0.05733 plus the elastic pre-slip; the doc's simulation gives 0.05772
    assert travel > v0 * v0 / (2 * mu * G)
    assert abs(travel - 0.05772) <= 0.5e-5
    # no slip memory in the literal (6): the disc is pulled all the way back (A6)
    low = 0.0
    for _ in range(500):
        assert sim.advance(100) == 0
        low = min(low, sim.x[0, 0] - x0)
    assert abs(low + 0.05772) <= 1e-5


@pytest.mark.parametrize(("variant", "omega_doc", "rel"), [(0, 156.5, 1e-6), (1, 9.2, 1e-4)])
def test_spin_pendulum(variant, omega_doc, rel):
    """Frictionless wall, c = 0. Literal law: I theta'' = -F_n r sin(theta), omega = sqrt(2g/r)
    (patch tilt, A5). Consistent variant: stiffness F_n delta, omega = sqrt(2 g delta_s)/r.
    The first reversal of the spin is at a quarter period; small amplitude (theta ~ 1e-3)
    shifts it by theta^2/16 ~ 1e-7; leapfrog by (omega dt)^2/24 < 1e-9."""
    omega = math.sqrt(2 * G / R) if variant == 0 else math.sqrt(2 * G * DELTA_S) / R
    assert omega == pytest.approx(omega_doc, abs=0.05)
    dt = 1e-6 if variant == 0 else 1e-5
    w0 = 0.1 * omega / 156.5
    sim = _disc(omega=w0, mu=0.0, c=0.0, dt=dt, variant=variant)
    prev = w0
    while True:
        assert sim.advance(1) == 0
        if sim.omega[0] <= 0.0:
            break
        prev = sim.omega[0]
    # omega^{n+1/2} lives at t - dt/2; interpolate its zero crossing
    t_half = sim.time - 0.5 * dt
    t_zero = t_half - dt * sim.omega[0] / (sim.omega[0] - prev)
    assert t_zero == pytest.approx(0.5 * math.pi / omega, rel=rel)


def _rolling_travel(c):
    """Forward travel before the first stop of a disc rolled at v0 = 1 (omega0 = -v0/r')."""
    v0 = 1.0
    sim = _disc(v=(v0, 0.0), omega=-v0 / (R - DELTA_S), mu=0.89, c=c)
    x0 = sim.x[0, 0]
    for _ in range(10_000):
        assert sim.advance(10) == 0
        if sim.v[0, 0] <= 0.0:
            return sim.x[0, 0] - x0
    raise AssertionError("the disc did not stop")


def test_gum_tape_travel_decreases_with_cohesion():
    """Literal law, zeta = 0: the adhesive trailing edge resists rolling (§4e gum tape).
    Doc: 0.0111 (c = 0), 0.00889 (1e4), 0.00798 cm (1e5). Tolerance: half a unit of its last
    printed digit plus its dense-sampling law's force error (5.4e-4 relative, §5.3)."""
    travel = {c: _rolling_travel(c) for c in (0.0, 1e4, 1e5)}
    for c, doc, unit in ((0.0, 0.0111, 1e-4), (1e4, 0.00889, 1e-5), (1e5, 0.00798, 1e-5)):
        assert abs(travel[c] - doc) <= 0.5 * unit + 5.4e-4 * doc, travel
    assert travel[0.0] >= travel[1e4] >= travel[1e5]
    # c = 0 stops too: the literal law's rocking stiffness, v0/omega_roll = 0.011 cm
    omega_roll = math.sqrt(M_EL * G * R / (0.5 * M_EL * R * R + M_EL * (R - DELTA_S) ** 2))
    assert omega_roll == pytest.approx(90.6, abs=0.05)
    assert travel[0.0] == pytest.approx(1.0 / omega_roll, rel=1.5e-2)  # harmonic estimate
