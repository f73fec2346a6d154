"""Bending and shear of bonded contacts and the 5-element bar (docs/MODEL.md, paper §3.1).

Bonds are built the physical way: discs are pushed together with prescribed velocities to
delta0 = 0.005 (region I there becomes region III, b = 2 sqrt(2 r* delta0) = 0.04 cm), then
pulled back to delta0/3 where F_n = 0 (the pre-stressed state of §4d). The build runs with
zeta = 0 so the dashpot does not widen region I (A10). r = 0.08, kn = 1e7, ks = 0.25e7,
c = 1e5, mu = 0, g = 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.contact import layout as lay
from cem_core.dynamics.integrate import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED
from cem_core.dynamics.system import Loads, Simulation
from tests.params import param_table

R = 0.08
KN, KS, C = 1e7, 0.25e7, 1e5
D0 = 0.005
B = 2 * math.sqrt(2 * (R / 2) * D0)  # 0.04 cm
S = D0 / 9000  # overlap change per build step: delta0 and delta0/3 are whole steps
DT = 5e-5
ALL = FIX_X | FIX_Y | FIX_ROT | PRESCRIBED
K_THETA = KN * B**3 / 12  # 53.333 dyn cm/rad
K_S = KS * B  # 1.0e5 dyn/cm


def _bonded_row(n):
    """n discs in a row along x, every neighbour pair bonded at delta0 and relaxed to delta0/3."""
    start = 2 * R + 2 * S  # delta = -2 s
    pp = param_table(kn=KN, ks=KS, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=C)
    mid = 0.5 * (n - 1)
    sim = Simulation(x=np.array([[k * start, 0.0] for k in range(n)]), radius=np.full(n, R),
                     density=np.full(n, 2.5), species=np.zeros(n, np.int64), pp=pp,
                     pw=np.zeros((1, 0, lay.N_PARAMS)), dt=DT, cons_mask=np.full(n, ALL),
                     cons_vel=np.zeros((n, 3)))  # fmt: skip
    speed = S / DT  # every gap closes by s per step

    def move(direction, steps):
        sim.cons_vel[:, 0] = -direction * speed * (np.arange(n) - mid)
        assert sim.advance(steps) == 0

    move(+1.0, 9002)  # now at delta0; the next step evaluates it
    move(-1.0, 6000)  # evaluates delta0 (b is set there), ends at delta0/3
    sim.cons_vel[:] = 0.0
    assert sim.advance(1) == 0  # a resting step at delta0/3
    res = sim.pairs.res[sim.pairs.res[:, lay.R_B] > 0.0]
    assert len(res) == n - 1
    assert np.allclose(res[:, lay.R_B], B, rtol=1e-10, atol=0.0)
    assert np.all(np.abs(res[:, lay.R_FN]) < 1e-8 * K_S * B)  # F_n = 0 at delta0/3
    assert np.allclose(sim.x[1:, 0] - sim.x[:-1, 0], 2 * R - D0 / 3, rtol=0, atol=1e-12)
    return sim


def test_bond_bending_stiffness():
    """Rotate disc i by theta: M = kn (b^3/12)(sin th_j - sin th_i), K_theta = 53.333."""
    assert abs(K_THETA - 53.333) <= 5e-4
    sim = _bonded_row(2)
    omega = 1.0  # rad/s for 10 steps: theta_i = 5e-4
    sim.cons_vel[0, 2] = omega
    assert sim.advance(10) == 0
    sim.cons_vel[0, 2] = 0.0
    assert sim.advance(1) == 0  # at rest: no dashpot, zeta = 0 anyway
    th = sim.alpha[0]
    assert th == pytest.approx(10 * omega * DT, rel=1e-12)
    res = sim.pairs.res[0]
    b = res[lay.R_B]
    assert res[lay.R_WBREAK] == 0.0 and res[lay.R_WSLIP] == 0.0 and b == pytest.approx(B, rel=1e-10)
    # symmetric bonded region, A1 = sin th_j - sin th_i: exact up to round-off
    assert res[lay.R_M] == pytest.approx(-KN * b**3 / 12 * math.sin(th), rel=1e-9, abs=0.0)
    assert -res[lay.R_M] / th == pytest.approx(K_THETA, rel=1e-6)  # linearised, th = 5e-4
    # the shear that comes with it: F_s = -ks b r_i' sin th_i, and T_i = M + r_i' F_s
    rip = R - (D0 / 3) / 2
    assert res[lay.R_FS] == pytest.approx(-KS * b * rip * math.sin(th), rel=1e-9, abs=0.0)
    fc = sim.pairs.fc[0]
    assert fc[lay.C_TI] == pytest.approx(res[lay.R_M] + rip * res[lay.R_FS], rel=1e-12, abs=0.0)
    assert sim.T[0] == fc[lay.C_TI] and sim.T[1] == fc[lay.C_TJ]


def test_bond_shear_stiffness():
    """Move disc j across the line of centres by s_t: u_s(0) = s_t (1 + O(theta^2)),
    F_s = K_s u_s(0) with K_s = ks b = 1e5, and the force on j restores it."""
    sim = _bonded_row(2)
    vt = 0.02
    sim.cons_vel[1, 1] = vt  # 10 steps: s_t = 1e-5 cm
    assert sim.advance(10) == 0
    sim.cons_vel[1, 1] = 0.0
    assert sim.advance(1) == 0
    s_t = sim.x[1, 1] - sim.x[0, 1]
    assert s_t == pytest.approx(10 * vt * DT, rel=1e-12)
    res = sim.pairs.res[0]
    d = math.hypot(sim.x[1, 0] - sim.x[0, 0], s_t)
    th = -math.atan2(s_t, sim.x[1, 0] - sim.x[0, 0])  # both elements: -(phi - phi0)
    u_s0 = -d * math.sin(th)  # -(r_i' + r_j') sin(theta), r_i' + r_j' = d
    assert abs(res[lay.R_M]) <= 1e-12 * K_S * s_t * B  # A1 = 0: no couple
    assert res[lay.R_FS] == pytest.approx(KS * res[lay.R_B] * u_s0, rel=1e-9, abs=0.0)
    assert res[lay.R_FS] / s_t == pytest.approx(K_S, rel=1e-6)  # u_s0 = s_t (1 + O(1e-9))
    # force on j: +F_n e_n - F_s e_t, e_t ~ +y: restoring, and equal and opposite on i
    assert sim.F[1, 1] == pytest.approx(-K_S * s_t, rel=1e-5)
    assert sim.F[0, 1] == -sim.F[1, 1]


def _chain_deflection(clamped, P):
    sim = _bonded_row(5)
    sim.pp[..., lay.P_ZETA_N] = 1.0  # damping to settle (zeta = 1 on the bonded contacts)
    sim.pp[..., lay.P_ZETA_S] = 1.0
    end = FIX_X | FIX_Y | (FIX_ROT if clamped else 0)
    sim.cons_mask[:] = [end, 0, 0, 0, end]
    sim.cons_vel[:] = 0.0
    sim.v[:] = 0.0
    sim.omega[:] = 0.0
    y0 = sim.x[2, 1]
    sim.loads = Loads(element=np.array([2]), force=np.array([[0.0, -P, 0.0]]),
                      t0=np.array([sim.time]), ramp=np.array([0.05]))  # fmt: skip
    trace = []
    for _ in range(20):
        assert sim.advance(2000) == 0  # 2 s in all
        trace.append((y0 - sim.x[2, 1]) / P)
    res = sim.pairs.res
    assert np.all(res[:, lay.R_WBREAK] == 0.0) and np.all(res[:, lay.R_NREG] == 1)
    return np.array(trace)


@pytest.mark.parametrize(
    ("clamped", "doc", "tol"),
    [
        # pinned: the slowest mode is lightly damped; over the last 0.5 s the deflection still
        # wanders by ~1e-5 (measured 8.5e-6); geometric (membrane) stiffening of the
        # axially held chain is -6.6e-4 P^2 relative, i.e. -7e-6 at P = 0.1
        (False, 5.9757e-4, 3e-5),
        (True, 1.2751e-4, 1e-6),  # clamped: settles to 1e-15; nonlinearity -7e-8 at P = 0.1
    ],
)
def test_five_disc_chain_mid_deflection(clamped, doc, tol):
    """v3/P = 5 d^2/(4 K_theta) + 1/K_s (pinned), d^2/(4 K_theta) + 1/K_s (clamped)."""
    d = 2 * R - D0 / 3
    closed = (5 if not clamped else 1) * d * d / (4 * K_THETA) + 1 / K_S
    assert abs(closed - doc) <= 0.5e-8  # the doc's number, 5 digits
    trace = _chain_deflection(clamped, P=0.1)
    assert np.ptp(trace[-5:]) <= tol * closed  # settled
    assert trace[-1] == pytest.approx(closed, rel=tol, abs=0.0)
