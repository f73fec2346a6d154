"""The SIMD lanes of the pair rows against the scalar row, to the bit.

:mod:`cem_core.dynamics.lanes` serves the common rows of a table's window (frictionless
cohesionless, bonded, or cohesionless with friction) four rows at a time; every row it does
not serve runs the scalar ``pair_row``. Both must give the same history, results and forces
to the bit, on rows that the lanes serve and on each kind of row they hand back (a large
rotation, an axis far from its anchor, b(t - dt) = 0, a class of another window, a first
touch, no contact; for bonded lanes: a region III of two intervals, a tensile limit within
reach, Type 3).
"""

from __future__ import annotations

import numpy as np
import pytest

from cem_core.contact.layout import (
    FLAG_ACTIVE,
    FLAG_IDLE,
    FLAG_SLIPPING,
    H_ALPHA_I0,
    H_BPREV,
    H_FLAGS,
    H_III,
    H_N0X,
    H_N0Y,
    H_NIII,
    N_PARAMS,
    P_C,
    P_MU,
    R_B,
    R_ONSET,
    R_WBREAK,
    R_WSLIP,
    R_WT,
    S_III,
    pack_params,
)
from cem_core.dynamics import contacts, lanes, row_law
from cem_core.dynamics.bundles import RowForces
from cem_core.dynamics.scatter import gather_pairs_parallel
from cem_core.dynamics.system import Simulation
from cem_core.jit import kernel
from tests.params import param_table


@kernel
def scalar_rows(ee, state, fixed, consts, work, parts):
    """Every pair row of ``ee`` through the scalar row and the block tallies, as before the
    lanes, each block's event rows listed in row order."""
    hist, res, blk_start = ee.hist, ee.res, ee.blk_start
    part, part_st, part_ev, part_rows = parts.sums, parts.status, parts.events, parts.event_rows
    for b in range(part.shape[0]):
        sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0)
        work[row_law.W_FOLD] = 0.0  # the block's folds' energy (contacts.pair_block)
        for k in range(blk_start[b], blk_start[b + 1]):
            contacts.pair_row(k, ee, state, fixed, consts, work)
            n_ev = sums[9]
            sums = contacts._tally_row(hist[k], res[k], sums)
            if sums[9] > n_ev:  # a break or the onset of slip
                part_rows[b, n_ev] = k
        part[b, 0], part[b, 1], part[b, 2], part[b, 3], part[b, 4] = sums[:5]
        part[b, 5], part[b, 6], part[b, 7] = sums[5:8]
        part[b, 8] = work[row_law.W_FOLD]
        part_st[b], part_ev[b] = sums[8], sums[9]


def active_rows(hist: np.ndarray) -> np.ndarray:
    """The rows of ``hist`` whose record is active."""
    return np.flatnonzero(hist[:, H_FLAGS].astype(np.int64) & FLAG_ACTIVE)


def heap(seed: int, species: int, parallel: bool = False) -> Simulation:
    """A compressed, shaken polydisperse patch of discs: most pairs in contact, moving and
    turning, with pair classes of different constants."""
    rng = np.random.default_rng(seed)
    side = 14
    n = side * side
    r = rng.uniform(0.09, 0.11, n)
    col, row = np.meshgrid(np.arange(side), np.arange(side))
    g = np.stack([col + 0.5 * (row % 2), row * np.sqrt(0.75)], -1).reshape(-1, 2) * 0.19
    x = g + rng.normal(0.0, 0.004, (n, 2))  # a triangular lattice: six neighbours each
    sp = rng.integers(0, species, n)
    pp = np.empty((species, species, N_PARAMS))
    for a in range(species):
        for b in range(species):
            kn = 1e7 * (1 + 0.5 * (a + b))
            pp[a, b] = pack_params(
                dict(kn=kn, ks=0.25e7, zeta_n=0.5, zeta_s=0.5, mu=0.0, cohesion=0.0)
            )
    return Simulation(
        x=x,
        radius=r,
        density=np.full(n, 2.5),
        species=sp,
        pp=pp,
        pw=np.zeros((species, 0, N_PARAMS)),
        dt=2e-6,
        v=rng.normal(0.0, 20.0, (n, 2)),
        omega=rng.normal(0.0, 200.0, n),
        parallel=parallel,
    )


def both(sim: Simulation) -> tuple[tuple, tuple, int]:
    """The rows, block tallies and element forces of one step by pair_rows_serial (lanes,
    forces added row by row) and by scalar_rows (forces gathered from its rows), from the
    same state; and how many rows the lanes served."""
    p = sim.pairs
    bundles = sim.step_arguments()
    state, fixed, consts = bundles[0], bundles[1], bundles[5]
    n = len(sim.radius)
    runs = []
    for lane_rows in (True, False):
        nb = len(p.blocks[0]) - 1
        ee = bundles[3]._replace(
            hist=p.hist.copy(),
            spill=p.spill.copy(),
            res=p.res.copy(),
            fc=p.fc.copy(),
            blk_bounds=np.array([0, nb], np.int64),  # one task
        )
        work = np.zeros((1, row_law.ROW_WORK))
        parts = contacts.BlockTallies(
            np.empty((nb, contacts.N_PART)),
            np.empty(nb, np.int64),
            np.zeros(nb, np.int64),
            np.full((nb, contacts.ROW_BLOCK), -1, np.int64),
        )
        F, T = np.zeros((n, 2)), np.zeros(n)
        if lane_rows:
            contacts.pair_rows_serial(ee, state, fixed, consts, work, parts, RowForces(F, T, True))
        else:
            scalar_rows(ee, state, fixed, consts, work[0], parts)
            gather_pairs_parallel(*p.by_element, ee.fc, F, T, np.array([0, n], np.int64))
        runs.append((ee.pi, ee.pj, ee.hist, ee.spill, ee.res, ee.fc, *parts, F, T))
    return runs[0], runs[1], len(served_rows(sim))


def served_rows(sim: Simulation) -> np.ndarray:
    """The pair rows whose step the lanes serve, from the simulation's state (left as it is)."""
    p = sim.pairs
    window = lanes.lane_window(sim.pp)
    if window == lanes.BONDED and sim.use_c0:
        return np.zeros(0, np.int64)
    state, fixed, ee, consts = (sim.step_arguments()[q] for q in (0, 1, 3, 5))
    ee = ee._replace(hist=p.hist.copy())  # the gather starts records
    buf = np.zeros(lanes.LANE_WORK)
    rows = []
    for k0 in range(0, len(p.a), lanes.LANES):
        k1 = min(k0 + lanes.LANES, len(p.a))
        n = lanes.gather_lanes(k0, k1, ee, state, fixed, consts, buf, window, False)
        lanes.run_lanes(buf, n, sim.dt, sim.theta_max, window)
        ok = buf[lanes.L_OK * lanes.LANES : lanes.L_OK * lanes.LANES + n] != 0.0
        rows.append(buf[lanes.L_ROW * lanes.LANES : lanes.L_ROW * lanes.LANES + n][ok])
    return np.concatenate(rows).astype(np.int64)


def assert_same_bits(a: tuple, b: tuple) -> None:
    names = (
        *("hist", "spill", "res", "fc"),
        *("block sums", "block status", "block events", "block event rows"),
        *("F", "T"),
    )
    for name, x, y in zip(names, a[2:], b[2:], strict=True):
        assert np.array_equal(x.view(np.int64), y.view(np.int64)), name


@pytest.mark.parametrize("species", [1, 3])
def test_lanes_give_the_scalar_rows_bits(species: int) -> None:
    sim = heap(species, species)
    sim.advance(30)
    active = len(active_rows(sim.pairs.hist))
    p = sim.pairs
    gap = np.hypot(*(sim.x[p.b] - sim.x[p.a]).T) - sim.radius[p.a] - sim.radius[p.b]
    idle = np.ones(len(p.a), bool)
    idle[active_rows(p.hist)] = False
    apart = int(np.count_nonzero(idle & (gap > 1e-9)))
    lane_rows, scalar, served = both(sim)
    assert active > 1.5 * len(sim.radius)  # a dense patch: most candidate pairs touch
    assert served > 0.8 * active  # the lanes serve most of them...
    assert apart > 0  # ...idle rows, which pair_block does not tally, are there...
    assert_same_bits(lane_rows, scalar)  # ...and change no bit
    # rotations of a tenth of a radian and more, still inside the series: served, to the bit
    h = sim.pairs.hist
    turned = active_rows(h)[::2]
    h[turned, H_ALPHA_I0] -= 0.2
    lane_rows, scalar, served_turned = both(sim)
    assert_same_bits(lane_rows, scalar)
    assert served_turned > served - 0.1 * len(turned)


def test_each_block_lists_its_event_rows_in_row_order() -> None:
    """The rows that break or start to slip, read from the results (a tallied row with
    W_BREAK > 0 or the onset mark), are the blocks' event rows, in row order, from the lanes
    as from the scalar rows; the log reads those rows alone (scatter.tally_pairs). With every
    slip flag cleared, each frictionless contact that slips (any shear) starts to slip."""
    sim = heap(1, 1)
    sim.advance(30)
    h = sim.pairs.hist
    h[:, H_FLAGS] = (h[:, H_FLAGS].astype(np.int64) & ~FLAG_SLIPPING).astype(np.float64)
    lane_rows, scalar, _ = both(sim)
    assert_same_bits(lane_rows, scalar)
    res, counts, rows = lane_rows[4], lane_rows[8], lane_rows[9]
    tallied = (res[:, R_B] > 0.0) | (res[:, R_WBREAK] > 0.0)
    event = tallied & ((res[:, R_WBREAK] > 0.0) | (res[:, R_ONSET] > 0.0))
    assert counts.sum() > len(sim.radius)  # onsets in every block
    assert np.all(counts > 0)
    listed = np.concatenate([rows[b, : counts[b]] for b in range(len(counts))])
    assert np.array_equal(listed, np.flatnonzero(event))


@pytest.mark.parametrize("friction", [0.0, 0.5])
def test_records_that_start_are_served(friction: float) -> None:
    """A record that starts this step (its pair overlaps, its record is idle) is started by
    the lanes' gather, and served when it has a width to start from: a pair whose region
    emptied while it overlaps and that keeps separating restarts with the width it had
    (docs/AMBIGUITIES.md C2). A first touch (b = 0) or a re-approach starts there too and goes
    to the scalar row. The same bits as the scalar rows, which start every record themselves."""
    sim = heap(31, 2)
    sim.pp[..., P_MU] = friction
    sim.advance(30)
    p = sim.pairs
    h = p.hist
    reset = active_rows(h)[::3]  # as the law leaves a region that emptied: idle, width kept
    assert np.all(h[reset, H_BPREV] > 0.0)
    h[reset, H_FLAGS] = 0.0
    first = reset[::4]  # ...and first touches
    h[first, H_BPREV] = 0.0
    lane_rows, scalar, _ = both(sim)
    assert_same_bits(lane_rows, scalar)
    R = sim.radius[p.a] + sim.radius[p.b]
    e = sim.x[p.b] - sim.x[p.a]
    ep = e - sim.dt * (sim.v[p.b] - sim.v[p.a])
    delta = R - np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1])  # as start_pair computes them
    delta_prev = R - np.sqrt(ep[:, 0] * ep[:, 0] + ep[:, 1] * ep[:, 1])
    keeps = (delta > 0.0) & (delta < delta_prev)  # restart_width keeps the width
    keeps[first] = False
    served = np.isin(reset, served_rows(sim))
    assert not served[~keeps[reset]].any()
    assert keeps[reset].sum() > 10
    if friction == 0.0:  # theta = 0 and the axis at its anchor: nothing to hand back
        assert served[keeps[reset]].all()
    else:  # unless its pieces do not fit the lanes' runs
        assert served[keeps[reset]].mean() > 0.5


def test_coincident_centres_start_as_in_the_scalar_row() -> None:
    """Two discs on one centre: the lanes' gather starts their record on the +X axis, as
    pair_row does, and hands the row back (d = 0 is outside the lanes): the same bits."""
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.5, zeta_s=0.5, mu=0.0, cohesion=0.0)
    sim = Simulation(x=np.zeros((2, 2)), radius=np.array([0.1, 0.12]),
                     density=np.full(2, 2.5), species=np.zeros(2, np.int64), pp=pp,
                     pw=np.zeros((1, 0, N_PARAMS)), dt=1e-7)  # fmt: skip
    lane_rows, scalar, served = both(sim)
    assert_same_bits(lane_rows, scalar)
    assert served == 0
    h = lane_rows[2]
    assert int(h[0, H_FLAGS]) & FLAG_ACTIVE and (h[0, H_N0X], h[0, H_N0Y]) == (1.0, 0.0)


def test_idle_rows_hold_zeros() -> None:
    """A pair row idle since its last step keeps the zeros it wrote then in its result and
    force rows (FLAG_IDLE) instead of writing them again: over 400 steps and rebuilds of a
    shaken patch, serial and on threads, every row flagged idle holds zeros, no active
    record carries the flag, and the two builds agree to the bit."""
    runs = []
    for parallel in (False, True):
        sim = heap(41, 1, parallel)
        idle_seen = 0
        for _ in range(20):
            assert sim.advance(20) == 0
            p = sim.pairs
            flags = p.hist[:, H_FLAGS].astype(np.int64)
            idle = (flags & FLAG_IDLE) != 0
            assert not (idle & ((flags & FLAG_ACTIVE) != 0)).any()
            assert not p.res[idle].any() and not p.fc[idle].any()
            idle_seen += int(idle.sum())
        assert sim.rebuilds > 1 and idle_seen > 0
        runs.append((sim.x.copy(), sim.pairs.hist.copy(), sim.pairs.res.copy()))
    for a, b in zip(*runs, strict=True):
        assert np.array_equal(a.view(np.int64), b.view(np.int64))


def test_rows_the_lanes_hand_back() -> None:
    """Rows outside the lanes' series or without a previous width go to the scalar row: the
    same bits, and fewer rows served. (A class with cohesion or friction turns the table to
    the bonded or frictional lanes: test_bonded_rows_the_lanes_hand_back,
    test_frictional_lanes_give_the_scalar_rows_bits.)"""
    sim = heap(7, 2)
    sim.advance(30)
    h = sim.pairs.hist
    active = active_rows(h)
    _, _, served_before = both(sim)
    pick = active[::5]
    h[pick[0::4], H_ALPHA_I0] += 0.4  # |theta_i| beyond SERIES_MAX
    turn = 0.05  # beyond AXIS_SERIES_MAX: the axis re-anchors
    n0x, n0y = h[pick[1::4], H_N0X].copy(), h[pick[1::4], H_N0Y].copy()
    h[pick[1::4], H_N0X] = np.cos(turn) * n0x - np.sin(turn) * n0y
    h[pick[1::4], H_N0Y] = np.sin(turn) * n0x + np.cos(turn) * n0y
    h[pick[2::4], H_BPREV] = 0.0  # the first step's elastic width
    lane_rows, scalar, served = both(sim)
    assert_same_bits(lane_rows, scalar)
    assert served <= served_before - len(pick[0::4]) - len(pick[1::4]) - len(pick[2::4])
    assert served > 0


def bonded_heap(seed: int, species: int, cohesion: float) -> Simulation:
    """The heap with cohesion c [dyn/cm^2] in every pair class, after 30 steps: its contact
    regions are region III of the next step."""
    sim = heap(seed, species)
    sim.pp[..., P_C] = cohesion
    sim.advance(30)
    return sim


@pytest.mark.parametrize("species", [1, 3])
def test_bonded_lanes_give_the_scalar_rows_bits(species: int) -> None:
    sim = bonded_heap(species, species, 1e6)
    active = len(active_rows(sim.pairs.hist))
    lane_rows, scalar, served = both(sim)
    assert active > 1.5 * len(sim.radius)
    assert np.count_nonzero(lane_rows[4][:, R_WT]) > 0.7 * active  # bonded: II ∩ III
    # a shaken patch: a contact closing this step has a region I wider than its III, and its
    # window goes to the scalar split (107 of the 135 rows handed back at seed 1)
    assert served > 0.6 * active
    assert_same_bits(lane_rows, scalar)


def test_bonded_rows_the_lanes_hand_back() -> None:
    """Bonded rows whose region III has two intervals or lost its one, whose tensile limit is
    within reach, or in a frictionless cohesionless class, run the scalar row: the same bits,
    and fewer rows served; with Type 3's C0 no row takes the lanes."""
    sim = bonded_heap(11, 2, 1e6)
    h, spill = sim.pairs.hist, sim.pairs.spill
    active = active_rows(h)
    _, _, served_before = both(sim)
    assert served_before > 0.6 * len(active)
    pick = active[::5]
    two = pick[0::3]  # region III cut in two: [e0, m] and [m + gap, e1]
    e0, e1 = h[two, H_III].copy(), h[two, H_III + 1].copy()
    mid = 0.5 * (e0 + e1)
    h[two, H_NIII] = 2.0
    h[two, H_III + 1] = mid
    spill[two, S_III] = mid + 0.01 * (e1 - e0)
    spill[two, S_III + 1] = e1
    h[pick[1::3], H_NIII] = 0.0  # no region III: a new contact region
    sim.pp[0, 0, P_C] = 0.0  # a cohesionless frictionless class: scalar in a bonded table
    lane_rows, scalar, served = both(sim)
    assert_same_bits(lane_rows, scalar)
    assert served < served_before - len(two) - len(pick[1::3])
    assert served > 0
    weak = bonded_heap(11, 1, 1.0)  # c = 1 dyn/cm^2: every row's limit is within reach
    lane_rows, scalar, served = both(weak)
    assert_same_bits(lane_rows, scalar)
    assert served == 0
    sim.use_c0 = True
    lane_rows, scalar, _ = both(sim)
    assert_same_bits(lane_rows, scalar)


@pytest.mark.parametrize("species", [1, 3])
def test_frictional_lanes_give_the_scalar_rows_bits(species: int) -> None:
    """Cohesionless rows with friction: region I cut at the Mohr-Coulomb lines, its pieces
    integrated in runs, in lanes; a frictionless class in a frictional table, and rows outside
    the lanes' series, run the scalar row."""
    sim = heap(20 + species, species)
    sim.pp[..., P_MU] = 0.5
    sim.advance(30)
    active = active_rows(sim.pairs.hist)
    lane_rows, scalar, served = both(sim)
    assert np.count_nonzero(lane_rows[4][:, R_WSLIP]) > 0.5 * len(active)  # slipping pieces
    assert served > 0.8 * len(active)
    assert_same_bits(lane_rows, scalar)
    sim.pairs.hist[active[::7], H_ALPHA_I0] += 0.4  # |theta_i| beyond SERIES_MAX
    lane_rows, scalar, served_turned = both(sim)
    assert_same_bits(lane_rows, scalar)
    # fewer served, by at most the rows turned (some of which the lanes handed back before)
    assert served - len(active[::7]) <= served_turned < served
    if species > 1:  # (with one class, mu = 0 everywhere turns the table frictionless)
        sim.pp[0, 0, P_MU] = 0.0
        lane_rows, scalar, served_mixed = both(sim)
        assert_same_bits(lane_rows, scalar)
        assert 0 < served_mixed < served_turned
