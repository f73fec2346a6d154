"""Real roots of polynomials of degree <= 4 on a finite interval.

The exact integrator splits the contact window at the roots of f_n (a concave quadratic), of
f_n^2 + f_s^2 - c^2 (a quartic) and of the Mohr-Coulomb lines f_s = ±(c + mu f_n)
(quadratics). Roots are isolated by the derivative cascade: between consecutive roots of p'
the polynomial p is monotone, so each sign change brackets exactly one root, which a
safeguarded Newton iteration finds to round-off. Coefficients are stored lowest order first:
p(x) = c[0] + c[1] x + c[2] x^2 + ...
"""

from __future__ import annotations

import math

from cem_core.jit import inline_kernel, kernel

_MAX_ITER = 80


@inline_kernel
def horner(c, deg, x):
    """p(x) for coefficients c[0..deg]."""
    y = c[deg]
    for k in range(deg - 1, -1, -1):
        y = y * x + c[k]
    return y


@inline_kernel
def _horner_d(c, deg, x):
    """(p(x), p'(x))."""
    y = c[deg]
    dy = 0.0
    for k in range(deg - 1, -1, -1):
        dy = dy * x + y
        y = y * x + c[k]
    return y, dy


@kernel
def _bracketed(c, deg, a, b, fa):
    """The root of p in [a, b] where p(a) = fa and p(b) have opposite signs."""
    lo, hi = a, b
    flo = fa
    x = 0.5 * (lo + hi)
    for _ in range(_MAX_ITER):
        fx, dfx = _horner_d(c, deg, x)
        if fx == 0.0:
            return x
        if (fx < 0.0) == (flo < 0.0):
            lo, flo = x, fx
        else:
            hi = x
        step_ok = dfx != 0.0
        if step_ok:
            xn = x - fx / dfx
            step_ok = lo < xn < hi
        x_new = xn if step_ok else 0.5 * (lo + hi)
        if abs(x_new - x) <= 1e-15 * (abs(x) + abs(hi - lo)) or hi - lo <= 1e-300:
            return x_new
        x = x_new
    return x


@inline_kernel
def _effective_degree(c, deg):
    """The degree once exactly-zero leading coefficients are dropped."""
    d = deg
    while d > 0 and c[d] == 0.0:
        d -= 1
    return d


@inline_kernel
def roots_le2(c, deg, lo, hi, out):
    """Roots in (lo, hi) of a polynomial of degree <= 2 (closed form, stable quadratic)."""
    d = _effective_degree(c, deg)
    if d == 0:
        return 0
    if d == 1:
        x = -c[0] / c[1]
        if lo < x < hi:
            out[0] = x
            return 1
        return 0
    ok, x1, x2 = quadratic_roots(c[0], c[1], c[2])
    if not ok:
        return 0
    n = 0
    if lo < x1 < hi:
        out[n] = x1
        n += 1
    if lo < x2 < hi and x2 != x1:
        out[n] = x2
        n += 1
    return n


@inline_kernel
def _between(c, d, lo, hi, crit, nc, out):
    """Roots of p (degree d) given the sorted roots ``crit[:nc]`` of p' in (lo, hi)."""
    n = 0
    a = lo
    fa = horner(c, d, a)
    for k in range(nc + 1):
        b = crit[k] if k < nc else hi
        fb = horner(c, d, b)
        if fa == 0.0 and a > lo:
            out[n] = a
            n += 1
        elif (fa < 0.0) != (fb < 0.0) and fb != 0.0:
            out[n] = _bracketed(c, d, a, b, fa)
            n += 1
        a, fa = b, fb
    return n


WORK = 23
"""Scratch floats real_roots needs: p and its derivatives down to degree 2 (5 each), and two
lists of roots (4 each)."""


@inline_kernel
def real_roots(c, deg, lo, hi, out, work):
    """Write the sorted real roots of p (degree <= 4) in the open interval (lo, hi) to ``out``.

    ``work`` is scratch of at least WORK floats (kernels pass a per-thread row, so the hot
    loop allocates nothing). Returns how many roots were written. Double roots that do not
    change sign are missed; they change the contact integrals only on a set of measure zero
    (docs/MODEL.md

    The derivative cascade is a loop over its levels: the derivative of degree <= 2 in
    closed form, then each p^(k) from the roots of p^(k+1) that bracket its own, up to p.
    Where this is inlined, each solver is one copy (Numba types an inlined helper again
    at every call site).
    """
    d = _effective_degree(c, deg)
    top = max(d - 2, 0)  # p^(top) has degree <= 2
    for q in range(d + 1):
        work[q] = c[q]
    for k in range(1, top + 1):  # p^(k) at work[5 k:], its degree d - k
        for j in range(1, d - k + 2):
            work[5 * k + j - 1] = j * work[5 * (k - 1) + j]
    crit = work[15:19]
    nc = roots_le2(work[5 * top : 5 * top + 5], d - top, lo, hi, crit)
    for k in range(top - 1, -1, -1):
        odd = (top - k) % 2 == 1
        src = work[15:19] if odd else work[19:23]
        crit = work[19:23] if odd else work[15:19]
        nc = _between(work[5 * k : 5 * k + 5], d - k, lo, hi, src, nc, crit)
    for q in range(nc):
        out[q] = crit[q]
    return nc


@inline_kernel
def quadratic_roots(a0, a1, a2):
    """Both real roots (x1 <= x2) of a0 + a1 x + a2 x^2 with a2 != 0, and whether they exist."""
    disc = a1 * a1 - 4.0 * a2 * a0
    if disc <= 0.0:
        return False, 0.0, 0.0
    q = -0.5 * (a1 + math.copysign(math.sqrt(disc), a1))
    x1 = q / a2
    x2 = a0 / q if q != 0.0 else x1
    if x1 > x2:
        x1, x2 = x2, x1
    return True, x1, x2
