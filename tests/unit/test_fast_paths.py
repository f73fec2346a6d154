"""The speed paths of the contact rows, each against the slow form it replaces.

* ``sin_one_minus_cos``: the Taylor series for |theta| <= SERIES_MAX against 60-digit decimal
  values, and continuous across the switch to libm;
* ``axis_turn``: the asin series for turns with |sin| <= 3/100 against the 60-digit decimal
  angle between the two axes, libm's atan2 beyond, and the re-anchored rotation of a contact
  axis through several whole turns;
* ``borrow``: views that share memory, leave non-array members alone and leak nothing;
* the short rows: a contact's history in 16 floats, with a region of several intervals (and
  Type 3's C0) in the spill row, through rebuilds, the row kernels and the bonding instant.
"""

from __future__ import annotations

import math
import sys
from decimal import Decimal, getcontext

import numba
import numpy as np
import pytest
from numba.core.runtime import _nrt_python as _nrt
from numba.core.runtime import rtsys

from cem_core.contact.pair import AXIS_SERIES_MAX, SERIES_MAX, axis_turn, sin_one_minus_cos
from cem_core.jit import borrow, kernel
from tests.params import param_table

getcontext().prec = 60
ULP = 2.0**-52


def _series(t: Decimal, first: Decimal, ratio) -> Decimal:
    total, term, k = Decimal(0), first, 1
    while abs(term) > Decimal(10) ** -70 * (abs(total) + Decimal(10) ** -300):
        total += term
        term = ratio(term, k)
        k += 1
    return total


def dec_sin(theta: float) -> Decimal:
    t = Decimal(theta)
    return _series(t, t, lambda term, k: -term * t * t / ((2 * k) * (2 * k + 1)))


def dec_omc(theta: float) -> Decimal:
    t = Decimal(theta)
    return _series(t, t * t / 2, lambda term, k: -term * t * t / ((2 * k + 1) * (2 * k + 2)))


def dec_atan(t: Decimal) -> Decimal:
    """atan(t) for |t| <= 3/100 (alternating series)."""
    return _series(t, t, lambda term, k: -term * t * t * (2 * k - 1) / (2 * k + 1))


@kernel
def _sin_omc(theta):
    return sin_one_minus_cos(theta)


@kernel
def _turn(n0x, n0y, ex, ey):
    return axis_turn(n0x, n0y, ex, ey)


def _rel(a: float, exact: Decimal) -> float:
    return float(abs((Decimal(a) - exact) / exact))


THETAS = [1e-12, 3e-9, 1e-6, 2.5e-4, 0.01, 0.05, 0.1, 0.15, 0.2, 0.2499, SERIES_MAX]


@pytest.mark.parametrize("theta", THETAS + [-t for t in THETAS])
def test_series_matches_the_decimal_values_to_round_off(theta: float) -> None:
    s, omc = _sin_omc(theta)
    assert _rel(s, dec_sin(theta)) <= 2 * ULP
    assert _rel(omc, dec_omc(theta)) <= 2 * ULP


@pytest.mark.parametrize("theta", [0.2500001, 0.3, 1.0, 3.0, -0.5, 10.0])
def test_beyond_the_series_it_is_two_sin_squared_of_the_half_angle(theta: float) -> None:
    s, omc = _sin_omc(theta)
    assert s == math.sin(theta)
    assert omc == 2.0 * math.sin(0.5 * theta) ** 2


def test_no_step_at_the_switch() -> None:
    below = _sin_omc(SERIES_MAX)
    above = _sin_omc(math.nextafter(SERIES_MAX, 1.0))
    assert below[0] == pytest.approx(above[0], rel=4 * ULP, abs=0.0)
    assert below[1] == pytest.approx(above[1], rel=4 * ULP, abs=0.0)


def test_zero_angle_is_exact() -> None:
    assert _sin_omc(0.0) == (0.0, 0.0)
    assert _turn(1.0, 0.0, 1.0, 0.0) == (0.0, False)


def _unit(angle: float) -> tuple[float, float]:
    return math.cos(angle), math.sin(angle)


def dec_angle(n0: tuple[float, float], e: tuple[float, float]) -> Decimal:
    """The angle from n0 to e, from their float components in 60 digits (atan series)."""
    a = [Decimal(v) for v in n0 + e]
    y = a[0] * a[3] - a[1] * a[2]
    x = a[0] * a[2] + a[1] * a[3]
    return dec_atan(y / x)


@pytest.mark.parametrize("turn", [1e-15, -3e-9, 1e-5, 0.004, -0.0099, 0.02, -0.0299])
@pytest.mark.parametrize("start", [0.0, 0.7, -2.0, 3.1])
def test_asin_series_matches_the_decimal_angle(turn: float, start: float) -> None:
    n0, e = _unit(start), _unit(start + turn)
    got, far = _turn(*n0, *e)
    assert not far
    exact = dec_angle(n0, e)
    # the series assumes |n0| = |e| = 1: their float norms add about an ulp each; and the
    # cross product y rounds its two products, an absolute error of up to an ulp of each
    rounding_y = ULP * (abs(n0[0] * e[1]) + abs(n0[1] * e[0]))
    assert float(abs(Decimal(got) - exact)) <= 4 * ULP * abs(turn) + rounding_y


@pytest.mark.parametrize("turn", [0.0301, 0.5, 1.5, 2.9, -0.3, -3.0])
def test_beyond_the_series_it_is_atan2_and_asks_for_a_new_anchor(turn: float) -> None:
    n0, e = _unit(0.4), _unit(0.4 + turn)
    got, far = _turn(*n0, *e)
    y = n0[0] * e[1] - n0[1] * e[0]
    x = n0[0] * e[0] + n0[1] * e[1]
    assert far and got == math.atan2(y, x)
    assert abs(y) > AXIS_SERIES_MAX or x <= 0.0


def test_no_step_at_the_series_switch() -> None:
    n0 = _unit(0.0)
    below = _turn(*n0, math.sqrt(1 - AXIS_SERIES_MAX**2), AXIS_SERIES_MAX)
    above = _turn(*n0, math.sqrt(1 - AXIS_SERIES_MAX**2), math.nextafter(AXIS_SERIES_MAX, 1.0))
    assert not below[1] and above[1]
    assert below[0] == pytest.approx(above[0], rel=4 * ULP, abs=0.0)


def test_a_contact_axis_keeps_its_unwrapped_rotation_through_three_whole_turns() -> None:
    """Disc j rolls round disc i without slip for three turns (6 pi rad, 0.003 rad a step):
    the contact re-anchors every few steps, and its relative rotations theta_i, theta_j, which
    the co-rotation keeps at zero, must stay at round-off. A lost or doubled 2 pi would show as
    a rotation of 2 pi and raise the rotation limit."""
    from cem_core.contact import layout as lay
    from cem_core.dynamics.system import Simulation

    r = np.array([0.5, 0.5])
    dist = 0.999
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.5, cohesion=1e5)
    sim = Simulation(x=np.array([[0.0, 0.0], [dist, 0.0]]), v=np.zeros((2, 2)),
                     omega=np.zeros(2), radius=r, density=np.array([2.5, 2.5]),
                     species=np.array([0, 0]), pp=pp, pw=np.zeros((1, 0, lay.N_PARAMS)),
                     dt=1e-6)  # fmt: skip
    step = 0.003
    n_steps = round(6 * math.pi / step)
    anchors = set()
    for k in range(1, n_steps + 1):
        angle = k * step
        sim.x[0] = 0.0
        sim.x[1] = (dist * math.cos(angle), dist * math.sin(angle))
        sim.v[:] = 0.0
        sim.omega[:] = 0.0
        sim.alpha[:] = angle  # both discs turn with the axis: no relative rotation
        assert sim.advance(1) == 0, f"status bits raised at step {k}"
        h = sim.pairs.hist[0]
        anchors.add(float(h[lay.H_PHI]))
        res = sim.pairs.res[0]
        assert abs(res[lay.R_FS]) <= 1e-9 * abs(res[lay.R_FN])
        assert abs(res[lay.R_M]) <= 1e-9 * abs(res[lay.R_FN]) * r[0]
    h = sim.pairs.hist[0]
    e = (math.cos(n_steps * step), math.sin(n_steps * step))
    turn, _ = _turn(h[lay.H_N0X], h[lay.H_N0Y], *e)
    # phi - phi0: from the axis at the first step (the contact starts there) to the last
    assert h[lay.H_PHI] + turn == pytest.approx((n_steps - 1) * step, abs=1e-9)
    # it re-anchored all the way round: once the turn from its anchor passes AXIS_SERIES_MAX
    assert len(anchors) > 0.9 * 6 * math.pi / (AXIS_SERIES_MAX + step)


@kernel
def _borrowed_fill(pack, value):
    (a, (b, scale, n)) = borrow(pack)
    for k in range(a.shape[0]):
        a[k] = value
    for k in range(b.shape[0]):
        b[k, 0] = scale * n
    return a.sum() + b[:, 0].sum()


def test_borrowed_views_share_memory_and_pass_scalars_through() -> None:
    a = np.zeros(5)
    b = np.zeros((3, 2))
    total = _borrowed_fill((a, (b, 2.5, 4)), 1.5)
    assert np.all(a == 1.5) and np.all(b[:, 0] == 10.0) and np.all(b[:, 1] == 0.0)
    assert total == 5 * 1.5 + 3 * 10.0


def test_borrow_leaks_nothing() -> None:
    a = np.zeros(1000)
    b = np.zeros((10, 2))
    _borrowed_fill((a, (b, 1.0, 1)), 0.0)
    _nrt.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats()
        for _ in range(200):
            _borrowed_fill((a, (b, 1.0, 1)), 0.0)
        after = rtsys.get_allocation_stats()
    finally:
        _nrt.memsys_disable_stats()
    assert after.alloc - before.alloc == after.free - before.free
    assert after.mi_alloc - before.mi_alloc == after.mi_free - before.mi_free
    assert sys.getrefcount(a) == 2  # our name and getrefcount's argument: nothing kept


def _pairs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pi = rng.integers(0, n - 1, 4 * n)
    pj = np.minimum(pi + rng.integers(1, 30, 4 * n), n - 1)
    keys = np.unique(pi * n + pj)
    return keys // n, keys % n


@pytest.mark.parametrize("seed", [0, 1])
def test_force_gather_equals_the_row_order_scatter_on_one_or_two_threads(seed: int) -> None:
    """The per-element gather adds each element's rows in row order: bit for bit the sums of
    a serial scatter in row order, with one thread or two; idle rows (b = 0, whose forces the
    row kernel zeroes) add nothing."""
    from cem_core.contact import layout as lay
    from cem_core.dynamics.scatter import gather_pairs_parallel
    from cem_core.dynamics.tables import element_rows

    n = 400
    pi, pj = _pairs(n, seed)
    rng = np.random.default_rng(seed + 10)
    idle = rng.random(len(pi)) < 0.2
    fc = rng.normal(size=(len(pi), lay.N_FC))
    fc[idle] = 0.0
    F_ref, T_ref = np.zeros((n, 2)), np.zeros(n)
    for k in range(len(pi)):
        if idle[k]:
            continue
        F_ref[pi[k]] += fc[k, :2]
        F_ref[pj[k]] -= fc[k, :2]
        T_ref[pi[k]] += fc[k, lay.C_TI]
        T_ref[pj[k]] += fc[k, lay.C_TJ]
    start, entries = element_rows(pi, pj, n)
    before = numba.get_num_threads()
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            for cuts in ([0, n], [0, 137, n], [0, 0, 256, n], [0, 256, n, n]):  # empty tasks
                F, T = np.full((n, 2), np.nan), np.full(n, np.nan)
                gather_pairs_parallel(start, entries, fc, F, T, np.array(cuts, np.int64))
                assert np.array_equal(F, F_ref) and np.array_equal(T, T_ref)
    finally:
        numba.set_num_threads(before)


def test_kick_drift_serial_and_parallel_agree_bit_for_bit() -> None:
    """The same bits on one thread and in tasks on several, the domains' energy sums
    included, and each domain's sums are its elements' energies added in element order."""
    from cem_core.dynamics.domains import DOMAIN
    from cem_core.dynamics.integrate import kick_drift_parallel, kick_drift_serial

    n = 2 * DOMAIN + 100  # three domains, the last one short

    def step(cuts: list[int] | None):
        rng = np.random.default_rng(3)
        x, v = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
        alpha, omega = rng.normal(size=n), rng.normal(size=n)
        mass, inertia = rng.random(n) + 0.5, rng.random(n) + 0.5
        F, T = rng.normal(size=(n, 2)), rng.normal(size=n)
        mask = np.where(rng.random(n) < 0.1, 1 | 4 | 8, 0).astype(np.int64)
        vel = rng.normal(size=(n, 3))
        e_el, e_part = np.zeros((n, 4)), np.full((3, 8), np.nan)
        x_ref = x.copy()
        args = (
            (x, v, alpha, omega, x_ref), (mass, inertia), np.array([0.0, -980.0]), 1e-3,
            (mask, vel), F, T, e_el, e_part, 1e-6,
        )  # fmt: skip
        if cuts is None:
            counts = kick_drift_serial(*args)
        else:
            counts = kick_drift_parallel(*args, np.array(cuts, np.int64))
        return (x, v, alpha, omega, e_el, e_part[:, :4]), counts

    a, ca = step(None)
    assert ca[0] > 0
    # a task may be empty, the last one starting inside the last domain too
    for cuts in ([0, n], [0, DOMAIN, n], [0, 2 * DOMAIN, 2 * DOMAIN, n], [0, DOMAIN, n, n]):
        b, cb = step(cuts)
        assert ca == cb
        for p, q in zip(a, b, strict=True):
            assert np.array_equal(p, q)
    e_el, e_part = a[4], a[5]
    for c in range(3):
        want = np.zeros(4)
        for i in range(c * DOMAIN, min(len(e_el), (c + 1) * DOMAIN)):
            want += e_el[i]  # in element order, as the domain adds them
        assert np.array_equal(e_part[c], want)


def test_kick_drift_applies_each_constraint_bit() -> None:
    """A fixed component stops, whatever cons_vel holds there, unless PRESCRIBED gives it
    cons_vel; free components keep their kick. The constraint's work is m (v_c - v)(v0 + v_c)/2
    per fixed component (the inertia for the rotation), and exactly 0 for a free element."""
    from cem_core.dynamics.integrate import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED, kick_drift_serial

    every = FIX_X | FIX_Y | FIX_ROT
    masks = np.array([0, FIX_X, FIX_Y | FIX_ROT, every | PRESCRIBED, FIX_ROT | PRESCRIBED])
    n = len(masks)
    v0, w0 = np.tile([1.0, -2.0], (n, 1)), np.full(n, 3.0)
    mass, inertia = np.full(n, 2.0), np.full(n, 0.5)
    F, T, dt = np.full((n, 2), 4.0), np.full(n, 1.0), 0.1
    vel = np.tile([7.0, 8.0, 9.0], (n, 1))  # on every row: read only where PRESCRIBED is set
    x, v, alpha, omega, e_el = np.zeros((n, 2)), v0.copy(), np.zeros(n), w0.copy(), np.zeros((n, 4))
    kick_drift_serial(
        (x, v, alpha, omega, x.copy()), (mass, inertia), np.zeros(2), dt, (masks, vel), F, T,
        e_el, np.zeros((1, 8)), 1.0,
    )  # fmt: skip
    vk, wk = v0 + dt * (F / mass[:, None]), w0 + dt * T / inertia  # the free kick
    want_v = np.array([vk[0], [0.0, vk[1, 1]], [vk[2, 0], 0.0], [7.0, 8.0], vk[4]])
    want_w = np.array([wk[0], wk[1], 0.0, 9.0, 9.0])
    np.testing.assert_allclose(v, want_v, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(omega, want_w, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(x, dt * want_v, rtol=1e-15, atol=0.0)
    fixed = (masks[:, None] & np.array([FIX_X, FIX_Y])) != 0
    work = (mass[:, None] * (want_v - vk) * 0.5 * (v0 + want_v) * fixed).sum(axis=1)
    work += inertia * (want_w - wk) * 0.5 * (w0 + want_w) * ((masks & FIX_ROT) != 0)
    np.testing.assert_allclose(e_el[:, 3], work, rtol=1e-12, atol=0.0)
    assert e_el[0, 3] == 0.0 and not np.signbit(e_el[0, 3])


def test_a_strided_prescribed_velocity_runs_as_its_contiguous_copy() -> None:
    """Kick-drift reads (N, k) arrays through flat views: a Simulation given a strided
    cons_vel (a view into a wider array) must step exactly as with a contiguous copy."""
    from cem_core.contact import layout as lay
    from cem_core.dynamics.system import Simulation

    n = 4
    wide = np.zeros((n, 6))
    wide[:, 0] = 1.5  # vx prescribed on element 0's fixed components below
    wide[:, 2] = -0.5
    wide[:, 4] = 3.0
    strided = wide[:, ::2]
    assert not strided.flags.c_contiguous

    def run(cons_vel: np.ndarray) -> np.ndarray:
        sim = Simulation(
            x=np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]),
            radius=np.full(n, 0.1),
            density=np.full(n, 2.5),
            species=np.zeros(n, np.int64),
            pp=param_table(kn=1e7, ks=0.25e7, zeta_n=0.5, zeta_s=0.5, mu=0.0, cohesion=0.0),
            pw=np.zeros((1, 0, lay.N_PARAMS)),
            dt=1e-5,
            cons_mask=np.array([1 | 2 | 4 | 8, 0, 0, 0]),
            cons_vel=cons_vel,
        )
        assert sim.advance(20) == 0
        return np.concatenate((sim.x.ravel(), sim.v.ravel(), sim.omega))

    moved = run(strided)
    assert moved[0] == pytest.approx(20 * 1e-5 * 1.5)  # element 0 follows its prescribed vx
    assert np.array_equal(moved, run(np.ascontiguousarray(strided)))


def test_contact_rows_start_on_cache_lines() -> None:
    """History, spill and result rows are whole cache lines (16, 32 and 16 floats) and start
    on 64-byte boundaries, after a rebuild as at creation; new rows are zero, kept rows
    carried, and with them a region of several intervals (the spill row only where it is
    in use; a spill row not in use is not written)."""
    from cem_core.contact import layout as lay
    from cem_core.dynamics.tables import ContactTable

    keys = np.array([3, 7, 12, 40], np.int64)
    t = ContactTable.from_keys(keys, 10)
    t.hist[:] = np.arange(t.hist.size).reshape(t.hist.shape)
    t.spill[:] = np.arange(t.spill.size).reshape(t.spill.shape) + 0.5
    t.hist[:, lay.H_FLAGS] = lay.FLAG_ACTIVE
    region = np.array([[-0.2, -0.1], [0.0, 0.1], [0.15, 0.3]])
    t.set_region(2, region)
    t.hist[1, lay.H_NIII] = 1.0  # key 7: a one-interval region and no C0 need no spill row
    u = t.rebuilt(np.array([5, 12], np.int64))
    widths = {"hist": lay.N_HIST, "spill": lay.N_SPILL, "res": lay.N_RES}
    for table in (t, u):
        for name, width in widths.items():
            arr = getattr(table, name)
            assert arr.shape[1] == width and (width * 8) % 64 == 0
            assert arr.ctypes.data % 64 == 0 and arr.flags.c_contiguous
    assert u.keys.tolist() == [3, 7, 12, 40, 5]  # one domain: the active rows first
    assert u.dom_start.tolist() == [0, 5] and u.dom_split.tolist() == [4]
    assert np.array_equal(u.hist[:4], t.hist)
    assert np.array_equal(u.spill[[0, 2, 3]], t.spill[[0, 2, 3]])
    assert not u.hist[4].any() and not u.res[4].any()  # a new row: its spill row not in use
    assert np.array_equal(u.region(2), region)
    with pytest.raises(ValueError, match="1 to 8 intervals"):
        u.set_region(0, np.zeros((lay.MAX_INTERVALS + 1, 2)))
    # the same rebuild into a used store (RowStore.with_room): full of another table's rows
    spare = u.store
    expected = {name: getattr(u, name).copy() for name in widths}
    for arr in (spare.hist, spare.spill, spare.res, spare.fc):
        arr[:] = 7.0
    v = t.rebuilt(np.array([5, 12], np.int64), spare)
    assert v.store is spare and v.hist.ctypes.data == spare.hist.ctypes.data
    for name in ("hist", "res"):
        assert np.array_equal(getattr(v, name), expected[name]), name
    assert np.array_equal(v.spill[[0, 2, 3]], expected["spill"][[0, 2, 3]])
    assert np.all(v.spill[[1, 4]] == 7.0)  # not in use: left as the other table wrote them
    assert not v.fc.any()
    big = ContactTable.from_keys(np.arange(spare.capacity + 1, dtype=np.int64), 100)
    w = big.rebuilt(big.keys, spare)  # no room: a new store
    assert w.store is not spare and w.store.capacity >= len(w.keys)


def test_rebuilds_reuse_the_row_store() -> None:
    """A simulation's rebuilds alternate between two row stores once they have room, and
    give the same bits as rebuilds into new arrays."""
    from cem_core.contact.layout import FLAG_ACTIVE, H_FLAGS, N_PARAMS
    from cem_core.dynamics.system import Simulation

    side = 14
    col, row = np.meshgrid(np.arange(side), np.arange(side))
    x = np.stack([col, row], -1).reshape(-1, 2) * 0.205  # a square lattice, gaps of 0.005
    n = len(x)
    v = np.random.default_rng(4).normal(0.0, 50.0, (n, 2))
    prm = param_table(kn=1e7, ks=0.25e7, zeta_n=0.5, zeta_s=0.5, mu=0.3, cohesion=0.0)

    def sim() -> Simulation:
        return Simulation(
            x=x,
            radius=np.full(n, 0.1),
            density=np.full(n, 2.5),
            species=np.zeros(n, np.int64),
            pp=prm,
            pw=np.zeros((1, 0, N_PARAMS)),
            dt=2e-6,
            v=v,
        )

    a, b = sim(), sim()
    rebuild_b = b.rebuild

    def into_new_arrays() -> None:
        b._spare = None
        rebuild_b()

    b.rebuild = into_new_arrays  # type: ignore[method-assign]
    stores = []
    for _ in range(40):
        assert a.advance(20) == 0 and b.advance(20) == 0
        stores.append(a.pairs.store)
        if a.rebuilds > 8:
            break
    assert a.rebuilds == b.rebuilds > 8
    assert np.count_nonzero(a.pairs.hist[:, H_FLAGS]) > 0  # contacts, opening and closing
    assert len({id(s) for s in stores[-10:]}) == 2  # two stores, in turn
    for name in ("hist", "res", "fc"):
        assert np.array_equal(getattr(a.pairs, name), getattr(b.pairs, name)), name
    assert _spill_in_use(a.pairs) == _spill_in_use(b.pairs)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
    a.rebuild()  # a rebuild lists the active rows first, each group in key order
    keys, flags = a.pairs.keys, a.pairs.hist[:, H_FLAGS]
    (split,) = a.pairs.dom_split  # 196 elements: one domain
    assert a.pairs.dom_start.tolist() == [0, len(keys)]
    active = (flags.astype(np.int64) & FLAG_ACTIVE) != 0
    assert 0 < split < len(keys)
    assert np.all(np.diff(keys[:split]) > 0) and np.all(np.diff(keys[split:]) > 0)
    assert np.all(active[:split]) and not active[split:].any()


def _spill_in_use(table) -> list[tuple[int, list[float]]]:
    """The spill values that the row kernels read, per row that has any: region III's
    intervals after the first (H_NIII > 1), and with FLAG_HAS_C0 the count and intervals of
    C0 (layout)."""
    from cem_core.contact import layout as lay

    used = []
    for k, h in enumerate(table.hist):
        row = table.spill[k]
        n_iii = int(h[lay.H_NIII])
        values = list(row[lay.S_III : lay.S_III + 2 * (n_iii - 1)]) if n_iii > 1 else []
        if int(h[lay.H_FLAGS]) & lay.FLAG_HAS_C0:
            n_c0 = int(row[lay.S_NC0])
            values += [float(n_c0), *row[lay.S_C0 : lay.S_C0 + 2 * n_c0]]
        if values:
            used.append((k, values))
    return used


def test_a_spill_row_not_in_use_is_never_read() -> None:
    """A rebuild leaves the spill rows that are not in use as the store held them (carry).
    Here a second run has every such row set to NaN after each rebuild: a bonded lattice,
    shaken and spun, whose bonds are frozen as Type 3's C0 halfway, and whose new contacts
    then close without one. Every state and result bit must be the first run's, and so must
    every spill value in use."""
    from cem_core.contact import layout as lay
    from cem_core.dynamics.system import Simulation

    side = 12
    col, row = np.meshgrid(np.arange(side), np.arange(side))
    x = np.stack([col, row], -1).reshape(-1, 2) * 0.199  # overlaps of 0.001 cm: bonded
    n = len(x)
    rng = np.random.default_rng(7)
    v, omega = rng.normal(0.0, 50.0, (n, 2)), rng.normal(0.0, 500.0, n)
    prm = param_table(kn=1e7, ks=0.25e7, zeta_n=0.3, zeta_s=0.3, mu=0.3, cohesion=1e5)

    def sim() -> Simulation:
        return Simulation(x=x, radius=np.full(n, 0.1), density=np.full(n, 2.5),
                          species=np.zeros(n, np.int64), pp=prm, pw=np.zeros((1, 0, lay.N_PARAMS)),
                          dt=2e-6, v=v, omega=omega)  # fmt: skip

    def poison(table) -> int:
        flags = table.hist[:, lay.H_FLAGS].astype(np.int64)
        unused = (table.hist[:, lay.H_NIII] <= 1.0) & (flags & lay.FLAG_HAS_C0 == 0)
        table.spill[unused] = np.nan
        return int(unused.sum())

    a, b = sim(), sim()
    rebuild_b = b.rebuild
    poisoned = [poison(b.pairs)]

    def rebuild_poisoned() -> None:
        rebuild_b()
        poisoned.append(poison(b.pairs))

    b.rebuild = rebuild_poisoned  # type: ignore[method-assign]
    frozen = []
    for chunk in range(30):
        if chunk == 10:
            frozen = [a.freeze_bonds(), b.freeze_bonds()]
            a.use_c0 = b.use_c0 = True
        assert a.advance(10) == 0 and b.advance(10) == 0
    assert a.rebuilds == b.rebuilds >= 4
    assert len(poisoned) == b.rebuilds  # the first, in the constructor, and the run's
    assert frozen[0] == frozen[1] > n  # most rows read C0 from their spill rows
    assert min(poisoned) > 0.2 * len(b.pairs.a)  # and many rows did not
    for name in ("hist", "res", "fc"):
        assert np.array_equal(getattr(a.pairs, name), getattr(b.pairs, name)), name
    for name in ("x", "v", "alpha", "omega"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert _spill_in_use(a.pairs) == _spill_in_use(b.pairs)
    assert np.isnan(b.pairs.spill).any()


def _bonded_pair(c0: bool):
    """Two discs pressed together by 1e-3 cm, bonded (c = 1e12: no point fails), at rest and
    held, after their first contact step."""
    from cem_core.contact import layout as lay
    from cem_core.dynamics.system import Simulation

    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.5, cohesion=1e12)
    sim = Simulation(x=np.array([[0.0, 0.0], [0.199, 0.0]]), v=np.zeros((2, 2)),
                     omega=np.zeros(2), radius=np.array([0.1, 0.1]),
                     density=np.array([2.5, 2.5]), species=np.array([0, 0]), pp=pp,
                     pw=np.zeros((1, 0, lay.N_PARAMS)), dt=1e-7, use_c0=c0)  # fmt: skip
    assert sim.advance(1) == 0
    return sim


def _held_step(sim) -> None:
    x = sim.x.copy()
    assert sim.advance(1) == 0
    sim.x[:] = x
    sim.v[:] = 0.0
    sim.omega[:] = 0.0


def test_a_region_of_several_intervals_goes_through_the_spill_row() -> None:
    """Region III planted as region I and two disjoint tensile pieces beside it: the law must
    read all three (the pieces' width comes back as the bonded tensile width |II ∩ III|) and
    the row must store all three again (in hist and spill) for the next step."""
    from cem_core.contact import layout as lay

    sim = _bonded_pair(False)
    rows = sim.pairs
    (lo, hi), = rows.region(0)  # fmt: skip
    planted = np.array([[lo, hi], [hi + 1e-3, hi + 1.5e-3], [hi + 2e-3, hi + 2.6e-3]])
    rows.set_region(0, planted)
    for _ in range(3):
        _held_step(sim)
        res = rows.res[0]
        assert int(res[lay.R_NREG]) == 3 and int(rows.hist[0, lay.H_NIII]) == 3
        assert np.allclose(rows.region(0), planted, rtol=0.0, atol=1e-12)
        # the planted pieces are 1.1e-3 wide; region I moves by round-off on a held step
        assert res[lay.R_WT] == pytest.approx(1.1e-3, abs=1e-8)
        assert res[lay.R_WBREAK] == 0.0 and res[lay.R_WI] == pytest.approx(hi - lo, abs=1e-8)


def test_the_bonding_instant_freezes_every_interval_of_the_region() -> None:
    """Type 3: C0 := region III, all its intervals (hist and spill). With III ∩ C0 applied,
    a piece of III outside C0 carries no tension: planting a fourth piece after the freeze
    leaves the tensile width that of the three frozen ones."""
    from cem_core.contact import layout as lay

    sim = _bonded_pair(True)
    rows = sim.pairs
    (lo, hi), = rows.region(0)  # fmt: skip
    planted = np.array([[lo, hi], [hi + 1e-3, hi + 1.5e-3], [hi + 2e-3, hi + 2.6e-3]])
    rows.set_region(0, planted)
    assert sim.freeze_bonds() == 1
    assert int(rows.spill[0, lay.S_NC0]) == 3
    assert np.array_equal(rows.spill[0, lay.S_C0 : lay.S_C0 + 6], planted.ravel())
    rows.set_region(0, np.vstack([planted, [[hi + 3e-3, hi + 3.5e-3]]]))
    _held_step(sim)
    assert rows.res[0, lay.R_WT] == pytest.approx(1.1e-3, abs=1e-8)
    assert int(rows.res[0, lay.R_NREG]) == 3


@pytest.mark.parametrize("eps", [1e-6, 1e-10, 5e-11, 1e-11, 1e-15, 0.0, -1e-15, -1e-11, -1e-10])
def test_an_idle_row_starts_exactly_where_the_discs_overlap(eps: float) -> None:
    """Idle rows clearly apart skip the square root (records.APART). Just beyond touch, at,
    and just inside it, a row must start exactly when r_i + r_j - sqrt(dx^2 + dy^2) > 0 in
    float64, as it does when it takes the square root."""
    from cem_core.contact.layout import FLAG_ACTIVE, H_FLAGS, N_PARAMS, R_B
    from cem_core.dynamics.system import Simulation

    r = np.array([0.1, 0.13])
    angle = 0.3
    d = (r[0] + r[1]) * (1.0 + eps)
    x = np.array([[0.01, -0.02], [0.01 + d * math.cos(angle), -0.02 + d * math.sin(angle)]])
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=0.0)
    sim = Simulation(x=x, radius=r, density=np.full(2, 2.5), species=np.zeros(2, np.int64),
                     pp=pp, pw=np.zeros((1, 0, N_PARAMS)), dt=1e-7)  # fmt: skip
    assert len(sim.pairs.a) == 1
    dx, dy = x[1] - x[0]
    starts = (r[0] + r[1]) - math.sqrt(dx * dx + dy * dy) > 0.0
    assert sim.advance(1) == 0
    assert bool(int(sim.pairs.hist[0, H_FLAGS]) & FLAG_ACTIVE) == starts
    assert (sim.pairs.res[0, R_B] > 0.0) == starts
    if not starts:
        assert not sim.pairs.res[0].any() and not sim.pairs.fc[0].any()
