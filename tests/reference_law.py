"""Independent, slow, plain-NumPy reference for ONE evaluation of the CEM contact law.

Written only from the model description (docs ``docs/MODEL.md`` §1.3-1.5, 2.1-2.5, 3, 5 and the
Hisatake-Murakami-Mori paper).  It is deliberately naive: the contact line is sampled on a dense
uniform grid of labels ``x`` (cell midpoints) and everything -- displacement fields, distributed
forces, region membership, caps and integrals -- is evaluated point by point.  Its only purpose is
to check the fast kernel on random states; it is not meant to be used in a simulation.

Conventions (docs/MODEL.md-2.4)
-----------------------------------
* ``e_n`` points from i to j (for a wall: ``e_n = -N_w``), ``e_t = z x e_n``; the label ``x`` is
  measured along ``e_t`` from the crossing of the n-axis with the contact plane.
* ``u_n > 0`` is compression, ``u_s`` is the displacement of j relative to i along ``e_t``.
* ``f_n > 0`` pushes element i, ``f_s > 0`` turns element i counter-clockwise.

Fields (eqs. (1)-(3); §3 for walls; ``1 - cos`` is computed as ``2 sin^2(theta/2)``)
-------------------------------------------------------------------------------------
element-element::

    R = r_i + r_j,  r* = r_i r_j / R,  r_i' = r_i - delta r_j / R,  r_j' = r_j - delta r_i / R
    u_n = A0 + A1 x + A2 x^2:  A0 = delta - r_i'(1-cos th_i) - r_j'(1-cos th_j),
                               A1 = sin th_j - sin th_i,  A2 = -1/(2 r*)
    u_s = B0 + B1 x:           B0 = -r_i' sin th_i - r_j' sin th_j,  B1 = cos th_j - cos th_i

element-wall (``r_j`` and ``theta_j`` ignored)::

    r* = r_i,  r_i' = r_i - delta
    u_n = delta - x^2/(2 r_i) - x sin th_i - r_i'(1 - cos th_i)
    u_s = (1 - cos th_i) x - r_i' sin th_i + s_w

Previous field and the first step  (THE CHOICE MADE HERE -- read this)
----------------------------------------------------------------------
``prev`` is the dict of the previous step's coefficients ``{"A0","A1","A2","B0","B1"}`` of
``u(t - dt, x)``, evaluated at the *same label* x (A12; the previous ``r_i'``, ``r_j'`` and ``s_w``
are baked into these coefficients, §5.5(2)).  ``field_coefficients`` builds it from a state.

* ``prev=None`` means "no previous field is known": the reference then takes
  ``u(t - dt, x) := u(t, x)``, i.e. ``D = u - u_prev = 0`` and the dashpot term of eq. (4) vanishes
  for this evaluation (whatever b is).  It does NOT use ``u_prev = 0``.
* To reproduce docs/MODEL.md's first contact step (§4b: "f_n = k_n(delta - x^2/2r) + eta delta_dot",
  delta_1 ~ v dt/2, A8, A12), pass ``prev = field_coefficients(...)`` of the *previous step's
  geometry* (pre-contact, so its delta is negative: ``delta_prev = r_i + r_j - d(t - dt)``, and
  theta = 0 because the reference angles are set at contact start) together with ``b_prev = 0``.
  Then ``D_n = delta - delta_prev`` is uniform in x and eta is taken from the current elastic
  width, as below.

Damping (eq. (5), A8)::

    b   = b_prev            if b_prev > 0
        = |{x : u_n(x) >= 0}| (current elastic width, from u, not f)   otherwise
    eta_n = zeta_n 2 sqrt(m kn / b),  eta_s = zeta_s 2 sqrt(m ks / b);   eta = 0 if b == 0
    f_n = kn u_n + eta_n (u_n - u_n_prev)/dt,   f_s = ks u_s + eta_s (u_s - u_s_prev)/dt   (raw)

Regions (eqs. (8)-(9), A10, A22) on the raw f (damping included, uncapped f_s)::

    I   = {f_n >= 0}                    (f_n == 0 belongs to I)
    II  = {f_n <= 0 and hypot(f_n, f_s) <= |c|}
    III = union(region_iii) [intersected with union(c0) when c0 is not None: Type 3]
    C   = I | (II & III)

``c0=None`` is the Type 1/2 policy; ``c0=[]`` (Type 3, contact not present before compression)
means no tension anywhere.  Intervals are closed.

Caps: on I, ``|f_s|`` is capped at ``|c| + mu f_n`` keeping its sign (eq. (6)); on ``II & III`` the
raw values are used; points of III with ``f_n <= 0`` and ``hypot > |c|`` (eq. (7)) and points of II
outside III carry no force.

Integration: midpoint rule on ``n_points`` cells covering ``hull(I | III)`` (the roots of the
concave quadratic ``f_n`` are computed analytically), padded by ``1e-9`` of its width.  The grid is
built symmetric about the window centre, so mirrored inputs give an exactly mirrored grid.

Returned dict (all floats unless stated)
-----------------------------------------
``F_n, F_s, M, M_s, U``
    ``int_C f_n``, ``int_C f_s`` (capped), ``int_C f_n x``, ``int_C f_s x`` (capped f_s),
    ``int_C (kn u_n^2 + ks u_s^2)/2`` (elastic u, no damping).
``b_new``               ``|C|`` (store as next ``b_prev``).
``width_compressive``   ``|I|``.
``width_tensile``       ``|II & III|`` (bonded width; includes the measure-zero set f_n == 0).
``width_broken``        ``|{x in III : f_n <= 0 and hypot(f_n, f_s) > |c|}|`` (III after c0).
``width_slip``          ``|{x in I : |f_s| > |c| + mu f_n}|``.
``region``              list of disjoint, merged ``(lo, hi)`` tuples of C from the grid mask
                        (cell edges); the next step's ``region_iii``.  ``[]`` when separated.
``separated``           bool, ``b_new == 0``.
``Fi_n, Fi_t``          force on i along ``e_n`` and ``e_t``: ``-F_n`` and ``F_s``.
``T_i``                 ``M + r_i' F_s``.
``T_j``                 ``-M + r_j' F_s`` (element-element); ``None`` for a wall.
``consistent``          dict of the non-paper energy-consistent variant (§2.5 item 3), built from
                        the same integrated ``F_n, F_s, M, M_s``:
                        ``F_n = F_n[1 + (r_j/R)(1-cos th_i) + (r_i/R)(1-cos th_j)]
                                + F_s[(r_j/R) sin th_i + (r_i/R) sin th_j]``,
                        ``T_i = cos th_i M + r_i' sin th_i F_n - sin th_i M_s
                                + r_i' cos th_i F_s``,
                        ``T_j = -cos th_j M + r_j' sin th_j F_n + sin th_j M_s
                                + r_j' cos th_j F_s``,
                        ``F_s = (T_i + T_j)/(r_i' + r_j')`` (force along e_t).  Wall: the limit
                        ``r_j/R -> 1, r_i/R -> 0``, ``T_j = None``, ``F_s = F_s``.
``coeffs``              current ``{"A0","A1","A2","B0","B1"}`` (the next step's ``prev``).
``fn_poly, fs_poly``    raw distributed-force polynomials ``(p0, p1, p2)`` and ``(q0, q1)``.
``eta_n, eta_s, b_eta`` viscosities and the width b used in eq. (5).
``b_elastic``           ``|{u_n >= 0}|``.
``r_star, r_i_prime``   geometry; ``r_j_prime`` (``None`` for a wall).
``region_iii_eff``      III after the c0 intersection, as merged intervals.
``window, h, n_points`` the sampling window ``(lo, hi)``, cell width and cell count (``None``, 0.0,
                        0 when nothing could be in contact).
"""

from __future__ import annotations

import math

import numpy as np

COEFF_KEYS = ("A0", "A1", "A2", "B0", "B1")

__all__ = [
    "COEFF_KEYS",
    "contact_geometry",
    "elastic_width",
    "field_coefficients",
    "reference_contact",
]


def _omc(theta: float) -> float:
    """1 - cos(theta) without cancellation."""
    s = math.sin(0.5 * theta)
    return 2.0 * s * s


def contact_geometry(
    *, delta: float, r_i: float, r_j: float | None, wall: bool
) -> tuple[float, float, float | None]:
    """Return ``(r_star, r_i', r_j')`` from eq. (1) (pair) or §3 (wall; ``r_j'`` is ``None``)."""
    if r_i <= 0.0:
        raise ValueError("r_i must be > 0")
    if wall:
        return float(r_i), float(r_i - delta), None
    if r_j is None or r_j <= 0.0:
        raise ValueError("r_j must be > 0 for an element-element contact")
    R = r_i + r_j
    return r_i * r_j / R, r_i - delta * r_j / R, r_j - delta * r_i / R


def field_coefficients(
    *,
    delta: float,
    theta_i: float,
    theta_j: float,
    r_i: float,
    r_j: float | None,
    wall: bool,
    s_w: float = 0.0,
) -> dict[str, float]:
    """Coefficients of ``u_n = A0 + A1 x + A2 x^2`` and ``u_s = B0 + B1 x`` for one state."""
    r_star, rip, rjp = contact_geometry(delta=delta, r_i=r_i, r_j=r_j, wall=wall)
    omc_i = _omc(theta_i)
    sin_i = math.sin(theta_i)
    if wall:
        return {
            "A0": delta - rip * omc_i,
            "A1": -sin_i,
            "A2": -0.5 / r_star,
            "B0": -rip * sin_i + s_w,
            "B1": omc_i,
        }
    omc_j = _omc(theta_j)
    sin_j = math.sin(theta_j)
    return {
        "A0": delta - rip * omc_i - rjp * omc_j,
        "A1": sin_j - sin_i,
        "A2": -0.5 / r_star,
        "B0": -rip * sin_i - rjp * sin_j,
        "B1": omc_i - omc_j,  # = cos(theta_j) - cos(theta_i)
    }


def _nonneg_interval(p0: float, p1: float, p2: float) -> tuple[float, float] | None:
    """Closed interval where the concave quadratic p0 + p1 x + p2 x^2 (p2 < 0) is >= 0."""
    if not p2 < 0.0:
        raise ValueError("the x^2 coefficient of f_n must be negative (concave quadratic)")
    disc = p1 * p1 - 4.0 * p2 * p0
    if disc < 0.0:
        return None
    sq = math.sqrt(disc)
    q = -0.5 * (p1 + math.copysign(sq, p1))
    if q == 0.0:  # p1 == 0 and p0 == 0: double root at 0
        return (0.0, 0.0)
    x1 = q / p2
    x2 = p0 / q
    return (min(x1, x2), max(x1, x2))


def elastic_width(coeffs: dict[str, float]) -> float:
    """``|{x : u_n(x) >= 0}|`` for the u_n coefficients in ``coeffs``."""
    iv = _nonneg_interval(coeffs["A0"], coeffs["A1"], coeffs["A2"])
    return 0.0 if iv is None else iv[1] - iv[0]


def _merge(intervals) -> list[tuple[float, float]]:
    """Validate and merge a list of closed intervals into sorted disjoint ones."""
    out: list[list[float]] = []
    for lo, hi in sorted((float(a), float(b)) for a, b in intervals):
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
            raise ValueError(f"bad interval ({lo}, {hi})")
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(a, b) for a, b in out]


def _intersect(a: list[tuple[float, float]], b: list[tuple[float, float]]):
    out = []
    for a0, a1 in a:
        for b0, b1 in b:
            lo, hi = max(a0, b0), min(a1, b1)
            if lo <= hi:
                out.append((lo, hi))
    return _merge(out)


def _in_intervals(x: np.ndarray, intervals: list[tuple[float, float]]) -> np.ndarray:
    mask = np.zeros(x.shape, dtype=bool)
    for lo, hi in intervals:
        mask |= (x >= lo) & (x <= hi)
    return mask


def _mask_to_intervals(x: np.ndarray, h: float, mask: np.ndarray) -> list[tuple[float, float]]:
    """Maximal runs of True cells -> [(left edge, right edge), ...]."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return [
        (float(x[s] - 0.5 * h), float(x[e] + 0.5 * h)) for s, e in zip(starts, ends, strict=True)
    ]


def reference_contact(
    *,
    delta: float,
    theta_i: float,
    theta_j: float,
    r_i: float,
    r_j: float | None,
    wall: bool,
    s_w: float,
    prev: dict | None,
    region_iii: list[tuple[float, float]],
    c0: list[tuple[float, float]] | None,
    kn: float,
    ks: float,
    zeta_n: float,
    zeta_s: float,
    mu: float,
    c: float,
    m: float,
    dt: float,
    b_prev: float,
    n_points: int = 200_001,
) -> dict:
    """One evaluation of the CEM contact law on a dense grid; see the module docstring."""
    if dt <= 0.0:
        raise ValueError("dt must be > 0")
    if mu < 0.0:
        raise ValueError("mu must be >= 0")
    if m < 0.0 or b_prev < 0.0:
        raise ValueError("m and b_prev must be >= 0")
    if int(n_points) != n_points or n_points < 1:
        raise ValueError("n_points must be a positive integer")
    n_points = int(n_points)
    if wall:
        theta_j = 0.0
    r_star, rip, rjp = contact_geometry(delta=delta, r_i=r_i, r_j=r_j, wall=wall)
    cur = field_coefficients(
        delta=delta, theta_i=theta_i, theta_j=theta_j, r_i=r_i, r_j=r_j, wall=wall, s_w=s_w
    )
    prv = dict(cur) if prev is None else {k: float(prev[k]) for k in COEFF_KEYS}
    abs_c = abs(c)

    # --- damping, eq. (5) with the first-step rule (A8) ---------------------------------------
    b_el = elastic_width(cur)
    # A8 with the overlap floored at half this step's approach (docs/AMBIGUITIES.md C1)
    floored = {**cur, "A0": max(cur["A0"], 0.5 * abs(cur["A0"] - prv["A0"]))}
    b_eta = b_prev if b_prev > 0.0 else elastic_width(floored)
    if b_eta > 0.0:
        eta_n = zeta_n * 2.0 * math.sqrt(m * kn / b_eta)
        eta_s = zeta_s * 2.0 * math.sqrt(m * ks / b_eta)
    else:
        eta_n = eta_s = 0.0

    # --- raw distributed-force polynomials, eq. (4) -------------------------------------------
    p = tuple(kn * cur[k] + eta_n * (cur[k] - prv[k]) / dt for k in ("A0", "A1", "A2"))
    q = tuple(ks * cur[k] + eta_s * (cur[k] - prv[k]) / dt for k in ("B0", "B1"))

    # --- window = hull(I u III_eff) -----------------------------------------------------------
    iv_I = _nonneg_interval(*p)
    iii = _merge(region_iii)
    if c0 is not None:
        iii = _intersect(iii, _merge(c0))
    pieces = list(iii) + ([iv_I] if iv_I is not None else [])

    consistent_zero = {"F_n": 0.0, "T_i": 0.0, "T_j": None if wall else 0.0, "F_s": 0.0}
    out: dict = {
        "F_n": 0.0, "F_s": 0.0, "M": 0.0, "M_s": 0.0, "U": 0.0,
        "b_new": 0.0, "width_compressive": 0.0, "width_tensile": 0.0,
        "width_broken": 0.0, "width_slip": 0.0,
        "region": [], "separated": True,
        "Fi_n": 0.0, "Fi_t": 0.0, "T_i": 0.0, "T_j": None if wall else 0.0,
        "consistent": consistent_zero,
        "coeffs": cur, "fn_poly": p, "fs_poly": q,
        "eta_n": eta_n, "eta_s": eta_s, "b_eta": b_eta, "b_elastic": b_el,
        "r_star": r_star, "r_i_prime": rip, "r_j_prime": rjp,
        "region_iii_eff": iii,
        "window": None, "h": 0.0, "n_points": 0,
    }  # fmt: skip
    if not pieces:
        return out
    lo = min(a for a, _ in pieces)
    hi = max(b for _, b in pieces)
    if not hi > lo:  # only measure-zero sets can be in contact
        return out

    # --- grid: cell midpoints, built symmetric about the window centre -------------------------
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo) * (1.0 + 2e-9)
    h = 2.0 * half / n_points
    x = centre + (np.arange(n_points, dtype=np.float64) - 0.5 * (n_points - 1)) * h

    A0, A1, A2, B0, B1 = (cur[k] for k in COEFF_KEYS)
    u_n = A0 + A1 * x + A2 * x * x
    u_s = B0 + B1 * x
    f_n = p[0] + p[1] * x + p[2] * x * x
    f_s = q[0] + q[1] * x
    f_tot = np.hypot(f_n, f_s)

    in_I = f_n >= 0.0
    in_II = (f_n <= 0.0) & (f_tot <= abs_c)
    in_III = _in_intervals(x, iii)
    in_C = in_I | (in_II & in_III)

    cap = abs_c + mu * f_n  # used on I only, where f_n >= 0
    slip = in_I & (np.abs(f_s) > cap)
    f_s_app = np.where(slip, np.copysign(cap, f_s), f_s)
    broken = in_III & (f_n <= 0.0) & (f_tot > abs_c)

    fn_c = f_n[in_C]
    fs_c = f_s_app[in_C]
    xc = x[in_C]
    F_n = float(h * np.sum(fn_c))
    F_s = float(h * np.sum(fs_c))
    M = float(h * np.sum(fn_c * xc))
    M_s = float(h * np.sum(fs_c * xc))
    # a capped (slipping) shear spring holds only the energy of the force it carries,
    # f_s^2 / (2 ks) (docs/AMBIGUITIES.md C7)
    shear = np.where(slip, 0.5 * f_s_app**2 / ks if ks > 0.0 else 0.0, 0.5 * ks * u_s**2)
    U = float(h * np.sum(0.5 * kn * u_n[in_C] ** 2 + shear[in_C]))

    # --- resultants, §2.4, and the consistent variant, §2.5(3) --------------------------------
    T_i = M + rip * F_s
    sin_i, cos_i = math.sin(theta_i), math.cos(theta_i)
    omc_i = _omc(theta_i)
    if wall:
        T_j = None
        w_j, w_i = 1.0, 0.0  # r_j/R -> 1, r_i/R -> 0
        omc_j = sin_j = 0.0
    else:
        T_j = -M + rjp * F_s
        R = r_i + r_j
        w_j, w_i = r_j / R, r_i / R
        sin_j, cos_j = math.sin(theta_j), math.cos(theta_j)
        omc_j = _omc(theta_j)
    Fn_c = F_n * (1.0 + w_j * omc_i + w_i * omc_j) + F_s * (w_j * sin_i + w_i * sin_j)
    Ti_c = cos_i * M + rip * sin_i * F_n - sin_i * M_s + rip * cos_i * F_s
    if wall:
        Tj_c = None
        Fs_c = F_s
    else:
        Tj_c = -cos_j * M + rjp * sin_j * F_n + sin_j * M_s + rjp * cos_j * F_s
        Fs_c = (Ti_c + Tj_c) / (rip + rjp)

    region = _mask_to_intervals(x, h, in_C)
    b_new = float(h * np.count_nonzero(in_C))
    out.update(
        {
            "F_n": F_n, "F_s": F_s, "M": M, "M_s": M_s, "U": U,
            "b_new": b_new,
            "width_compressive": float(h * np.count_nonzero(in_I)),
            "width_tensile": float(h * np.count_nonzero(in_II & in_III)),
            "width_broken": float(h * np.count_nonzero(broken)),
            "width_slip": float(h * np.count_nonzero(slip)),
            "region": region, "separated": b_new == 0.0,
            "Fi_n": -F_n, "Fi_t": F_s, "T_i": T_i, "T_j": T_j,
            "consistent": {"F_n": Fn_c, "T_i": Ti_c, "T_j": Tj_c, "F_s": Fs_c},
            "window": (float(x[0] - 0.5 * h), float(x[-1] + 0.5 * h)),
            "h": h, "n_points": n_points,
        }
    )  # fmt: skip
    return out
