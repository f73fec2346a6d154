"""Contact geometry and resultants: from element states to u(x) polynomials and back to forces.

Element-element (docs/MODEL.md: n points from i to j, x runs along e_t = z × e_n.
    delta   = r_i + r_j - d                              [cm]  geometric overlap (A1)
    r_i'    = r_i - delta r_j/(r_i + r_j)                [cm]  eq. (1); r_j' likewise
    theta_i = (alpha_i - alpha_i0) - (phi - phi0)        [rad] relative rotation of i
Element-wall (docs/MODEL.md: the wall is an element of infinite radius; r_i' = h, and
the tangential field carries the sliding integral s_w [cm].

1 - cos(theta) is never computed as 1 minus cos(theta): that form loses every digit of u_n
when theta ~ 1e-8 (docs/MODEL.md :func:`sin_one_minus_cos` gives both functions of
a rotation at once, from their Taylor series for the small angles of a contact (cheaper than
the libm calls, which took a tenth of a contact row), and from libm's sin and
2 sin^2(theta/2) beyond.
"""

from __future__ import annotations

import math

from cem_core import status
from cem_core.contact.layout import VARIANT_CONSISTENT
from cem_core.jit import inline_kernel

SERIES_MAX = 0.25
"""|theta| [rad] up to which :func:`sin_one_minus_cos` sums the series: there the first
omitted terms, theta^13/13! and theta^14/14!, are below 1e-17 of the sums (a tenth of an
ulp). Against 60-digit values at 10,001 points of (0, 0.25], the worst errors are 0.57 ulp
for sin and 1.43 ulp for 1 - cos (libm's sin and 2 sin^2(theta/2): 0.49 and 1.46).
Rotations of a tenth of a radian and more are common where nothing resists them (a
frictionless contact's discs turn freely): the row lanes (:mod:`cem_core.dynamics.lanes`)
serve rotations up to here."""


@inline_kernel
def sin_series(theta):
    """(sin(theta), 1 - cos(theta)) from their Taylor series: |theta| <= SERIES_MAX only.

    Estrin's scheme: the powers and the pairs of terms are computed side by side, so the
    chain of dependent operations is half as long as Horner's. No branch: the row lanes
    (:mod:`cem_core.dynamics.lanes`) evaluate it four rows at a time.
    """
    t2 = theta * theta
    t4 = t2 * t2
    s = theta + (theta * t2) * (
        ((-1.0 / 6.0) + t2 * (1.0 / 120.0))
        + t4 * ((-1.0 / 5040.0) + t2 * (1.0 / 362880.0) + t4 * (-1.0 / 39916800.0))
    )
    omc = 0.5 * t2 + t4 * (
        ((-1.0 / 24.0) + t2 * (1.0 / 720.0))
        + t4 * ((-1.0 / 40320.0) + t2 * (1.0 / 3628800.0) + t4 * (-1.0 / 479001600.0))
    )
    return s, omc


@inline_kernel
def sin_one_minus_cos(theta):
    """(sin(theta), 1 - cos(theta)), both without cancellation."""
    if abs(theta) <= SERIES_MAX:
        return sin_series(theta)
    h = math.sin(0.5 * theta)
    return math.sin(theta), 2.0 * h * h


@inline_kernel
def pair_polynomials(delta, rot_i, rot_j, r_i, r_j):
    """(A0, A1, A2, B0, B1), r_i', r_j' of eqs. (1)-(3), with rot_i = (sin theta_i,
    1 - cos theta_i) and rot_j likewise."""
    R = r_i + r_j
    inv_R = 1.0 / R
    r_star = r_i * r_j * inv_R
    ri_p = r_i - delta * r_j * inv_R
    rj_p = r_j - delta * r_i * inv_R
    si, ci = rot_i
    sj, cj = rot_j
    A0 = delta - ri_p * ci - rj_p * cj
    A1 = sj - si
    A2 = -0.5 / r_star
    B0 = -ri_p * si - rj_p * sj
    B1 = ci - cj
    return (A0, A1, A2, B0, B1), ri_p, rj_p


@inline_kernel
def pair_coefficients(delta, theta_i, theta_j, r_i, r_j):
    """(A0, A1, A2, B0, B1), r_i', r_j' of eqs. (1)-(3) for an element pair."""
    return pair_polynomials(delta, sin_one_minus_cos(theta_i), sin_one_minus_cos(theta_j), r_i, r_j)


@inline_kernel
def wall_coefficients(delta, theta_i, r_i, s_w):
    """(A0, A1, A2, B0, B1) and r_i' for an element-wall contact (docs/MODEL.md"""
    ri_p = r_i - delta
    si, ci = sin_one_minus_cos(theta_i)
    return (delta - ri_p * ci, -si, -0.5 / r_i, -ri_p * si + s_w, ci), ri_p


@inline_kernel
def resultants(F_n, F_s, M, M_s, theta_i, theta_j, ri_p, rj_p, wi, wj, d, variant):
    """Normal force, shear force and torques on i and j from the integrals of eq. (10).

    Paper law (default): T_i = M + r_i' F_s, T_j = -M + r_j' F_s (docs/MODEL.md, A3).
    Energy-consistent variant (ours, not the paper's; docs/MODEL.md item 3): the
    forces are the exact gradients of U, with F_s = (T_i + T_j)/d for a pair.
    wi = r_j/(r_i + r_j) and wj = r_i/(r_i + r_j) (1 and 0 for a wall, where d is unused
    and F_s stays the sliding resultant).
    Returns (F_n, F_s, T_i, T_j): the force on i is -F_n e_n + F_s e_t.
    """
    if variant != VARIANT_CONSISTENT:
        return F_n, F_s, M + ri_p * F_s, -M + rj_p * F_s
    si, ci = sin_one_minus_cos(theta_i)
    sj, cj = sin_one_minus_cos(theta_j)
    cos_i = 1.0 - ci
    cos_j = 1.0 - cj
    fn_c = F_n * (1.0 + wi * ci + wj * cj) + F_s * (wi * si + wj * sj)
    ti = cos_i * M + ri_p * si * F_n - si * M_s + ri_p * cos_i * F_s
    tj = -cos_j * M + rj_p * sj * F_n + sj * M_s + rj_p * cos_j * F_s
    fs_c = (ti + tj) / d if d > 0.0 else F_s
    return fn_c, fs_c, ti, tj


AXIS_SERIES_MAX = 0.03
"""|sin| of an axis turn up to which :func:`axis_turn` sums the asin series: there the first
omitted term, 63 y^11 / 2816, is below 1.4e-17 of the sum (an eighth of an ulp). The wider
the range, the less often a contact re-anchors, a step that leaves the row lanes."""


@inline_kernel
def axis_turn(n0x, n0y, ex, ey):
    """(angle [rad] from the unit axis n0 to the unit axis e, far).

    For a turn with |sin| <= AXIS_SERIES_MAX (an axis within a few steps of its anchor) the
    angle is the asin series of y = n0 x e, with no division: for unit vectors y is the sine
    to round-off. Beyond, it is libm's atan2 and ``far`` is True: the caller then re-anchors
    at e, so that later turns are small again.
    """
    y = n0x * ey - n0y * ex
    x = n0x * ex + n0y * ey
    if x > 0.0 and abs(y) <= AXIS_SERIES_MAX:
        return asin_series(y), False
    return math.atan2(y, x), True


@inline_kernel
def asin_series(y):
    """asin(y) from its series: |y| <= AXIS_SERIES_MAX only (no branch, like sin_series)."""
    y2 = y * y
    return y + (y * y2) * (
        ((1.0 / 6.0) + y2 * (3.0 / 40.0)) + (y2 * y2) * ((5.0 / 112.0) + y2 * (35.0 / 1152.0))
    )


@inline_kernel
def limit_status(theta_i, theta_j, theta_max, delta, r_min, fx, fy, torques):
    """Status bits of a contact row's step: a rotation beyond theta_max [rad], an overlap
    beyond half the smaller radius r_min [cm], a force fx, fy [dyn] or a torque sum [dyn cm]
    that is not finite."""
    st = 0
    if abs(theta_i) > theta_max or abs(theta_j) > theta_max:
        st |= status.ROTATION_LIMIT
    if delta > 0.5 * r_min:
        st |= status.OVERLAP_LIMIT
    if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(torques)):
        st |= status.NON_FINITE
    return st
