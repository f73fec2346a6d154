"""Normal impacts (docs/MODEL.md and the time-step study of the paper (§4b, Figs. 6-7).

All impacts start with the first contact step at delta_1 = v dt / 2 (the phase used for the
§4b numbers). Element: d = 0.16 cm, rho = 2.5; wall constants kn = 2e7, ks = 0.5e7, c = mu = 0,
g = 0 (A21).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.contact import layout as lay
from cem_core.dynamics.system import Simulation, Walls
from tests.params import param_table

R = 0.08
M_EL = 2.5 * math.pi * R * R
# t_c = 2 (delta_max / v) int_0^1 (1 - u^{5/2})^{-1/2} du = 2.9433 delta_max / v
TC_FACTOR = 2.0 * math.sqrt(math.pi) * math.gamma(1.4) / math.gamma(0.9)


def _base_wall():
    return Walls(
        ["base"],
        a=np.array([[-1.0, 0.0]]),
        normal=np.array([[0.0, 1.0]]),
        tangent=np.array([[1.0, 0.0]]),
        length=np.array([np.inf]),
        velocity=np.zeros((1, 2)),
        active=np.array([1]),
    )


def wall_sim(*, kn=2e7, zeta=0.0, dt=1e-6, v0=1.0, n_sample=0):
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=0.0)
    pw = param_table(kn=kn, ks=0.5e7, zeta_n=zeta, zeta_s=zeta, mu=0.0, cohesion=0.0)
    return Simulation(
        x=np.array([[0.0, R + 0.5 * v0 * dt]]),  # delta_0 = -v dt/2, so delta_1 = +v dt/2
        v=np.array([[0.0, -v0]]),
        radius=np.array([R]),
        density=np.array([2.5]),
        species=np.array([0]),
        pp=pp,
        pw=pw,
        dt=dt,
        walls=_base_wall(),
        n_sample=n_sample,
    )


def wall_impact(sim, v0=1.0, t_max=0.02):
    """Step until the disc has left; overlap history, first-separation and final velocity."""
    dt = sim.dt
    deltas, fmax = [], 0.0
    v_first_sep = None
    was_in = False
    for _ in range(int(t_max / dt)):
        deltas.append(R - sim.x[0, 1])
        st = sim.advance(1)
        assert st == 0, st
        b = sim.wall_rows.res[0, lay.R_B]
        fmax = max(fmax, sim.wall_rows.res[0, lay.R_FN])
        if was_in and b == 0.0 and v_first_sep is None:
            v_first_sep = sim.v[0, 1] / v0  # the contact region emptied for the first time
        was_in = b > 0.0
        if sim.x[0, 1] > R and sim.v[0, 1] > 0.0 and not was_in:
            break  # g = 0: no further contact is possible
    else:
        raise AssertionError("the disc did not leave the wall")
    return dict(v_ratio=sim.v[0, 1] / v0, deltas=np.array(deltas), f_max=fmax,
                v_first_sep=v_first_sep)  # fmt: skip


def _contact_time(deltas, dt):
    """Time with delta > 0: enters at dt/2 by construction, exit by linear interpolation."""
    pos = np.flatnonzero(deltas > 0.0)
    k = pos[-1]
    assert pos[0] == 1 and k + 1 < len(deltas)
    t_out = (k + deltas[k] / (deltas[k] - deltas[k + 1])) * dt
    return t_out - 0.5 * dt


def _closed_form(kn, m_eff, r_star, v):
    delta_max = (15.0 * m_eff * v * v / (16.0 * kn * math.sqrt(2.0 * r_star))) ** 0.4
    return delta_max, TC_FACTOR * delta_max / v


# --------------------------------------------------------------------------------------------
# 4a: elastic normal impact, zeta = 0
# --------------------------------------------------------------------------------------------
def test_4a_disc_on_wall():
    dt = 1e-6
    out = wall_impact(wall_sim(dt=dt))
    d_max, t_c = _closed_form(2e7, M_EL, R, 1.0)
    # the doc's table, to half a unit of its last printed digit
    assert abs(d_max - 5.1058e-4) <= 0.5e-8 and abs(t_c - 1.5028e-3) <= 0.5e-7
    # leapfrog amplitude/phase errors are O((omega dt)^2 / 24) ~ 3e-7 with omega = 2682 s^-1;
    # sampling the peak at steps costs (a dt^2/8)/delta_max ~ 1e-7
    assert out["deltas"].max() == pytest.approx(d_max, rel=2e-6, abs=0.0)
    assert _contact_time(out["deltas"], dt) == pytest.approx(t_c, rel=2e-5, abs=0.0)
    assert out["v_ratio"] == pytest.approx(1.0, abs=1e-6)  # e = 1: the law derives from U
    # F_max = K delta_max^{3/2} = 123.1 dyn; each step's F is sampled, so same accuracy
    assert out["f_max"] == pytest.approx(4 / 3 * 2e7 * math.sqrt(2 * R) * d_max**1.5, rel=5e-6)
    assert abs(out["f_max"] - 123.1) <= 0.05


@pytest.mark.parametrize(("kn", "d_doc", "tc_doc"), [(1e7, 5.8650e-4, 1.7262e-3),
                                                     (2e7, 4.4448e-4, 1.3082e-3)])  # fmt: skip
def test_4a_two_equal_discs(kn, d_doc, tc_doc):
    dt, v = 1e-6, 1.0  # relative approach speed
    pp = param_table(kn=kn, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=0.0)
    x = np.array([[-R - 0.25 * v * dt, 0.0], [R + 0.25 * v * dt, 0.0]])
    sim = Simulation(x=x, v=np.array([[v / 2, 0.0], [-v / 2, 0.0]]), radius=np.array([R, R]),
                     density=np.array([2.5, 2.5]), species=np.array([0, 0]), pp=pp,
                     pw=np.zeros((1, 0, lay.N_PARAMS)), dt=dt)  # fmt: skip
    deltas = []
    for _ in range(int(2.5 * tc_doc / dt)):
        deltas.append(2 * R - (sim.x[1, 0] - sim.x[0, 0]))
        assert sim.advance(1) == 0
    deltas = np.array(deltas)
    d_max, t_c = _closed_form(kn, M_EL / 2, R / 2, v)
    assert abs(d_max - d_doc) <= 0.5e-8 and abs(t_c - tc_doc) <= 0.5e-7
    assert deltas.max() == pytest.approx(d_max, rel=2e-6, abs=0.0)
    assert _contact_time(deltas, dt) == pytest.approx(t_c, rel=2e-5, abs=0.0)
    v_after = sim.v[1, 0] - sim.v[0, 0]
    assert v_after == pytest.approx(v, abs=1e-6)  # e = 1
    assert sim.v[0, 0] + sim.v[1, 0] == pytest.approx(0.0, abs=1e-15)  # momentum


# --------------------------------------------------------------------------------------------
# 4b: the time-step study (zeta = 1, kn = 2e7 unless stated)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("dt", "doc"), [(1e-4, 0.0915), (1.5e-4, 0.457), (2e-4, 0.811),
                                         (3e-4, 1.525)])  # fmt: skip
def test_4b_rebound_at_large_dt(dt, doc):
    """V'/V above the first-step limit: 0.09, 0.46, 0.81, 1.52 in docs/MODEL.md
    Two significant digits: |V'/V - doc| <= half a unit of the doc's second digit."""
    out = wall_impact(wall_sim(zeta=1.0, dt=dt))
    half_unit = 0.5 * 10 ** (math.floor(math.log10(doc)) - 1)
    assert abs(out["v_ratio"] - doc) <= half_unit, out["v_ratio"]


def test_4b_unstable_at_3e_4():
    """Energy creation: V' > V beyond the limit (the paper's ~1e-4 s for zeta = 1)."""
    assert wall_impact(wall_sim(zeta=1.0, dt=3e-4))["v_ratio"] > 1.0
    # and below the limit the same impact loses energy
    assert wall_impact(wall_sim(zeta=1.0, dt=2.5e-5))["v_ratio"] < 0.2


@pytest.mark.parametrize(
    ("zeta", "dt", "doc", "rel"),
    [
        (1.0, 5e-6, 0.0829, 2e-3),  # the doc's convergence table, 3 digits
        (1.0, 1e-6, 0.0903, 2e-3),
        (0.5, 2e-7, 0.247, 1e-2),  # "e(0.5) ~ 0.247": 0.2469 here, 0.2474 at 1e-7
    ],
)
def test_4b_plateau_at_first_separation(zeta, dt, doc, rel):
    """The plateau numbers of docs/MODEL.md are the velocity at the step where the contact
    region (on f, damping included, A10) first empties - while the disc still overlaps."""
    out = wall_impact(wall_sim(zeta=zeta, dt=dt))
    assert out["v_first_sep"] == pytest.approx(doc, rel=rel, abs=0.0)


@pytest.mark.parametrize(("zeta", "dt", "doc", "rel"), [(1.0, 1e-6, 0.0903, 2e-3),
                                                        (0.5, 2e-7, 0.247, 1e-2)])  # fmt: skip
def test_4b_plateau_final_rebound(zeta, dt, doc, rel):
    out = wall_impact(wall_sim(zeta=zeta, dt=dt))
    assert out["v_ratio"] == pytest.approx(doc, rel=rel, abs=0.0)


def test_4a_sampled_integration_impact():
    """Sampled integration in a run (regression: its regions used to fragment into
    MAX_INTERVALS pieces, stopping the run with HISTORY_OVERFLOW within two steps)."""
    n = 2001
    exact = wall_impact(wall_sim(dt=1e-6))
    sampled = wall_impact(wall_sim(dt=1e-6, n_sample=n))
    # midpoint rule on a kinked integrand: F_n error ~ 1/(2 N^2) = 1.2e-7 relative
    assert sampled["deltas"].max() == pytest.approx(exact["deltas"].max(), rel=1e-6)
    assert sampled["v_ratio"] == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("phase", [0.25, 1e-2, 1e-8])
def test_4b_first_step_impulse_is_bounded_for_any_phase(phase):
    """§4b: the first contact step is stable when its impulse F_1 dt < m v. At the paper's
    working dt = 2.5e-5 (zeta = 1, kn = 2e7) phase 1/2 gives F_1 dt / (m v) = 0.44; a contact
    that starts with a smaller delta_1 = phase v dt must not be kicked harder than that."""
    dt, v0 = 2.5e-5, 1.0

    def first_impulse(ph):
        sim = wall_sim(zeta=1.0, dt=dt, v0=v0)
        sim.x[0, 1] = R + (1.0 - ph) * v0 * dt  # delta_1 = ph v dt after one drift
        assert sim.advance(1) == 0 and sim.wall_rows.res[0, lay.R_B] == 0.0
        assert sim.advance(1) == 0
        return sim.wall_rows.res[0, lay.R_FN] * dt / (M_EL * v0)

    ref = first_impulse(0.5)
    assert 0.4 < ref < 0.5
    assert first_impulse(phase) <= ref * (1 + 1e-9)
