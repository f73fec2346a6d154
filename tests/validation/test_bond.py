"""A bonded pair pulled apart quasi-statically (docs/MODEL.md and Type 1 vs Type 3 (§1.6).

Two d = 0.16 cm discs (r* = 0.04), kn = 1e7, ks = 0.25e7, c = 1e5 (c/kn = 0.01 cm), zeta = 0,
mu = 0. Both discs move with prescribed velocities (PRESCRIBED on x, y and rotation), so the
path delta(t) is exact and the force history is the static law with its history: the bond is
built by compressing to delta0, then pulled. The approach starts at delta = -2 s (s = overlap
change per step) so that every evaluated delta is a multiple of s and delta0 is hit exactly.

The exact integrator reproduces the closed forms at every step to round-off, so the whole
F(delta) curve is compared, not only its peak.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.contact import layout as lay
from cem_core.dynamics.books import E_DISS, E_ELASTIC, E_KIN, E_ROT, E_WORK
from cem_core.dynamics.integrate import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED
from cem_core.dynamics.system import Simulation
from tests.params import param_table

R = 0.08
RS = R / 2
KN, C = 1e7, 1e5
DT = 1e-5
VREL = 0.025  # cm/s, relative approach speed
S = VREL * DT  # overlap change per step: 2.5e-7 cm
ALL = FIX_X | FIX_Y | FIX_ROT | PRESCRIBED


def _pair():
    pp = param_table(kn=KN, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=C)
    half = R + S  # delta(0) = -2 s
    return Simulation(x=np.array([[-half, 0.0], [half, 0.0]]), radius=np.array([R, R]),
                      density=np.array([2.5, 2.5]), species=np.array([0, 0]), pp=pp,
                      pw=np.zeros((1, 0, lay.N_PARAMS)), dt=DT, cons_mask=np.array([ALL, ALL]),
                      cons_vel=np.zeros((2, 3)))  # fmt: skip


def _delta(sim):
    return 2 * R - (sim.x[1, 0] - sim.x[0, 0])


def _drive(sim, direction):
    """Relative approach speed +VREL (compress) or -VREL (pull) from the next step on."""
    sim.cons_vel[0, 0] = 0.5 * direction * VREL
    sim.cons_vel[1, 0] = -0.5 * direction * VREL


def _compress_to(sim, target):
    """Compress so that the last step before the reversal evaluates delta = target."""
    n = round((target - _delta(sim)) / S)
    _drive(sim, +1.0)
    assert sim.advance(n) == 0
    assert _delta(sim) == pytest.approx(target, abs=1e-12)  # accumulated round-off of x
    # the state now sits at delta = target; it is evaluated by the next step


def _pull(sim, until=-0.0102):
    """Pull monotonically; (delta, F_n, b) of every step until the region vanishes."""
    _drive(sim, -1.0)
    rows = []
    while _delta(sim) > until:
        d = _delta(sim)
        assert sim.advance(1) == 0
        res = sim.pairs.res[0]
        rows.append((d, res[lay.R_FN], res[lay.R_B]))
        if res[lay.R_B] == 0.0:
            break
    return np.array(rows)


def _closed_form(delta, a0, d0):
    """F_n(delta) [dyn] of §4c for a bond of half-width a0 built at d0 (monotone pull)."""
    if delta >= d0 - C / KN:
        return 2 * a0 * KN * (delta - d0 / 3)  # linear, stiffness kn b0
    a = math.sqrt(2 * RS * (delta + C / KN))  # unzipping from the edges
    return 2.0 / 3.0 * a * (2 * KN * delta - C)


@pytest.mark.parametrize(("d0", "doc_peak", "doc_at"), [(0.01, 2666.7, -0.005),
                                                        (0.001, 1669.6, -0.009)])  # fmt: skip
def test_4c_pull_off_curve(d0, doc_peak, doc_at):
    sim = _pair()
    _compress_to(sim, d0)
    rows = _pull(sim)
    assert rows[0, 0] == pytest.approx(d0, abs=1e-12)
    d0 = rows[0, 0]  # the evaluated delta0 (round-off of the positions: ~1e-14 cm)
    a0 = math.sqrt(2 * RS * d0)
    # the bond region built by compression is region I at delta0: [-a0, a0]
    assert rows[0, 2] == pytest.approx(2 * a0, rel=1e-13, abs=0.0)
    # the whole curve, step by step (exact integration: round-off only)
    in_contact = rows[rows[:, 2] > 0.0]
    expect = np.array([_closed_form(d, a0, d0) for d in in_contact[:, 0]])
    assert np.max(np.abs(in_contact[:, 1] - expect)) <= 1e-9 * abs(doc_peak)
    # peak tension
    k = int(np.argmin(rows[:, 1]))
    if d0 >= C / (2 * KN):  # ductile: smooth maximum (4/3) c sqrt(r* c/kn) at -c/(2 kn)
        f_pull = 4.0 / 3.0 * C * math.sqrt(RS * C / KN)
        tol = 1e-9 * f_pull
        assert abs(rows[k, 0] - doc_at) <= S
    else:  # brittle: the maximum is at the onset of edge failure, between two steps
        f_pull = 2 * a0 * (C - 2.0 / 3.0 * KN * d0)
        tol = 2 * a0 * KN * S  # the force changes by this much per step
        assert abs(rows[k, 0] - (d0 - C / KN)) <= S
    assert abs(-rows[k, 1] - f_pull) <= tol
    assert abs(-rows[k, 1] - doc_peak) <= 0.05 + tol  # the doc's value, 5 digits
    # complete separation at delta = -c/kn: the first empty region is within one step of it
    assert rows[-1, 2] == 0.0 and rows[-1, 1] == 0.0
    assert -C / KN - S < rows[-1, 0] <= -C / KN
    assert int(sim.pairs.hist[0, lay.H_FLAGS]) & lay.FLAG_ACTIVE == 0


@pytest.mark.parametrize(("type3", "doc_peak"), [(False, 2623.0), (True, 1670.0)])
def test_type1_vs_type3_peak(type3, doc_peak):
    """Bond at delta0 = 1e-3, compress to delta1 = 4e-3, pull. Type 3 (use_c0) may carry
    tension only inside the region frozen at the bonding instant (A22)."""
    d0, d1 = 1e-3, 4e-3
    sim = _pair()
    _compress_to(sim, d0)
    assert sim.advance(1) == 0  # this step evaluates delta0: the bonding instant
    assert sim.pairs.res[0, lay.R_B] == pytest.approx(2 * math.sqrt(2 * RS * d0), rel=1e-13)
    if type3:
        assert sim.freeze_bonds() == 1
        sim.use_c0 = True
    _compress_to(sim, d1)
    rows = _pull(sim)
    a = math.sqrt(2 * RS * (d0 if type3 else d1))
    d_ref = d0 if type3 else d1
    # both are brittle (d < c/2kn): the peak is the onset of edge failure at d_ref - c/kn
    f_pull = 2 * a * (C - 2.0 / 3.0 * KN * d_ref)
    k = int(np.argmin(rows[:, 1]))
    assert abs(rows[k, 0] - (d_ref - C / KN)) <= S
    assert abs(-rows[k, 1] - f_pull) <= 2 * a * KN * S
    assert abs(-rows[k, 1] - doc_peak) <= 1.0  # doc: 2623 vs 1670 (4 digits)
    assert -C / KN - S < rows[-1, 0] <= -C / KN


def test_type3_new_contact_carries_no_tension():
    """A pair that was not in contact at the freeze has C0 = {} under Type 3: compress, then
    pull: the contact separates at delta = 0 instead of -c/kn."""
    sim = _pair()
    assert sim.freeze_bonds() == 0  # nothing in contact yet
    sim.use_c0 = True
    _compress_to(sim, 1e-3)
    rows = _pull(sim)
    assert np.all(rows[:, 1] >= 0.0)
    assert -S < rows[-1, 0] <= 0.0


@pytest.mark.parametrize("d0", [0.01, 0.001])
def test_a_rupture_books_the_energy_its_bond_held(d0):
    """Without damping, the work done on the pair (by the prescribed motion) is what the bond
    stores, and after its rupture what failed in tension (eq. 7) has dissipated: nothing
    else takes energy. The balance kin + elastic + dissipated - work must close through the
    whole pull, the energy of every failing point booked at the step it fails."""
    sim = _pair()
    _compress_to(sim, d0)

    def balance(e):
        return e[E_KIN] + e[E_ROT] + e[E_ELASTIC] + e[E_DISS] - e[E_WORK]

    e0 = balance(sim.energy)
    stored = sim.energy[E_ELASTIC]
    rows = _pull(sim)
    assert rows[-1, 2] == 0.0  # separated
    e = sim.energy
    err = abs(balance(e) - e0)
    assert e[E_ELASTIC] == 0.0
    assert e[E_DISS] > stored  # the compression's energy and the pull's work
    # measured 4e-5 (d0 = 0.01) and 3e-5 (0.001) of it: the work of the prescribed motion
    # is summed per step; without the rupture's energy the error is all of it
    assert err <= 1e-3 * e[E_DISS]
