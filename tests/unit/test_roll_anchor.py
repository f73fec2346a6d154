"""The rotation anchor's roll bound (``rotation_anchor.roll``, ours, not the paper's:
docs/AMBIGUITIES.md C17).

Discs that roll on each other like gears (r_i theta_i = -r_j theta_j) move the vertex of u_n,
and with it F_n, to x = r* (sin theta_j - sin theta_i): the paper's law gives a rolling moment
that grows without bound until |theta| passes guards.theta_max. With the roll bound, a record
whose |theta_j - theta_i| passes it is cut back to the bound and its labels follow the
material points: every spring keeps its stretch, the moment saturates, the guard is not reached.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.contact.layout import (
    FLAG_ACTIVE,
    FLAG_HAS_C0,
    H_A0P,
    H_ALPHA_I0,
    H_ALPHA_J0,
    H_FLAGS,
    H_III,
    H_NIII,
    H_SW,
    N_HIST,
    N_PARAMS,
    N_SPILL,
    R_B,
    R_FN,
    R_M,
    S_C0,
    S_III,
    S_NC0,
)
from cem_core.contact.pair import pair_coefficients
from cem_core.dynamics.records import FOLD_COMMON, FOLD_ROLL, fold_due, fold_roll
from cem_core.dynamics.system import Simulation
from tests.params import param_table
from tests.unit.test_lanes import active_rows, assert_same_bits, both, heap

R_I, R_J, DELTA = 0.08, 0.15, 0.004
R_STAR = R_I * R_J / (R_I + R_J)


def _law_fields(delta: float, ti: float, tj: float, offset: float) -> tuple[float, ...]:
    """(A0, A1, A2, B0 - offset, B1): u as the law sees it."""
    c, _, _ = pair_coefficients(delta, ti, tj, R_I, R_J)
    return c[0], c[1], c[2], c[3] - offset, c[4]


def _at(coef: tuple[float, ...], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return coef[0] + x * (coef[1] + x * coef[2]), coef[3] + x * coef[4]


def _record(ti: float, tj: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A Type 3 record of a pair at (theta_i, theta_j) with a shear offset, u(t - dt) a
    step of rolling earlier, region III of three intervals and C0 of two."""
    h = np.zeros(N_HIST)
    spill = np.zeros(N_SPILL)
    h[H_FLAGS] = FLAG_ACTIVE | FLAG_HAS_C0
    h[H_ALPHA_I0], h[H_ALPHA_J0] = rng.uniform(-1.0, 1.0, 2)
    h[H_SW] = rng.uniform(-1e-3, 1e-3)
    prev, _, _ = pair_coefficients(DELTA * 0.999, ti - 1e-4, tj + 1e-4, R_I, R_J)
    h[H_A0P : H_A0P + 5] = prev
    h[H_NIII] = 3
    h[H_III : H_III + 2] = (-0.03, -0.01)
    spill[S_III : S_III + 4] = (0.0, 0.01, 0.015, 0.03)
    spill[S_NC0] = 2
    spill[S_C0 : S_C0 + 4] = (-0.02, 0.0, 0.005, 0.02)
    return h, spill


@pytest.mark.parametrize("bend", [0.2, -0.2, 0.6, -0.8])
def test_a_roll_fold_keeps_every_spring_at_its_material_point(bend: float) -> None:
    """A fold just past the bound (the step rolling passes it) takes theta_j - theta_i to
    the bound, keeps the r-weighted mean, shifts every label (III, C0) by one s and keeps u
    at the shifted labels: u_n's slope and curvature exactly and its vertex height to 2e-3
    of delta, u_s but for its second-order slope; u(t) - u(t - dt), the dashpots' input, to
    round-off."""
    rng = np.random.default_rng(int(1e3 * abs(bend)) + (bend < 0))
    roll = abs(bend)
    c = 0.004
    over = bend * (1 + 2e-3)  # one step of rolling past the bound
    ti, tj = c - R_J / (R_I + R_J) * over, c + R_I / (R_I + R_J) * over
    h, spill = _record(ti, tj, rng)
    h0, spill0 = h.copy(), spill.copy()
    before = _law_fields(DELTA, ti, tj, h0[H_SW])
    ti2, tj2 = fold_roll(h, spill, ti, tj, DELTA, R_I, R_J, roll)
    assert tj2 - ti2 == pytest.approx(math.copysign(roll, bend), abs=1e-14)
    assert R_I * ti2 + R_J * tj2 == pytest.approx(R_I * ti + R_J * tj, abs=1e-16)
    # the reference angles moved by what was folded
    assert h[H_ALPHA_I0] - h0[H_ALPHA_I0] == pytest.approx(ti - ti2, abs=1e-15)
    assert h[H_ALPHA_J0] - h0[H_ALPHA_J0] == pytest.approx(tj - tj2, abs=1e-15)
    s = h0[H_III] - h[H_III]
    lost = math.sin(tj) - math.sin(ti) - (math.sin(tj2) - math.sin(ti2))
    assert s == pytest.approx(R_STAR * lost)

    def labels(h: np.ndarray, spill: np.ndarray) -> np.ndarray:
        return np.concatenate([h[H_III : H_III + 2], spill[S_III : S_III + 4], spill[S_C0:][:4]])

    np.testing.assert_allclose(labels(h0, spill0) - labels(h, spill), s, rtol=0, atol=1e-16)
    after = _law_fields(DELTA, ti2, tj2, h[H_SW])
    x = np.linspace(-0.04, 0.04, 81)
    un0, us0 = _at(before, x + s)
    un1, us1 = _at(after, x)

    # u_n moves as a whole by what the overshoot of rolling changed the law's vertex height
    # A0 - A1^2 / (4 A2) (the O(delta theta^2) of r' and the O(r theta^4)): a tooth of the
    # saw that holds the vertex height at the bound's
    def vertex(c: tuple[float, ...]) -> float:
        return c[0] - c[1] ** 2 / (4 * c[2])

    tooth = vertex(after) - vertex(before)
    assert abs(tooth) < 2e-3 * DELTA
    np.testing.assert_allclose(un1 - un0, tooth, rtol=0, atol=1e-15)
    assert after[1] == pytest.approx(before[1] + 2 * s * before[2], abs=1e-15)
    assert after[2] == before[2]
    assert after[3] == pytest.approx(before[3] + s * before[4], abs=1e-16)
    # the shear slope cos theta_j - cos theta_i is the one term not kept (second order)
    np.testing.assert_allclose(us1, us0, rtol=0, atol=abs(after[4] - before[4]) * 0.05 + 1e-16)
    prev0 = tuple(h0[H_A0P : H_A0P + 5])  # u(t - dt) as the law saw it, offset taken
    prev1 = tuple(h[H_A0P : H_A0P + 5])
    d0 = np.subtract(_at(before, x + s), _at(prev0, x + s))
    d1 = np.subtract(_at(after, x), _at(prev1, x))
    np.testing.assert_allclose(d1, d0, rtol=0, atol=1e-15)


def test_fold_due_reads_the_rolling_without_the_line_of_centres() -> None:
    """FOLD_ROLL from |(alpha_j - alpha_j0) - (alpha_i - alpha_i0)| alone; with both bounds
    off nothing folds, and the common bound still decides FOLD_COMMON."""
    h = np.zeros(N_HIST)
    h[H_FLAGS] = FLAG_ACTIVE
    h[8] = 1.0  # H_N0X: the anchor axis +x
    d = R_I + R_J - DELTA
    inf = math.inf
    assert fold_due(h, 0.2, -0.11, R_I, R_J, d, 0.0, (inf, inf)) == 0
    assert fold_due(h, 0.2, -0.11, R_I, R_J, d, 0.0, (inf, 0.3)) == FOLD_ROLL
    assert fold_due(h, 0.2, -0.09, R_I, R_J, d, 0.0, (inf, 0.3)) == 0
    assert fold_due(h, 0.2, -0.11, R_I, R_J, d, 0.0, (0.01, 0.3)) == FOLD_ROLL  # mean 0.002
    assert fold_due(h, 0.25, -0.11, R_I, R_J, d, 0.0, (0.01, 0.3)) == FOLD_ROLL | FOLD_COMMON
    assert fold_due(h, 0.25, 0.0, R_I, R_J, d, 0.0, (0.01, inf)) == FOLD_COMMON


def rolled_pair(roll: float, cohesion: float, total: float = 3.0) -> tuple[np.ndarray, ...]:
    """Two frictionless discs held at overlap DELTA and rolled like gears by 2e-3 rad of
    theta_j - theta_i a step, up to ``total`` [rad], undamped: (rolling [rad], F_n [dyn],
    M [dyn cm], b [cm], status) of every step."""
    kn = 1.0e7
    sim = Simulation(
        x=np.array([[0.0, 0.0], [R_I + R_J - DELTA, 0.0]]),
        radius=np.array([R_I, R_J]),
        density=np.full(2, 2.5),
        species=np.zeros(2, np.int64),
        pp=param_table(kn=kn, ks=0.25 * kn, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=cohesion),
        pw=np.zeros((1, 0, N_PARAMS)),
        dt=1e-6,
        anchor_roll=roll,
    )
    out = []
    for g in np.arange(round(total / 2e-3) + 1) * 2e-3:
        sim.alpha[:] = -R_J / (R_I + R_J) * g, R_I / (R_I + R_J) * g
        sim.x[:] = [[0.0, 0.0], [R_I + R_J - DELTA, 0.0]]
        sim.v[:] = 0.0
        sim.omega[:] = 0.0
        bad = sim.advance(1)
        res = sim.pairs.res[0]
        out.append((g, res[R_FN], res[R_M], res[R_B], bad))
    return tuple(np.array(col) for col in zip(*out, strict=True))


def test_the_paper_law_loses_the_overlap_as_the_discs_roll() -> None:
    """Off, c = 0: with delta held, F_n falls to under 5 % of its start by 1.2 rad of
    rolling, its lever arm |M / F_n| = r* (sin theta_j - sin theta_i) passing twice the
    contact's half-width; the record then empties and starts again at theta = 0."""
    g, fn, m, b, st = rolled_pair(math.inf, 0.0)
    assert not st.any()
    late = (g > 1.1) & (g < 1.3)
    assert fn[late].min() < 0.05 * fn[0]
    held = (g < 1.3) & (fn > 0.01 * fn[0])
    assert np.abs(m[held] / fn[held]).max() > 2 * b[0] / 2
    assert fn[(g > 1.3) & (g < 1.6)].max() > 0.9 * fn[0]  # started again


@pytest.mark.parametrize(("roll", "cohesion"), [(0.3, 0.0), (0.3, 1e5), (0.6, 0.0)])
def test_with_the_roll_bound_the_moment_saturates(roll: float, cohesion: float) -> None:
    """On: the paper's law's bits until the rolling passes the bound; beyond, the discs roll
    on with F_n and M held (the rolling resistance saturates) and no guard over 3 rad. Without
    cohesion M / F_n is r* (sin theta_j - sin theta_i) at the bound exactly, as in the
    paper's law for region I."""
    g, fn, m, _, st = rolled_pair(roll, cohesion)
    off = rolled_pair(math.inf, cohesion, total=roll)
    assert not st.any()
    before = g < roll
    np.testing.assert_array_equal(m[before], off[2][before[: len(off[2])]])
    late = g > roll + 0.3  # bonded: region III grows at the leading edge for a while
    np.testing.assert_allclose(m[late], m[-1], rtol=0.01)
    np.testing.assert_allclose(fn[late], fn[-1], rtol=0.03)
    if cohesion == 0.0:
        late = g > roll + 0.01
        th_i, th_j = -R_J / (R_I + R_J) * roll, R_I / (R_I + R_J) * roll
        arm = R_STAR * (math.sin(th_j) - math.sin(th_i))
        np.testing.assert_allclose(m[late] / fn[late], arm, rtol=1e-3)
        np.testing.assert_allclose(fn[late], fn[0], rtol=0.02)


def test_lanes_give_the_scalar_rows_bits_with_the_roll_bound() -> None:
    """Rows that roll past the bound this step go to the scalar row; rows folded earlier
    are served by the lanes; the same bits either way."""
    sim = heap(5, 2)
    sim.anchor_roll = 0.01
    sim.advance(40)
    p = sim.pairs
    active = active_rows(p.hist)
    h = p.hist[active]
    turned_i = sim.alpha[p.a[active]] - h[:, H_ALPHA_I0]
    rolled = (sim.alpha[p.b[active]] - h[:, H_ALPHA_J0]) - turned_i
    assert np.count_nonzero(np.abs(rolled) > sim.anchor_roll) > 0  # some fold in this step
    lane_rows, scalar, served = both(sim)
    assert served > 0.3 * len(active)
    assert_same_bits(lane_rows, scalar)
