"""O(N) neighbour search: candidate contact pairs from a cell list, and their bookkeeping.

A pair (i, j), i < j, is a candidate when ``r_i + r_j + gap > 0`` and
``|x_i - x_j|**2 < (r_i + r_j + gap)**2``, i.e. ``d < r_i + r_j + gap`` (coincident centres,
d = 0, count). :func:`build_pairs` finds exactly that set with a uniform grid: elements are
counting-sorted into cells of side ``2*max(r) + gap`` (slightly enlarged against rounding)
over the bounding box of the positions, and each element scans its own and the 8
neighbouring cells. The grid never has more than ``4*N + 16`` cells: a very spread-out set
gets larger cells instead, which stays exact (only slower if the set is also clustered).
Each element's distances are tested once, its pairs written into a buffer sized by the
elements of its cells, and compacted; a clustered set whose cells hold many elements counts
first and writes second instead. No pair is ever dropped.

Inputs are not validated and the kernels never raise. They are total all the same: an
element with a non-finite position never satisfies the pair test and is not binned; an
infinite radius or gap falls back to one cell (all-pairs), which again gives the defined set.
Keys (:func:`pair_keys`) are ``i*n + j`` and need ``n**2 < 2**63``.
"""

from __future__ import annotations

import math

import numpy as np

from cem_core.jit import inline_kernel, kernel, parallel_kernel, prange, threaded, unsigned

__all__ = ["build_pairs", "max_displacement_sq", "pair_keys", "touching_pairs"]

_GROW = 1.0 + 1e-6  # cell-size margin: covers rounding in the cell index up to ~1e9 cells


@kernel
def _bin(x, r, gap):
    """Counting sort into the grid. Returns (cx, cy, nx, ny, start, (items, cells)); cx = -1:
    unbinned. Cell c holds the elements items[start[c]:start[c + 1]], ascending, and cells has
    their (x, y, r) in the same order: a scan reads a row of cells as one contiguous run."""
    n = x.shape[0]
    cx = np.full(n, -1, np.int64)
    cy = np.full(n, -1, np.int64)
    rmax = -np.inf
    for i in range(n):
        if r[i] > rmax:
            rmax = r[i]
    xmin = np.inf
    xmax = -np.inf
    ymin = np.inf
    ymax = -np.inf
    nfin = 0
    for i in range(n):
        if math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]):
            nfin += 1
            xmin = min(xmin, x[i, 0])
            xmax = max(xmax, x[i, 0])
            ymin = min(ymin, x[i, 1])
            ymax = max(ymax, x[i, 1])
    cut = 2.0 * rmax + gap
    if nfin < 2 or not cut > 0.0:  # no pair can satisfy d < r_i + r_j + gap <= cut
        return cx, cy, 0, 0, np.zeros(1, np.int64), (np.zeros(0, np.int64), np.zeros((0, 3)))
    # Half coordinates keep the extent finite even for positions near the float64 limit.
    ex = 0.5 * xmax - 0.5 * xmin
    ey = 0.5 * ymax - 0.5 * ymin
    limit = 4.0 * n + 16.0
    h = 0.5 * cut * _GROW  # half cell size
    if not math.isfinite(h):
        nx, ny = 1, 1
    else:
        if (np.floor(ex / h) + 1.0) * (np.floor(ey / h) + 1.0) > limit:
            h = max(h, math.sqrt(ex) * math.sqrt(ey) / math.sqrt(limit), max(ex, ey) / limit)
        while (np.floor(ex / h) + 1.0) * (np.floor(ey / h) + 1.0) > limit:
            h *= 1.5
        nx = int(np.floor(ex / h)) + 1
        ny = int(np.floor(ey / h)) + 1
    start = np.zeros(nx * ny + 1, np.int64)
    for i in range(n):
        if math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]):
            if nx > 1 or ny > 1:
                cx[i] = min(math.floor((0.5 * x[i, 0] - 0.5 * xmin) / h), nx - 1)
                cy[i] = min(math.floor((0.5 * x[i, 1] - 0.5 * ymin) / h), ny - 1)
            else:
                cx[i] = 0
                cy[i] = 0
            start[cy[i] * nx + cx[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(nfin, np.int64)
    cells = np.empty((nfin, 3))
    for i in range(n):  # ascending i: each cell's list is sorted
        if cx[i] >= 0:
            c = cy[i] * nx + cx[i]
            items[fill[c]] = i
            cells[fill[c], 0] = x[i, 0]
            cells[fill[c], 1] = x[i, 1]
            cells[fill[c], 2] = r[i]
            fill[c] += 1
    return cx, cy, nx, ny, start, (items, cells)


@inline_kernel
def _scan(i, x, r, gap, cx, cy, nx, ny, start, binned, out, pos, room):
    """Visit the candidates j > i of element i; write them to out[pos:] if out is non-empty.

    The three cells of each grid row are adjacent in the binned order, so each row is one run
    of ``binned`` = (items, cells) (:func:`_bin`). Returns the number of pairs found.

    With ``room`` (out[pos:] has a slot for every element scanned, :func:`_reach`) the loop
    has no branch on the pair test: each element scanned is written at out[pos + k], and k
    advances only on a hit. A quarter of the scanned elements are pairs, in no order that a
    predictor learns, so the branch mispredicts (docs/PERFORMANCE.md). Without
    ``room`` only the pairs are written.
    """
    items, cells = binned
    k = 0
    if cx[i] < 0:
        return 0
    xi = x[i, 0]
    yi = x[i, 1]
    ri = r[i]
    write = out.shape[0] > 0
    for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
        lo = start[gy * nx + max(cx[i] - 1, 0)]
        hi = start[gy * nx + min(cx[i] + 2, nx)]
        for m in range(lo, hi):
            u = unsigned(m)
            j = items[u]
            dx = xi - cells[u, 0]
            dy = yi - cells[u, 1]
            cut = ri + cells[u, 2] + gap
            hit = (j > i) & (cut > 0.0) & (dx * dx + dy * dy < cut * cut)
            if room or (write and hit):
                out[unsigned(pos + k)] = j
            k += 1 if hit else 0
    return k


@kernel
def _sort_slice(a, lo, hi):
    """Sort a[lo:hi] in place (insertion sort for short rows, numpy sort otherwise)."""
    if hi - lo > 32:
        a[lo:hi].sort()  # in place: a slice copy compiles Numba's shape-error formatting
        return
    for p in range(lo + 1, hi):
        v = a[p]
        q = p - 1
        while q >= lo and a[q] > v:
            a[q + 1] = a[q]
            q -= 1
        a[q + 1] = v


@inline_kernel
def _reach(i, cx, cy, nx, ny, start):
    """Elements in the cells that element i scans: a bound of its candidate count."""
    if cx[i] < 0:
        return 0
    k = 0
    for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
        lo = gy * nx + max(cx[i] - 1, 0)
        hi = gy * nx + min(cx[i] + 2, nx)
        k += start[hi] - start[lo]
    return k


_ONE_PASS = 64
"""Scanned elements per element (on average) up to which :func:`build_pairs` tests every
distance once, writing into a buffer of the bounds; beyond (a clustered set in few cells)
it counts first and writes second, so that its memory stays O(pairs)."""


@parallel_kernel
def build_pairs(x, r, gap):
    """All candidate pairs (i < j) with ``|x_i - x_j| < r_i + r_j + gap``.

    x : (N, 2) float64, centre positions [cm].
    r : (N,) float64, radii [cm].
    gap : float, extra search distance (skin) [cm], >= 0.
    Returns (pi, pj): two (P,) int64 arrays of element indices, pi < pj, sorted
    lexicographically by (pi, pj). O(N) time and memory for a packing.
    """
    n = x.shape[0]
    cx, cy, nx, ny, start, binned = _bin(x, r, gap)
    none = np.zeros(0, np.int64)
    bound = np.zeros(n + 1, np.int64)
    for i in prange(n):
        bound[i + 1] = _reach(i, cx, cy, nx, ny, start)
    for i in range(n):
        bound[i + 1] += bound[i]
    one_pass = bound[n] <= _ONE_PASS * n
    buf = np.empty(bound[n] if one_pass else 0, np.int64)
    cnt = np.zeros(n + 1, np.int64)
    for i in prange(n):
        if one_pass:
            cnt[i + 1] = _scan(i, x, r, gap, cx, cy, nx, ny, start, binned, buf, bound[i], True)
            _sort_slice(buf, bound[i], bound[i] + cnt[i + 1])
        else:
            cnt[i + 1] = _scan(i, x, r, gap, cx, cy, nx, ny, start, binned, none, 0, False)
    for i in range(n):
        cnt[i + 1] += cnt[i]
    pi = np.empty(cnt[n], np.int64)
    pj = np.empty(cnt[n], np.int64)
    for i in prange(n):
        if one_pass:
            for q in range(cnt[i + 1] - cnt[i]):
                pj[cnt[i] + q] = buf[bound[i] + q]
        else:
            _scan(i, x, r, gap, cx, cy, nx, ny, start, binned, pj, cnt[i], False)
            _sort_slice(pj, cnt[i], cnt[i + 1])
        for q in range(cnt[i], cnt[i + 1]):
            pi[q] = i
    return pi, pj


def touching_pairs(x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pi, pj) of :func:`build_pairs` with no skin: the pairs in contact now. For one-off
    checks of a scene, so serial (it compiles without the parallel lowering); none for
    fewer than two elements."""
    if len(r) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pi, pj = threaded(build_pairs, False)(x, r, 0.0)
    return pi, pj


@kernel
def pair_keys(pi, pj, n):
    """Scalar pair keys ``pi*n + pj`` [int64].

    pi, pj : (P,) int64 element indices; n : int, number of elements (N).
    Lexicographically sorted (pi, pj) with pj < n give ascending keys.
    """
    keys = np.empty(pi.shape[0], np.int64)
    for k in range(pi.shape[0]):
        keys[k] = pi[k] * np.int64(n) + pj[k]
    return keys


@kernel
def max_displacement_sq(x, x_ref):
    """Largest squared displacement ``max_i |x_i - x_ref_i|**2`` [cm^2] (0.0 for N = 0).

    x, x_ref : (N, 2) float64, current and reference (last rebuild) positions [cm].
    The host rebuilds the pair list when this exceeds (skin/2)**2. NaN entries propagate.
    """
    m = 0.0
    for i in range(x.shape[0]):
        dx = x[i, 0] - x_ref[i, 0]
        dy = x[i, 1] - x_ref[i, 1]
        d2 = dx * dx + dy * dy
        if d2 > m or d2 != d2:
            m = d2
    return m
