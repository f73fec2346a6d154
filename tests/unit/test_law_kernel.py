"""The contact-law kernel (``cem_core.contact.law.evaluate``) against independent checks.

* the dense-grid plain-NumPy reference (``tests/reference_law.py``) on random states, to the
  reference's own grid accuracy;
* sampled(N) integration converging to the exact one;
* the closed forms of docs/MODEL.md and §2.5 (static normal law, c -> 0, the gradient of U);
* pair-order mirror symmetry (§5.5(3));
* the 1 - cos(theta) cancellation (§5.5(8)) and the polynomial root helper.

Tolerances are derived in each test from the accuracy of what is compared:
the reference is a midpoint rule on cells of width h, so each discontinuity of an integrand
(ends of region I where f_s jumps, ends of region III, the eq. (7) cut-off) misassigns at most
one cell: |error| <= h * max|f| per discontinuity; continuous kinks cost only O(h^2).
The exact kernel (3-point Gauss-Legendre on pieces, exact for degree <= 5) is limited only by
round-off.
"""

from __future__ import annotations

import math
import sys
from decimal import Decimal, getcontext
from pathlib import Path

import numpy as np
import pytest

_ROOT = Path(__file__).resolve().parents[2]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

from cem_core import status  # noqa: E402
from cem_core.contact import law, roots  # noqa: E402
from cem_core.contact import layout as lay  # noqa: E402
from cem_core.contact.pair import (  # noqa: E402
    pair_coefficients,
    resultants,
    wall_coefficients,
)
from tests.params import param_table  # noqa: E402
from tests.reference_law import COEFF_KEYS, field_coefficients, reference_contact  # noqa: E402

R = 0.08
M_EL = 2.5 * math.pi * R * R
K2 = 2 * lay.MAX_INTERVALS


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def evaluate(*args):
    """law.evaluate with a scratch row (law.WORK floats); returns the new region's intervals,
    which the law leaves in the scratch row, as a flat (lo, hi) array (res[R_NREG] of them)."""
    work = np.zeros(law.WORK)
    law.evaluate(*args, work)
    return work[law.W_REGION :]


def real_roots(c, deg, lo, hi, out):
    """roots.real_roots, with its scratch row (roots.WORK floats) when the API takes one."""
    if hasattr(roots, "WORK"):
        return roots.real_roots(c, deg, lo, hi, out, np.zeros(roots.WORK))
    return roots.real_roots(c, deg, lo, hi, out)


def _flat(ivs):
    out = np.zeros(K2)
    for k, (a, b) in enumerate(ivs):
        out[2 * k] = a
        out[2 * k + 1] = b
    return out


def _kernel(st, n_sample=0):
    """Run ``evaluate`` + ``resultants`` on a reference-style state dict."""
    wall = st["wall"]
    if wall:
        cur, rip = wall_coefficients(st["delta"], st["theta_i"], st["r_i"], st.get("s_w", 0.0))
        rjp = 0.0
    else:
        cur, rip, rjp = pair_coefficients(
            st["delta"], st["theta_i"], st["theta_j"], st["r_i"], st["r_j"]
        )
    prev = st.get("prev")
    pv = cur if prev is None else tuple(prev[k] for k in COEFF_KEYS)
    coef = tuple(float(q) for q in cur) + tuple(float(q) for q in pv)
    prm = lay.pack_params({**st, "cohesion": st["c"]})  # the state's constants by name
    iii = st.get("region_iii", [])
    c0 = st.get("c0")
    res = np.zeros(lay.N_RES)
    region = evaluate(
        coef,
        prm,
        float(st["m"]),
        float(st["dt"]),
        float(st["b_prev"]),
        _flat(iii),
        len(iii),
        _flat(c0 or []),
        len(c0 or []),
        c0 is not None,
        int(n_sample),
        res,
    )
    out = {
        "F_n": res[lay.R_FN], "F_s": res[lay.R_FS], "M": res[lay.R_M], "M_s": res[lay.R_MS],
        "U": res[lay.R_U], "b_new": res[lay.R_B], "width_compressive": res[lay.R_WI],
        "width_tensile": res[lay.R_WT], "width_broken": res[lay.R_WBREAK],
        "width_slip": res[lay.R_WSLIP], "status": int(res[lay.R_STATUS]),
        "region": [
            (region[2 * k], region[2 * k + 1])
            for k in range(int(res[lay.R_NREG]))
        ],
        "coeffs": cur, "r_i_prime": rip, "r_j_prime": rjp,
    }  # fmt: skip
    args = (res[lay.R_FN], res[lay.R_FS], res[lay.R_M], res[lay.R_MS], st["theta_i"])
    if wall:
        geo = (0.0, rip, 0.0, 1.0, 0.0, 0.0)
    else:
        rsum = st["r_i"] + st["r_j"]
        geo = (st["theta_j"], rip, rjp, st["r_j"] / rsum, st["r_i"] / rsum, rip + rjp)
    lit = resultants(*args, *geo, lay.VARIANT_PAPER)
    con = resultants(*args, *geo, lay.VARIANT_CONSISTENT)
    out["T_i"], out["T_j"] = lit[2], lit[3]
    out["consistent"] = {"F_n": con[0], "F_s": con[1], "T_i": con[2], "T_j": con[3]}
    return out


def _random_state(rng, wall=None):
    """A random contact state covering compression, bonded tension, breaks, slip and Type 3."""
    if wall is None:
        wall = bool(rng.random() < 0.4)
    r_i = rng.uniform(0.05, 0.2)
    r_j = None if wall else rng.uniform(0.05, 0.2)
    r_star = r_i if wall else r_i * r_j / (r_i + r_j)
    th_i = rng.uniform(-0.05, 0.05)
    th_j = 0.0 if wall else rng.uniform(-0.05, 0.05)
    delta = rng.uniform(-5e-4, 3e-3)
    s_w = rng.uniform(-2e-4, 2e-4) if wall else 0.0
    prev = None
    if rng.random() > 0.1:
        prev = field_coefficients(
            delta=delta - rng.uniform(-3e-5, 3e-5),
            theta_i=th_i - rng.uniform(-1e-3, 1e-3),
            theta_j=0.0 if wall else th_j - rng.uniform(-1e-3, 1e-3),
            r_i=r_i, r_j=r_j, wall=wall, s_w=s_w - rng.uniform(-1e-5, 1e-5),
        )  # fmt: skip
    w = math.sqrt(2 * r_star * 3e-3)
    k = int(rng.integers(0, 4))
    pts = np.sort(rng.uniform(-w, w, 2 * k))
    iii = [(float(pts[2 * q]), float(pts[2 * q + 1])) for q in range(k)]
    c0 = None
    if rng.random() < 0.4:
        c0 = [(float(-w * rng.uniform(0.2, 1.0)), float(w * rng.uniform(0.2, 1.0)))]
    kn = float(rng.choice([1e7, 2e7]))
    return dict(
        delta=delta, theta_i=th_i, theta_j=th_j, r_i=r_i, r_j=r_j, wall=wall, s_w=s_w,
        prev=prev, region_iii=iii, c0=c0, kn=kn, ks=kn * rng.uniform(0.1, 0.5),
        zeta_n=rng.uniform(0, 1), zeta_s=rng.uniform(0, 1), mu=rng.uniform(0, 1),
        c=float(rng.choice([0.0, 1e3, 3e4, 1e5, 1e6])),
        m=2.5 * math.pi * r_i * r_i * rng.uniform(0.5, 1.0), dt=10 ** rng.uniform(-6, -4),
        b_prev=float(rng.choice([0.0, rng.uniform(0.2, 2.0) * w])),
    )  # fmt: skip


def _grid(ref):
    lo, hi = ref["window"]
    n = ref["n_points"]
    h = ref["h"]
    return 0.5 * (lo + hi) + (np.arange(n) - 0.5 * (n - 1)) * h


# --------------------------------------------------------------------------------------------
# exact kernel vs the dense-grid reference
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_exact_matches_reference_on_random_states(seed):
    rng = np.random.default_rng(1000 + seed)
    seen = dict(tension=0, broken=0, slip=0, two_pieces=0, type3=0, wall=0, separated=0)
    for _ in range(40):
        st = _random_state(rng)
        ref = reference_contact(**st, n_points=200_001)
        ker = _kernel(st)
        if ref["window"] is None:
            assert ker["b_new"] == 0.0 and ker["F_n"] == 0.0 and ker["region"] == []
            seen["separated"] += 1
            continue
        x = _grid(ref)
        p, q = ref["fn_poly"], ref["fs_poly"]
        fmax = float(np.max(np.abs(p[0] + x * (p[1] + x * p[2])) + np.abs(q[0] + q[1] * x)))
        cf = ref["coeffs"]
        un = cf["A0"] + x * (cf["A1"] + x * cf["A2"])
        us = cf["B0"] + cf["B1"] * x
        umax = float(np.max(0.5 * st["kn"] * un**2 + 0.5 * st["ks"] * us**2))
        h = ref["h"]
        width = x[-1] - x[0] + h
        xmax = float(np.max(np.abs(x))) + h
        # discontinuities of the integrands: ends of I, ends of III_eff, the eq. (7) cut-off
        n_jump = 2 + 2 * len(ref["region_iii_eff"]) + 4
        tol_f = n_jump * h * fmax + 1e-9 * fmax * width
        tol_w = (n_jump + 4) * h  # + the Mohr-Coulomb roots for width_slip
        for key, tol in (
            ("F_n", tol_f), ("F_s", tol_f), ("M", tol_f * xmax), ("M_s", tol_f * xmax),
            ("U", n_jump * h * umax + 1e-9 * umax * width),
            ("b_new", tol_w), ("width_compressive", tol_w), ("width_tensile", tol_w),
            ("width_slip", tol_w),
        ):  # fmt: skip
            assert abs(ker[key] - ref[key]) <= tol, (key, ker[key], ref[key], tol, st)
        if st["c"] > 0.0:  # with c = 0 the reference still counts III ∩ {f_n<0}; see report
            assert abs(ker["width_broken"] - ref["width_broken"]) <= tol_w
        tol_t = tol_f * (xmax + st["r_i"] + (st["r_j"] or 0.0))
        assert abs(ker["T_i"] - ref["T_i"]) <= tol_t
        assert abs(ker["consistent"]["F_n"] - ref["consistent"]["F_n"]) <= 2 * tol_f
        assert abs(ker["consistent"]["T_i"] - ref["consistent"]["T_i"]) <= 2 * tol_t
        if not st["wall"]:
            assert abs(ker["T_j"] - ref["T_j"]) <= tol_t
            assert abs(ker["consistent"]["T_j"] - ref["consistent"]["T_j"]) <= 2 * tol_t
        # the new region III: same pieces, ends within one cell
        assert len(ker["region"]) == len(ref["region"]), (ker["region"], ref["region"])
        for (a, b), (ra, rb) in zip(ker["region"], ref["region"], strict=True):
            assert abs(a - ra) <= 1.01 * h and abs(b - rb) <= 1.01 * h
        assert ker["status"] == 0
        seen["tension"] += ker["width_tensile"] > 0
        seen["broken"] += ker["width_broken"] > 0
        seen["slip"] += ker["width_slip"] > 0
        seen["two_pieces"] += len(ker["region"]) > 1
        seen["type3"] += st["c0"] is not None
        seen["wall"] += st["wall"]
    # the random states really exercise every branch of the law
    assert min(seen.values()) >= 1, seen


# --------------------------------------------------------------------------------------------
# sampled(N) -> exact
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(3))
def test_sampled_converges_to_exact(seed):
    """Per state: |error| <= (jumps) h max|f| (midpoint rule, see module docstring).
    Over the states: the mean error falls by O(h) to O(h^2) per decade of N."""
    rng = np.random.default_rng(2000 + seed)
    ns = (101, 1001, 10001, 100001)
    errs = []
    while len(errs) < 8:
        st = _random_state(rng)
        ex = _kernel(st)
        if ex["b_new"] == 0.0:
            continue
        lo = min([a for a, _ in st["region_iii"]] + [a for a, _ in ex["region"]])
        hi = max([b for _, b in st["region_iii"]] + [b for _, b in ex["region"]])
        ref = reference_contact(**st, n_points=2001)  # only for max|f| over the window
        x = _grid(ref)
        p, q = ref["fn_poly"], ref["fs_poly"]
        fmax = float(np.max(np.abs(p[0] + x * (p[1] + x * p[2])) + np.abs(q[0] + q[1] * x)))
        n_jump = 2 + 2 * len(st["region_iii"]) + 4
        row = []
        for n in ns:
            sa = _kernel(st, n_sample=n)
            e = max(abs(sa["F_n"] - ex["F_n"]), abs(sa["F_s"] - ex["F_s"]))
            h = (hi - lo) / n
            assert e <= n_jump * h * fmax * 1.5, (n, e, n_jump * h * fmax)
            row.append(e / (fmax * (hi - lo)) + 1e-18)
        errs.append(row)
    gm = np.exp(np.mean(np.log(np.array(errs)), axis=0))
    order = -np.diff(np.log10(gm))  # per decade of N
    assert np.all(order >= 0.7) and np.all(order <= 2.2), (order, gm)


def test_sampled_static_error_is_the_midpoint_rule_error():
    """f_n = kn(delta - x^2/2r*) on [-a, a]: the midpoint rule errs by exactly 1/(2 N^2)."""
    delta = 3e-4
    for wall, kn, r_j in ((True, 2e7, None), (False, 1e7, 0.05)):
        st = dict(delta=delta, theta_i=0.0, theta_j=0.0, r_i=R, r_j=r_j, wall=wall, s_w=0.0,
                  prev=None, region_iii=[], c0=None, kn=kn, ks=0.25 * kn, zeta_n=0.0,
                  zeta_s=0.0, mu=0.0, c=0.0, m=M_EL, dt=1e-5, b_prev=0.0)  # fmt: skip
        r_star = R if wall else R * r_j / (R + r_j)
        f_closed = 4.0 / 3.0 * kn * math.sqrt(2 * r_star) * delta**1.5
        for n in (40001, 400001):
            rel = _kernel(st, n_sample=n)["F_n"] / f_closed - 1.0
            assert rel < 1e-9  # docs/MODEL.md: static F_n to 1e-9 (sampled)
            assert rel == pytest.approx(1.0 / (2 * n * n), rel=2e-2, abs=0.0)


def test_sampled_region_is_a_merged_interval_list():
    """Adjacent cells must merge into one interval. Regression: cell edges x -/+ h/2 are
    recomputed per cell and differ by round-off; the merge slack was once 1e-15 |a|, too
    small near x = 0, so regions fragmented and HISTORY_OVERFLOW stopped every sampled run."""
    rng = np.random.default_rng(7)
    for _ in range(30):
        st = _random_state(rng)
        ex = _kernel(st)
        sa = _kernel(st, n_sample=20001)
        assert sa["status"] & status.HISTORY_OVERFLOW == 0
        assert len(sa["region"]) == len(ex["region"])


# --------------------------------------------------------------------------------------------
# 4a static normal law
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("delta", [1e-6, 1e-4, 2.7732e-4, 5e-3])
@pytest.mark.parametrize(("wall", "r_j", "kn"), [(True, None, 2e7), (False, R, 1e7),
                                                 (False, 0.03, 1e7)])  # fmt: skip
def test_static_normal_force_exact(delta, wall, r_j, kn):
    st = dict(delta=delta, theta_i=0.0, theta_j=0.0, r_i=R, r_j=r_j, wall=wall, prev=None,
              region_iii=[], c0=None, kn=kn, ks=0.25 * kn, zeta_n=0.0, zeta_s=0.0, mu=0.5,
              c=0.0, m=M_EL, dt=1e-5, b_prev=0.0)  # fmt: skip
    out = _kernel(st)
    r_star = R if wall else R * r_j / (R + r_j)
    a = math.sqrt(2 * r_star * delta)
    # Gauss-Legendre is exact for the quadratic: only round-off remains (docs/MODEL.md: 1e-16)
    f_closed = 4.0 / 3.0 * kn * math.sqrt(2 * r_star) * delta**1.5
    assert out["F_n"] == pytest.approx(f_closed, rel=1e-13, abs=0.0)
    assert out["U"] == pytest.approx(8.0 / 15.0 * kn * a * delta**2, rel=1e-13, abs=0.0)
    assert out["b_new"] == pytest.approx(2 * a, rel=1e-13, abs=0.0)
    assert abs(out["M"]) <= 1e-13 * out["F_n"] * a and out["F_s"] == 0.0
    assert len(out["region"]) == 1


# --------------------------------------------------------------------------------------------
# c -> 0 is the compressive-only law
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(6))
def test_c_to_zero_is_compressive_only(seed):
    rng = np.random.default_rng(3000 + seed)
    st = _random_state(rng)
    st.update(delta=rng.uniform(2e-4, 2e-3))
    no_hist = dict(st, region_iii=[], c0=None)
    zero = _kernel(dict(st, c=0.0))
    # with c = 0, II has measure zero: region III and C0 play no role at all
    assert zero == _kernel(dict(no_hist, c=0.0))
    assert zero["width_tensile"] == 0.0 and zero["b_new"] == zero["width_compressive"]
    # tension only in III (|f_n| <= c) and a cap raised by at most c: |dF| <= c * widths
    iii_w = sum(b - a for a, b in st["region_iii"])
    xmax = max([abs(v) for iv in st["region_iii"] for v in iv] + [1.0])
    for c in (1e-1, 1e-3, 1e-5):
        small = _kernel(dict(st, c=c))
        assert abs(small["F_n"] - zero["F_n"]) <= c * iii_w * (1 + 1e-9) + 1e-12 * abs(zero["F_n"])
        assert abs(small["F_s"] - zero["F_s"]) <= c * (iii_w + small["width_compressive"]) * (
            1 + 1e-9
        ) + 1e-12 * (abs(zero["F_s"]) + abs(zero["F_n"]))
        assert abs(small["M"] - zero["M"]) <= c * iii_w * xmax + 1e-12 * abs(zero["F_n"]) * xmax


@pytest.mark.parametrize("seed", range(6))
def test_c_zero_closed_forms(seed):
    """zeta = 0, c = 0, no cap: region I = {u_n >= 0} and (docs/MODEL.md
    F_n = kn w^3/(12 r*), M = -F_n r*(sin th_i - sin th_j), F_s = ks u_s(x_c) w."""
    rng = np.random.default_rng(4000 + seed)
    st = _random_state(rng, wall=bool(seed % 2))
    st.update(delta=rng.uniform(2e-4, 2e-3), c=0.0, zeta_n=0.0, zeta_s=0.0, mu=1e9)
    out = _kernel(st)
    A0, A1, A2, B0, B1 = out["coeffs"]
    r_star = st["r_i"] if st["wall"] else st["r_i"] * st["r_j"] / (st["r_i"] + st["r_j"])
    w = math.sqrt(A1 * A1 - 4 * A2 * A0) / abs(A2)
    x_c = -A1 / (2 * A2)
    f_n = st["kn"] * w**3 / (12 * r_star)
    th_j = 0.0 if st["wall"] else st["theta_j"]
    # mu huge: the cap mu f_n still vanishes at the edges of I, leaving a slip fringe of width
    # ~ |f_s| / (mu |f_n'|); it changes F_s by <= ks |u_s| width_slip
    assert out["width_slip"] < 1e-8 * w
    assert out["F_n"] == pytest.approx(f_n, rel=1e-12, abs=0.0)
    assert out["M"] == pytest.approx(
        -out["F_n"] * r_star * (math.sin(st["theta_i"]) - math.sin(th_j)), rel=1e-10, abs=1e-14
    )
    us_max = abs(B0) + abs(B1) * (abs(x_c) + w)
    assert out["F_s"] == pytest.approx(
        st["ks"] * (B0 + B1 * x_c) * w, abs=2 * st["ks"] * us_max * out["width_slip"] + 1e-14
    )
    # mu = 0 (and c = 0): every point is capped to zero shear
    assert _kernel(dict(st, mu=0.0))["F_s"] == 0.0


@pytest.mark.parametrize("seed", range(6))
def test_frictionless_cohesionless_window_is_one_capped_piece(seed):
    """c = mu = 0: the Mohr-Coulomb lines are f_s = 0 and the cap is f_s = 0 on both sides,
    so the exact law does not split region I there. All of I slips, F_s and M_s vanish, and
    F_n, M, U agree with 20000 sampled cells to the midpoint rule's accuracy."""
    rng = np.random.default_rng(5000 + seed)
    st = _random_state(rng, wall=bool(seed % 2))
    st.update(delta=rng.uniform(2e-4, 2e-3), c=0.0, mu=0.0)
    ex = _kernel(st)
    sa = _kernel(st, n_sample=20000)
    assert ex["F_s"] == 0.0 and ex["M_s"] == 0.0
    assert ex["width_slip"] == pytest.approx(ex["width_compressive"], rel=1e-12)
    for key in ("F_n", "M", "U"):
        assert ex[key] == pytest.approx(sa[key], rel=1e-5, abs=1e-9 * abs(ex["F_n"]) + 1e-300)


@pytest.mark.parametrize("seed", range(6))
def test_bonded_window_inside_its_limits_equals_the_split(seed):
    """A bonded window III - I - III whose |f_n|, |f_s| stay below c is integrated without the
    break-point split. The same window with its region III given as two abutting intervals
    goes through the split (two intervals), which must find the same single elastic run: the
    integrals equal to the bit, the widths and the new region to round-off, nothing broken
    or slipping, and the new region the whole III interval."""
    rng = np.random.default_rng(7000 + seed)
    st = _random_state(rng, wall=bool(seed % 2))
    st.update(delta=rng.uniform(2e-5, 1e-4), c=1e6, prev=None)
    ((x1, x2),) = _kernel(dict(st, region_iii=[], c0=None))["region"]  # region I alone
    e0 = x1 - rng.uniform(0.2, 1.0) * (x2 - x1)
    e1 = x2 + rng.uniform(0.2, 1.0) * (x2 - x1)
    one = _kernel(dict(st, region_iii=[(e0, e1)], c0=None))
    mid = e0 + (x1 - e0) * rng.uniform(0.2, 0.8)  # inside the left tensile part
    two = _kernel(dict(st, region_iii=[(e0, mid), (mid, e1)], c0=None))
    assert one["width_tensile"] > 0.0 and one["width_compressive"] > 0.0
    assert one["width_broken"] == 0.0 and one["width_slip"] == 0.0
    assert one["region"] == [(e0, e1)]
    for key in ("F_n", "F_s", "M", "M_s", "U"):
        assert one[key] == two[key], key
    for key in ("width_compressive", "width_tensile", "b_new"):
        assert one[key] == pytest.approx(two[key], rel=1e-13), key
    assert two["region"] == [(e0, e1)]


def _through_the_split(coef, prm, m, dt, b_prev):
    """(res, region) of a cohesionless window (c = 0, no region III) cut at the break-points
    of ``law._split`` and integrated piece by piece, with the prologue of ``law.evaluate``
    (eta, f_n and f_s, region I)."""
    A0, A1, A2, P0 = coef[0], coef[1], coef[2], coef[5]
    b_eta = b_prev if b_prev > 0.0 else law.elastic_width(max(A0, 0.5 * abs(A0 - P0)), A1, A2)
    fp, (en, es) = law.distributed(coef, prm, m, dt, b_eta)
    kn, ks, mu = prm[lay.P_KN], prm[lay.P_KS], prm[lay.P_MU]
    has_i, x1, x2 = roots.quadratic_roots(fp[0], fp[1], fp[2])
    assert has_i
    res = np.zeros(lay.N_RES)
    work = np.zeros(law.WORK)
    reg = work[law.W_REGION :]
    kmc, eff = (kn, ks, mu, 0.0), work[: 2 * K2]
    nb = law._split(x1, x2, (has_i, x1, x2), fp, kmc, eff, 0, work)
    br = work[law._W_BR :]
    sums, widths = law._pieces(reg, br, nb, law.tiny_piece(x1, x2), coef, kmc, (en, es), fp, eff, 0)
    law.store_result(res, sums, widths, coef)
    return res, reg


def _frictional_state(seed):
    """A random compressed contact without cohesion, with friction and a nearby previous
    state, approaching (so the dashpots act and region I exists)."""
    rng = np.random.default_rng(9000 + seed)
    st = _random_state(rng, wall=bool(seed % 2))
    delta = rng.uniform(2e-5, 1e-3)
    # rotations small enough for a stick zone in the middle of region I
    st.update(
        theta_i=rng.uniform(-2e-3, 2e-3), theta_j=0.0 if st["wall"] else rng.uniform(-2e-3, 2e-3)
    )
    prev = field_coefficients(
        delta=delta - rng.uniform(0.0, 1e-6),  # approaching: the dashpot adds compression
        theta_i=st["theta_i"] - rng.uniform(-1e-4, 1e-4),
        theta_j=0.0 if st["wall"] else st["theta_j"] - rng.uniform(-1e-4, 1e-4),
        r_i=st["r_i"], r_j=st["r_j"], wall=st["wall"], s_w=st["s_w"] - rng.uniform(-1e-6, 1e-6),
    )  # fmt: skip
    st.update(delta=delta, c=0.0, mu=rng.uniform(0.05, 1.0), prev=prev, region_iii=[], c0=None)
    return st


@pytest.mark.parametrize("seed", range(16))
def test_frictional_window_equals_the_split(seed):
    """A cohesionless contact with friction (c = 0, mu > 0) is split only where |f_s| =
    mu f_n, without the general break-point machinery. The same window sent through the
    split must give the same result row and new region, to the bit."""
    st = _frictional_state(seed)
    cur, _, _ = (
        (*wall_coefficients(st["delta"], st["theta_i"], st["r_i"], st["s_w"]), 0.0)
        if st["wall"]
        else pair_coefficients(st["delta"], st["theta_i"], st["theta_j"], st["r_i"], st["r_j"])
    )
    prev = st["prev"]
    pv = cur if prev is None else tuple(prev[k] for k in COEFF_KEYS)
    coef = tuple(float(q) for q in cur) + tuple(float(q) for q in pv)
    prm = lay.pack_params({**st, "cohesion": 0.0})
    args = (coef, prm, float(st["m"]), float(st["dt"]), float(st["b_prev"]))
    res = np.zeros(lay.N_RES)
    region = evaluate(*args, _flat([]), 0, _flat([]), 0, False, 0, res)
    split, split_region = _through_the_split(*args)
    assert np.array_equal(res, split)
    n = int(res[lay.R_NREG])
    assert n == 1 and np.array_equal(region[:2], split_region[:2])
    assert res[lay.R_WI] > 0.0


def test_frictional_windows_slip_at_their_edges():
    """The random frictional windows above do slip: |f_s| > mu f_n near the edges of region I,
    where f_n -> 0, unless f_s vanishes there. Most windows have slip and stick pieces."""
    slip = stick = 0
    for seed in range(16):
        out = _kernel(_frictional_state(seed))
        slip += out["width_slip"] > 0.0
        stick += out["width_slip"] < out["width_compressive"]
    assert slip >= 8 and stick >= 8


# --------------------------------------------------------------------------------------------
# mirror symmetry of the pair order: i <-> j, x -> -x
# --------------------------------------------------------------------------------------------
def _mirror(ivs):
    return None if ivs is None else sorted((-b, -a) for a, b in ivs)


@pytest.mark.parametrize("seed", range(10))
def test_pair_order_mirror_symmetry(seed):
    rng = np.random.default_rng(5000 + seed)
    st = _random_state(rng, wall=False)
    a = _kernel(st)
    pm = None
    if st["prev"] is not None:
        pm = dict(st["prev"])
        pm["A1"], pm["B1"] = -pm["A1"], -pm["B1"]
    ms = dict(st, theta_i=st["theta_j"], theta_j=st["theta_i"], r_i=st["r_j"], r_j=st["r_i"],
              prev=pm, region_iii=_mirror(st["region_iii"]), c0=_mirror(st["c0"]))  # fmt: skip
    if st["prev"] is None:
        ms["prev"] = None
    b = _kernel(ms)
    sf = abs(a["F_n"]) + abs(a["F_s"]) + 1e-300
    sm = sf * (st["r_i"] + st["r_j"])
    # the same physical contact: equal normal/shear resultants, mirrored couples
    assert b["F_n"] == pytest.approx(a["F_n"], abs=1e-12 * sf)
    assert b["F_s"] == pytest.approx(a["F_s"], abs=1e-12 * sf)
    assert b["M"] == pytest.approx(-a["M"], abs=1e-12 * sm)
    assert b["M_s"] == pytest.approx(-a["M_s"], abs=1e-12 * sm)
    # the force on each element: e_n and e_t both flip, so (-F_n e_n + F_s e_t) on "i" of the
    # mirrored contact is the force on j of the original; torques swap
    assert b["T_i"] == pytest.approx(a["T_j"], abs=1e-12 * sm)
    assert b["T_j"] == pytest.approx(a["T_i"], abs=1e-12 * sm)
    assert b["consistent"]["T_i"] == pytest.approx(a["consistent"]["T_j"], abs=1e-12 * sm)
    assert b["consistent"]["F_s"] == pytest.approx(a["consistent"]["F_s"], abs=1e-12 * sf)
    assert b["U"] == pytest.approx(a["U"], rel=1e-12, abs=1e-300)
    for k in ("b_new", "width_compressive", "width_tensile", "width_broken", "width_slip"):
        assert b[k] == pytest.approx(a[k], abs=1e-14 * (st["r_i"] + st["r_j"]))
    assert len(a["region"]) == len(b["region"])
    for (lo, hi), (mlo, mhi) in zip(a["region"], reversed(b["region"]), strict=True):
        assert mlo == pytest.approx(-hi, abs=1e-15) and mhi == pytest.approx(-lo, abs=1e-15)


# --------------------------------------------------------------------------------------------
# the energy-consistent variant is the gradient of U (zeta = 0, fixed region, no cap)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("wall", [False, True])
@pytest.mark.parametrize(("th_i", "th_j"), [(0.0, 0.0), (0.03, -0.02), (-0.05, 0.04)])
def test_consistent_variant_is_gradient_of_u(wall, th_i, th_j):
    b, delta = 0.06, 0.003
    st = dict(delta=delta, theta_i=th_i, theta_j=0.0 if wall else th_j, r_i=R,
              r_j=None if wall else 0.06, wall=wall, s_w=2e-5 if wall else 0.0, prev=None,
              region_iii=[(-b / 2, b / 2)], c0=None, kn=1e7, ks=0.25e7, zeta_n=0.0,
              zeta_s=0.0, mu=0.0, c=1e12, m=M_EL, dt=1e-5, b_prev=b)  # fmt: skip
    out = _kernel(st)
    assert out["b_new"] == pytest.approx(b, rel=1e-14, abs=0.0) and out["width_compressive"] < b

    def u(**d):
        o = _kernel(dict(st, **d))
        assert o["region"] == out["region"]  # the region is held fixed
        return o["U"]

    # central differences: truncation (eps/scale)^2 ~ 1e-11, round-off U*1e-16/eps ~ 1e-10
    ed, et = 1e-8, 1e-6
    du_dd = (u(delta=delta + ed) - u(delta=delta - ed)) / (2 * ed)
    du_dti = (u(theta_i=th_i + et) - u(theta_i=th_i - et)) / (2 * et)
    con = out["consistent"]
    scale_t = abs(out["F_n"]) * R + abs(out["M"])
    assert con["F_n"] == pytest.approx(du_dd, rel=1e-7, abs=0.0)
    assert con["T_i"] == pytest.approx(-du_dti, rel=1e-7, abs=1e-9 * scale_t)
    if wall:
        du_ds = (u(s_w=2e-5 + ed) - u(s_w=2e-5 - ed)) / (2 * ed)
        assert con["F_s"] == out["F_s"] == pytest.approx(du_ds, rel=1e-7, abs=0.0)
    else:
        du_dtj = (u(theta_j=th_j + et) - u(theta_j=th_j - et)) / (2 * et)
        assert con["T_j"] == pytest.approx(-du_dtj, rel=1e-7, abs=1e-9 * scale_t)
        d = out["r_i_prime"] + out["r_j_prime"]
        assert con["F_s"] == pytest.approx((con["T_i"] + con["T_j"]) / d, rel=1e-14, abs=0.0)
    if th_i == th_j == 0.0:  # the paper's law is the gradient only at theta = 0
        assert con["F_n"] == out["F_n"] and con["T_i"] == out["T_i"]
    else:
        assert abs(con["T_i"] - out["T_i"]) > 1e-4 * scale_t


# --------------------------------------------------------------------------------------------
# 1 - cos(theta) without cancellation (docs/MODEL.md, §5.5(8))
# --------------------------------------------------------------------------------------------
def _dec_series(theta, kind):
    """1 - cos(theta) or sin(theta) by the Taylor series in 60-digit decimal arithmetic."""
    getcontext().prec = 60
    t = Decimal(theta)  # exact binary value of the float
    total = Decimal(0)
    term = t * t / 2 if kind == "omc" else t
    k = 1
    while abs(term) > Decimal(10) ** -80 * (abs(total) + Decimal(10) ** -300):
        total += term
        if kind == "omc":
            term = -term * t * t / ((2 * k + 1) * (2 * k + 2))
        else:
            term = -term * t * t / ((2 * k) * (2 * k + 1))
        k += 1
    return total


@pytest.mark.parametrize(("th_i", "th_j"), [(1e-9, 3e-9), (-2e-9, 5e-10), (1e-8, -1e-8)])
def test_one_minus_cos_without_cancellation(th_i, th_j):
    r_i, r_j, delta = 0.08, 0.05, 0.0
    (k_a0, _, _, k_b0, k_b1), rip, rjp = pair_coefficients(delta, th_i, th_j, r_i, r_j)
    assert rip == r_i and rjp == r_j  # delta = 0
    getcontext().prec = 60
    omc_i, omc_j = _dec_series(th_i, "omc"), _dec_series(th_j, "omc")
    a0 = float(Decimal(delta) - Decimal(r_i) * omc_i - Decimal(r_j) * omc_j)
    b1 = float(omc_i - omc_j)
    b0 = float(-Decimal(r_i) * _dec_series(th_i, "sin") - Decimal(r_j) * _dec_series(th_j, "sin"))
    assert k_a0 == pytest.approx(a0, rel=1e-14, abs=0.0)
    assert k_b1 == pytest.approx(b1, rel=1e-14, abs=0.0)
    assert k_b0 == pytest.approx(b0, rel=1e-14, abs=0.0)
    (w_a0, _, _, _, w_b1), _ = wall_coefficients(delta, th_i, r_i, 0.0)
    assert w_a0 == pytest.approx(float(-Decimal(r_i) * omc_i), rel=1e-14, abs=0.0)
    assert w_b1 == pytest.approx(float(omc_i), rel=1e-14, abs=0.0)
    # the naive form loses everything here: this test would catch a regression to it
    naive = delta - r_i * (1 - math.cos(th_i)) - r_j * (1 - math.cos(th_j))
    assert abs(naive - a0) > 0.1 * abs(a0)
    # math.fsum of the exact Taylor terms agrees with the decimal value
    fs = math.fsum([delta, -r_i * th_i**2 / 2, r_i * th_i**4 / 24, -r_j * th_j**2 / 2,
                    r_j * th_j**4 / 24])  # fmt: skip
    assert fs == pytest.approx(a0, rel=1e-14, abs=0.0)


# --------------------------------------------------------------------------------------------
# roots helper against numpy.roots
# --------------------------------------------------------------------------------------------
def _numpy_real_roots(c, lo, hi):
    r = np.roots(np.trim_zeros(np.asarray(c)[::-1], "f"))
    rr = np.sort(r[np.abs(r.imag) <= 1e-7 * np.maximum(1.0, np.abs(r))].real)
    return r, rr[(rr > lo) & (rr < hi)]


def _well_separated(r, lo, hi, gap):
    """Roots (complex included) pairwise >= gap apart and >= gap from the interval ends."""
    rs = list(r)
    for p in range(len(rs)):
        for q in range(p + 1, len(rs)):
            if abs(rs[p] - rs[q]) < gap:
                return False
        if min(abs(rs[p] - lo), abs(rs[p] - hi)) < gap:
            return False
    return True


@pytest.mark.parametrize("deg", [2, 3, 4])
def test_real_roots_against_numpy(deg):
    rng = np.random.default_rng(6000 + deg)
    lo, hi = -2.0, 2.0
    checked = counted = 0
    out = np.empty(4)
    for t in range(600):
        if t % 2:  # random coefficients over six decades
            c = rng.normal(size=deg + 1) * 10 ** rng.uniform(-3, 3, deg + 1)
        else:  # from prescribed roots (real ones and a complex pair)
            rts = list(rng.uniform(-2.5, 2.5, deg))
            if deg >= 2 and rng.random() < 0.5:
                re, im = rng.uniform(-2, 2), rng.uniform(0.05, 1.0)
                rts[:2] = [re + 1j * im, re - 1j * im]
            c = np.real(np.poly(rts))[::-1] * 10 ** rng.uniform(-3, 3)
        c = np.ascontiguousarray(c, dtype=np.float64)
        r, expect = _numpy_real_roots(c, lo, hi)
        if not _well_separated(r, lo, hi, 1e-3):
            continue  # near-double roots: both methods are ill-conditioned; (§5.2: measure 0)
        n = real_roots(c, deg, lo, hi, out)
        checked += 1
        counted += n
        assert n == len(expect), (c, out[:n], expect)
        # separation >= 1e-3 bounds the condition number; numpy's eigenvalues are good to ~1e-13
        assert np.allclose(out[:n], expect, rtol=0, atol=1e-9), (c, out[:n], expect)
        assert np.all(np.diff(out[:n]) > 0)
    assert checked > 300 and counted > 300


def test_real_roots_degenerate_leading_coefficient():
    out = np.empty(4)
    c = np.array([-1.0, 0.0, 1.0, 0.0, 0.0])  # x^2 - 1 stored as a quartic
    n = real_roots(c, 4, -5.0, 5.0, out)
    assert n == 2 and np.allclose(out[:2], [-1.0, 1.0], atol=1e-15)
    assert real_roots(np.array([2.0, 0.0, 0.0, 0.0, 0.0]), 4, -5.0, 5.0, out) == 0
    n = real_roots(np.array([1.0, -2.0, 0.0, 0.0, 0.0]), 4, -5.0, 5.0, out)  # 1 - 2x
    assert n == 1 and out[0] == 0.5


# --------------------------------------------------------------------------------------------
# the simulation's contact rows, step by step, against a reference driven with its own history
# --------------------------------------------------------------------------------------------
def _wall_scene(kind):
    from cem_core.dynamics.system import Simulation, Walls

    walls = Walls(["base"], a=np.array([[-1.0, 0.0]]), normal=np.array([[0.0, 1.0]]),
                  tangent=np.array([[1.0, 0.0]]), length=np.array([np.inf]),
                  velocity=np.zeros((1, 2)), active=np.array([1]))  # fmt: skip
    if kind == "bonding":  # oblique, spinning landing under gravity that bonds (c > 0)
        dt, v, w, g = 1e-5, (0.3, -1.0), 20.0, -980.0
        prm = lay.pack_params(dict(kn=2e7, ks=0.5e7, zeta_n=0.5, zeta_s=0.5, mu=0.5, cohesion=1e4))
    else:  # zeta = 1 normal impact: the damping-induced separation and A15 restarts
        dt, v, w, g = 5e-6, (0.0, -1.0), 0.0, 0.0
        prm = lay.pack_params(dict(kn=2e7, ks=0.5e7, zeta_n=1.0, zeta_s=1.0, mu=0.0, cohesion=0.0))
    return Simulation(x=np.array([[0.0, R - 0.5 * v[1] * dt]]), v=np.array([v]),
                      omega=np.array([w]), radius=np.array([R]), density=np.array([2.5]),
                      species=np.array([0]), pp=np.zeros((1, 1, lay.N_PARAMS)),
                      pw=prm.reshape(1, 1, -1), dt=dt, walls=walls, gravity=(0.0, g))  # fmt: skip


def _pair_scene():
    from cem_core.dynamics.system import Simulation

    r = np.array([0.08, 0.06])
    e = np.array([math.cos(0.4), math.sin(0.4)])
    vrel = np.array([-1.0, 0.3])
    x = np.array([[0.0, 0.0], (r.sum() - 0.5e-5 * (vrel @ e)) * e])
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=0.3, zeta_s=0.3, mu=0.5, cohesion=1e5)
    return Simulation(x=x, v=np.array([[0.0, 0.0], vrel]), omega=np.array([5.0, -8.0]),
                      radius=r, density=np.array([2.5, 2.5]), species=np.array([0, 0]), pp=pp,
                      pw=np.zeros((1, 0, lay.N_PARAMS)), dt=1e-5)  # fmt: skip


@pytest.mark.parametrize(
    "kind",
    ["wall-bonding", "wall-restarts", "pair-bonding"],
)
def test_simulation_rows_match_reference_step_by_step(kind):
    """The reference is driven with the same element states but keeps its own history
    (prev field, b, region). A new record (A15) takes prev from the previous geometry, theta0
    reset, III empty, and b(t-dt) = 0 (elastic width, A8) - except while a still-overlapping
    pair keeps separating after its region emptied (0 < delta < delta_prev), where it keeps
    the last nonzero b: the rule that reproduces docs/MODEL.md's plateau.
    Tolerance: the doc's worst dense-sampling error at 20001 points, 5.4e-4 of the force scale
    (§5.3), which also covers the O(h) drift of the reference's own b and region (measured:
    <= 2e-5)."""
    pair = kind.startswith("pair")
    sim = _pair_scene() if pair else _wall_scene(kind.split("-")[1])
    dt = sim.dt
    prm = sim.pp[0, 0] if pair else sim.pw[0, 0]
    ri = sim.radius[0]
    rj = sim.radius[1] if pair else None
    hist = None
    rows = []
    starts = 0
    last_b = 0.0
    for _ in range(400 if not pair else 300):
        x, v, al = sim.x.copy(), sim.v.copy(), sim.alpha.copy()
        assert sim.advance(1) == 0
        res = (sim.pairs if pair else sim.wall_rows).res[0]
        if pair:
            dv = x[1] - x[0]
            delta = ri + rj - math.hypot(*dv)
            phi = math.atan2(dv[1], dv[0])
            dprev = ri + rj - math.hypot(*(dv - dt * (v[1] - v[0])))
        else:
            delta, phi, dprev = ri - x[0, 1], 0.0, ri - (x[0, 1] - dt * v[0, 1])
        if hist is None:
            if not delta > 0.0:
                assert res[lay.R_B] == 0.0
                continue
            starts += 1
            prev = field_coefficients(delta=dprev, theta_i=0.0, theta_j=0.0, r_i=ri, r_j=rj,
                                      wall=not pair)  # fmt: skip
            b_prev = last_b if 0.0 < delta < dprev else 0.0  # still separating: keep b
            hist = dict(prev=prev, b_prev=b_prev, region=[], a0=al.copy(), phi0=phi, s_w=0.0)
        elif not pair:
            hist["s_w"] -= dt * v[0, 0]  # s_w += dt (v_w - v_i) . e_t, e_t = +x
        th_i = al[0] - hist["a0"][0] - (phi - hist["phi0"])
        th_j = (al[1] - hist["a0"][1] - (phi - hist["phi0"])) if pair else 0.0
        ref = reference_contact(
            delta=delta, theta_i=th_i, theta_j=th_j, r_i=ri, r_j=rj, wall=not pair,
            s_w=hist["s_w"], prev=hist["prev"], region_iii=hist["region"], c0=None,
            kn=prm[lay.P_KN], ks=prm[lay.P_KS], zeta_n=prm[lay.P_ZETA_N],
            zeta_s=prm[lay.P_ZETA_S], mu=prm[lay.P_MU], c=prm[lay.P_C],
            m=float(sim.mass.min()), dt=dt, b_prev=hist["b_prev"], n_points=20_001,
        )  # fmt: skip
        rows.append((ref["F_n"], res[lay.R_FN], ref["F_s"], res[lay.R_FS], ref["M"], res[lay.R_M],
                     ref["b_new"], res[lay.R_B]))  # fmt: skip
        hist.update(prev=ref["coeffs"], b_prev=ref["b_new"], region=ref["region"])
        last_b = ref["b_new"] or last_b
        if ref["separated"]:
            hist = None
    rows = np.array(rows)
    scale = np.max(np.abs(rows[:, 0]) + np.abs(rows[:, 2]))
    assert np.max(np.abs(rows[:, 0] - rows[:, 1])) <= 5.4e-4 * scale
    assert np.max(np.abs(rows[:, 2] - rows[:, 3])) <= 5.4e-4 * scale
    assert np.max(np.abs(rows[:, 4] - rows[:, 5])) <= 5.4e-4 * scale * R
    # both see the same contact region, or the same separation, on every step
    assert np.array_equal(rows[:, 6] > 0.0, rows[:, 7] > 0.0)
    assert len(rows) > 200
    if kind == "wall-restarts":
        assert starts > 10  # the cycling of §4b's separation phase, on both sides


@pytest.mark.parametrize("n_sample", [0, 64])
def test_points_that_fail_in_tension_book_their_energy(n_sample):
    """A pulled bond without damping: region III = [-a0, a0] from a compression to d0, now
    at delta = -0.002 cm, c = 1e5. f_n = kn (delta - x^2 / 2r*) < 0 everywhere, and
    |f_n| > c beyond |x| = xb = sqrt(2 r* (c/kn + delta)): the edges fail (eq. 7). Their
    springs' energy, int 1/2 kn u_n^2 dx over the failed width (u_s = 0), must be the
    step's tension failures' energy, and no dashpot works; the middle stays bonded and
    elastic. Exact integration to
    round-off; N sampled cells misplace each edge by up to a cell."""
    r, d0, delta, kn, c = 0.08, 0.01, -0.002, 1e7, 1e5
    rs = r / 2
    a0 = math.sqrt(2 * rs * d0)
    xb = math.sqrt(2 * rs * (c / kn + delta))
    cur, _, _ = pair_coefficients(delta, 0.0, 0.0, r, r)
    coef = tuple(float(q) for q in cur) * 2  # u(t - dt) = u(t): no dashpot term
    prm = lay.pack_params(dict(kn=kn, ks=0.25e7, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=c))
    res = np.zeros(lay.N_RES)
    evaluate(coef, prm, M_EL, 1e-5, 2 * a0, _flat([(-a0, a0)]), 1, _flat([]), 0, False,
             n_sample, res)  # fmt: skip

    def primitive(x: float) -> float:  # of (delta - x^2 / 2 r*)^2
        return delta**2 * x - delta * x**3 / (3 * rs) + x**5 / (20 * rs**2)

    def density(x: float) -> float:  # 1/2 kn u_n^2 [erg/cm]
        return 0.5 * kn * (delta - x * x / (2 * rs)) ** 2

    released = 2 * 0.5 * kn * (primitive(a0) - primitive(xb))
    kept = 2 * 0.5 * kn * primitive(xb)
    if n_sample == 0:
        tol_w, tol_e, tol_u = 1e-12 * a0, 1e-12 * released, 1e-12 * kept
    else:
        h = 2 * a0 / n_sample
        tol_w, tol_e, tol_u = 2 * h, 2 * h * density(a0), 2 * h * density(xb)
    assert abs(res[lay.R_WBREAK] - 2 * (a0 - xb)) <= tol_w
    assert abs(res[lay.R_TENSION] - released) <= tol_e
    assert res[lay.R_DISS] == 0.0
    assert abs(res[lay.R_U] - kept) <= tol_u
    assert released > 0.1 * kept  # the check is not lost in the tolerance
