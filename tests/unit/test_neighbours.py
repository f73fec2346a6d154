"""Neighbour search against brute force, and the pair-list bookkeeping kernels."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cem_core.contact.layout import FLAG_ACTIVE, H_FLAGS, N_HIST
from cem_core.dynamics.domains import DOMAIN
from cem_core.dynamics.neighbours import build_pairs, max_displacement_sq, pair_keys
from cem_core.dynamics.tables import merged_rows


def brute_pairs(x, r, gap):
    """All pairs i < j with d < r_i + r_j + gap, same arithmetic as the kernel."""
    n = len(x)
    with np.errstate(over="ignore", invalid="ignore"):
        dx = x[:, None, 0] - x[None, :, 0]
        dy = x[:, None, 1] - x[None, :, 1]
        cut = r[:, None] + r[None, :] + gap
        hit = (cut > 0.0) & (dx * dx + dy * dy < cut * cut)
    hit &= np.triu(np.ones((n, n), bool), k=1)
    pi, pj = np.nonzero(hit)  # row-major: lexicographic (i, j)
    return pi.astype(np.int64), pj.astype(np.int64)


def check(x, r, gap):
    x = np.ascontiguousarray(x, np.float64).reshape(-1, 2)
    r = np.ascontiguousarray(r, np.float64)
    pi, pj = build_pairs(x, r, float(gap))
    bi, bj = brute_pairs(x, r, gap)
    assert pi.dtype == np.int64
    assert pj.dtype == np.int64
    np.testing.assert_array_equal(pi, bi)
    np.testing.assert_array_equal(pj, bj)
    return len(pi)


def packing(seed, n, rmin=0.08, rmax=0.15, fill=0.8):
    """Random polydisperse discs in a square of packing fraction ~fill (overlaps allowed)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(rmin, rmax, n)
    side = np.sqrt(np.pi * np.sum(r**2) / fill)
    x = rng.uniform(-0.5 * side, 0.5 * side, (n, 2))
    return x, r


@pytest.mark.parametrize(("seed", "n"), [(0, 10), (1, 300), (2, 1000), (3, 2000)])
@pytest.mark.parametrize("gap", [0.0, 0.02])
def test_polydisperse_matches_brute_force(seed, n, gap):
    x, r = packing(seed, n)
    assert check(x, r, gap) >= n  # a dense packing: at least as many pairs as discs


def test_radius_ratio_20():
    rng = np.random.default_rng(7)
    x, r = packing(7, 1500, rmin=0.01, rmax=0.02)
    big = rng.random(1500) < 0.02
    r[big] = 0.2  # ratio 20 against the smallest discs; many small discs per cell
    assert check(x, r, 0.005) > 1500


def test_touching_exactly_is_not_a_pair():
    # d == r_i + r_j + gap is excluded, d just below is included.
    x = np.array([[0.0, 0.0], [0.25, 0.0], [0.0, 0.25 - 1e-12]])
    r = np.array([0.125, 0.125, 0.125])
    pi, pj = build_pairs(x, r, 0.0)
    assert list(zip(pi, pj, strict=True)) == [(0, 2)]


@pytest.mark.parametrize("n", [0, 1, 2])
def test_tiny_sets(n):
    x = np.zeros((n, 2))
    r = np.full(n, 0.1)
    assert check(x, r, 0.0) == (1 if n == 2 else 0)


@pytest.mark.parametrize("n", [40, 200])
def test_coincident_centres_all_pair(n):
    """40 in one cell: one pass into the bounded buffer; 200: more than 64 scanned elements
    per element, so the search counts first and writes second (memory O(pairs))."""
    x = np.tile([[3.0, -4.0]], (n, 1))
    assert check(x, np.full(n, 0.1), 0.0) == n * (n - 1) // 2


def test_crowded_cells_count_first_and_write_only_pairs():
    """300 discs in a unit square with a cell side of 0.2: about 100 scanned elements per
    element, so the search counts first and writes second, and only about one in eight
    scanned elements is a pair. The writing pass must put exactly the pairs in each element's
    slice, none into the next element's."""
    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 1.0, (300, 2))
    n_pairs = check(x, np.full(300, 0.1), 0.0)
    assert 0 < n_pairs < 300 * 299 // 2 // 4


def test_huge_negative_and_spread_out():
    x, r = packing(11, 500)
    check(x + np.array([1e9, -3e9]), r, 0.01)  # offset far from the origin
    # Two clusters 1e12 apart, plus lone points: the grid cap must bound memory.
    y = np.concatenate([x, x[:100] + 1e12, [[-1e15, 1e15], [1e300, -1e300]]])
    s = np.concatenate([r, r[:100], [0.1, 0.1]])
    check(y, s, 0.01)
    # Extents near the float64 limit, and zero radii with zero gap (no possible pair).
    z = np.array([[-1.7e308, 0.0], [1.7e308, 0.0], [0.0, 0.0], [0.05, 0.0]])
    assert check(z, np.full(4, 0.1), 0.0) == 1
    assert check(z, np.zeros(4), 0.0) == 0


def test_non_finite_positions_are_never_paired():
    x = np.array([[0.0, 0.0], [np.nan, 0.0], [0.1, 0.0], [np.inf, 0.0], [np.inf, 0.0]])
    check(x, np.full(5, 0.1), 0.0)


coord = st.one_of(
    st.sampled_from([0.0, 0.1, -0.1, 0.25, 1.0, -3.0]),  # makes duplicates and exact ties
    st.floats(-5.0, 5.0, allow_nan=False),
    st.floats(-1e12, 1e12, allow_nan=False),
)


@settings(max_examples=300, deadline=None)
@given(
    pts=st.lists(
        st.tuples(coord, coord, st.sampled_from([0.0, 0.05, 0.125, 0.3]) | st.floats(0.0, 2.0)),
        max_size=25,
    ),
    gap=st.sampled_from([0.0, 0.1]) | st.floats(0.0, 1.0),
    dup=st.booleans(),
)
def test_property_matches_brute_force(pts, gap, dup):
    a = np.array(pts, np.float64).reshape(-1, 3)
    if dup:
        a = np.concatenate([a, a[: len(a) // 2]])  # exact duplicates of some elements
    check(a[:, :2], a[:, 2], gap)


def test_pair_keys_sorted():
    x, r = packing(5, 400)
    pi, pj = build_pairs(x, r, 0.0)
    keys = pair_keys(pi, pj, 400)
    np.testing.assert_array_equal(keys, pi * 400 + pj)
    assert np.all(np.diff(keys) > 0)


def _old_rows(keys, active, n_b):
    """An old table's (a, b, hist) for ascending keys, FLAG_ACTIVE where ``active``."""
    keys = np.asarray(keys, np.int64)
    hist = np.zeros((len(keys), N_HIST))
    hist[:, H_FLAGS] = np.where(active, float(FLAG_ACTIVE | 4), 4.0)  # other bits set too
    return keys // n_b, keys % n_b, hist


def _one_run(k):
    """The layout of an old table whose k rows are one domain's second run."""
    return np.array([0, k], np.int64), np.zeros(1, np.int64)


def test_merged_rows_keeps_active_old_drops_inactive():
    old = np.array([1, 4, 6, 9, 12], np.int64)
    act = np.array([True, False, True, False, True])
    new = np.array([2, 4, 6, 7, 20], np.int64)
    a, b, rows, start, split = merged_rows(*_old_rows(old, act, 5), *_one_run(5), new, 5)
    np.testing.assert_array_equal(a * 5 + b, [1, 6, 12, 2, 4, 7, 20])  # the active ones first
    np.testing.assert_array_equal(rows, [0, 2, 4, -1, 1, -1, -1])
    assert start.tolist() == [0, 7] and split.tolist() == [3]
    a, b, rows, start, split = merged_rows(*_old_rows(old, ~act, 5), *_one_run(5), new, 5)
    np.testing.assert_array_equal(a * 5 + b, [4, 9, 2, 6, 7, 20])
    np.testing.assert_array_equal(rows, [1, 3, -1, 2, -1, -1])
    assert start.tolist() == [0, 6] and split.tolist() == [2]
    none = _old_rows(np.zeros(0, np.int64), np.zeros(0, bool), 5)
    a, b, rows, start, split = merged_rows(
        *none, np.zeros(1, np.int64), np.zeros(0, np.int64), new, 5
    )
    np.testing.assert_array_equal(a, new // 5)
    np.testing.assert_array_equal(b, new % 5)
    np.testing.assert_array_equal(rows, np.full(5, -1))
    assert start.tolist() == [0, 5] and split.tolist() == [0]
    a, b, rows, start, split = merged_rows(
        *_old_rows(old, act, 5), *_one_run(5), np.zeros(0, np.int64), 5
    )
    np.testing.assert_array_equal(a * 5 + b, [1, 6, 12])
    np.testing.assert_array_equal(rows, [0, 2, 4])
    assert start.tolist() == [0, 3] and split.tolist() == [3]


@settings(max_examples=300, deadline=None)
@given(
    old=st.sets(st.integers(0, 4 * DOMAIN * 9 - 1), max_size=80),
    new=st.sets(st.integers(0, 4 * DOMAIN * 9 - 1), max_size=80),
    n_b=st.integers(1, 9),
    seed=st.integers(0, 2**32 - 1),
)
def test_merged_rows_property(old, new, n_b, seed):
    """Up to four domains of keys (a // DOMAIN), the old rows as a table holds them: domain
    by domain, two runs in each, each ascending by key; the rebuilt rows the same way, the
    active old rows first in each domain."""
    rng = np.random.default_rng(seed)
    old = {k % (4 * DOMAIN * n_b) for k in old}
    new = {k % (4 * DOMAIN * n_b) for k in new}
    domain = lambda k: k // n_b // DOMAIN  # noqa: E731
    n_dom = max([domain(k) + 1 for k in old | new], default=0)
    ko, dom_start, dom_split = [], [0], []
    for d in range(n_dom):
        mine = sorted(k for k in old if domain(k) == d)
        first = rng.random(len(mine)) < 0.5
        ko += [k for k, f in zip(mine, first, strict=True) if f]
        dom_split.append(len(ko))
        ko += [k for k, f in zip(mine, first, strict=True) if not f]
        dom_start.append(len(ko))
    ko = np.array(ko, np.int64)
    kn = np.array(sorted(new), np.int64)
    act = rng.random(len(ko)) < 0.5
    layout = (np.array(dom_start, np.int64), np.array(dom_split, np.int64))
    a, b, rows, start, split = merged_rows(*_old_rows(ko, act, n_b), *layout, kn, n_b)
    active = set(ko[act].tolist())
    union, want_start, want_split = [], [0], []
    for d in range(n_dom):
        union += sorted(k for k in active if domain(k) == d)
        want_split.append(len(union))
        union += sorted(k for k in new - active if domain(k) == d)
        want_start.append(len(union))
    np.testing.assert_array_equal(a * n_b + b, union)
    assert start.tolist() == want_start and split.tolist() == want_split
    assert np.all((b >= 0) & (b < n_b))
    want = [ko.tolist().index(k) if k in old else -1 for k in union]
    np.testing.assert_array_equal(rows, want)


def test_max_displacement_sq():
    x0 = np.array([[0.0, 0.0], [1.0, 1.0], [-2.0, 5.0]])
    x = x0 + np.array([[0.1, 0.0], [0.0, -0.3], [0.2, 0.2]])
    assert max_displacement_sq(x, x0) == pytest.approx(0.09)
    assert max_displacement_sq(np.zeros((0, 2)), np.zeros((0, 2))) == 0.0
