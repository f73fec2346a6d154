"""A contact record that starts: the step a pair comes into contact, or comes back (sec. 2.4).

Two kernels start pair records, the same way: :func:`cem_core.dynamics.contacts.pair_row`,
and the lanes' gather (:func:`cem_core.dynamics.lanes.gather_lanes`), which starts them so
that the SIMD lanes serve a record's first step as well. The element-wall row starts its
records itself, with the b(t - dt) rule of :func:`restart_width`.

The rotation anchor (``rotation_anchor``, ours, not the paper's: docs/AMBIGUITIES.md C16)
re-anchors a pair record whose two discs have turned together against the line of centres
(:func:`fold_rotation`) and, with its ``roll`` bound (C17), lets the discs of one that have
rolled on each other roll on to a new contact location (:func:`fold_roll`); :func:`fold_due`
says which, :func:`fold_record` does it.
"""

from __future__ import annotations

import math

from cem_core.contact.layout import (
    FLAG_ACTIVE,
    FLAG_HAS_C0,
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
    S_C0,
    S_III,
    S_NC0,
)
from cem_core.contact.pair import pair_coefficients, wall_coefficients
from cem_core.jit import inline_kernel, kernel

APART = 1.0 + 1e-10
"""Squared distance over (r_i + r_j)^2 [-] beyond which d > r_i + r_j holds whatever the
rounding of d^2, (r_i + r_j)^2 and the square root (each within 2^-53): the rows that stay
apart skip the square root and give the same result as when they take it."""

FOLD_COMMON = 1
""":func:`fold_due` bit: fold the rotation common to both discs (:func:`fold_rotation`)."""
FOLD_ROLL = 2
""":func:`fold_due` bit: cut back the rolling of the discs on each other (:func:`fold_roll`)."""


@inline_kernel
def restart_width(h, delta, delta_prev):
    """b(t - dt) of a record that starts now (docs/AMBIGUITIES.md C2).

    A first touch or a re-approach (delta growing) starts with b = 0, so eq. (5) takes the
    elastic width (A8). A pair whose region emptied while it still overlaps and that keeps
    separating restarts with the width it had when it separated: it does not get the wide
    elastic width, whose small eta would push it apart again at every step.
    """
    if not 0.0 < delta < delta_prev:
        h[H_BPREV] = 0.0


@inline_kernel
def start_pair(h, i, j, dx, dy, R, delta, en, state, r, dt):
    """Start the record ``h`` of pair (i, j) at this step: the reference angles alpha_i0 and
    alpha_j0, the anchor n-axis en = (enx, eny), phi - phi0 = 0, no region III, and
    u(t - dt) from the geometry of the previous step, x - dt v (b(t - dt) by
    :func:`restart_width`).

    dx, dy = x_j - x_i [cm]; R = r_i + r_j and delta = R - d [cm]; state the step's
    Kinematics (:mod:`cem_core.dynamics.bundles`); r [cm]; dt [s].
    """
    v, alpha = state.v, state.alpha
    h[H_FLAGS] = float(FLAG_ACTIVE)
    h[H_ALPHA_I0] = alpha[i]
    h[H_ALPHA_J0] = alpha[j]
    h[H_N0X] = en[0]
    h[H_N0Y] = en[1]
    h[H_PHI] = 0.0
    h[H_SW] = 0.0
    h[H_NIII] = 0.0
    dxp = dx - dt * (v[j, 0] - v[i, 0])
    dyp = dy - dt * (v[j, 1] - v[i, 1])
    delta_prev = R - math.sqrt(dxp * dxp + dyp * dyp)
    restart_width(h, delta, delta_prev)
    prev, _, _ = pair_coefficients(delta_prev, 0.0, 0.0, r[i], r[j])
    for q in range(5):
        h[H_A0P + q] = prev[q]


@kernel  # a call, not inlined: a record starts once, and the wall row compiles without it
def start_wall(h, alpha_i, delta, delta_prev, r_i):
    """Start the element-wall record ``h`` at this step: the reference angle alpha_i [rad],
    no shear offset, no region III, and u(t - dt) from the overlap delta_prev [cm] of the
    previous step (b(t - dt) by :func:`restart_width`); delta [cm] is the overlap now."""
    h[H_FLAGS] = float(FLAG_ACTIVE)
    h[H_ALPHA_I0] = alpha_i
    h[H_SW] = 0.0
    h[H_NIII] = 0.0
    restart_width(h, delta, delta_prev)
    prev, _ = wall_coefficients(delta_prev, 0.0, r_i, 0.0)
    for q in range(5):
        h[H_A0P + q] = prev[q]


@inline_kernel
def pair_axis(dx, dy, d):
    """The unit n-axis (enx, eny) from i to j, for dx, dy = x_j - x_i and d = |x_j - x_i|
    [cm]; coincident centres (d = 0) take +X: any axis is as good."""
    if d > 0.0:
        inv_d = 1.0 / d
        return dx * inv_d, dy * inv_d
    return 1.0, 0.0


@inline_kernel
def starts_now(h, i, j, dx, dy, state, r, dt):
    """Whether the idle record ``h`` of pair (i, j) starts at this step, started if so, as
    :func:`cem_core.dynamics.contacts.pair_row` starts it: when the pair overlaps
    (delta > 0). A record that does not start is left as it is (an idle row)."""
    d_sq = dx * dx + dy * dy
    R = r[i] + r[j]
    if d_sq > R * R * APART:
        return False
    d = math.sqrt(d_sq)
    delta = R - d
    if not delta > 0.0:
        return False
    start_pair(h, i, j, dx, dy, R, delta, pair_axis(dx, dy, d), state, r, dt)
    return True


@inline_kernel
def fold_due(h, alpha_i, alpha_j, r_i, r_j, dx, dy, anchor):
    """Which folds the active pair record ``h`` takes at this step, as FOLD_* bits (0: none).
    anchor = (bound, roll) [rad], inf when off.

    FOLD_COMMON: the part of theta_i, theta_j common to both discs, their r-weighted mean,
    exceeds ``bound``. The mean is estimated without a square root or a division,
    (r_i + r_j) mean ~ the record's share minus n0 x (dx, dy), which is d sin(turn from the
    anchor axis). FOLD_ROLL: |theta_j - theta_i| = |(alpha_j - alpha_j0) - (alpha_i -
    alpha_i0)|, in which phi cancels, exceeds ``roll``. The lanes' gather and
    :func:`cem_core.dynamics.contacts.pair_row` evaluate both on the same inputs and so take
    the same decision. alpha_i, alpha_j [rad]; r_i, r_j and dx, dy = x_j - x_i [cm].
    """
    bound, roll = anchor
    due = 0
    turned_i = alpha_i - h[H_ALPHA_I0]
    turned_j = alpha_j - h[H_ALPHA_J0]
    if bound < math.inf:
        R = r_i + r_j
        share = r_i * turned_i + r_j * turned_j - R * h[H_PHI]
        turn = h[H_N0X] * dy - h[H_N0Y] * dx
        if abs(share - turn) > bound * R:
            due |= FOLD_COMMON
    if abs(turned_j - turned_i) > roll:
        due |= FOLD_ROLL
    return due


@inline_kernel
def fold_record(h, spill, due, theta_i, theta_j, delta, r_i, r_j, anchor):
    """The folds ``due`` (:func:`fold_due`, anchor = (bound, roll) [rad]) of the pair record
    ``h`` (spill row ``spill``), rolling first: returns the new (theta_i, theta_j) [rad]."""
    if due & FOLD_ROLL:
        theta_i, theta_j = fold_roll(h, spill, theta_i, theta_j, delta, r_i, r_j, anchor[1])
    if due & FOLD_COMMON:
        theta_i, theta_j = fold_rotation(h, theta_i, theta_j, delta, r_i, r_j)
    return theta_i, theta_j


@kernel  # a call, not inlined: the rare path stays out of the scalar row's code
def fold_rotation(h, theta_i, theta_j, delta, r_i, r_j):
    """Re-anchor the pair record ``h`` (ours, not the paper's: docs/AMBIGUITIES.md C16): take
    the part of theta_i, theta_j [rad] common to both discs, their r-weighted mean c, out of
    the rotations, and return the new (theta_i - c, theta_j - c).

    c is the turn of the line of centres against both discs (a sliding pair has
    theta_i = theta_j = -(phi - phi0)); in eqs. (2)-(3) it costs u_n r'(1 - cos theta) on
    each side, an overlap the springs lose although the discs still overlap by delta [cm].
    What the springs hold is kept: u_s(x = 0) = B0 through the shear offset H_SW (u_s is the
    tangential spring stretch, no slip is released), theta_j - theta_i (the bending), and the
    region III labels (x is measured along the current contact plane, which does not move).
    u(t - dt) is shifted by the change, so that the dashpots see none. Only u_n regains the
    r'(1 - cos) terms, a jump of about (r_i + r_j) c^2 / 2 in A0, and B1, A1 change at second
    order.
    """
    c = (r_i * theta_i + r_j * theta_j) / (r_i + r_j)
    before, _, _ = pair_coefficients(delta, theta_i, theta_j, r_i, r_j)
    ti = theta_i - c
    tj = theta_j - c
    after, _, _ = pair_coefficients(delta, ti, tj, r_i, r_j)
    offset = h[H_SW]
    new_offset = after[3] - (before[3] - offset)
    h[H_SW] = new_offset
    h[H_ALPHA_I0] += c
    h[H_ALPHA_J0] += c
    for q in range(5):
        jump = after[q] - before[q]
        if q == 3:  # B0 minus the offset is what the law sees: unchanged up to round-off
            jump = (after[3] - new_offset) - (before[3] - offset)
        h[H_A0P + q] += jump
    return ti, tj


@kernel  # a call, not inlined: the rare path stays out of the scalar row's code
def fold_roll(h, spill, theta_i, theta_j, delta, r_i, r_j, roll):
    """Let the discs of the pair record ``h`` roll on (ours, not the paper's:
    docs/AMBIGUITIES.md C17): their rolling on each other, theta_j - theta_i [rad], is cut
    back to +-``roll`` [rad] about the r-weighted mean c of theta_i, theta_j (the common
    part stays for :func:`fold_rotation`), and the labels follow the material points:
    x' = x - s. Returns the new (theta_i, theta_j).

    In eqs. (2)-(3) rolling moves the vertex of u_n, the compressed zone, to x = r* (sin
    theta_j - sin theta_i), and F_n pushes there: a rolling moment F_n r* (sin theta_j -
    sin theta_i) that grows without bound, its lever arm past the discs' edge at large
    theta. Cut back, the vertex sits at most at r* sin-difference of ``roll`` (the moment
    saturates: a rolling-resistance limit), and the zone beyond is a new contact location
    on both surfaces. s = r* (A1 - A1') shifts u by exactly what its slope loses, so every
    spring keeps its stretch at its material point: u_n'(x') = u_n(x' + s) with A1', A2
    exact and A0' within O(theta^4) (the parallel-axis identity of the r theta^2 terms),
    u_s' through the shear offset H_SW (but for the second-order slope cos theta_j - cos
    theta_i). Region III and Type 3's C0 shift with their labels; delta is kept. u(t - dt)
    is shifted alike, so the dashpots see no change. delta, r_i, r_j [cm].
    """
    R = r_i + r_j
    c = (r_i * theta_i + r_j * theta_j) / R
    keep = roll / abs(theta_j - theta_i)
    ti = c + keep * (theta_i - c)
    tj = c + keep * (theta_j - c)
    before, _, _ = pair_coefficients(delta, theta_i, theta_j, r_i, r_j)
    after, _, _ = pair_coefficients(delta, ti, tj, r_i, r_j)
    s = (before[1] - after[1]) * (r_i * r_j / R)
    moved = _moved(before, s)
    offset = h[H_SW]
    new_offset = after[3] - (moved[3] - offset)
    h[H_SW] = new_offset
    _refit(h, after, moved, s, (after[3] - new_offset) - (moved[3] - offset))
    h[H_ALPHA_I0] += theta_i - ti
    h[H_ALPHA_J0] += theta_j - tj
    _shift_labels(h, spill, s)
    return ti, tj


@kernel  # a call, not inlined: the rare path stays out of the wall row's code
def fold_wall_roll(h, spill, theta_i, delta, r_i, roll):
    """:func:`fold_roll` for the element-wall record ``h``: the wall is a disc of infinite
    radius that does not turn, so theta_i [rad] is all rolling, cut back to +-``roll``
    [rad]; the vertex of u_n moves from x = -r_i sin theta_i to -r_i sin(roll), and the
    sliding integral s_w takes up what B0 loses, so u_s keeps its stretch. Returns the new
    theta_i. delta, r_i [cm]."""
    ti = math.copysign(roll, theta_i)
    before, _ = wall_coefficients(delta, theta_i, r_i, h[H_SW])
    after, _ = wall_coefficients(delta, ti, r_i, 0.0)
    s = (before[1] - after[1]) * r_i  # the vertex -A1 / (2 A2) of u_n moves by s
    moved = _moved(before, s)
    h[H_SW] = moved[3] - after[3]
    after = (after[0], after[1], after[2], moved[3], after[4])
    _refit(h, after, moved, s, 0.0)
    h[H_ALPHA_I0] += theta_i - ti
    _shift_labels(h, spill, s)
    return ti


@inline_kernel
def _moved(coef, s):
    """The coefficients (A0, A1, A2, B0, B1) of u(x + s) [s in cm]."""
    a0, a1, a2, b0, b1 = coef
    return a0 + s * (a1 + s * a2), a1 + 2.0 * s * a2, a2, b0 + s * b1, b1


@inline_kernel
def _refit(h, after, moved, s, b0_jump):
    """u(t - dt) of the record ``h`` at the labels moved by s [cm], plus the jump of the
    fit this step (after - moved; ``b0_jump`` for B0), so that u(t) - u(t - dt), what the
    dashpots see, is that of the same material points."""
    prev = _moved((h[H_A0P], h[H_A0P + 1], h[H_A0P + 2], h[H_A0P + 3], h[H_A0P + 4]), s)
    for q in range(5):
        h[H_A0P + q] = prev[q] + (b0_jump if q == 3 else after[q] - moved[q])


@inline_kernel
def _shift_labels(h, spill, s):
    """Region III and Type 3's C0 of the record ``h`` (spill row ``spill``) at labels x - s."""
    n = int(h[H_NIII])
    if n > 0:
        h[H_III] -= s
        h[H_III + 1] -= s
    for q in range(2 * n - 2):
        spill[S_III + q] -= s
    if int(h[H_FLAGS]) & FLAG_HAS_C0:
        for q in range(2 * int(spill[S_NC0])):
            spill[S_C0 + q] -= s


@inline_kernel
def shear_offset(cur, h):
    """The pair's u coefficients ``cur`` (A0..B1 of :func:`pair_coefficients`) with the shear
    offset of :func:`fold_rotation` taken from B0: the same bits when it is 0 (x - 0 = x,
    also for x = -0)."""
    return cur[0], cur[1], cur[2], cur[3] - h[H_SW], cur[4]


@inline_kernel
def continue_overlapping(h, delta, approach):
    """For the energy-consistent variant: an element-wall record whose region emptied while
    the element still overlaps the wall (delta > 0 [cm]) and keeps leaving it (approach =
    d delta / dt < 0 [cm/s]) stays active with an empty region III, its reference angle kept,
    so that the energy it holds stays continuous (docs/AMBIGUITIES.md C2); one that
    approaches again restarts (A15)."""
    if delta > 0.0 and approach < 0.0 and not int(h[H_FLAGS]) & FLAG_ACTIVE:
        h[H_FLAGS] = float(FLAG_ACTIVE)


@kernel  # a call, not inlined: the energy-consistent variant's alone
def rereference_empty(h, i, j, delta, en, alpha, r, mean):
    """For the energy-consistent variant: a pair record whose region emptied while the pair
    still overlaps (delta > 0 [cm]) stays active with an empty region III, re-referenced to
    the smallest rotations that keep it empty, theta_i = theta_j = +-acos(1 - delta / d)
    about the current axis en (then u_n <= 0, its maximum 0 at x = 0), of the sign opposite
    to ``mean`` [rad], the mean rotation that emptied it, so that the rotation that goes on
    (a frictionless pair's spin) takes the new one back towards 0. Its energy stays
    continuous (U = 0), and a pair that approaches again is seen at once. Restarted at
    theta = 0 (A15) it took the energy of the plain overlap from nowhere at every restart;
    kept at its own rotations it could miss a growing overlap (docs/AMBIGUITIES.md C2).
    u(t - dt) of the next step is u now in the new frame."""
    if not delta > 0.0 or int(h[H_FLAGS]) & FLAG_ACTIVE:
        return
    d = r[i] + r[j] - delta
    theta = math.acos(max(-1.0, 1.0 - delta / d))
    theta = theta if mean < 0.0 else -theta
    h[H_FLAGS] = float(FLAG_ACTIVE)
    h[H_ALPHA_I0] = alpha[i] - theta
    h[H_ALPHA_J0] = alpha[j] - theta
    h[H_N0X] = en[0]
    h[H_N0Y] = en[1]
    h[H_PHI] = 0.0
    h[H_SW] = 0.0  # no shear offset of the rotation anchor in the new frame
    now, _, _ = pair_coefficients(delta, theta, theta, r[i], r[j])
    for q in range(5):
        h[H_A0P + q] = now[q]
