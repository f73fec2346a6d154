"""A contact row's calls of the contact law (:func:`cem_core.contact.law.evaluate`): once on
its record (:func:`row_law`), again when its damping is refitted (:func:`refit_damping`,
docs/AMBIGUITIES.md C18), and the energy booking of a fold (:func:`book_fold`,
docs/ENERGY.md); with the scratch row that the row kernels share (ROW_WORK).

The refit and the booking are rare: out-of-line calls, so that the rows' code
(:mod:`cem_core.dynamics.contacts`) stays small.
"""

from __future__ import annotations

from cem_core.contact.law import WORK, RegionInputs, evaluate, normal_energy_on
from cem_core.contact.layout import (
    FLAG_HAS_C0,
    H_A0P,
    H_BPREV,
    H_FLAGS,
    H_III,
    H_NIII,
    MAX_INTERVALS,
    R_B,
    R_QN,
    R_QNX,
    R_QS,
    R_QSX,
    R_U,
    R_UN,
    S_C0,
    S_III,
    S_NC0,
)
from cem_core.dynamics.lanes import LANE_WORK
from cem_core.jit import WITH_ENERGY, inline_kernel, kernel

_K2 = 2 * MAX_INTERVALS
_W_III = WORK  # region III gathered from hist and spill, when it has more than one interval
W_FOLD = _W_III + _K2  # the folds' energy booked by the rows of a block so far [erg]
W_LANES = -(-(W_FOLD + 1) // 8) * 8  # the lanes buffer, on a cache line of its own
ROW_WORK = W_LANES + LANE_WORK
"""Floats in a scratch row of the row kernels: the law's (law.WORK), region III's, the
folds' energy (W_FOLD) and the lanes' (:mod:`cem_core.dynamics.lanes`), in whole cache lines,
so that no two threads' rows share a line."""


@kernel
def row_law(h, spill, coef, prm, mm, dt, n_sample, use_c0, out, work):
    """The law on this row's history, the new region's intervals left in
    work[W_REGION:WORK]. Out of line: the scalar pair rows and the wall rows share one
    compiled law per build (inlined into each row kernel, a cold start took minutes); most
    pair rows of a step are served by the lanes, which keep theirs inline."""
    flags = int(h[H_FLAGS])
    n_c0 = int(spill[S_NC0]) if flags & FLAG_HAS_C0 else 0
    n_iii = int(h[H_NIII])
    iii = h[H_III : H_III + 2]
    if n_iii > 1:
        iii = work[_W_III:ROW_WORK]
        iii[0] = h[H_III]
        iii[1] = h[H_III + 1]
        for q in range(2, 2 * n_iii):
            iii[q] = spill[S_III + q - 2]
    prior = RegionInputs(h[H_BPREV], iii, n_iii, spill[S_C0 : S_C0 + _K2], n_c0, use_c0)
    evaluate(coef, prm, mm, dt, prior, n_sample, out, work)


REFIT_LIMIT = 4.0
"""With ``damping_refit`` (docs/AMBIGUITIES.md C18): eta_n b dt / m [-] of a row's normal
dashpot over its region beyond which its damping is refitted (:func:`regrown`), twice the
explicit limit of a lone dashpot (c dt / m < 2)."""


@inline_kernel
def regrown(b, b_prev, kn, zeta_n, m, dt, refit):
    """With ``refit`` (``damping_refit``, docs/AMBIGUITIES.md C18): whether the normal dashpot
    of eq. (5), eta_n = zeta_n 2 sqrt(m kn / b(t - dt)) per unit length, over the region of
    width b [cm] that the law found passes REFIT_LIMIT, eta_n b dt / m > REFIT_LIMIT, as
    4 zeta_n^2 kn (b dt)^2 > REFIT_LIMIT^2 m b(t - dt), without a square root. kn
    [dyn/cm^3], m [g] (the smaller mass, A9), dt [s]. A first step (b(t - dt) = 0) has its
    own rule (A8, C1)."""
    if not (refit and b_prev > 0.0):
        return False
    bdt = b * dt
    return 4.0 * zeta_n * zeta_n * kn * (bdt * bdt) > REFIT_LIMIT * REFIT_LIMIT * m * b_prev


_BOOKED = (R_QN, R_QNX, R_QS, R_QSX, R_U, R_UN)
"""The result columns of the last step that the law reads for this step's booked energy
(law.store_result)."""


@inline_kernel
def booked_inputs(out, refit):
    """The last step's _BOOKED columns of the result row ``out``, kept for a refit of its
    damping (zeros when the refit or the energy booking is off: without the booking the law
    reads none of them, cem_core.jit.PARTS)."""
    if WITH_ENERGY and refit:
        return out[R_QN], out[R_QNX], out[R_QS], out[R_QSX], out[R_U], out[R_UN]
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@kernel  # a call, not inlined: the rare path stays out of the row's code
def refit_damping(h, spill, coef, prm, mm, dt, n_sample, use_c0, out, work, last):
    """The law again on this row (ours, not the paper's: docs/AMBIGUITIES.md C18), with eta of
    eq. (5) from the width b of the region it found instead of b(t - dt). eta per unit length
    is set for a region of width b(t - dt): a region that had nearly emptied (a pair that
    rolls apart) and that the dashpots widen at once, by the tilt rate of u_n, got the
    per-length damping of the narrow one over a region hundreds of times wider, past the
    explicit step's limit. ``last`` are the last step's booked inputs (:func:`booked_inputs`),
    which the first evaluation overwrote; the other arguments are :func:`row_law`'s."""
    if WITH_ENERGY:
        for q in range(6):
            out[_BOOKED[q]] = last[q]
    held = h[H_BPREV]
    h[H_BPREV] = out[R_B]
    row_law(h, spill, coef, prm, mm, dt, n_sample, use_c0, out, work)
    h[H_BPREV] = held


@inline_kernel
def held_normal(h, spill, kn):
    """int 1/2 kn u_n(t - dt)^2 dx over region III of the record ``h`` (spill row ``spill``)
    [erg]: what its normal springs held at the last step, as R_UN counts it."""
    prev = (h[H_A0P], h[H_A0P + 1], h[H_A0P + 2])
    n = int(h[H_NIII])
    held = normal_energy_on(h[H_III], h[H_III + 1], prev, kn) if n > 0 else 0.0
    for q in range(n - 1):
        held += normal_energy_on(spill[S_III + 2 * q], spill[S_III + 2 * q + 1], prev, kn)
    return held


@kernel  # a call, not inlined: the rare path stays out of the row's code
def book_fold(h, spill, kn, held, out, work):
    """Book a fold of the record ``h`` (docs/ENERGY.md): the change of what its normal
    springs held at the last step, from ``held`` [erg] before the fold to what they hold
    after it, is the fold's (work[W_FOLD], with the sign of an energy that left), and the
    last step's U and its normal part are taken as after the fold, so that the region's
    term (law.store_result) sees none of it."""
    jump = held_normal(h, spill, kn) - held
    out[R_U] += jump
    out[R_UN] += jump
    work[W_FOLD] -= jump
