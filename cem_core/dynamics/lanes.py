"""The common pair rows, four rows at a time: SIMD lanes for frictionless cohesionless and
for bonded contacts.

Most rows of a step are an active contact with small rotations (the series of
:mod:`cem_core.contact.pair`), an n-axis near its anchor, b(t - dt) > 0 and one of two
windows:

* frictionless and cohesionless (c = mu = 0): region I, one piece;
* bonded (c > 0, region III one interval, no Type 3 C0): the window III - I - III of one
  elastic run, nothing near failing or slipping (:func:`cem_core.contact.law.one_elastic_run`).

For those rows the step is arithmetic without a branch that Numba cannot turn into a select,
so LLVM's loop vectorizer runs it over SIMD lanes (4 doubles with AVX2) when the rows are
laid out as columns: :func:`lane_law` and :func:`bonded_lane_law` are those loops, one body
compiled for each window. The scalar row was latency-bound, a long chain of square roots and
divisions that one row at a time cannot overlap.

A cohesionless row with friction has a third window: f_n falls to 0 at both ends of region I,
so any shear there slips, and region I is nearly always cut at the Mohr-Coulomb lines into
pieces (law._frictional, law._pieces) that are integrated in runs: slip, stick, slip.
:func:`frictional_lane_law` keeps the runs in registers. It is a body of its own that shares
with the others only the steps before region I (:func:`_lane_head`) and after the sums
(:func:`_lane_forces`, :func:`_store_lane_results`): Numba types and lowers every branch of
an inlined body, taken or not, so a window's code in the other windows' body made each of
their kernels compile it too (the cold first step went from 240 to 557 s).

A table's lanes serve one window (:func:`lane_window`): bonded when some pair class has
cohesion, else frictional when some has friction, else frictionless. Rows of the other
windows run the scalar row, as do rows that fail or hold a region of several intervals.

A block of rows goes through three passes (:func:`cem_core.dynamics.contacts.pair_block`):
``gather_lanes`` starts the records that start now and copies each candidate row's inputs
into a lane of ``buf`` (columns of LANES floats, one per field L_*), the lane law computes
every lane, and the caller stores a lane's results where its row's own checks passed (L_OK)
and runs the scalar :func:`~cem_core.dynamics.contacts.pair_row` for every other row. The
lane law composes the scalar row's own functions in the same order, so both give the same
results to the bit.

``buf`` is one flat array and field f of lane q is ``buf[f * LANES + q]`` (:func:`_slot`):
constant offsets from one base, which lets LLVM prove that the lanes do not overlap (with a
column array each it gave up: "too many memory checks").
"""

from __future__ import annotations

import math

from cem_core.contact.law import (
    NO_SUMS,
    NO_WIDTHS,
    accumulate,
    add_run,
    classify,
    coulomb_roots,
    distributed,
    elastic_run,
    normal_energy_on,
    one_elastic_run,
    one_piece,
    region_add,
    sorted4,
    tiny_piece,
)
from cem_core.contact.layout import (
    FLAG_ACTIVE,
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
    P_C,
    P_KN,
    P_KS,
    P_MU,
    P_ZETA_N,
    P_ZETA_S,
    VARIANT_PAPER,
    Column,
    offsets,
)
from cem_core.contact.pair import (
    AXIS_SERIES_MAX,
    SERIES_MAX,
    asin_series,
    limit_status,
    pair_polynomials,
    resultants,
    sin_series,
)
from cem_core.contact.roots import quadratic_roots
from cem_core.dynamics.records import fold_due, starts_now
from cem_core.jit import (
    WITH_ENERGY,
    WITH_LANES_BONDED,
    WITH_LANES_FRICTIONAL,
    WITH_LANES_FRICTIONLESS,
    borrow,
    inline_kernel,
    kernel,
    prefetch_write,
    unsigned,
)

LANES = 64
"""Rows per pass [-]: the lanes' N_FIELDS fields fill 29.2 kB, inside the L1 cache."""

FIELDS = (
    # inputs, written by gather_lanes
    Column("ROW", "the row's index in its table"),
    Column("DX", "x_j - x_i [cm]"),
    Column("DY", "y_j - y_i [cm]"),
    Column("RI", "r_i [cm]"),
    Column("RJ", "r_j [cm]"),
    Column("MM", "the smaller mass [g]"),
    Column("AI", "alpha_i - alpha_i0 [rad]"),
    Column("AJ", "alpha_j - alpha_j0 [rad]"),
    Column("N0X", "the anchor (H_N0X)"),
    Column("N0Y", "(H_N0Y)"),
    Column("PHI", "phi - phi0 at the anchor (H_PHI) [rad]"),
    Column("PREV", "u at t - dt (H_A0P..H_B1P)", 5),
    Column("BPREV", "b(t - dt) [cm]"),
    Column("PRM", "kn, ks, zeta_n, zeta_s", 4),
    Column("C", "cohesion c [dyn/cm^2] (bonded lanes)"),
    Column("E0", "region III, one interval [cm]; 0, 0 for none (cohesionless lanes)"),
    Column("E1", "its end [cm]"),
    Column("MU", "friction coefficient mu [-] (frictional lanes)"),
    Column("SOFF", "the rotation anchor's shear offset [cm] (H_SW, records.fold_rotation)"),
    # outputs, written by the lane law
    Column("CUR", "A0..B1 now", 5),
    Column("SUMS", "law.NO_SUMS but the last (no point of a lane fails in tension)", 13),
    Column("OLD", "this step's normal energy over the last step's region (R_OLD) [erg/cm]"),
    Column("FX", "force on i, x [dyn]"),
    Column("FY", "y [dyn]"),
    Column("TI", "torque on i [dyn cm]"),
    Column("TJ", "torque on j [dyn cm]"),
    Column("WI", "|I| [cm]"),
    Column("WT", "|II ∩ III| [cm]"),
    Column("WSLIP", "the capped width [cm]"),
    Column("NREG", "intervals in the new region: 0 or 1"),
    Column("LO", "the new region's start [cm]"),
    Column("HI", "its end [cm]"),
    Column("STATUS", "status bits of the row"),
    Column("OK", "1 where the lane's result is the row's, 0 where the scalar row must run"),
)
"""The fields of a lane, in ``buf`` order (field f of lane q is ``buf[f * LANES + q]``)."""
_AT = offsets(FIELDS)
L_ROW, L_DX, L_DY, L_RI, L_RJ, L_MM = (_AT[n] for n in ("ROW", "DX", "DY", "RI", "RJ", "MM"))
L_AI, L_AJ, L_N0X, L_N0Y, L_PHI = (_AT[n] for n in ("AI", "AJ", "N0X", "N0Y", "PHI"))
L_PREV, L_BPREV, L_PRM = _AT["PREV"], _AT["BPREV"], _AT["PRM"]
L_C, L_E0, L_E1, L_MU, L_SOFF = (_AT[n] for n in ("C", "E0", "E1", "MU", "SOFF"))
L_CUR, L_SUMS, L_OLD = _AT["CUR"], _AT["SUMS"], _AT["OLD"]
L_FX, L_FY, L_TI, L_TJ = (_AT[n] for n in ("FX", "FY", "TI", "TJ"))
L_WI, L_WT, L_WSLIP, L_NREG = (_AT[n] for n in ("WI", "WT", "WSLIP", "NREG"))
L_LO, L_HI, L_STATUS, L_OK = (_AT[n] for n in ("LO", "HI", "STATUS", "OK"))
N_FIELDS = sum(f.width for f in FIELDS)
LANE_WORK = N_FIELDS * LANES
"""Floats in a lanes buffer."""


@inline_kernel
def lanes_apply(n_sample, variant):
    """True when the lanes can serve a table's rows: exact integration, the paper's law."""
    return n_sample == 0 and variant == VARIANT_PAPER


FRICTIONLESS, BONDED, FRICTIONAL = 0, 1, 2
"""The windows that lanes serve: a table's rows take one of them (:func:`lane_window`)."""


@inline_kernel
def lane_window(pp):
    """The window a table's lanes serve: BONDED when some pair class has cohesion, else
    FRICTIONAL when some has friction, else FRICTIONLESS. Rows of the other classes run the
    scalar row."""
    window = FRICTIONLESS
    for a in range(pp.shape[0]):
        for b in range(pp.shape[1]):
            if pp[a, b, P_C] != 0.0:
                return BONDED
            if pp[a, b, P_MU] != 0.0:
                window = FRICTIONAL
    return window


@inline_kernel
def _served(h, prm, window):
    """True for an active row that the lanes try: one of its table's window (bonded rows with
    one III interval, cohesionless rows with friction, or frictionless cohesionless rows)."""
    if window == BONDED:
        return prm[P_C] != 0.0 and h[H_NIII] == 1.0
    if window == FRICTIONAL:
        return prm[P_C] == 0.0 and prm[P_MU] != 0.0
    return prm[P_C] == 0.0 and prm[P_MU] == 0.0


@inline_kernel
def one_class(pp):
    """True for a table of one pair class: its parameter lanes are the same in every row and
    are written once (:func:`fill_params`), not by :func:`gather_lanes` row by row."""
    return pp.shape[0] == 1 and pp.shape[1] == 1


@inline_kernel
def _put_params(buf, q, prm, window):
    """Lane q's parameter fields (L_PRM, and L_C or L_MU as the window reads them)."""
    buf[_slot(L_PRM + 0, q)] = prm[P_KN]
    buf[_slot(L_PRM + 1, q)] = prm[P_KS]
    buf[_slot(L_PRM + 2, q)] = prm[P_ZETA_N]
    buf[_slot(L_PRM + 3, q)] = prm[P_ZETA_S]
    if window == BONDED:
        buf[_slot(L_C, q)] = abs(prm[P_C])
    elif window == FRICTIONAL:
        buf[_slot(L_MU, q)] = prm[P_MU]


@inline_kernel
def fill_params(buf, prm, window):
    """The parameter fields of every lane of ``buf`` from one pair class's row ``prm``."""
    for q in range(LANES):
        _put_params(buf, q, prm, window)


@kernel  # a call per LANES rows: pair_block compiles without this code
def gather_lanes(k0, k1, ee, state, fixed, consts, buf, window, same_params):
    """Lanes for the rows k0 <= k < k1 of ``ee`` (PairRows) that the lanes try
    (:func:`_served`); returns how many. ``state``, ``fixed`` and ``consts`` are the step's
    Kinematics, Bodies and StepConstants (:mod:`cem_core.dynamics.bundles`). A record that
    the rotation anchor folds this step (:func:`.records.fold_due`) is left to the scalar
    row. The result and force rows of all rows k0..k1 are prefetched for writing. With
    ``same_params`` (a table of one pair class, :func:`one_class`) the parameter fields are
    left as :func:`fill_params` wrote them.

    An idle record whose pair overlaps now is started here (:func:`.records.starts_now`, as
    pair_row starts it), so that the lanes serve its first step too: on a settled heap about
    1,500 of 23,000 rows per step are pairs that separate while they overlap, whose region
    empties and whose record starts again at the next step, each a slow scalar row
    otherwise. At most LANES rows: k1 - k0 <= LANES.
    """
    ee, state, fixed, consts, buf = borrow((ee, state, fixed, consts, buf))  # (cem_core.jit.borrow)
    pi, pj, hist, res, fc, pp = ee.pi, ee.pj, ee.hist, ee.res, ee.fc, ee.pp
    x, alpha = state.x, state.alpha
    r, m, species = fixed.r, fixed.m, fixed.species
    dt, anchor = consts.dt, (consts.anchor, consts.roll)
    n = 0
    for k in range(k0, k1):
        row = unsigned(k)
        # the rows that the lane store or pair_row will write: on their way while the lanes run
        prefetch_write(res[row], 0)
        prefetch_write(res[row], 8)
        prefetch_write(fc[row], 0)
        h = hist[row]
        i = unsigned(pi[row])
        j = unsigned(pj[row])
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        if not int(h[H_FLAGS]) & FLAG_ACTIVE and not starts_now(h, i, j, dx, dy, state, r, dt):
            continue
        prm = pp[0, 0] if same_params else pp[species[i], species[j]]
        if not _served(h, prm, window):
            continue
        if fold_due(h, alpha[i], alpha[j], r[i], r[j], dx, dy, anchor):  # pair_row folds it
            continue
        buf[_slot(L_ROW, n)] = k
        buf[_slot(L_DX, n)] = dx
        buf[_slot(L_DY, n)] = dy
        buf[_slot(L_RI, n)] = r[i]
        buf[_slot(L_RJ, n)] = r[j]
        buf[_slot(L_MM, n)] = min(m[i], m[j])
        buf[_slot(L_AI, n)] = alpha[i] - h[H_ALPHA_I0]
        buf[_slot(L_AJ, n)] = alpha[j] - h[H_ALPHA_J0]
        buf[_slot(L_N0X, n)] = h[H_N0X]
        buf[_slot(L_N0Y, n)] = h[H_N0Y]
        buf[_slot(L_PHI, n)] = h[H_PHI]
        for q in range(5):
            buf[_slot(L_PREV + q, n)] = h[H_A0P + q]
        buf[_slot(L_BPREV, n)] = h[H_BPREV]
        buf[_slot(L_SOFF, n)] = h[H_SW]
        if not same_params:
            _put_params(buf, n, prm, window)
        # a cohesionless row's region III is one interval or none (region I is one)
        some = h[H_NIII] > 0.0
        buf[_slot(L_E0, n)] = h[H_III] if some else 0.0
        buf[_slot(L_E1, n)] = h[H_III + 1] if some else 0.0
        n += 1
    return n


@inline_kernel
def _slot(f, q):
    """The index of field f of lane q in a lanes buffer, unsigned (:func:`cem_core.jit.unsigned`):
    the gather's lane count and the store's lane grow row by row, and a signed index cost a
    compare and a select at every access."""
    return unsigned(f * LANES + q)


@inline_kernel
def lane(buf, f, q):
    """Field f of lane q."""
    return buf[_slot(f, q)]


@inline_kernel
def lane5(buf, f, q):
    """Fields f..f+4 of lane q: a polynomial's five coefficients (L_PREV, L_CUR) or the
    first five sums."""
    return (
        lane(buf, f, q),
        lane(buf, f + 1, q),
        lane(buf, f + 2, q),
        lane(buf, f + 3, q),
        lane(buf, f + 4, q),
    )


@inline_kernel
def _lane_head(buf, q, dt):
    """Lane q up to region I, as pair_row and law.evaluate compute it: the geometry, the
    rotations, u now and at t - dt, the distributed forces and the roots of f_n.

    Returns (d, R, delta, en, checks, theta, cur, rp, coef, kn, ks, fp, eta_dt, region_i)
    with en = (enx, eny), checks = (whether the axis turn is inside its series, b(t - dt)),
    theta = (theta_i, theta_j), rp = (r_i', r_j') and region_i = (has_i, x1, x2).
    """
    dx = lane(buf, L_DX, q)
    dy = lane(buf, L_DY, q)
    r_i = lane(buf, L_RI, q)
    r_j = lane(buf, L_RJ, q)
    d = math.sqrt(dx * dx + dy * dy)
    R = r_i + r_j
    delta = R - d
    inv_d = 1.0 / d
    enx = dx * inv_d
    eny = dy * inv_d
    n0x = lane(buf, L_N0X, q)
    n0y = lane(buf, L_N0Y, q)
    y = n0x * eny - n0y * enx
    axis_ok = n0x * enx + n0y * eny > 0.0 and abs(y) <= AXIS_SERIES_MAX
    phi = lane(buf, L_PHI, q) + asin_series(y)
    theta_i = lane(buf, L_AI, q) - phi
    theta_j = lane(buf, L_AJ, q) - phi
    cur, ri_p, rj_p = pair_polynomials(delta, sin_series(theta_i), sin_series(theta_j), r_i, r_j)
    cur = (cur[0], cur[1], cur[2], cur[3] - lane(buf, L_SOFF, q), cur[4])  # records.shear_offset
    coef = cur + lane5(buf, L_PREV, q)
    kn = lane(buf, L_PRM, q)
    ks = lane(buf, L_PRM + 1, q)
    prm = (kn, ks, lane(buf, L_PRM + 2, q), lane(buf, L_PRM + 3, q), 0.0, 0.0)
    b_prev = lane(buf, L_BPREV, q)
    fp, eta_dt = distributed(coef, prm, lane(buf, L_MM, q), dt, b_prev)
    a2 = fp[2]
    root_ok, x1, x2 = quadratic_roots(fp[0], fp[1], a2)
    has_i = root_ok and a2 != 0.0
    return (
        d,
        R,
        delta,
        (enx, eny),
        (axis_ok, b_prev),
        (theta_i, theta_j),
        cur,
        (ri_p, rj_p),
        coef,
        kn,
        ks,
        fp,
        eta_dt,
        (has_i, x1, x2),
    )


@inline_kernel
def _lane_forces(buf, q, theta_max, head, sums):
    """Lane q's force on i [dyn], torques [dyn cm] and status bits from ``head``
    (:func:`_lane_head`) and its window's sums (as law.NO_SUMS), and whether the row is one
    the lanes serve as far as its geometry goes: d > 0, the axis turn and both rotations
    inside their series, b(t - dt) > 0.

    Returns (fx, fy, t_i, t_j, status bits, ok), for :func:`_store_lane_results`.
    """
    d, R, delta, en, checks, theta, _, rp, _, _, _, _, _, _ = head
    enx, eny = en
    axis_ok, b_prev = checks
    theta_i, theta_j = theta
    r_i = lane(buf, L_RI, q)
    r_j = lane(buf, L_RJ, q)
    f_n, f_s, t_i, t_j = resultants(
        sums[0],
        sums[2],
        sums[1],
        sums[3],
        theta_i,
        theta_j,
        rp[0],
        rp[1],
        r_j / R,
        r_i / R,
        d,
        VARIANT_PAPER,
    )
    fx = -f_n * enx - f_s * eny
    fy = -f_n * eny + f_s * enx
    st = limit_status(theta_i, theta_j, theta_max, delta, min(r_i, r_j), fx, fy, t_i + t_j)
    # last, as in the scalar row: before the law, LLVM threaded the law's own test of
    # b(t - dt) through this one and no longer vectorized the loop
    ok = (
        d > 0.0
        and axis_ok
        and abs(theta_i) <= SERIES_MAX
        and abs(theta_j) <= SERIES_MAX
        and b_prev > 0.0
    )
    return fx, fy, t_i, t_j, st, ok


@inline_kernel
def _store_lane_results(buf, q, cur, sums, forces, widths, region, ok, old):
    """Lane q's results into ``buf``: u now (A0..B1), the sums (as law.NO_SUMS), forces =
    (fx, fy [dyn], t_i, t_j [dyn cm], status bits), widths = (|I|, |II ∩ III|, capped width
    [cm], intervals in the new region), the new region = (lo, hi) [cm], whether the lane's
    result is the row's, and R_OLD.

    Written out field by field: a tuple indexed by a loop variable goes through memory, and
    LLVM then gives up on vectorizing the loop. (With the resultants in the same inlined
    function as these stores, it gave up as well.)
    """
    fx, fy, t_i, t_j, st = forces
    w_i, w_t, w_slip, n_reg = widths
    lo, hi = region
    buf[_slot(L_CUR, q)] = cur[0]
    buf[_slot(L_CUR + 1, q)] = cur[1]
    buf[_slot(L_CUR + 2, q)] = cur[2]
    buf[_slot(L_CUR + 3, q)] = cur[3]
    buf[_slot(L_CUR + 4, q)] = cur[4]
    buf[_slot(L_SUMS, q)] = sums[0]
    buf[_slot(L_SUMS + 1, q)] = sums[1]
    buf[_slot(L_SUMS + 2, q)] = sums[2]
    buf[_slot(L_SUMS + 3, q)] = sums[3]
    buf[_slot(L_SUMS + 4, q)] = sums[4]
    if WITH_ENERGY:  # the booking's sums (cem_core.jit.PARTS)
        buf[_slot(L_SUMS + 5, q)] = sums[5]
        buf[_slot(L_SUMS + 6, q)] = sums[6]
        buf[_slot(L_SUMS + 7, q)] = sums[7]
        buf[_slot(L_SUMS + 8, q)] = sums[8]
        buf[_slot(L_SUMS + 9, q)] = sums[9]
        buf[_slot(L_SUMS + 10, q)] = sums[10]
        buf[_slot(L_SUMS + 11, q)] = sums[11]
        buf[_slot(L_SUMS + 12, q)] = sums[12]
        buf[_slot(L_OLD, q)] = old
    buf[_slot(L_FX, q)] = fx
    buf[_slot(L_FY, q)] = fy
    buf[_slot(L_TI, q)] = t_i
    buf[_slot(L_TJ, q)] = t_j
    buf[_slot(L_WI, q)] = w_i
    buf[_slot(L_WT, q)] = w_t
    buf[_slot(L_WSLIP, q)] = w_slip
    buf[_slot(L_NREG, q)] = n_reg
    buf[_slot(L_LO, q)] = lo
    buf[_slot(L_HI, q)] = hi
    buf[_slot(L_STATUS, q)] = st
    buf[_slot(L_OK, q)] = 1.0 if ok else 0.0


@inline_kernel
def lane_old(buf, q, cur, kn):
    """Lane q's R_OLD [erg/cm]: this step's normal energy over the last step's region III (0
    without the energy booking)."""
    if not WITH_ENERGY:
        return 0.0
    return 0.0 + normal_energy_on(lane(buf, L_E0, q), lane(buf, L_E1, q), cur, kn)


@inline_kernel
def _lane_law(buf, n, dt, theta_max, window):
    """The pair row of lanes 0 <= q < n (see the module docstring), without branches, for
    the windows FRICTIONLESS and BONDED.

    Each lane computes what :func:`~cem_core.dynamics.contacts.pair_row` computes for an
    active row of the window, in the same order: one piece of region I, or the window
    III - I - III of one elastic run (:func:`cem_core.contact.law.one_elastic_run`). L_OK
    says whether the row is one the lanes serve (:func:`_lane_head`, and the window's own
    condition).
    """
    for q in range(n):
        head = _lane_head(buf, q, dt)
        coef, kn, ks, fp, eta_dt, region_i = head[8:]
        has_i, x1, x2 = region_i
        if window == BONDED:
            # the window hull(I, III) of law.evaluate, and its one elastic run over III
            e0 = lane(buf, L_E0, q)
            e1 = lane(buf, L_E1, q)
            lo = min(x1 if has_i else e0, e0)
            hi = max(x2 if has_i else e1, e1)
            c = lane(buf, L_C, q)
            run_ok = has_i and one_elastic_run(x1, x2, e0, e1, tiny_piece(lo, hi), fp, c)
            sums = accumulate(NO_SUMS, e0, e1, 1, 1.0, coef, (kn, ks, 0.0, c), eta_dt)
            w_i, w_t, _, w_slip, _, n_reg, _, _ = elastic_run(e0, x1, x2, e1)
        else:
            lo = x1
            hi = x2
            run_ok = True
            sums, code = one_piece(lo, hi, coef, (kn, ks, 0.0, 0.0), eta_dt, fp)
            if not (has_i and hi > lo):
                sums = NO_SUMS
                code = 0
            # the one piece's widths; the tolerance does not matter for a first piece
            w_i, w_t, _, w_slip, _, n_reg, _, _ = region_add(NO_WIDTHS, lo, hi, code, 0.0)[0]
        fx, fy, t_i, t_j, st, ok = _lane_forces(buf, q, theta_max, head, sums)
        forces = (fx, fy, t_i, t_j, st)
        widths = (w_i, w_t, w_slip, 1.0 * n_reg)
        old = lane_old(buf, q, head[6], kn)
        _store_lane_results(buf, q, head[6], sums, forces, widths, (lo, hi), ok and run_ok, old)


RUN_SLOTS = 3
"""Runs of a frictional window that a lane integrates [-]: slip, stick, slip. f_s is linear
and mu f_n concave on region I, so a stick run is never cut in two; a window of more runs is
handed back to the scalar row."""


@inline_kernel
def _frictional_piece(state, a, b, tiny, fp, mu):
    """``state`` plus the piece [a, b] of a frictional window, as law._pieces adds it
    (left out when no longer than ``tiny`` [cm]): law._add_piece's runs in registers and
    the widths of law.region_add.

    state = (runs, the last run's slot, widths as law.NO_WIDTHS, the new region's start);
    runs = RUN_SLOTS (start, end, kind) triples. A run beyond the slots puts the slot at
    RUN_SLOTS, a second interval the count at 2: the lane is handed back.
    """
    runs, slot, widths, reg_lo = state
    a0, a1, a2, s0, s1 = fp
    xm = 0.5 * (a + b)
    fs = s0 + xm * s1
    code = classify(a0 + xm * (a1 + xm * a2), fs, 0.0, mu, False)
    kind = 0.0
    if code == 1:
        kind = 1.0
    elif code == 2:
        kind = 2.0 if fs >= 0.0 else -2.0
    take = b - a > tiny
    (a_0, b_0, k_0), (a_1, b_1, k_1), (a_2, b_2, k_2) = runs
    # one select per register (& does not short-circuit): a chain of ifs on ``slot``
    # becomes a switch, which the loop vectorizer cannot turn into selects
    current = k_2
    current = k_1 if slot == 1 else current
    current = k_0 if slot == 0 else current
    new = take & ((slot < 0) | (kind != current))
    slot = min(slot + 1, RUN_SLOTS) if new else slot
    a_0 = a if new & (slot == 0) else a_0
    a_1 = a if new & (slot == 1) else a_1
    a_2 = a if new & (slot == 2) else a_2
    k_0 = kind if new & (slot == 0) else k_0
    k_1 = kind if new & (slot == 1) else k_1
    k_2 = kind if new & (slot == 2) else k_2
    b_0 = b if take & (slot == 0) else b_0
    b_1 = b if take & (slot == 1) else b_1
    b_2 = b if take & (slot == 2) else b_2
    widths, interval, fresh = region_add(widths, a, b, code if take else 0, 2.0 * tiny)
    reg_lo = a if fresh and interval == 0 else reg_lo
    return ((a_0, b_0, k_0), (a_1, b_1, k_1), (a_2, b_2, k_2)), slot, widths, reg_lo


@kernel
def frictional_lane_law(buf, n, dt, theta_max):
    """Frictional cohesionless lanes 0 <= q < n (see the module docstring), without branches.

    Each lane computes what the scalar law computes for an active row: region I = [x1, x2]
    cut where |f_s| = mu f_n (law._frictional's break-points), its pieces classified and
    integrated in runs (law._pieces), in the same order. L_OK also needs mu a2 != 0
    (law._exact takes the split otherwise), a new region of one interval, and runs that fit
    the slots; an empty region I is served (no sums).
    """
    for q in range(n):
        head = _lane_head(buf, q, dt)
        coef, kn, ks, fp, eta_dt, region_i = head[8:]
        has_i, x1, x2 = region_i
        mu = lane(buf, L_MU, q)
        _, p1, p2 = coulomb_roots(1.0, x1, x2, fp, mu)
        _, q1, q2 = coulomb_roots(-1.0, x1, x2, fp, mu)
        m1, m2, m3, m4 = sorted4(p1, p2, q1, q2)
        tiny = tiny_piece(x1, x2)
        empty = (0.0, 0.0, 0.0)
        state = ((empty, empty, empty), -1, NO_WIDTHS, 0.0)
        state = _frictional_piece(state, x1, m1, tiny, fp, mu)
        state = _frictional_piece(state, m1, m2, tiny, fp, mu)
        state = _frictional_piece(state, m2, m3, tiny, fp, mu)
        state = _frictional_piece(state, m3, m4, tiny, fp, mu)
        state = _frictional_piece(state, m4, x2, tiny, fp, mu)
        runs, slot, (w_i, _, _, w_slip, _, n_piece, hi, _), lo = state
        kmc = (kn, ks, mu, 0.0)
        (a_0, b_0, k_0), (a_1, b_1, k_1), (a_2, b_2, k_2) = runs
        sums = add_run(NO_SUMS, a_0, b_0, k_0, coef, kmc, eta_dt)
        sums = add_run(sums, a_1, b_1, k_1, coef, kmc, eta_dt)
        sums = add_run(sums, a_2, b_2, k_2, coef, kmc, eta_dt)
        n_reg = 1.0 * n_piece
        none = not (has_i and x2 > x1)
        run_ok = none or (mu * fp[2] != 0.0 and n_piece <= 1 and slot < RUN_SLOTS)
        if none:
            sums = NO_SUMS
            w_i = 0.0
            w_slip = 0.0
            n_reg = 0.0
        w_t = 0.0
        fx, fy, t_i, t_j, st, ok = _lane_forces(buf, q, theta_max, head, sums)
        forces = (fx, fy, t_i, t_j, st)
        widths = (w_i, w_t, w_slip, n_reg)
        old = lane_old(buf, q, head[6], kn)
        _store_lane_results(buf, q, head[6], sums, forces, widths, (lo, hi), ok and run_ok, old)


@kernel
def lane_law(buf, n, dt, theta_max):
    """Frictionless cohesionless lanes 0 <= q < n (:func:`_lane_law`)."""
    _lane_law(buf, n, dt, theta_max, FRICTIONLESS)


@kernel
def bonded_lane_law(buf, n, dt, theta_max):
    """Bonded lanes 0 <= q < n (:func:`_lane_law`)."""
    _lane_law(buf, n, dt, theta_max, BONDED)


LANE_ROUND = 4
"""The lane laws run over a multiple of this many lanes [-]: the doubles in one AVX2
register, the vector width that LLVM gives their loops (also on AVX-512, where it prefers
256-bit vectors). The loop's scalar remainder costs several vector lanes a lane: on the
N = 1e4 heap, rounding up cost 2.8 % more lanes and saved 3-7 % of the lane law's time."""


@inline_kernel
def run_lanes(buf, n, dt, theta_max, window):
    """The lane law of ``window`` over lanes 0 <= q < n, rounded up to a multiple of
    LANE_ROUND: the lanes past n compute on what ``buf`` holds there, and no caller reads
    them."""
    n = min(LANES, -(-n // LANE_ROUND) * LANE_ROUND)
    # a scene's build has the flag of its own window alone (cem_core.jit.PARTS)
    if window == BONDED:
        if WITH_LANES_BONDED:
            bonded_lane_law(buf, n, dt, theta_max)
    elif window == FRICTIONAL:
        if WITH_LANES_FRICTIONAL:
            frictional_lane_law(buf, n, dt, theta_max)
    elif WITH_LANES_FRICTIONLESS:
        lane_law(buf, n, dt, theta_max)
