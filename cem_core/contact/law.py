"""The CEM contact law for one contact and one step: eqs. (4)-(10) of the paper.

Input is the displacement field of the contact as polynomials in the contact-plane label x
[cm] (docs/MODEL.md:

    u_n(x) = A0 + A1 x + A2 x^2      u_s(x) = B0 + B1 x          (now, t)
    u_n_prev, u_s_prev               the same at t - dt, evaluated at the same labels

The fixed composition order is: distributed forces (4) with damping (5) -> regions I, II, III
classified on f, damping included (A10) -> caps (6), (7) -> contact region (9) ->
integrals (10). Two integration modes share that order:

* ``n_sample == 0``: exact. The window hull(I ∪ III) is split at the roots of f_n, of
  f_n^2 + f_s^2 = c^2, of the Mohr-Coulomb lines f_s = ±(c + mu f_n) and at the ends of the
  III intervals. Region membership is constant on each piece, and 3-point Gauss-Legendre
  integrates every integrand (degree <= 4) exactly. Three common windows need no split and
  skip it with the same operations: a frictionless cohesionless contact (region I, one
  piece), a cohesionless contact with friction (region I split only where |f_s| = mu f_n)
  and a bonded contact whose window III - I - III stays inside the limits (one elastic run).
* ``n_sample = N > 0``: N midpoint cells over the window; O(h^2) error where f is
  continuous and O(h) at the jumps (III edges, the eq. (7) cut-off).

Each piece of the law is one function that returns its result by value, called by the
scalar row, the lanes (:mod:`cem_core.dynamics.lanes`), the wall rows and sampled
integration alike: the distributed field (:func:`distributed`), the classification
(:func:`classify`), the break-points (:func:`_split`, :func:`_frictional`), the integration
of a piece (:func:`accumulate`, a Gauss point at a time: :func:`_point`), the widths and
region update (:func:`region_add`) and the result row (:func:`store_result`, once per
evaluation). The fast paths choose which of them run. Numba types an ``inline="always"``
helper again at every call site, so each is called from one site where it can be (a loop
over the pieces, not unrolled copies), and the rare paths are out of line.

Results go to ``res`` (columns R_* of :mod:`cem_core.contact.layout`). The new contact
region's intervals go to the scratch row, ``work[W_REGION:]`` (their count to res[R_NREG]),
and the caller stores them as region III for the next step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cem_core import status
from cem_core.contact.layout import (
    MAX_INTERVALS,
    P_C,
    P_KN,
    P_KS,
    P_MU,
    P_ZETA_N,
    P_ZETA_S,
    R_B,
    R_DISS,
    R_FN,
    R_FS,
    R_M,
    R_MS,
    R_NREG,
    R_OLD,
    R_ONSET,
    R_QN,
    R_QNX,
    R_QS,
    R_QSX,
    R_REGION,
    R_SLIP,
    R_STATUS,
    R_TENSION,
    R_U,
    R_UN,
    R_WBREAK,
    R_WI,
    R_WSLIP,
    R_WT,
    R_XBREAK,
)
from cem_core.contact.roots import WORK as ROOTS_WORK
from cem_core.contact.roots import quadratic_roots, real_roots, roots_le2
from cem_core.jit import (
    WITH_COHESION,
    WITH_ENERGY,
    WITH_FRICTION,
    WITH_SAMPLED,
    inline_kernel,
    kernel,
)

_GL_X = math.sqrt(3.0 / 5.0)
_GL_W0 = 8.0 / 9.0
_GL_W1 = 5.0 / 9.0
_MAX_BREAKS = 4 * MAX_INTERVALS + 16
_MAX_EFF = 2 * MAX_INTERVALS
# scratch layout of ``work``: effective III, break-points, roots, a polynomial, root work,
# and the new region (an output: W_REGION is where the caller reads it)
_W_EFF = 0
_W_BR = _W_EFF + 2 * _MAX_EFF
_W_TMP = _W_BR + _MAX_BREAKS
_W_POLY = _W_TMP + 4
_W_ROOTS = _W_POLY + 5
W_REGION = _W_ROOTS + ROOTS_WORK
WORK = W_REGION + 2 * MAX_INTERVALS


@inline_kernel
def elastic_width(A0, A1, A2):
    """|{x : u_n(x) >= 0}| [cm], the width used for b at the first contact step (A8)."""
    ok, x1, x2 = quadratic_roots(A0, A1, A2)
    return x2 - x1 if ok else 0.0


@inline_kernel
def damping_coefficients(prm, m, b):
    """eta_n, eta_s [dyn s/cm^3] of eq. (5) for smaller mass m [g] and width b [cm]."""
    if b <= 0.0:
        return 0.0, 0.0
    m_b = m / b
    eta_n = prm[P_ZETA_N] * 2.0 * math.sqrt(m_b * prm[P_KN])
    eta_s = prm[P_ZETA_S] * 2.0 * math.sqrt(m_b * prm[P_KS])
    return eta_n, eta_s


@inline_kernel
def distributed(coef, prm, m, dt, b_eta):
    """(a0, a1, a2, s0, s1), (eta_n / dt, eta_s / dt): the distributed forces of eq. (4)
    with the dashpots of eq. (5), f_n = a0 + a1 x + a2 x^2 [dyn/cm^2] and f_s = s0 + s1 x,
    for the width b_eta [cm] that sets the damping."""
    A0, A1, A2, B0, B1, P0, P1, P2, Q0, Q1 = coef
    eta_n, eta_s = damping_coefficients(prm, m, b_eta)
    inv_dt = 1.0 / dt  # the same for every row: the compiler takes it out of the row loops
    eta_dt_n = eta_n * inv_dt
    eta_dt_s = eta_s * inv_dt
    kn, ks = prm[P_KN], prm[P_KS]
    a0 = kn * A0 + eta_dt_n * (A0 - P0)
    a1 = kn * A1 + eta_dt_n * (A1 - P1)
    a2 = kn * A2 + eta_dt_n * (A2 - P2)
    s0 = ks * B0 + eta_dt_s * (B0 - Q0)
    s1 = ks * B1 + eta_dt_s * (B1 - Q1)
    return (a0, a1, a2, s0, s1), (eta_dt_n, eta_dt_s)


@inline_kernel
def _intersect(a, na, b, nb, out):
    """Intersection of two sorted disjoint interval lists (flat lo, hi pairs)."""
    n = 0
    p = 0
    q = 0
    while p < na and q < nb:
        lo = max(a[2 * p], b[2 * q])
        hi = min(a[2 * p + 1], b[2 * q + 1])
        if hi > lo and n < _MAX_EFF:
            out[2 * n] = lo
            out[2 * n + 1] = hi
            n += 1
        if a[2 * p + 1] < b[2 * q + 1]:
            p += 1
        else:
            q += 1
    return n


@inline_kernel
def _inside(iv, n, x):
    for k in range(n):
        if iv[2 * k] <= x <= iv[2 * k + 1]:
            return True
    return False


@inline_kernel
def classify(fn, fs, c, mu, in_iii):
    """Region code of a point: 1 compressive (I), 2 capped I, 3 bonded II∩III, 4 broken, 0 none."""
    if fn >= 0.0:
        if abs(fs) > c + mu * fn:
            return 2
        return 1
    if in_iii:
        if fn * fn + fs * fs <= c * c:
            return 3
        if c > 0.0:
            return 4
    return 0


@inline_kernel
def _point(sums, x, w, code, sgn, coef, kmc, eta_dt, half_inv_ks):
    """``sums`` plus the integrands at label x [cm] with weight w [cm] (region ``code``).

    sums as NO_SUMS; kmc = (kn, ks, mu, c). On a capped point (code 2)
    f_s = sgn (c + mu f_n), and the shear spring holds only the energy of the force it can
    carry, f_s^2 / (2 ks) = f_s^2 half_inv_ks (:func:`_half_inv`; docs/AMBIGUITIES.md C7);
    its shear dashpot does no work of its own (the cap sets f_s), and the work f_s D_s that
    the spring does not store is the slip's. The dashpot stresses q = eta D / dt enter as
    their moments int q dx and int q x dx (for :func:`dashpot_work`). The energy the point
    held at t - dt (for the region's balance, R_REGION) is its springs' at u(t - dt); a
    capped point's shear spring then held the cap's force less the elastic part of the
    step's change, sgn mu kn D_n.
    """
    A0, A1, A2, B0, B1, P0, P1, P2, Q0, Q1 = coef
    eta_dt_n, eta_dt_s = eta_dt
    kn, ks, mu, c = kmc
    un = A0 + x * (A1 + x * A2)
    us = B0 + x * B1
    un_p = P0 + x * (P1 + x * P2)
    us_p = Q0 + x * Q1
    dn = un - un_p
    ds = us - us_p
    fn = kn * un + eta_dt_n * dn
    fs = ks * us + eta_dt_s * ds
    shear_energy = 0.5 * ks * us * us
    shear_prev = 0.5 * ks * us_p * us_p
    qn = w * (eta_dt_n * dn)
    qs = w * (eta_dt_s * ds)
    slip = 0.0
    if code == 2:
        fs = sgn * (c + mu * fn)
        shear_energy = fs * fs * half_inv_ks
        fs_p = fs - sgn * mu * kn * dn
        shear_prev = fs_p * fs_p * half_inv_ks
        qs = 0.0
        slip = fs * ds - (shear_energy - shear_prev)
    normal_energy = 0.5 * kn * un * un
    s_fn, s_m, s_fs, s_ms, s_u, s_qn, s_qnx, s_qs, s_qsx, s_slip, s_pn, s_ps, s_un, s_t = sums
    if not WITH_ENERGY:  # without the booking, its sums stay as they came
        return (
            s_fn + w * fn,
            s_m + w * fn * x,
            s_fs + w * fs,
            s_ms + w * fs * x,
            s_u + w * (normal_energy + shear_energy),
            s_qn,
            s_qnx,
            s_qs,
            s_qsx,
            s_slip,
            s_pn,
            s_ps,
            s_un,
            s_t,
        )
    return (
        s_fn + w * fn,
        s_m + w * fn * x,
        s_fs + w * fs,
        s_ms + w * fs * x,
        s_u + w * (normal_energy + shear_energy),
        s_qn + qn,
        s_qnx + qn * x,
        s_qs + qs,
        s_qsx + qs * x,
        s_slip + w * slip,
        s_pn + w * (0.5 * kn * un_p * un_p),
        s_ps + w * shear_prev,
        s_un + w * normal_energy,
        s_t,
    )


@inline_kernel
def _half_inv(ks):
    """1 / (2 ks) [cm^3/dyn], 0 for ks = 0: a capped point's shear energy per f_s^2."""
    return 0.5 / ks if ks > 0.0 else 0.0


@inline_kernel
def accumulate(sums, a, b, code, sgn, coef, kmc, eta_dt):
    """``sums`` plus the integrals over the piece [a, b] (3-point Gauss-Legendre: exact to
    degree 5)."""
    xs, ws = _gauss_points(a, b)
    e = _half_inv(kmc[1])
    # written out, not a loop over the points: with the loop the bonded heap's serial step
    # was 5-9 % slower (the loop compiled a little faster)
    sums = _point(sums, xs[0], ws[0], code, sgn, coef, kmc, eta_dt, e)
    sums = _point(sums, xs[1], ws[1], code, sgn, coef, kmc, eta_dt, e)
    return _point(sums, xs[2], ws[2], code, sgn, coef, kmc, eta_dt, e)


@inline_kernel
def _gauss_points(a, b):
    """The labels [cm] and weights [cm] of 3-point Gauss-Legendre on [a, b]: the midpoint first."""
    half = 0.5 * (b - a)
    mid = 0.5 * (a + b)
    xs = (mid, mid - _GL_X * half, mid + _GL_X * half)
    return xs, (_GL_W0 * half, _GL_W1 * half, _GL_W1 * half)


@inline_kernel
def _spring_energy(x, coef, kmc):
    """1/2 kn u_n^2 + 1/2 ks u_s^2 at label x [erg/cm]: what the springs there hold."""
    un = coef[0] + x * (coef[1] + x * coef[2])
    us = coef[3] + x * coef[4]
    return 0.5 * kmc[0] * un * un + 0.5 * kmc[1] * us * us


@inline_kernel
def _released(sums, a, b, coef, kmc):
    """``sums`` with the elastic energy of the springs on [a, b] [erg/cm] added to the tension
    failures': the piece failed in tension this step (eq. 7), and what its springs held
    leaves the elastic energy for good. 3-point Gauss-Legendre, exact for the quartic."""
    if not WITH_ENERGY:
        return sums
    xs = _gauss_points(a, b)[0]
    energy = 0.0
    for g in range(3):
        term = (_GL_W0 if g == 0 else _GL_W1) * _spring_energy(xs[g], coef, kmc)
        energy = term if g == 0 else energy + term
    return _failed(sums, 0.5 * (b - a) * energy)


@inline_kernel
def _failed(sums, energy):
    """``sums`` with ``energy`` [erg/cm] added to the energy of the points failed in tension."""
    if not WITH_ENERGY:
        return sums
    return (*sums[:13], sums[13] + energy)


@inline_kernel
def add_run(sums, a, b, kind, coef, kmc, eta_dt):
    """``sums`` plus the integrals over the run [a, b] of kind 1 (elastic: codes 1, 3),
    +-2 (capped, f_s of that sign: code 2) or 0 (nothing to integrate).

    One integration, kept or not: no branch that the row lanes cannot turn into a select
    (:mod:`cem_core.dynamics.lanes`), and one copy of ``accumulate`` where it is inlined."""
    ended = accumulate(
        sums, a, b, 1 if kind == 1.0 else 2, 1.0 if kind > 0.0 else -1.0, coef, kmc, eta_dt
    )
    return ended if kind != 0.0 else sums


NO_SUMS = (0.0,) * 14
"""The integrals of an empty window, in :func:`_point`'s order: int f_n, int f_n x, int f_s,
int f_s x, U, the dashpot stresses' moments int q_n, int q_n x, int q_s, int q_s x, the slip
work, the energy the region's normal and shear springs held at t - dt, U's normal part, and
the energy of the points that failed in tension [dyn, dyn cm, erg/cm]."""


@inline_kernel
def normal_energy_on(lo, hi, coef, kn):
    """int 1/2 kn u_n(x)^2 dx over [lo, hi] [erg/cm], u_n = A0 + A1 x + A2 x^2 now (exact)."""
    A0, A1, A2 = coef[0], coef[1], coef[2]
    c1 = A0 * A1
    c2 = (A1 * A1 + 2.0 * A0 * A2) * (1.0 / 3.0)
    c3 = 0.5 * A1 * A2
    c4 = 0.2 * A2 * A2
    p_hi = hi * (A0 * A0 + hi * (c1 + hi * (c2 + hi * (c3 + hi * c4))))
    p_lo = lo * (A0 * A0 + lo * (c1 + lo * (c2 + lo * (c3 + lo * c4))))
    return 0.5 * kn * (p_hi - p_lo)


@inline_kernel
def dashpot_work(res, sums, coef):
    """The dashpot work [erg/cm] booked at this step: the work of this step's and the last
    step's dashpot stresses over this step's increment D = u(t) - u(t - dt), half each,
    int (q(t) + q(t - dt)) D dx / 2. Summed over the steps, each stress works over the
    central increment (D(t) + D(t + dt)) / 2, as leapfrog's energy at time t counts it (the
    backward int q D dx alone is off by O(dt): 6 % of the rebound's energy at dt = 2.5e-5).
    D is linear in the label (A2 does not change), so the moments of q suffice; res still
    holds the last step's moments on entry."""
    dn0 = coef[0] - coef[5]
    dn1 = coef[1] - coef[6]
    ds0 = coef[3] - coef[8]
    ds1 = coef[4] - coef[9]
    now = sums[5] * dn0 + sums[6] * dn1 + sums[7] * ds0 + sums[8] * ds1
    last = res[R_QN] * dn0 + res[R_QNX] * dn1 + res[R_QS] * ds0 + res[R_QSX] * ds1
    return 0.5 * (now + last)


NO_WIDTHS = (0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, 0)
"""Widths of an empty window: (|I|, |II ∩ III|, broken, slipping [cm], sum of broken label x
width [cm^2], new-region count, its last end [cm], status bits), as :func:`_record` keeps them."""


@inline_kernel
def store_result(res, sums, widths, coef):
    """The integrals, the energies, the widths and the new region's count into the result
    row (sums as NO_SUMS, widths as NO_WIDTHS, coef as :func:`evaluate` takes it).

    res still holds the last step's results on entry, and R_OLD this step's normal energy
    over the last step's region. What the last region held and the new one does not, less
    what failed in tension, left with the points that left it (R_REGION): the normal
    springs' energy at the mean of its values at u(t - dt) on the new region and at u(t) on
    the old one, as leapfrog's energy at t sees a region change between t - dt and t (either
    alone is off by O(dt): 11 % of the zeta = 1 rebound's energy at dt = 2.5e-5, as the
    dashpot widens region I over stretched springs, C1); the shear springs' at u(t - dt)."""
    if WITH_ENERGY:  # without the booking its columns stay 0
        u_prev = res[R_U]
        un_prev = res[R_UN]
        normal_left = 0.5 * ((un_prev - sums[10]) + (res[R_OLD] - sums[12]))
        res[R_DISS] = dashpot_work(res, sums, coef)
        res[R_QN], res[R_QNX], res[R_QS], res[R_QSX] = sums[5:9]
        res[R_SLIP] = sums[9]
        res[R_UN] = sums[12]
        res[R_TENSION] = sums[13]
        res[R_REGION] = normal_left + ((u_prev - un_prev) - sums[11]) - sums[13]
    res[R_FN], res[R_M], res[R_FS], res[R_MS], res[R_U] = sums[:5]
    w_i, w_t, w_break, w_slip, x_break, n_reg, _, st = widths
    res[R_WI] = w_i
    res[R_WT] = w_t
    res[R_WBREAK] = w_break
    res[R_WSLIP] = w_slip
    res[R_XBREAK] = x_break / w_break if w_break > 0.0 else 0.0
    res[R_B] = w_i + w_t
    res[R_STATUS] = st
    res[R_ONSET] = 0.0
    res[R_NREG] = n_reg


@inline_kernel
def region_add(widths, a, b, code, tol):
    """(``widths`` (as NO_WIDTHS) plus the classified piece [a, b], where it goes in the new
    region): ``slot`` is the interval whose end becomes b (-1: none), ``fresh`` whether the
    piece starts it at a. A piece starting within ``tol`` [cm] of the last interval's end
    extends that interval. By value, for the lanes; :func:`_record` writes the region."""
    w_i, w_t, w_break, w_slip, x_break, n, last, st = widths
    length = b - a
    if code == 0:
        return widths, -1, False
    if code == 4:
        broken = w_i, w_t, w_break + length, w_slip, x_break + length * 0.5 * (a + b), n, last, st
        return broken, -1, False
    if code == 3:
        w_t += length
    else:
        w_i += length
        if code == 2:
            w_slip += length
    if n > 0 and a <= last + tol:
        return (w_i, w_t, w_break, w_slip, x_break, n, b, st), n - 1, False
    if n == MAX_INTERVALS:
        full = st | status.HISTORY_OVERFLOW
        return (w_i, w_t, w_break, w_slip, x_break, n, b, full), n - 1, False
    return (w_i, w_t, w_break, w_slip, x_break, n + 1, b, st), n, True


@inline_kernel
def _record(reg, a, b, code, tol, widths):
    """``widths`` (as NO_WIDTHS) plus the classified piece [a, b] (:func:`region_add`); the
    new region's intervals go to ``reg`` (flat lo, hi pairs)."""
    widths, slot, fresh = region_add(widths, a, b, code, tol)
    if fresh:
        reg[2 * slot] = a
    if slot >= 0:
        reg[2 * slot + 1] = b
    return widths


class RegionInputs(NamedTuple):
    """What the law reads of a contact's last step (:func:`evaluate`)."""

    b_prev: float  # b(t - dt) [cm]; 0 at the first step, then the elastic width is used (A8)
    iii: np.ndarray  # region III as flat (lo, hi) pairs [cm]
    n_iii: int  # the intervals in iii
    c0: np.ndarray  # Type 3's frozen region C0, flat (lo, hi) pairs [cm]
    n_c0: int  # the intervals in c0
    use_c0: bool  # Type 3: region III intersected with C0


@inline_kernel  # inlined into the row kernels: as a call it cost a tenth of a row
def evaluate(coef, prm, m, dt, prior, n_sample, res, work):
    """Evaluate the contact law: F_n, F_s, M, M_s, U and the widths to res, the new region to
    work[W_REGION:].

    coef     (A0, A1, A2, B0, B1, A0p, A1p, A2p, B0p, B1p): u now and at t-dt [cm, cm/cm^k]
    prm      parameter row (P_* columns): kn, ks, zeta_n, zeta_s, mu, cohesion c
    m        the smaller mass of the pair [g] (eq. 5, A9)
    dt       time step [s]
    prior    the regions of the last step (:class:`RegionInputs`)
    n_sample 0 = exact piecewise integration, N > 0 = N sampled cells
    res      result row, filled here (R_* columns)
    work     scratch of at least WORK floats (a per-thread row: the law allocates nothing);
             on return work[W_REGION:] holds the new region's res[R_NREG] intervals
    """
    b_prev, iii, n_iii = prior.b_prev, prior.iii, prior.n_iii
    A0, A1, A2 = coef[0], coef[1], coef[2]
    c = abs(prm[P_C])
    if WITH_ENERGY:
        old = 0.0  # this step's normal energy over the last step's region, for R_REGION
        for k in range(n_iii):
            old += normal_energy_on(iii[2 * k], iii[2 * k + 1], coef, prm[P_KN])
        res[R_OLD] = old
    # first step (A8): the elastic width, with the overlap floored at half this step's
    # approach, so that a touch at delta -> 0+ does not give eta -> infinity (C1)
    b_eta = b_prev if b_prev > 0.0 else elastic_width(max(A0, 0.5 * abs(A0 - coef[5])), A1, A2)
    fp, eta_dt = distributed(coef, prm, m, dt, b_eta)
    a0, a1, a2 = fp[0], fp[1], fp[2]

    eff = work[_W_EFF:_W_BR]
    reg = work[W_REGION:WORK]
    n_eff = 0
    if WITH_COHESION and c > 0.0:  # c = 0: region II has measure zero, no tension (§5.5(7))
        if prior.use_c0:
            n_eff = _intersect(iii, n_iii, prior.c0, prior.n_c0, eff)
        else:
            for k in range(2 * n_iii):
                eff[k] = iii[k]
            n_eff = n_iii
    has_i, x1, x2 = quadratic_roots(a0, a1, a2) if a2 != 0.0 else (False, 0.0, 0.0)
    last = max(2 * n_eff - 1, 0)
    lo = x1 if has_i else eff[0]
    hi = x2 if has_i else eff[last]
    if n_eff > 0:
        lo = min(lo, eff[0])
        hi = max(hi, eff[last])
    sums, widths = NO_SUMS, NO_WIDTHS  # an empty window
    if (has_i or n_eff > 0) and not hi <= lo:
        kmc = (prm[P_KN], prm[P_KS], prm[P_MU], c)
        if WITH_SAMPLED and n_sample > 0:
            sums, widths = _sampled(reg, lo, hi, n_sample, coef, kmc, eta_dt, fp, eff, n_eff)
        else:
            region_i = (has_i, x1, x2)
            sums, widths = _exact(reg, lo, hi, region_i, coef, kmc, eta_dt, fp, eff, n_eff, work)
    store_result(res, sums, widths, coef)


@inline_kernel
def _tension_limit_reached(a0, a1, a2, s0, s1, c, wl, wr):
    """False when max |f_n|^2 + max |f_s|^2 < c^2 on [wl, wr]: f_n^2 + f_s^2 = c^2 has no
    root there. f_n is a quadratic (extremes at the ends or its vertex), f_s is linear."""
    fl = a0 + wl * (a1 + wl * a2)
    fr = a0 + wr * (a1 + wr * a2)
    fn_max = max(abs(fl), abs(fr))
    if a2 != 0.0:
        xv = -0.5 * a1 / a2
        if wl < xv < wr:
            fn_max = max(fn_max, abs(a0 + xv * (a1 + xv * a2)))
    fs_max = max(abs(s0 + s1 * wl), abs(s0 + s1 * wr))
    return fn_max * fn_max + fs_max * fs_max >= c * c


NO_RUN = (NO_SUMS, 0.0, 0.0, 0.0, NO_WIDTHS)
"""An empty piecewise integration: (sums, run start, run end, run kind, widths)."""


@inline_kernel
def _add_piece(run, a, b, code, fs, tol, reg, coef, kmc, eta_dt):
    """``run`` (as NO_RUN) plus the classified piece [a, b]. Consecutive pieces with the same
    integrand are integrated as one run: codes 1 and 3 share the elastic one, code 2 the
    capped one of its sign (run kind 1, +2 or -2; 0 is no integrand). Gauss-Legendre is
    exact on the run as on its pieces (degree <= 4)."""
    sums, run_a, run_b, run_kind, widths = run
    kind = 0.0
    if code == 1 or code == 3:
        kind = 1.0
    elif code == 2:
        kind = 2.0 if fs >= 0.0 else -2.0
    elif WITH_COHESION and code == 4:
        sums = _released(sums, a, b, coef, kmc)
    if kind != run_kind:
        sums = add_run(sums, run_a, run_b, run_kind, coef, kmc, eta_dt)
        run_kind = kind
        run_a = a
    return sums, run_a, b, run_kind, _record(reg, a, b, code, tol, widths)


@inline_kernel
def tiny_piece(lo, hi):
    """Pieces of the window [lo, hi] no longer than this [cm] are left out of the split."""
    return 1e-13 * (hi - lo)


@inline_kernel
def one_piece(lo, hi, coef, kmc, eta_dt, fp):
    """(sums, region code) of a window [lo, hi] that is one piece of one region: classified
    at its midpoint, integrated as :func:`_pieces` integrates a lone piece (codes 1 and 2;
    a cohesionless window has no region II)."""
    a0, a1, a2, s0, s1 = fp
    xm = 0.5 * (lo + hi)
    fs = s0 + xm * s1
    code = classify(a0 + xm * (a1 + xm * a2), fs, kmc[3], kmc[2], False)
    sums = NO_SUMS
    if code != 0:
        sums = accumulate(NO_SUMS, lo, hi, code, 1.0 if fs >= 0.0 else -1.0, coef, kmc, eta_dt)
    return sums, code


@inline_kernel
def one_elastic_run(x1, x2, e0, e1, tiny, fp, c):
    """True when the bonded window III - I - III is one elastic run: region I = [x1, x2]
    inside the one III interval [e0, e1], each of the three pieces longer than ``tiny`` [cm],
    and the bound of |f_n| and |f_s| below c over [e0, e1]. Then no point fails or slips, the
    tensile limit has no root, and the split would give the pieces II, I, II."""
    a0, a1, a2, s0, s1 = fp
    return (
        x1 - e0 > tiny
        and e1 - x2 > tiny
        and x2 - x1 > tiny
        and not _tension_limit_reached(a0, a1, a2, s0, s1, c, e0, e1)
    )


@inline_kernel
def _exact(reg, lo, hi, region_i, coef, kmc, eta_dt, fp, eff, n_eff, work):
    """(sums, widths) of the piecewise integration over [lo, hi] (as NO_SUMS, NO_WIDTHS);
    region_i = (has_i, x1, x2) bounds region I.

    Two common windows need no break-point search (:func:`one_piece`, :func:`elastic_run`)
    and take the same operations in the same order, so the same results to the bit; the
    others are cut at their break-points (:func:`_frictional`, :func:`_split`, compiled out
    of line) and integrated piece by piece (:func:`_pieces`, one call here: one compile).
    """
    has_i, x1, x2 = region_i
    a2 = fp[2]
    mu, c = kmc[2], kmc[3]
    tiny = tiny_piece(lo, hi)
    if n_eff == 0 and c == 0.0 and mu == 0.0:
        # cohesionless and frictionless: region I is one piece, capped at f_s = 0 (see the
        # Mohr-Coulomb lines in _split); the split would find no break-point inside it
        sums, code = one_piece(lo, hi, coef, kmc, eta_dt, fp)
        return sums, _record(reg, lo, hi, code, 2.0 * tiny, NO_WIDTHS)
    if WITH_COHESION and n_eff == 1 and has_i:
        # the common bonded window III - I - III (see one_elastic_run)
        e0 = eff[0]
        e1 = eff[1]
        if one_elastic_run(x1, x2, e0, e1, tiny, fp, c):
            reg[0] = e0
            reg[1] = e1
            sums = accumulate(NO_SUMS, e0, e1, 1, 1.0, coef, kmc, eta_dt)
            return sums, elastic_run(e0, x1, x2, e1)
    if WITH_COHESION or WITH_FRICTION:  # without both, the first window is every window
        if WITH_FRICTION and n_eff == 0 and c == 0.0 and has_i and mu * a2 != 0.0:
            # cohesionless with friction: region I split only at the Mohr-Coulomb lines
            nb = _frictional(lo, hi, fp, mu, work)
        else:
            nb = _split(lo, hi, region_i, fp, kmc, eff, n_eff, work)
        br = work[_W_BR:_W_TMP]
        return _pieces(reg, br, nb, tiny, coef, kmc, eta_dt, fp, eff, n_eff)
    return NO_SUMS, NO_WIDTHS


@inline_kernel
def elastic_run(e0, x1, x2, e1):
    """The widths (as NO_WIDTHS) of the bonded window III - I - III that is one elastic run
    (:func:`one_elastic_run`): the pieces II, I, II as :func:`_record` adds them, in that
    order, into one new region [e0, e1]."""
    return 0.0 + (x2 - x1), (0.0 + (x1 - e0)) + (e1 - x2), 0.0, 0.0, 0.0, 1, e1, 0


@inline_kernel
def coulomb_roots(sgn, lo, hi, fp, mu):
    """(n, r1, r2): the roots in (lo, hi) of f_s = sgn mu f_n (c = 0), as roots_le2 gives
    them (the same stable quadratic, so the same values); unused ones are ``hi``."""
    a0, a1, a2, s0, s1 = fp
    ok, r1, r2 = quadratic_roots(s0 - sgn * (0.0 + mu * a0), s1 - sgn * mu * a1, -sgn * mu * a2)
    if not ok:
        return 0, hi, hi
    n = 0
    out1 = hi
    out2 = hi
    if lo < r1 < hi:
        out1 = r1
        n += 1
    if lo < r2 < hi and r2 != r1:
        if n == 0:
            out1 = r2
        else:
            out2 = r2
        n += 1
    return n, out1, out2


@inline_kernel
def sorted4(p, q, r, s):
    """p, q, r, s in ascending order (a sorting network)."""
    if q < p:
        p, q = q, p
    if s < r:
        r, s = s, r
    if r < p:
        p, r = r, p
    if s < q:
        q, s = s, q
    if r < q:
        q, r = r, q
    return p, q, r, s


@kernel
def _pieces(reg, br, nb, tiny, coef, kmc, eta_dt, fp, eff, n_eff):
    """(sums, widths) of a window cut at the sorted break-points br[:nb] (nb >= 2): each
    piece longer than ``tiny`` [cm] classified at its midpoint and added to its run
    (:func:`_add_piece`), the new region's intervals to ``reg``. Out of line: the one copy
    of the piece loop, for the break-points of :func:`_split` and :func:`_frictional`."""
    a0, a1, a2, s0, s1 = fp
    mu, c = kmc[2], kmc[3]
    run = NO_RUN
    for p in range(nb):
        # after the last piece, an empty one of no region (code 0) ends the last run
        end = p + 1 == nb
        a = br[p]
        b = a if end else br[p + 1]
        if not end and b - a <= tiny:
            continue
        xm = 0.5 * (a + b)
        fs = s0 + xm * s1
        code = 0 if end else classify(a0 + xm * (a1 + xm * a2), fs, c, mu, _inside(eff, n_eff, xm))
        run = _add_piece(run, a, b, code, fs, 2.0 * tiny, reg, coef, kmc, eta_dt)
    return run[0], run[4]


@kernel  # out of line, like _split: inlined it tripled the cold first step
def _frictional(lo, hi, fp, mu, work):
    """The break-points of region I = [lo, hi] of a cohesionless contact with friction (c = 0,
    mu > 0) to work[_W_BR:], sorted; returns how many (6). Those of :func:`_split` here are
    lo, hi and the roots where |f_s| = mu f_n (eq. 6, :func:`coulomb_roots`, unused ones at
    hi), so the pieces are the same to the bit."""
    br = work[_W_BR:_W_TMP]
    for k in range(2):
        _, r1, r2 = coulomb_roots(1.0 - 2.0 * k, lo, hi, fp, mu)  # f_s = +mu f_n, then -mu f_n
        br[2 * k + 1] = r1
        br[2 * k + 2] = r2
    br[0] = lo
    br[1], br[2], br[3], br[4] = sorted4(br[1], br[2], br[3], br[4])
    br[5] = hi
    return 6


@kernel
def _split(lo, hi, region_i, fp, kmc, eff, n_eff, work):
    """The break-points of the window [lo, hi] to work[_W_BR:], sorted; returns how many:
    its ends, the ends of region I and of the III intervals (eff[:2 n_eff]) inside it, and
    the roots there of the tensile limit (eq. 7) and of the Mohr-Coulomb lines (eq. 6)."""
    has_i, x1, x2 = region_i
    a0, a1, a2, s0, s1 = fp
    mu, c = kmc[2], kmc[3]
    br = work[_W_BR:_W_TMP]
    nb = 0
    br[nb] = lo
    br[nb + 1] = hi
    nb += 2
    if has_i:
        if lo < x1 < hi:
            br[nb] = x1
            nb += 1
        if lo < x2 < hi:
            br[nb] = x2
            nb += 1
    tmp = work[_W_TMP:_W_POLY]
    poly = work[_W_POLY:_W_ROOTS]
    rw = work[_W_ROOTS:W_REGION]
    if n_eff > 0:
        for k in range(2 * n_eff):
            if lo < eff[k] < hi:
                br[nb] = eff[k]
                nb += 1
        # f_n^2 + f_s^2 - c^2 (quartic): the tensile limit, eq. (7); skipped when a bound of
        # |f_n| and |f_s| on the window shows it has no root there
        wl = max(lo, eff[0])
        wr = min(hi, eff[2 * n_eff - 1])
        if _tension_limit_reached(a0, a1, a2, s0, s1, c, wl, wr):
            poly[0] = a0 * a0 + s0 * s0 - c * c
            poly[1] = 2.0 * a0 * a1 + 2.0 * s0 * s1
            poly[2] = a1 * a1 + 2.0 * a0 * a2 + s1 * s1
            poly[3] = 2.0 * a1 * a2
            poly[4] = a2 * a2
            nr = real_roots(poly, 4, wl, wr, tmp, rw)
            for k in range(nr):
                br[nb] = tmp[k]
                nb += 1
    if has_i and (c > 0.0 or mu > 0.0):
        # Mohr-Coulomb lines f_s = ±(c + mu f_n) inside region I, eq. (6); with c = mu = 0
        # both are f_s = 0 and the cap is f_s = 0 on either side: no break-point
        for sgn in (1.0, -1.0):
            poly[0] = s0 - sgn * (c + mu * a0)
            poly[1] = s1 - sgn * mu * a1
            poly[2] = -sgn * mu * a2
            nr = roots_le2(poly, 2, x1, x2, tmp)
            for k in range(nr):
                br[nb] = tmp[k]
                nb += 1
    # insertion sort of the break-points
    for p in range(1, nb):
        v = br[p]
        q = p - 1
        while q >= 0 and br[q] > v:
            br[q + 1] = br[q]
            q -= 1
        br[q + 1] = v
    return nb


@kernel
def _sampled(reg, lo, hi, n, coef, kmc, eta_dt, fp, eff, n_eff):
    """(sums, widths) of the midpoint rule with n cells over [lo, hi]."""
    a0, a1, a2, s0, s1 = fp
    mu, c = kmc[2], kmc[3]
    h = (hi - lo) / n
    e = _half_inv(kmc[1])
    sums = NO_SUMS
    widths = NO_WIDTHS
    for k in range(n):
        x = lo + (k + 0.5) * h
        fn = a0 + x * (a1 + x * a2)
        fs = s0 + x * s1
        code = classify(fn, fs, c, mu, _inside(eff, n_eff, x))
        if code == 1 or code == 2 or code == 3:
            sums = _point(sums, x, h, code, 1.0 if fs >= 0.0 else -1.0, coef, kmc, eta_dt, e)
        elif code == 4:  # the cell's springs failed (see _released)
            sums = _failed(sums, h * _spring_energy(x, coef, kmc))
        widths = _record(reg, x - 0.5 * h, x + 0.5 * h, code, 1e-9 * h, widths)
    return sums, widths
