"""Per-contact work of one step: geometry -> law -> resultants -> history, for every row.

Each row of a contact table is independent, so the row loops run under ``prange``; they are
compiled twice from the same source, serial and parallel (:mod:`cem_core.jit`). Forces are
written per row into ``fc``; the serial build adds them onto the elements as it goes, in row
order, and the parallel build gathers them afterwards in the same order
(:mod:`cem_core.dynamics.scatter`). The tallies are summed per fixed block of rows, so the
serial and parallel builds give identical results bit for bit. Within a block, the
common rows go through the SIMD lanes of :mod:`cem_core.dynamics.lanes` (the same bits as
:func:`pair_row`, four rows at a time).

The kernels take the step's bundles (:mod:`cem_core.dynamics.bundles`) and read their
fields by name: ``ee`` (PairRows) or ``ew`` (WallRows), the table and its parameters;
``state`` (Kinematics); ``fixed`` (Bodies); ``walls`` (WallState); ``consts``
(StepConstants), the step's scalars and choices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cem_core.contact.law import W_REGION, WORK, store_result
from cem_core.contact.layout import (
    C_FX,
    C_FY,
    C_TI,
    C_TJ,
    FLAG_ACTIVE,
    FLAG_IDLE,
    FLAG_SLIPPING,
    H_A0P,
    H_ALPHA_I0,
    H_ALPHA_J0,
    H_BPREV,
    H_FLAGS,
    H_III,
    H_N0X,
    H_N0Y,
    H_NIII,
    H_PHI,
    H_SW,
    P_KN,
    P_ZETA_N,
    R_B,
    R_DISS,
    R_FN,
    R_FS,
    R_M,
    R_MS,
    R_NREG,
    R_OLD,
    R_ONSET,
    R_REGION,
    R_SLIP,
    R_STATUS,
    R_TENSION,
    R_U,
    R_WBREAK,
    R_WSLIP,
    R_WT,
    S_III,
    VARIANT_CONSISTENT,
)
from cem_core.contact.pair import (
    axis_turn,
    limit_status,
    pair_coefficients,
    resultants,
    wall_coefficients,
)
from cem_core.dynamics.lanes import (
    BONDED,
    L_BPREV,
    L_CUR,
    L_FX,
    L_FY,
    L_HI,
    L_LO,
    L_MM,
    L_NREG,
    L_OK,
    L_OLD,
    L_PRM,
    L_ROW,
    L_STATUS,
    L_SUMS,
    L_TI,
    L_TJ,
    L_WI,
    L_WSLIP,
    L_WT,
    LANES,
    fill_params,
    gather_lanes,
    lane,
    lane5,
    lane_window,
    lanes_apply,
    one_class,
    run_lanes,
)
from cem_core.dynamics.records import (
    APART,
    continue_overlapping,
    fold_due,
    fold_record,
    fold_wall_roll,
    pair_axis,
    rereference_empty,
    shear_offset,
    start_pair,
    start_wall,
)
from cem_core.dynamics.row_law import (
    ROW_WORK,
    W_FOLD,
    W_LANES,
    book_fold,
    booked_inputs,
    held_normal,
    refit_damping,
    regrown,
    row_law,
)
from cem_core.jit import (
    WITH_ENERGY,
    WITH_LANES,
    borrow,
    inline_kernel,
    kernel,
    parallel_kernel,
    prange,
    unsigned,
)


@inline_kernel
def _idle(res_row, fc_row):
    for q in range(res_row.shape[0]):
        res_row[q] = 0.0
    for q in range(fc_row.shape[0]):
        fc_row[q] = 0.0


@inline_kernel
def _idle_pair(h, res_row, fc_row):
    """An idle pair row: zeros in its result and force rows, written on its first idle step
    only (FLAG_IDLE). A settled heap's idle rows (a seventh of its rows) mostly stay idle from
    step to step, and rewriting their 20 zeros was most of their cost. Nothing else writes
    those rows: a rebuild carries a row's history and results together and zeroes its force
    row, and the flag goes with the first contact (:func:`.records.start_pair`)."""
    if not int(h[H_FLAGS]) & FLAG_IDLE:
        _idle(res_row, fc_row)
        h[H_FLAGS] = float(FLAG_IDLE)


@inline_kernel
def _store_history(h, spill, coef, out, reg):
    """Current u coefficients, b and region (``reg``, from the law) become the history of
    the next step: the region's first interval in ``h``, any others in ``spill``."""
    for q in range(5):
        h[H_A0P + q] = coef[q]
    if out[R_B] > 0.0:  # a separation keeps the last width: see the restart rule below
        h[H_BPREV] = out[R_B]
    n = int(out[R_NREG])
    h[H_NIII] = n
    if n == 0:  # the contact region vanished: completely separated (sec. 2.4)
        h[H_FLAGS] = 0.0
        return
    h[H_III] = reg[0]
    h[H_III + 1] = reg[1]
    for q in range(2, 2 * n):
        spill[S_III + q - 2] = reg[q]


@inline_kernel
def _lane_sums(buf, q):
    """Lane q's sums (as law.NO_SUMS; no point of a lane fails in tension), the booking's
    left at 0 without it (cem_core.jit.PARTS)."""
    f = lane5(buf, L_SUMS, q)
    if not WITH_ENERGY:
        return (f[0], f[1], f[2], f[3], f[4], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return (
        *f,
        *lane5(buf, L_SUMS + 5, q),
        lane(buf, L_SUMS + 10, q),
        lane(buf, L_SUMS + 11, q),
        lane(buf, L_SUMS + 12, q),
        0.0,
    )


@inline_kernel
def _store_lane(k, q, ee, buf):
    """Lane q's results (:mod:`cem_core.dynamics.lanes`) into row k of ``ee``, stored as the
    scalar row stores them: a new region of one interval at most, no failure."""
    hist, spill, res, fc = ee.hist, ee.spill, ee.res, ee.fc
    out = res[k]
    sums = _lane_sums(buf, q)
    if WITH_ENERGY:
        out[R_OLD] = lane(buf, L_OLD, q)
    hi = lane(buf, L_HI, q)
    n_reg = int(lane(buf, L_NREG, q))
    st = int(lane(buf, L_STATUS, q))
    w_i = lane(buf, L_WI, q)
    w_t = lane(buf, L_WT, q)
    cur = lane5(buf, L_CUR, q)
    widths = (w_i, w_t, 0.0, lane(buf, L_WSLIP, q), 0.0, n_reg, hi, st)
    store_result(out, sums, widths, _with_prev(cur, hist[k]))
    _store_history(hist[k], spill[k], cur, out, (lane(buf, L_LO, q), hi))
    fc[k, C_FX] = lane(buf, L_FX, q)
    fc[k, C_FY] = lane(buf, L_FY, q)
    fc[k, C_TI] = lane(buf, L_TI, q)
    fc[k, C_TJ] = lane(buf, L_TJ, q)


@inline_kernel
def _with_prev(cur, h):
    """(A0..B1 now, A0..B1 at t - dt): the coefficient tuple the law takes."""
    return (
        cur[0],
        cur[1],
        cur[2],
        cur[3],
        cur[4],
        h[H_A0P],
        h[H_A0P + 1],
        h[H_A0P + 2],
        h[H_A0P + 3],
        h[H_A0P + 4],
    )


@inline_kernel
def pair_row(k, ee, state, fixed, consts, work):
    """Process element-element contact row k of ``ee`` (i = ee.pi[k] < j = ee.pj[k]); work =
    this thread's scratch row (ROW_WORK floats). Returns True for an idle row (no contact,
    zeros in its result and force rows), which adds nothing to the tallies or to the forces.
    """
    pi, pj, hist, spill, res, fc, pp = ee.pi, ee.pj, ee.hist, ee.spill, ee.res, ee.fc, ee.pp
    x, alpha = state.x, state.alpha
    r, m, species = fixed.r, fixed.m, fixed.species
    dt, n_sample, variant, use_c0 = consts.dt, consts.n_sample, consts.variant, consts.use_c0
    theta_max, refit = consts.theta_max, consts.refit
    anchor = (consts.anchor, consts.roll)
    i = unsigned(pi[k])
    j = unsigned(pj[k])
    h = hist[k]
    out = res[k]
    dx = x[j, 0] - x[i, 0]
    dy = x[j, 1] - x[i, 1]
    d_sq = dx * dx + dy * dy
    R = r[i] + r[j]
    if d_sq > R * R * APART and not int(h[H_FLAGS]) & FLAG_ACTIVE:
        _idle_pair(h, out, fc[k])  # an idle row that stays apart: d > R for sure, no square root
        return True
    d = math.sqrt(d_sq)
    delta = R - d
    enx, eny = pair_axis(dx, dy, d)
    if not int(h[H_FLAGS]) & FLAG_ACTIVE:
        if not delta > 0.0:
            _idle_pair(h, out, fc[k])
            return True
        start_pair(h, i, j, dx, dy, R, delta, (enx, eny), state, r, dt)
    fold = fold_due(h, alpha[i], alpha[j], r[i], r[j], dx, dy, anchor)  # the record as found
    # phi - phi0: the rotation of the n-axis since contact start, the anchor's plus the turn
    # from the anchor direction (re-anchored here when that turn is no longer small)
    turned, far = axis_turn(h[H_N0X], h[H_N0Y], enx, eny)
    phi = h[H_PHI] + turned
    if far:
        h[H_PHI] = phi
        h[H_N0X] = enx
        h[H_N0Y] = eny
    theta_i = (alpha[i] - h[H_ALPHA_I0]) - phi
    theta_j = (alpha[j] - h[H_ALPHA_J0]) - phi
    prm = pp[species[i], species[j]]
    if fold:
        held = held_normal(h, spill[k], prm[P_KN]) if WITH_ENERGY else 0.0
        theta_i, theta_j = fold_record(
            h, spill[k], fold, theta_i, theta_j, delta, r[i], r[j], anchor
        )
        if WITH_ENERGY:
            book_fold(h, spill[k], prm[P_KN], held, out, work)
    cur, ri_p, rj_p = pair_coefficients(delta, theta_i, theta_j, r[i], r[j])
    cur = shear_offset(cur, h)
    coef = _with_prev(cur, h)
    mm = min(m[i], m[j])
    last = booked_inputs(out, refit)
    row_law(h, spill[k], coef, prm, mm, dt, n_sample, use_c0, out, work)
    if regrown(out[R_B], h[H_BPREV], prm[P_KN], prm[P_ZETA_N], mm, dt, refit):
        refit_damping(h, spill[k], coef, prm, mm, dt, n_sample, use_c0, out, work, last)
    reg = work[W_REGION:WORK]
    f_n, f_s, t_i, t_j = resultants(
        out[R_FN],
        out[R_FS],
        out[R_M],
        out[R_MS],
        theta_i,
        theta_j,
        ri_p,
        rj_p,
        r[j] / R,
        r[i] / R,
        d,
        variant,
    )
    _store_history(h, spill[k], coef, out, reg)
    if variant == VARIANT_CONSISTENT:
        mean = 0.5 * (theta_i + theta_j)
        rereference_empty(h, i, j, delta, (enx, eny), alpha, r, mean)
    fx = -f_n * enx - f_s * eny
    fy = -f_n * eny + f_s * enx
    fc[k, C_FX] = fx
    fc[k, C_FY] = fy
    fc[k, C_TI] = t_i
    fc[k, C_TJ] = t_j
    out[R_STATUS] = int(out[R_STATUS]) | limit_status(
        theta_i, theta_j, theta_max, delta, min(r[i], r[j]), fx, fy, t_i + t_j
    )
    return False


@inline_kernel
def wall_row(k, ew, state, fixed, walls, consts, work):
    """Process element-wall contact row k of ``ew`` (element ei[k], wall wi[k]); docs/MODEL.md

    A wall is the segment a + s*tangent, 0 <= s <= length (length = inf: a line, any s),
    whose unit normal N_w points to the side where elements are.
    """
    ei, wi, hist, spill, res, fc, pw = ew.ei, ew.wi, ew.hist, ew.spill, ew.res, ew.fc, ew.pw
    x, v, alpha = state.x, state.v, state.alpha
    r, m, species = fixed.r, fixed.m, fixed.species
    dt, n_sample, variant, use_c0 = consts.dt, consts.n_sample, consts.variant, consts.use_c0
    theta_max, roll, refit = consts.theta_max, consts.roll, consts.refit
    w_a, w_n, w_t, w_len = walls.a, walls.normal, walls.tangent, walls.length
    w_v, w_on = walls.velocity, walls.active
    i = ei[k]
    w = wi[k]
    h = hist[k]
    out = res[k]
    rx = x[i, 0] - w_a[w, 0]
    ry = x[i, 1] - w_a[w, 1]
    s = rx * w_t[w, 0] + ry * w_t[w, 1]
    gap = rx * w_n[w, 0] + ry * w_n[w, 1]
    delta = r[i] - gap
    # the foot may sit exactly at an end: round-off must not let the element fall through
    tol = 1e-9 * r[i]
    inside = w_on[w] != 0 and (-tol <= s <= w_len[w] + tol or w_len[w] == math.inf)
    enx, eny = -w_n[w, 0], -w_n[w, 1]
    etx, ety = -eny, enx
    if not int(h[H_FLAGS]) & FLAG_ACTIVE:
        if not (delta > 0.0 and inside):
            _idle(out, fc[k])
            return
        gap_prev = gap - dt * (
            (v[i, 0] - w_v[w, 0]) * w_n[w, 0] + (v[i, 1] - w_v[w, 1]) * w_n[w, 1]
        )
        start_wall(h, alpha[i], delta, r[i] - gap_prev, r[i])
    elif not inside:  # slid off the end of a segment, or the wall was removed
        h[H_FLAGS] = 0.0
        held = out[R_U]
        _idle(out, fc[k])
        if WITH_ENERGY:
            out[R_REGION] = held  # what the springs held leaves with the record
        return
    else:
        h[H_SW] += dt * ((w_v[w, 0] - v[i, 0]) * etx + (w_v[w, 1] - v[i, 1]) * ety)
    theta_i = alpha[i] - h[H_ALPHA_I0]
    prm = pw[species[i], w]
    if abs(theta_i) > roll:  # rolled past the anchor's roll bound (C17)
        held = held_normal(h, spill[k], prm[P_KN]) if WITH_ENERGY else 0.0
        theta_i = fold_wall_roll(h, spill[k], theta_i, delta, r[i], roll)
        if WITH_ENERGY:
            book_fold(h, spill[k], prm[P_KN], held, out, work)
    cur, ri_p = wall_coefficients(delta, theta_i, r[i], h[H_SW])
    coef = _with_prev(cur, h)
    last = booked_inputs(out, refit)
    row_law(h, spill[k], coef, prm, m[i], dt, n_sample, use_c0, out, work)
    if regrown(out[R_B], h[H_BPREV], prm[P_KN], prm[P_ZETA_N], m[i], dt, refit):
        refit_damping(h, spill[k], coef, prm, m[i], dt, n_sample, use_c0, out, work, last)
    reg = work[W_REGION:WORK]
    f_n, f_s, t_i, _ = resultants(
        out[R_FN], out[R_FS], out[R_M], out[R_MS], theta_i, 0.0, ri_p, 0.0, 1.0, 0.0, 0.0, variant
    )
    _store_history(h, spill[k], coef, out, reg)
    if variant == VARIANT_CONSISTENT:
        approach = (v[i, 0] - w_v[w, 0]) * enx + (v[i, 1] - w_v[w, 1]) * eny
        continue_overlapping(h, delta, approach)
    fx = -f_n * enx + f_s * etx
    fy = -f_n * eny + f_s * ety
    fc[k, C_FX] = fx
    fc[k, C_FY] = fy
    fc[k, C_TI] = t_i
    fc[k, C_TJ] = 0.0
    out[R_STATUS] = int(out[R_STATUS]) | limit_status(
        theta_i, 0.0, theta_max, delta, r[i], fx, fy, t_i
    )


ROW_BLOCK = 256
"""Rows per block of the pair kernels. Each block also sums its rows' tallies, and the host
adds the blocks in order, so the sums are the same for any number of threads."""


@inline_kernel
def slip_onset(h, out):
    """True on the step a contact starts to slip; keeps the flag in the history row."""
    flags = int(h[H_FLAGS])
    slipping = out[R_WSLIP] > 0.0
    onset = slipping and not flags & FLAG_SLIPPING
    if flags:
        h[H_FLAGS] = float(flags | FLAG_SLIPPING) if slipping else float(flags & ~FLAG_SLIPPING)
    return onset


N_PART = 9
"""Sums per block of pair rows (:func:`_tally_row`): U, dashpot work, contacts, bonded
contacts, broken contacts, tension failures', slip and region energies; then the folds'
energy (W_FOLD)."""


class BlockTallies(NamedTuple):
    """What each block of pair rows sums and lists (:func:`pair_block`), for the host's sum
    in block order (:func:`cem_core.dynamics.scatter.tally_pairs`); :func:`block_parts`."""

    sums: np.ndarray  # (B, N_PART) the block's sums, in N_PART's order
    status: np.ndarray  # (B,) int64, the OR of its rows' status bits
    events: np.ndarray  # (B,) int64, how many of its rows break or start to slip
    event_rows: np.ndarray  # (B, ROW_BLOCK) int64, those rows, in row order


@inline_kernel
def _tally_row(h, out, sums):
    """Add row ``out`` to sums = (U, dashpot, count, bonded, broken, tension, slip, region,
    status bits, events); keep the slip flag in ``h`` and mark the step a slip starts in
    R_ONSET. A row whose region emptied this step adds the energy that left with it."""
    u, diss, count, bonded, broken, tension, slip, region, st, n_ev = sums
    st |= int(out[R_STATUS])
    region += out[R_REGION]
    if out[R_B] == 0.0 and out[R_WBREAK] == 0.0:
        return u, diss, count, bonded, broken, tension, slip, region, st, n_ev
    u += out[R_U]
    diss += out[R_DISS]
    tension += out[R_TENSION]
    slip += out[R_SLIP]
    if out[R_B] > 0.0:
        count += 1.0
    if out[R_WT] > 0.0:
        bonded += 1.0
    onset = slip_onset(h, out)
    out[R_ONSET] = 1.0 if onset else 0.0
    if out[R_WBREAK] > 0.0:
        broken += 1.0
    if out[R_WBREAK] > 0.0 or onset:
        n_ev += 1
    return u, diss, count, bonded, broken, tension, slip, region, st, n_ev


@inline_kernel
def _add_forces(k, ee, F, T):
    """Row k's force and torques onto its two elements (F [dyn], T [dyn cm]), as the gather
    of :mod:`cem_core.dynamics.scatter` adds them: in ascending k, the same sums."""
    pi, pj, fc = ee.pi, ee.pj, ee.fc
    i = unsigned(pi[k])
    j = unsigned(pj[k])
    F[i, 0] += fc[k, C_FX]
    F[i, 1] += fc[k, C_FY]
    T[i] += fc[k, C_TI]
    F[j, 0] -= fc[k, C_FX]
    F[j, 1] -= fc[k, C_FY]
    T[j] += fc[k, C_TJ]


@kernel
def pair_block(b, ee, state, fixed, consts, work, parts, forces):
    """Pair rows of block b of ``ee`` (rows [blk_start[b], blk_start[b + 1]), at most
    ROW_BLOCK) with one scratch row ``work``, and the block's tallies in row b of ``parts``
    (BlockTallies): the rows of block b that break or start to slip this step are
    parts.event_rows[b, :parts.events[b]], in row order, so that the event log reads those
    rows alone.
    The block lists them after its rows, while they are in this thread's cache, rather than
    checking in the row loop (docs/PERFORMANCE.md).

    The rows go LANES at a time: the rows that the SIMD lanes serve (the table's window,
    :func:`~cem_core.dynamics.lanes.lane_window`) take their results from the lane law
    (gathered and computed by a call each per LANES rows, out of line), every other row
    runs :func:`pair_row`. Each row but an idle one is tallied as it is done (an idle row
    adds nothing), and with
    forces.add (RowForces) its force and torques are added to its elements there as well
    (:func:`_add_forces`; serial only: the blocks must run in order, one at a time). The
    rows are inlined here: a call per row, passing a dozen arrays, cost about a quarter of
    the row's time. A table of one pair class reads its parameter lanes from ``work`` as
    :func:`~cem_core.dynamics.lanes.fill_params` left them (:func:`_pair_rows` fills them)."""
    ee, state, fixed, consts, work, parts, forces = borrow(
        (ee, state, fixed, consts, work, parts, forces)
    )
    hist, res, pp, blk_start = ee.hist, ee.res, ee.pp, ee.blk_start
    F, T, add = forces.F, forces.T, forces.add
    event_rows = parts.event_rows
    dt, n_sample, variant, use_c0 = consts.dt, consts.n_sample, consts.variant, consts.use_c0
    theta_max, refit = consts.theta_max, consts.refit
    window = lane_window(pp)
    # Type 3 intersects region III with C0: no bonded row is one interval of III alone
    use_lanes = lanes_apply(n_sample, variant) and not (window == BONDED and use_c0)
    same_params = one_class(pp)
    buf = work[W_LANES:ROW_WORK]
    sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0)
    work[W_FOLD] = 0.0
    k_start = blk_start[b]
    k_end = blk_start[b + 1]
    for k0 in range(k_start, k_end, LANES):
        k1 = min(k0 + LANES, k_end)
        n = 0
        if WITH_LANES and use_lanes:
            n = gather_lanes(k0, k1, ee, state, fixed, consts, buf, window, same_params)
            run_lanes(buf, n, dt, theta_max, window)
        q = 0
        for k in range(k0, k1):
            row = unsigned(k)  # the row's index into the table (cem_core.jit.unsigned)
            served = False
            if q < n and int(lane(buf, L_ROW, q)) == k:
                served = lane(buf, L_OK, q) != 0.0
                # a lane whose region regrew: the scalar row refits its damping
                b_lane = lane(buf, L_WI, q) + lane(buf, L_WT, q)  # law.store_result's R_B
                kn, zeta_n = lane(buf, L_PRM, q), lane(buf, L_PRM + 2, q)
                b_prev, mm = lane(buf, L_BPREV, q), lane(buf, L_MM, q)
                served = served and not regrown(b_lane, b_prev, kn, zeta_n, mm, dt, refit)
                q += 1
            if WITH_LANES and served:
                _store_lane(row, q - 1, ee, buf)
            elif pair_row(row, ee, state, fixed, consts, work):
                continue  # an idle row (a seventh of a settled heap's): nothing to tally or add
            sums = _tally_row(hist[row], res[row], sums)
            if add:
                _add_forces(row, ee, F, T)
    if sums[9] > 0:  # list the block's event rows: the rows the tally counted as events
        q = 0
        for k in range(k_start, k_end):
            out = res[unsigned(k)]
            tallied = out[R_B] > 0.0 or out[R_WBREAK] > 0.0
            if tallied and (out[R_WBREAK] > 0.0 or out[R_ONSET] > 0.0):
                event_rows[b, q] = k
                q += 1
    part, part_st, part_ev = parts.sums, parts.status, parts.events
    part[b, 0], part[b, 1], part[b, 2], part[b, 3], part[b, 4] = sums[:5]
    part[b, 5], part[b, 6], part[b, 7] = sums[5:8]
    part[b, 8] = work[W_FOLD]
    part_st[b] = sums[8]
    part_ev[b] = sums[9]


@kernel
def wall_block(lo, hi, ew, state, fixed, walls, consts, work):
    """Element-wall rows lo <= k < hi of ``ew``, like :func:`pair_block`; their folds' energy
    is left in work[W_FOLD]."""
    ew, state, fixed, walls, consts, work = borrow((ew, state, fixed, walls, consts, work))
    work[W_FOLD] = 0.0
    for k in range(lo, hi):
        wall_row(k, ew, state, fixed, walls, consts, work)


def _pair_rows(ee, state, fixed, consts, work, parts, forces):
    """All pair rows of ``ee``, block by block (:func:`pair_block`), in tasks of whole domains:
    task t the blocks [ee.blk_bounds[t], ee.blk_bounds[t + 1]) in order, with the scratch row
    work[t] (a table of one pair class has its parameter lanes written there first, once);
    ``parts`` has a row per block (:func:`cem_core.dynamics.domains.domain_tasks`).
    ``forces`` (RowForces): with forces.add, the rows' forces are added to F and T in row
    order, which only the serial build, one task, may ask; without, the caller gathers them
    (:mod:`cem_core.dynamics.scatter`).

    The blocks borrow their arrays (:func:`cem_core.jit.borrow`); a parallel kernel must not:
    Numba's parallel lowering writes a borrowed array's prange-loop stores to a copy.
    """
    pp, blk_bounds = ee.pp, ee.blk_bounds
    if WITH_LANES and one_class(pp):  # every task's parameter lanes, once a step
        window = lane_window(pp)
        for t in range(blk_bounds.shape[0] - 1):
            fill_params(work[t, W_LANES:ROW_WORK], pp[0, 0], window)
    for t in prange(blk_bounds.shape[0] - 1):
        for b in range(blk_bounds[t], blk_bounds[t + 1]):
            pair_block(b, ee, state, fixed, consts, work[t], parts, forces)


@kernel
def block_parts(n_blocks):
    """The BlockTallies of n_blocks blocks, unwritten."""
    return BlockTallies(
        np.empty((n_blocks, N_PART)),
        np.empty(n_blocks, np.int64),
        np.empty(n_blocks, np.int64),
        np.empty((n_blocks, ROW_BLOCK), np.int64),
    )


def _wall_rows(ew, state, fixed, walls, consts, work):
    """All element-wall rows of ``ew``, blocked like :func:`_pair_rows`."""
    n = ew.ei.shape[0]
    size = (n + work.shape[0] - 1) // work.shape[0]
    for b in prange(work.shape[0]):
        wall_block(b * size, min(n, (b + 1) * size), ew, state, fixed, walls, consts, work[b])


pair_rows_serial = kernel(_pair_rows)
pair_rows_parallel = parallel_kernel(_pair_rows)
wall_rows_serial = kernel(_wall_rows)
wall_rows_parallel = parallel_kernel(_wall_rows)
