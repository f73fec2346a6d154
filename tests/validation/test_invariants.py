"""Conservation properties of the integrated model (docs/MODEL.md, §2.4, §2.5).

* energy: leapfrog conserves E = kinetic + rotational + elastic U to O(dt^2) when the law is
  the gradient of U - normal-only motion, and the energy-consistent variant (variant = 1);
  the literal law is not (its error does not shrink with dt);
* angular momentum of a free bonded pair: exactly conserved by leapfrog in the discrete form
  L = sum m x^{n+1} x v^{n+1/2} + I omega^{n+1/2} (= sum m x^n x v^{n+1/2}, since
  x^{n+1} - x^n is parallel to v^{n+1/2}), because every contact's forces and torques
  balance exactly (r_i' + r_j' = d, §2.4); so it holds to round-off;
* Newton III and the torque balance on a random packing, every step;
* serial and parallel (prange) contact rows give bit-identical trajectories.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.contact import layout as lay
from cem_core.dynamics.books import E_DISS, E_ELASTIC, E_GRAV, E_KIN, E_ROT, E_WORK
from cem_core.dynamics.contacts import ROW_BLOCK
from cem_core.dynamics.integrate import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED
from cem_core.dynamics.system import Simulation, Walls
from tests.params import param_table

R = 0.08


def _total_energy(sim, booked=True):
    """E + the booked terms - external work; without ``booked``, E - external work alone."""
    e = sim.energy
    total = e[E_KIN] + e[E_ROT] + e[E_GRAV] + e[E_ELASTIC] - e[E_WORK]
    return total + e[E_DISS] if booked else total


def _angular_momentum(sim):
    m, x, v = sim.mass, sim.x, sim.v
    lz = float(
        np.sum(m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])) + np.sum(sim.inertia * sim.omega)
    )
    scale = float(
        np.sum(m * np.hypot(*x.T) * np.hypot(*v.T)) + np.sum(sim.inertia * np.abs(sim.omega))
    )
    return lz, scale


# --------------------------------------------------------------------------------------------
# energy, normal motion
# --------------------------------------------------------------------------------------------
def _wall_impact_energy_error(dt, booked=False):
    walls = Walls(["base"], a=np.array([[-1.0, 0.0]]), normal=np.array([[0.0, 1.0]]),
                  tangent=np.array([[1.0, 0.0]]), length=np.array([np.inf]),
                  velocity=np.zeros((1, 2)), active=np.array([1]))  # fmt: skip
    pw = param_table(kn=2e7, ks=0.5e7, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=0.0)
    sim = Simulation(x=np.array([[0.0, R + 0.5 * dt]]), v=np.array([[0.0, -1.0]]),
                     radius=np.array([R]), density=np.array([2.5]), species=np.array([0]),
                     pp=np.zeros((1, 1, lay.N_PARAMS)), pw=pw, dt=dt,
                     walls=walls)  # fmt: skip
    assert sim.advance(1) == 0
    e0 = _total_energy(sim, booked)
    worst = 0.0
    for _ in range(int(2e-3 / dt)):  # the whole contact (t_c = 1.5e-3) and beyond
        assert sim.advance(1) == 0
        worst = max(worst, abs(_total_energy(sim, booked) - e0))
    assert sim.v[0, 1] > 0.0
    return worst / e0


def test_energy_error_is_second_order_for_normal_motion():
    errs = [_wall_impact_energy_error(dt) for dt in (4e-6, 2e-6, 1e-6)]
    assert errs[-1] < 1e-6
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    # O(dt^2): 4 when dt halves (doc 4.009); the contact onset is the only non-smooth event
    assert all(3.8 < q < 4.2 for q in ratios), ratios
    # the booked region term (points joining and leaving region I, at u(t - dt) and u(t))
    # is itself O(dt^2) here: the balance with it stays second order
    booked = [_wall_impact_energy_error(dt, booked=True) for dt in (4e-6, 2e-6, 1e-6)]
    assert booked[-1] < 3e-6
    assert all(3.8 < booked[k] / booked[k + 1] < 4.2 for k in range(2)), booked


# --------------------------------------------------------------------------------------------
# a free bonded pair: build a bond by compression, release it with velocities and spins
# --------------------------------------------------------------------------------------------
ALL = FIX_X | FIX_Y | FIX_ROT | PRESCRIBED


def _free_bonded_pair(dt, variant):
    """Discs r = 0.08 and 0.06 bonded at delta0 = 0.005 (relaxed to delta0/3), line of centres
    at 0.3 rad, then released with translation, shear and spin; c huge, mu = 0, zeta = 0."""
    r_j, d0 = 0.06, 0.005
    e = np.array([math.cos(0.3), math.sin(0.3)])
    s = d0 / 3000  # overlap change per build step
    x_i = np.array([0.31, -0.17])
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=1e12)
    sim = Simulation(x=np.array([x_i, x_i + (R + r_j + 2 * s) * e]),
                     radius=np.array([R, r_j]), density=np.array([2.5, 2.5]),
                     species=np.array([0, 0]), pp=pp, pw=np.zeros((1, 0, lay.N_PARAMS)),
                     dt=dt, variant=variant, cons_mask=np.array([ALL, ALL]),
                     cons_vel=np.zeros((2, 3)))  # fmt: skip
    speed = s / dt
    sim.cons_vel[1, :2] = -speed * e
    assert sim.advance(3002) == 0  # to delta0
    sim.cons_vel[1, :2] = speed * e
    assert sim.advance(2000) == 0  # back to delta0/3
    assert sim.pairs.res[0, lay.R_B] == pytest.approx(2 * math.sqrt(2 * R * r_j / (R + r_j) * d0))
    sim.cons_mask[:] = 0
    sim.v[:] = [[0.1, 0.4], [-0.2, -0.5]]
    sim.omega[:] = [3.0, -2.0]
    return sim


def _pair_run(dt, variant, t_end=6e-3):
    sim = _free_bonded_pair(dt, variant)
    assert sim.advance(1) == 0
    e0 = _total_energy(sim)  # includes the constraint work of the build: an offset
    en = sim.energy
    e_scale = en[E_KIN] + en[E_ROT] + en[E_ELASTIC]
    l0, scale = _angular_momentum(sim)
    de = dl = 0.0
    for _ in range(int(t_end / dt)):
        assert sim.advance(1) == 0
        de = max(de, abs(_total_energy(sim) - e0))
        dl = max(dl, abs(_angular_momentum(sim)[0] - l0))
    res = sim.pairs.res[0]
    # the bond held and its region stayed the bonded one (a fixed region, no cap, no break)
    assert res[lay.R_WBREAK] == 0.0 and res[lay.R_WSLIP] == 0.0 and int(res[lay.R_NREG]) == 1
    assert res[lay.R_WI] < res[lay.R_B]
    theta = max(abs(sim.alpha[0]), abs(sim.alpha[1]))
    return de / e_scale, dl / scale, theta


def test_consistent_variant_energy_is_second_order():
    (e2, _, th), (e1, _, _) = _pair_run(2e-6, 1), _pair_run(1e-6, 1)
    assert 5e-3 < th < 0.1  # rotations really occur
    assert e1 < 1e-6
    assert 3.8 < e2 / e1 < 4.2  # doc: 3.99-4.00


def test_literal_law_energy_error_does_not_shrink():
    """The paper's resultants are the gradient of U only at theta = 0 (§2.5 item 1):
    a Delta t-independent error of order 1e-4 (doc: 1.6e-4 for |theta| <= 7e-3)."""
    (e2, _, _), (e1, _, _) = _pair_run(2e-6, 0), _pair_run(1e-6, 0)
    assert e1 > 1e-5 and 0.8 < e2 / e1 < 1.25


@pytest.mark.parametrize("variant", [0, 1])
def test_angular_momentum_of_free_bonded_pair(variant):
    _, dl, _ = _pair_run(2e-6, variant, t_end=4e-3)
    # 2000 steps of round-off, each ~1e-16 of the momentum scale
    assert dl <= 1e-13, dl


# --------------------------------------------------------------------------------------------
# random packing: Newton III, torque balance, serial == parallel
# --------------------------------------------------------------------------------------------
def _packing(*, parallel=False, variant=0, seed=11, n=6, dt=1e-5):
    rng = np.random.default_rng(seed)
    rad = rng.uniform(0.07, 0.085, n * n)
    grid = np.array([[a, b] for a in range(n) for b in range(n)], dtype=float) * 0.15
    x = grid + rng.uniform(-0.008, 0.008, grid.shape)
    pp = np.zeros((2, 2, lay.N_PARAMS))
    for i in range(2):
        for j in range(2):
            c = (1e4, 3e4)[(i + j) % 2]
            pp[i, j] = lay.pack_params(
                dict(kn=1e7, ks=0.25e7, zeta_n=0.5, zeta_s=0.5, mu=0.5, cohesion=c)
            )
    return Simulation(x=x, v=rng.normal(0.0, 1.0, (n * n, 2)), omega=rng.normal(0.0, 10.0, n * n),
                      radius=rad, density=np.full(n * n, 2.5),
                      species=rng.integers(0, 2, n * n), pp=pp,
                      pw=np.zeros((2, 0, lay.N_PARAMS)), dt=dt,
                      parallel=parallel, variant=variant)  # fmt: skip


@pytest.mark.parametrize("variant", [0, 1])
def test_newton_third_law_and_torque_balance_on_packing(variant):
    sim = _packing(variant=variant)
    seen_bonded = seen_contacts = 0
    for _ in range(400):
        x = sim.x.copy()  # forces of a step are computed at the positions before its drift
        assert sim.advance(1) == 0
        F, T = sim.F, sim.T
        f_scale = np.abs(F).sum()
        if f_scale == 0.0:
            continue
        # pairs add +f to i and -f to j: the sum vanishes up to the summation round-off
        assert np.all(np.abs(F.sum(axis=0)) <= 1e-14 * f_scale)
        moment = np.sum(x[:, 0] * F[:, 1] - x[:, 1] * F[:, 0]) + T.sum()
        m_scale = np.sum(np.abs(x[:, 0] * F[:, 1]) + np.abs(x[:, 1] * F[:, 0])) + np.abs(T).sum()
        assert abs(moment) <= 1e-13 * m_scale  # needs r_i' + r_j' = d in every contact
        res = sim.pairs.res
        seen_contacts = max(seen_contacts, int(np.sum(res[:, lay.R_B] > 0.0)))
        seen_bonded = max(seen_bonded, int(np.sum(res[:, lay.R_WT] > 0.0)))
    assert seen_contacts >= 15 and seen_bonded >= 5  # a real packing with bonds


def _two_discs(order):
    """An oblique, spinning collision of unequal discs that bonds (c > 0), with damping and
    friction; ``order`` lists which physical disc is element 0 and 1."""
    r = np.array([0.08, 0.06])
    e = np.array([math.cos(0.4), math.sin(0.4)])
    vrel = np.array([-1.0, 0.3])
    x = np.array([[0.0, 0.0], (r.sum() - 0.5e-5 * (vrel @ e)) * e])
    v = np.array([[0.0, 0.0], vrel])
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.3, zeta_s=0.3, mu=0.5, cohesion=1e5)
    k = list(order)
    return Simulation(x=x[k], v=v[k], omega=np.array([5.0, -8.0])[k], radius=r[k],
                      density=np.array([2.5, 2.5]), species=np.array([0, 0]), pp=pp,
                      pw=np.zeros((1, 0, lay.N_PARAMS)), dt=1e-5)  # fmt: skip


def test_pair_order_does_not_matter():
    """Swapping the element indices swaps i and j of the contact (n -> -n, x -> -x, §5.5(3)):
    every element must feel the same force and torque, and move the same way."""
    a, b = _two_discs((0, 1)), _two_discs((1, 0))
    bonded = 0
    for _ in range(600):
        assert a.advance(1) == 0 and b.advance(1) == 0
        # Not bitwise: phi differs by pi, the mirrored roots are polished independently (to
        # 1e-15 of the window), and the dashpot amplifies round-off in u by
        # eta/(kn dt) ~ 100 here; measured differences stay below 5e-11 of sum|F|.
        f_scale = np.abs(a.F).sum() + 1e-300
        t_scale = f_scale * 0.14
        assert np.allclose(a.F, b.F[::-1], rtol=0, atol=1e-9 * f_scale)
        assert np.allclose(a.T, b.T[::-1], rtol=0, atol=1e-9 * t_scale)
        bonded += a.pairs.res[0, lay.R_WT] > 0.0
    assert bonded > 100
    assert np.allclose(a.x, b.x[::-1], rtol=0, atol=1e-14)
    assert np.allclose(a.omega, b.omega[::-1], rtol=1e-9, atol=0)


@pytest.mark.parametrize(("n", "seed", "steps"), [(6, 11, 1000), (30, 3, 400)])
def test_serial_and_parallel_trajectories_are_identical(n, seed, steps):
    """n = 30: 900 discs, several blocks of pair rows shared between the threads."""
    a = _packing(parallel=False, n=n, seed=seed)
    b = _packing(parallel=True, n=n, seed=seed)
    assert a.advance(steps) == 0 and b.advance(steps) == 0
    assert a.rebuilds > 1  # neighbour rebuilds happened on the way
    if n > 6:
        assert len(a.pairs.a) > 4 * ROW_BLOCK
    for name in ("x", "v", "alpha", "omega", "F", "T", "energy"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.pairs.hist, b.pairs.hist)
    assert np.array_equal(a.pairs.res, b.pairs.res)
