"""Tests of the plain-NumPy reference contact law against closed forms (docs/MODEL.md"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

_ROOT = Path(__file__).resolve().parents[2]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

from tests.reference_law import (  # noqa: E402
    COEFF_KEYS,
    elastic_width,
    field_coefficients,
    reference_contact,
)

R = 0.08  # d = 0.16 cm element
M_EL = 2.5 * math.pi * R * R  # 0.0502655 g


def _call(**over):
    kw = dict(
        delta=1e-4, theta_i=0.0, theta_j=0.0, r_i=R, r_j=R, wall=False, s_w=0.0,
        prev=None, region_iii=[], c0=None, kn=1e7, ks=0.25e7, zeta_n=0.0, zeta_s=0.0,
        mu=0.0, c=0.0, m=M_EL, dt=2.5e-5, b_prev=0.0, n_points=20_001,
    )  # fmt: skip
    kw.update(over)
    return reference_contact(**kw)


def _rel(a, b):
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------------------------
# 4a: static Hertz-like normal law
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("wall", "kn", "r_star"), [(False, 1e7, R / 2), (True, 2e7, R)], ids=["pair", "wall"]
)
@pytest.mark.parametrize("n_points", [20_001, 200_001])
def test_4a_static_normal_force(wall, kn, r_star, n_points):
    delta = 1e-4
    out = _call(delta=delta, wall=wall, kn=kn, n_points=n_points)
    a = math.sqrt(2 * r_star * delta)
    assert _rel(out["F_n"], 4.0 / 3.0 * kn * math.sqrt(2 * r_star) * delta**1.5) < 1e-6
    assert _rel(out["U"], 8.0 / 15.0 * kn * a * delta**2) < 1e-6
    assert _rel(out["b_new"], 2 * a) < 1e-6
    assert out["width_compressive"] == out["b_new"]
    assert out["width_tensile"] == 0.0 and out["width_slip"] == 0.0
    assert len(out["region"]) == 1
    lo, hi = out["region"][0]
    assert abs(lo + a) < 1e-6 * a and abs(hi - a) < 1e-6 * a
    assert abs(out["M"]) < 1e-9 * out["F_n"] * a and out["F_s"] == 0.0
    assert out["Fi_n"] == -out["F_n"] and out["Fi_t"] == 0.0
    if wall:
        assert out["T_j"] is None and out["r_j_prime"] is None
        assert out["r_i_prime"] == R - delta


def test_separated_when_nothing_in_contact():
    out = _call(delta=-1e-4, region_iii=[(-0.01, 0.01)], c=1e5, kn=1e7)
    # f_n = kn(delta - x^2/2r*) <= -1e3 > -c: the old region stays bonded (II & III)
    assert not out["separated"] and out["width_compressive"] == 0.0
    out = _call(delta=-1e-4, region_iii=[])
    assert out["separated"] and out["region"] == [] and out["F_n"] == 0.0
    assert out["window"] is None


# --------------------------------------------------------------------------------------------
# Damping and the first step (eq. (5), A8, §4b)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("b_prev", [0.0, 3e-3])
def test_normal_dashpot_widens_region_one(b_prev):
    """Pure normal motion: f_n = kn(delta_eff - x^2/2r*) with delta_eff = delta + eta v / kn."""
    kn, zeta, dt, v = 2e7, 1.0, 1e-5, 1.0
    delta = 0.5 * v * dt
    prev = field_coefficients(
        delta=delta - v * dt, theta_i=0.0, theta_j=0.0, r_i=R, r_j=None, wall=True
    )
    ks, s_w = 0.5e7, 1e-6  # tangential dashpot: prev s_w = 0, D_s = s_w uniform
    out = _call(delta=delta, wall=True, kn=kn, ks=ks, zeta_n=zeta, zeta_s=zeta, dt=dt, prev=prev,
                b_prev=b_prev, s_w=s_w, mu=1e9)  # fmt: skip
    b_el = 2 * math.sqrt(2 * R * delta)
    b = b_prev if b_prev > 0 else b_el
    eta = zeta * 2 * math.sqrt(M_EL * kn / b)
    assert _rel(out["b_eta"], b) < 1e-12 and _rel(out["b_elastic"], b_el) < 1e-12
    assert _rel(out["eta_n"], eta) < 1e-12
    eta_s = zeta * 2 * math.sqrt(M_EL * ks / b)
    assert _rel(out["eta_s"], eta_s) < 1e-12
    assert out["width_slip"] == 0.0
    assert _rel(out["F_s"], (ks * s_w + eta_s * s_w / dt) * out["width_compressive"]) < 1e-12
    d_eff = delta + eta * v / kn
    assert d_eff > 10 * delta  # the first-step mechanism of §4b
    assert _rel(out["F_n"], 4.0 / 3.0 * kn * math.sqrt(2 * R) * d_eff**1.5) < 1e-6
    assert _rel(out["width_compressive"], 2 * math.sqrt(2 * R * d_eff)) < 1e-6
    # U uses the elastic field only, over the (damping-widened) contact region
    a = math.sqrt(2 * R * d_eff)
    U = 0.5 * kn * (2 * a * delta**2 - 2 * delta * a**3 / (3 * R) + a**5 / (10 * R * R))
    U += 0.5 * ks * s_w**2 * 2 * a
    assert _rel(out["U"], U) < 1e-7


def test_prev_none_means_no_dashpot():
    st = dict(delta=2e-4, theta_i=0.02, theta_j=-0.01, zeta_n=1.0, zeta_s=1.0)
    a = _call(**st, prev=None)
    cur = field_coefficients(delta=2e-4, theta_i=0.02, theta_j=-0.01, r_i=R, r_j=R, wall=False)
    b = _call(**st, prev=cur)
    c = _call(**{**st, "zeta_n": 0.0, "zeta_s": 0.0})
    for k in ("F_n", "F_s", "M", "M_s", "U", "b_new"):
        assert a[k] == b[k] == c[k]
    assert a["eta_n"] > 0.0  # eta is computed, but D = 0
    assert set(a["coeffs"]) == set(COEFF_KEYS)


def test_eta_zero_when_no_width():
    out = _call(delta=-1e-3, zeta_n=1.0, zeta_s=1.0, b_prev=0.0, region_iii=[(-1e-3, 1e-3)],
                c=1e9)  # fmt: skip
    assert out["b_eta"] == 0.0 and out["eta_n"] == 0.0 and out["eta_s"] == 0.0
    assert elastic_width(out["coeffs"]) == 0.0


# --------------------------------------------------------------------------------------------
# 4c: bonded pair pulled apart (r* = 0.04, kn = 1e7, c = 1e5, zeta = 0)
# --------------------------------------------------------------------------------------------
KN, C, RS = 1e7, 1e5, R / 2


def _a(d):
    return math.sqrt(2 * RS * d)


@pytest.mark.parametrize(
    ("delta0", "delta"),
    [(0.01, 0.01), (0.01, 0.005), (0.01, 0.0), (0.001, 0.0), (0.001, -0.005), (0.001, -0.0089)],
)
def test_4c_linear_branch(delta0, delta):
    assert delta >= delta0 - C / KN
    a0 = _a(delta0)
    out = _call(delta=delta, kn=KN, c=C, region_iii=[(-a0, a0)])
    assert _rel(out["F_n"], 2 * a0 * KN * (delta - delta0 / 3)) < 1e-6
    assert _rel(out["b_new"], 2 * a0) < 1e-6
    assert out["width_broken"] == 0.0
    if delta > 0:
        assert _rel(out["width_compressive"], 2 * _a(delta)) < 1e-3
    else:
        # only the measure-zero set f_n = 0 (at delta = 0: the midpoint x = 0) can be in I
        assert out["width_compressive"] <= out["h"]
        assert _rel(out["width_tensile"], 2 * a0) < 1e-6


@pytest.mark.parametrize("delta", [-0.002, -0.005, -0.008])
def test_4c_unzipped_branch(delta):
    delta0 = 0.01
    assert delta < delta0 - C / KN
    a = math.sqrt(2 * RS * (delta + C / KN))
    a_prev = math.sqrt(2 * RS * (delta + 1e-5 + C / KN))  # previous quasi-static state
    out = _call(delta=delta, kn=KN, c=C, region_iii=[(-a_prev, a_prev)], n_points=200_001)
    assert _rel(out["F_n"], 2.0 / 3.0 * a * (2 * KN * delta - C)) < 5e-5
    h = out["h"]
    assert abs(out["b_new"] - 2 * a) <= 2 * h
    assert abs(out["width_tensile"] - 2 * a) <= 2 * h
    assert abs(out["width_broken"] - 2 * (a_prev - a)) <= 2 * h
    assert len(out["region"]) == 1
    lo, hi = out["region"][0]
    assert abs(lo + a) <= h and abs(hi - a) <= h
    # the same answer with the original bond as region III (II is nested)
    out0 = _call(delta=delta, kn=KN, c=C, region_iii=[(-_a(delta0), _a(delta0))],
                 n_points=200_001)  # fmt: skip
    assert _rel(out0["F_n"], out["F_n"]) < 5e-5


def test_4c_quasi_static_pull_sequence():
    """Compress to delta0 = 0.01, then pull with region III carried over: peak 2666.67 dyn."""
    region = _call(delta=0.01, kn=KN, c=C)["region"]
    assert len(region) == 1 and _rel(region[0][1], _a(0.01)) < 1e-6
    peak, peak_at, sep_at = 0.0, None, None
    for delta in np.arange(0.01, -0.0102, -5e-5):
        out = _call(delta=float(delta), kn=KN, c=C, region_iii=region)
        region = out["region"]
        if out["F_n"] < peak:
            peak, peak_at = out["F_n"], delta
        if out["separated"]:
            sep_at = delta
            break
    assert _rel(-peak, 4.0 / 3.0 * C * math.sqrt(RS * C / KN)) < 1e-3
    assert abs(peak_at + C / (2 * KN)) < 2e-4
    assert sep_at is not None and -C / KN - 1e-4 < sep_at < -C / KN


def test_4c_type1_vs_type3():
    """Build at delta0 = 1e-3, compress to delta1 = 4e-3; Type 3 keeps only C0 for tension."""
    d0, d1 = 1e-3, 4e-3
    a0, a1 = _a(d0), _a(d1)
    iii = [(-a1, a1)]
    # Type 1 onset of edge failure from delta1: F = 2 a1 kn (delta - delta1/3) = -2623.7
    t1 = _call(delta=d1 - C / KN + 1e-7, kn=KN, c=C, region_iii=iii)
    assert _rel(t1["F_n"], 2 * a1 * KN * (d1 - C / KN + 1e-7 - d1 / 3)) < 1e-6
    assert _rel(-t1["F_n"], 2 * a1 * (C - 2.0 / 3.0 * KN * d1)) < 1e-4
    # Type 3 onset from the frozen region C0 = [-a0, a0]: -1669.6
    t3 = _call(delta=d0 - C / KN + 1e-7, kn=KN, c=C, region_iii=iii, c0=[(-a0, a0)])
    assert _rel(-t3["F_n"], 2 * a0 * (C - 2.0 / 3.0 * KN * d0)) < 1e-4
    assert t3["region_iii_eff"] == [(-a0, a0)]
    # Type 3 contact that was not present before compression: no tension at all
    t3n = _call(delta=-1e-4, kn=KN, c=C, region_iii=iii, c0=[])
    assert t3n["separated"]


def test_disjoint_region_pieces():
    a0 = _a(0.005)
    iii = [(-a0, -0.5 * a0), (0.4 * a0, a0)]
    out = _call(delta=-0.001, kn=KN, c=C, region_iii=iii)
    assert len(out["region"]) == 2
    for (lo, hi), (elo, ehi) in zip(out["region"], iii, strict=True):
        assert abs(lo - elo) <= out["h"] and abs(hi - ehi) <= out["h"]
    # analytic integral of kn(delta - x^2/2r*) over the two pieces
    F = sum(KN * ((hi - lo) * -0.001 - (hi**3 - lo**3) / (6 * RS)) for lo, hi in iii)
    assert _rel(out["F_n"], F) < 1e-3


def test_region_ii_uses_the_total_force():
    """Wall, theta = 0, uniform shear f_s = 0.6 c: the bond unzips at |f_n| = c' = 0.8 c."""
    kn, ks, c, delta0, delta = 2e7, 0.5e7, 1e5, 0.004, -0.002
    s_w = 0.6 * c / ks
    a0 = math.sqrt(2 * R * delta0)
    c_eff = math.sqrt(c * c - (ks * s_w) ** 2)
    a = math.sqrt(2 * R * (delta + c_eff / kn))
    assert a < a0
    out = _call(delta=delta, wall=True, kn=kn, ks=ks, c=c, mu=0.89, s_w=s_w,
                region_iii=[(-a0, a0)], n_points=200_001)  # fmt: skip
    assert _rel(out["F_n"], 2.0 / 3.0 * a * (2 * kn * delta - c_eff)) < 5e-5
    assert _rel(out["F_s"], ks * s_w * 2 * a) < 5e-5  # raw f_s on II & III
    h = out["h"]
    assert abs(out["width_broken"] - 2 * (a0 - a)) <= 2 * h
    assert abs(out["width_tensile"] - 2 * a) <= 2 * h
    assert out["width_slip"] == 0.0 and out["width_compressive"] == 0.0


def test_broken_width_counts_region_iii_only():
    delta, c = 1e-4, 1e3
    a = _a(delta)
    out = _call(delta=delta, kn=KN, c=c, region_iii=[(-5 * a, -4 * a)])
    # every point of III has f_n <= -15 kn delta < -c: broken; the gap (-4a, -a) is not III
    assert out["window"][0] < -5 * a + 1e-12
    assert abs(out["width_broken"] - a) <= 2 * out["h"]
    assert out["b_new"] == out["width_compressive"] and out["width_tensile"] == 0.0
    assert len(out["region"]) == 1
    assert _rel(out["F_n"], 4.0 / 3.0 * KN * math.sqrt(2 * RS) * delta**1.5) < 1e-5


# --------------------------------------------------------------------------------------------
# 4d: bending / shear of a symmetric bonded region, all points inside, no cap
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("th_i", "th_j"), [(0.01, -0.004), (-0.02, -0.02), (0.0, 0.015)])
def test_4d_bending_moment_and_shear(th_i, th_j):
    b, d0 = 0.04, 0.005
    delta = d0 / 3
    kn, ks = 1e7, 0.25e7
    out = _call(delta=delta, theta_i=th_i, theta_j=th_j, kn=kn, ks=ks, c=1e12, mu=0.0,
                region_iii=[(-b / 2, b / 2)])  # fmt: skip
    assert out["width_compressive"] < b and out["width_slip"] == 0.0
    assert out["width_broken"] == 0.0
    assert _rel(out["b_new"], b) < 1e-6
    cf = out["coeffs"]
    M = kn * b**3 / 12 * (math.sin(th_j) - math.sin(th_i))
    assert abs(out["M"] - M) < 1e-6 * abs(M) + 1e-9
    rip, rjp = out["r_i_prime"], out["r_j_prime"]
    F_s = -ks * b * (rip * math.sin(th_i) + rjp * math.sin(th_j))
    assert abs(out["F_s"] - F_s) < 1e-6 * abs(F_s) + 1e-9
    assert _rel(out["F_n"], kn * b * (cf["A0"] + cf["A2"] * b * b / 12)) < 1e-6
    assert out["T_i"] == pytest.approx(out["M"] + rip * out["F_s"], rel=1e-14, abs=1e-12)
    assert out["T_j"] == pytest.approx(-out["M"] + rjp * out["F_s"], rel=1e-14, abs=1e-12)
    assert rip + rjp == pytest.approx(2 * R - delta, rel=1e-15)


# --------------------------------------------------------------------------------------------
# Mirror symmetry i <-> j, x -> -x
# --------------------------------------------------------------------------------------------
def _mirror_iv(ivs):
    return None if ivs is None else [(-b, -a) for a, b in ivs]


def _random_state(rng):
    ri, rj = rng.uniform(0.05, 0.2, 2)
    th_i, th_j = rng.uniform(-0.05, 0.05, 2)
    delta = rng.uniform(-2e-4, 2e-3)
    prev = field_coefficients(delta=delta - rng.uniform(-2e-5, 2e-5),
                              theta_i=th_i - rng.uniform(-1e-3, 1e-3),
                              theta_j=th_j - rng.uniform(-1e-3, 1e-3),
                              r_i=ri, r_j=rj, wall=False)  # fmt: skip
    w = math.sqrt(2 * ri * rj / (ri + rj) * 2e-3)
    x0, x1, x2 = np.sort(rng.uniform(-w, w, 3))
    iii = [(float(x0), float(x1)), (float(x2), float(w))]
    c0 = None if rng.random() < 0.5 else [(float(-w / 2), float(w * 0.8))]
    return dict(delta=delta, theta_i=th_i, theta_j=th_j, r_i=ri, r_j=rj, prev=prev,
                region_iii=iii, c0=c0, zeta_n=rng.uniform(0, 1), zeta_s=rng.uniform(0, 1),
                mu=rng.uniform(0, 1), c=rng.choice([0.0, 1e3, 3e4, 1e5]),
                b_prev=rng.choice([0.0, w]))  # fmt: skip


@pytest.mark.parametrize("seed", range(8))
def test_mirror_symmetry(seed):
    st = _random_state(np.random.default_rng(seed))
    a = _call(**st)
    pm = dict(st["prev"])
    pm["A1"], pm["B1"] = -pm["A1"], -pm["B1"]
    mst = dict(st, theta_i=st["theta_j"], theta_j=st["theta_i"], r_i=st["r_j"], r_j=st["r_i"],
               prev=pm, region_iii=_mirror_iv(st["region_iii"]),
               c0=_mirror_iv(st["c0"]))  # fmt: skip
    b = _call(**mst)
    scale_f = abs(a["F_n"]) + abs(a["F_s"]) + 1.0
    scale_m = scale_f * 0.01
    assert b["F_n"] == pytest.approx(a["F_n"], rel=1e-11, abs=1e-12 * scale_f)
    assert b["F_s"] == pytest.approx(a["F_s"], rel=1e-11, abs=1e-12 * scale_f)
    assert b["M"] == pytest.approx(-a["M"], rel=1e-9, abs=1e-12 * scale_m)
    assert b["M_s"] == pytest.approx(-a["M_s"], rel=1e-9, abs=1e-12 * scale_m)
    assert b["T_i"] == pytest.approx(a["T_j"], rel=1e-9, abs=1e-12 * scale_m)
    assert b["T_j"] == pytest.approx(a["T_i"], rel=1e-9, abs=1e-12 * scale_m)
    assert b["U"] == pytest.approx(a["U"], rel=1e-11)
    for k in ("b_new", "width_compressive", "width_tensile", "width_broken", "width_slip"):
        assert b[k] == pytest.approx(a[k], rel=1e-12, abs=1e-15)
    assert len(a["region"]) == len(b["region"])
    for (lo, hi), (mlo, mhi) in zip(a["region"], reversed(b["region"]), strict=True):
        assert mlo == pytest.approx(-hi, abs=1e-15) and mhi == pytest.approx(-lo, abs=1e-15)
    # consistent variant mirrors too
    ca, cb = a["consistent"], b["consistent"]
    assert cb["F_n"] == pytest.approx(ca["F_n"], rel=1e-11, abs=1e-12 * scale_f)
    assert cb["T_i"] == pytest.approx(ca["T_j"], rel=1e-9, abs=1e-12 * scale_m)
    assert cb["F_s"] == pytest.approx(ca["F_s"], rel=1e-9, abs=1e-12 * scale_f)


# --------------------------------------------------------------------------------------------
# c -> 0: compressive-only law
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("wall", [False, True])
def test_c_zero_is_compressive_only(seed, wall):
    rng = np.random.default_rng(100 + seed)
    st = _random_state(rng)
    st.update(wall=wall, zeta_n=0.0, zeta_s=0.0, mu=1e9, c=0.0, prev=None,
              delta=rng.uniform(2e-4, 2e-3))  # fmt: skip
    if wall:
        st["s_w"] = rng.uniform(-1e-4, 1e-4)
    a = _call(**st)
    b = _call(**dict(st, region_iii=[], c0=None))
    for k in ("F_n", "F_s", "M", "M_s", "U", "b_new"):
        assert a[k] == pytest.approx(b[k], rel=1e-3, abs=1e-9)  # windows differ -> grids differ
    assert a["width_tensile"] == 0.0 and b["width_tensile"] == 0.0
    assert a["b_new"] == a["width_compressive"]
    # closed forms over I = [x_c - w/2, x_c + w/2] (no slip since mu is huge)
    r_star = b["r_star"]
    cf = b["coeffs"]
    x_c = r_star * cf["A1"]
    w = elastic_width(cf)
    kn, ks = 1e7, 0.25e7
    F_n = kn * w**3 / (12 * r_star)
    assert b["width_slip"] == 0.0
    assert _rel(b["F_n"], F_n) < 1e-6
    assert b["M"] == pytest.approx(x_c * F_n, rel=1e-5, abs=1e-9 * F_n * r_star)
    th_j = 0.0 if wall else st["theta_j"]
    # §2.5(2): M = -F_n r*(sin th_i - sin th_j)
    assert b["M"] == pytest.approx(-b["F_n"] * r_star * (math.sin(st["theta_i"]) - math.sin(th_j)),
                                   rel=1e-5, abs=1e-9 * F_n * r_star)  # fmt: skip
    F_s = ks * (cf["B0"] + cf["B1"] * x_c) * w
    assert b["F_s"] == pytest.approx(F_s, rel=1e-5, abs=1e-9 * F_n)
    # a tiny positive c is close to c = 0
    t = _call(**dict(st, c=1e-3))
    assert t["F_n"] == pytest.approx(a["F_n"], rel=1e-6)


def test_c_zero_mu_zero_kills_shear():
    out = _call(delta=5e-4, theta_i=0.03, theta_j=0.01, c=0.0, mu=0.0)
    assert out["F_s"] == 0.0 and out["M_s"] == 0.0
    assert out["width_slip"] == pytest.approx(out["width_compressive"], rel=1e-3)


# --------------------------------------------------------------------------------------------
# Friction cap (6) on a wall with a uniform slide s_w
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("c", "s_sign"), [(0.0, 1.0), (0.0, -1.0), (300.0, 1.0), (300.0, -1.0)])
def test_wall_friction_cap_closed_form(c, s_sign):
    kn, ks, mu, delta = 2e7, 0.5e7, 0.89, 2.7732e-4
    s_w = s_sign * 0.6 * mu * kn * delta / ks  # slips near the edges, sticks in the middle
    out = _call(delta=delta, wall=True, kn=kn, ks=ks, mu=mu, c=c, s_w=s_w)
    a = math.sqrt(2 * R * delta)
    fs = ks * abs(s_w)
    x_s = math.sqrt(2 * R * (delta - (fs - c) / (mu * kn)))
    assert 0 < x_s < a
    F_s = fs * 2 * x_s + 2 * (c + mu * kn * delta) * (a - x_s) - mu * kn * (a**3 - x_s**3) / (3 * R)
    assert _rel(out["F_s"], s_sign * F_s) < 1e-6
    assert abs(out["width_slip"] - 2 * (a - x_s)) <= 2 * out["h"]
    assert out["consistent"]["F_s"] == out["F_s"]
    assert out["consistent"]["T_j"] is None
    assert out["T_i"] == pytest.approx(out["M"] + (R - delta) * out["F_s"], rel=1e-14)


# --------------------------------------------------------------------------------------------
# Consistent variant (§2.5): the gradient of U on a fixed region, zeta = 0, no caps
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("wall", [False, True])
@pytest.mark.parametrize(("th_i", "th_j"), [(0.0, 0.0), (0.03, -0.02), (-0.05, 0.04)])
def test_consistent_variant_is_gradient_of_energy(wall, th_i, th_j):
    b, delta = (0.06 if wall else 0.05), 0.003
    st = dict(delta=delta, theta_i=th_i, theta_j=th_j, wall=wall, s_w=2e-5 if wall else 0.0,
              c=1e12, mu=0.0, region_iii=[(-b / 2, b / 2)], n_points=4001)  # fmt: skip
    out = _call(**st)
    assert out["width_compressive"] < b and _rel(out["b_new"], b) < 1e-6
    win = out["window"]

    def energy(**d):
        o = _call(**dict(st, **d))
        assert o["window"] == win  # fixed region and grid
        return o["U"]

    eps_d, eps_t = 1e-8, 1e-6
    dU_dd = (energy(delta=delta + eps_d) - energy(delta=delta - eps_d)) / (2 * eps_d)
    dU_dti = (energy(theta_i=th_i + eps_t) - energy(theta_i=th_i - eps_t)) / (2 * eps_t)
    con = out["consistent"]
    scale_t = abs(out["F_n"]) * R + abs(out["M"])
    assert out["F_n"] > 0.05 * 1e7 * b * delta  # not a near-zero resultant
    assert con["F_n"] == pytest.approx(dU_dd, rel=1e-6)
    assert con["T_i"] == pytest.approx(-dU_dti, rel=1e-6, abs=1e-8 * scale_t)
    if not wall:
        dU_dtj = (energy(theta_j=th_j + eps_t) - energy(theta_j=th_j - eps_t)) / (2 * eps_t)
        assert con["T_j"] == pytest.approx(-dU_dtj, rel=1e-6, abs=1e-8 * scale_t)
        d = out["r_i_prime"] + out["r_j_prime"]
        assert con["F_s"] == pytest.approx((con["T_i"] + con["T_j"]) / d, rel=1e-14)
    if th_i == th_j == 0.0:  # literal and consistent agree at theta = 0
        assert con["F_n"] == out["F_n"] and con["T_i"] == out["T_i"]
        if not wall:
            assert con["T_j"] == out["T_j"]
            assert con["F_s"] == pytest.approx(out["F_s"], rel=1e-12, abs=1e-12)
    else:  # and differ at O(theta)
        assert con["T_i"] != pytest.approx(out["T_i"], rel=1e-6)


def test_bad_inputs():
    with pytest.raises(ValueError):
        _call(region_iii=[(0.01, -0.01)])
    with pytest.raises(ValueError):
        _call(dt=0.0)
    with pytest.raises(ValueError):
        _call(prev={"A0": 0.0, "A1": 0.0, "A2": -100.0, "B0": 0.0, "B1": 0.0}, zeta_n=1.0)
