"""Contact tables: candidate rows with their history, rebuilt without losing any contact.

A table is keyed canonically: (i, j) with i < j for pairs, (i, w) for element-wall rows.
A rebuild takes the new candidates of the neighbour search, adds every row that is still
active (a bond can stretch beyond the candidate range), and carries each surviving row's
history over by key (docs/MODEL.md

A rebuilt table lists its rows domain by domain (a // DOMAIN, :mod:`cem_core.dynamics.domains`:
the unit of the threads' split), and in each domain the rows that are active first and the
others after them, each group in ascending key order (:func:`merged_rows`): the step's row
loop then meets long runs of rows that take the same path, where in key order the idle rows
of a heap sat between the contacts (docs/PERFORMANCE.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cem_core.contact.layout import (
    FLAG_ACTIVE,
    FLAG_HAS_C0,
    H_FLAGS,
    H_III,
    H_NIII,
    MAX_INTERVALS,
    N_FC,
    N_HIST,
    N_RES,
    N_SPILL,
    S_C0,
    S_III,
    S_NC0,
)
from cem_core.dynamics.domains import DOMAIN, domain_blocks, domain_starts, n_domains
from cem_core.dynamics.neighbours import build_pairs, pair_keys
from cem_core.jit import inline_kernel, kernel, parallel_kernel, prange, threaded

_LINE = 64  # bytes in a cache line


def rows_array(k: int, width: int, zero: bool) -> np.ndarray:
    """A (k, width) float64 array whose rows start on cache-line boundaries.

    Every row of hist, spill and res (widths multiples of 8 floats) then starts a line of its
    own: a hist or res row of 16 floats is two lines, not three.
    """
    pad = _LINE // 8
    buf = (np.zeros if zero else np.empty)(k * width + pad)
    skip = (-buf.ctypes.data % _LINE) // 8
    return buf[skip : skip + k * width].reshape(k, width)


@dataclass
class RowStore:
    """The row arrays of a contact table, with room for ``capacity`` rows.

    A rebuild writes its rows into a store that has room for them (:meth:`with_room`), the
    one its simulation used before the last rebuild: memory whose pages were touched before.
    A fresh array's pages each fault on their first touch (docs/PERFORMANCE.md).
    """

    hist: np.ndarray  # (capacity, N_HIST)
    spill: np.ndarray  # (capacity, N_SPILL)
    res: np.ndarray  # (capacity, N_RES)
    fc: np.ndarray  # (capacity, N_FC)

    @property
    def capacity(self) -> int:
        return self.hist.shape[0]

    @classmethod
    def with_room(cls, k: int, spare: RowStore | None) -> RowStore:
        """``spare`` if it has room for k rows, else a new store with room for k and an
        eighth more (a settling packing gains rows between rebuilds). Its rows are not
        written: :func:`carry` fills them."""
        if spare is not None and spare.capacity >= k:
            return spare
        cap = k + k // 8
        return cls(
            hist=rows_array(cap, N_HIST, zero=False),
            spill=rows_array(cap, N_SPILL, zero=False),
            res=rows_array(cap, N_RES, zero=False),
            fc=np.empty((cap, N_FC)),
        )


@dataclass
class ContactTable:
    """Rows of one kind of contact. ``a``/``b`` are (i, j) or (element, wall) [int64];
    hist, spill, res and fc have the columns of :mod:`cem_core.contact.layout`. A rebuilt
    table's rows are the first rows of ``store``."""

    a: np.ndarray
    b: np.ndarray
    hist: np.ndarray
    spill: np.ndarray
    res: np.ndarray
    fc: np.ndarray
    n_b: int  # key base: number of elements (pairs) or of walls (wall rows)
    dom_start: np.ndarray  # (D + 1,): domain d's rows are [dom_start[d], dom_start[d + 1])
    dom_split: np.ndarray  # (D,): [dom_start[d], dom_split[d]) and the rest of d ascend by key
    store: RowStore | None = None

    @classmethod
    def empty(cls, n_b: int) -> ContactTable:
        return cls.from_keys(np.zeros(0, np.int64), n_b)

    @classmethod
    def from_keys(cls, keys: np.ndarray, n_b: int) -> ContactTable:
        """A table of zero rows for ``keys`` (ascending), in that order."""
        k = len(keys)
        a = keys // max(n_b, 1)
        dom_start, dom_split = domain_starts(a, n_domains(int(a[-1]) + 1) if k else 0)
        return cls(
            a=a,
            b=keys % max(n_b, 1),
            hist=rows_array(k, N_HIST, zero=True),
            spill=rows_array(k, N_SPILL, zero=True),
            res=rows_array(k, N_RES, zero=True),
            fc=np.zeros((k, N_FC)),
            n_b=n_b,
            dom_start=dom_start,
            dom_split=dom_split,
        )

    @property
    def keys(self) -> np.ndarray:
        """The rows' keys a * n_b + b, in row order (ascending within each of a domain's two
        groups, see dom_split)."""
        return pair_keys(self.a, self.b, self.n_b)

    @cached_property
    def blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """(blk_start, dom_blk) of :func:`cem_core.dynamics.domains.domain_blocks`: the
        blocks of pair rows, none across a domain."""
        return domain_blocks(self.dom_start)

    @cached_property
    def by_element(self) -> tuple[np.ndarray, np.ndarray]:
        """(start, entries) of a pair table: element e's rows, in row order, are the entries
        ``entries[start[e]:start[e + 1]]``, each 2k (e is the row's i) or 2k + 1 (its j)."""
        return element_rows(self.a, self.b, self.n_b)

    def rebuilt(
        self, new_keys: np.ndarray, spare: RowStore | None = None, threads: bool = True
    ) -> ContactTable:
        """A table over ``new_keys`` (ascending) ∪ active rows, domain by domain, the active
        rows first in each (:func:`merged_rows`); history and last results carried over by
        key, new rows zero (their spill rows are not in use: :func:`carry`). Its rows go into
        ``spare`` when it has room for them (:meth:`RowStore.with_room`): a store that no
        table in use holds. Without ``threads`` the kernels run (and compile) serially."""
        a, b, rows, dom_start, dom_split = threaded(merged_rows, threads)(
            self.a, self.b, self.hist, self.dom_start, self.dom_split, new_keys, max(self.n_b, 1)
        )
        k = len(rows)
        store = RowStore.with_room(k, spare)
        table = ContactTable(
            a=a,
            b=b,
            hist=store.hist[:k],
            spill=store.spill[:k],
            res=store.res[:k],
            fc=store.fc[:k],
            n_b=self.n_b,
            dom_start=dom_start,
            dom_split=dom_split,
            store=store,
        )
        threaded(carry, threads)(
            rows,
            (self.hist, self.spill, self.res),
            (table.hist, table.spill, table.res, table.fc),
        )
        return table

    def region(self, k: int) -> np.ndarray:
        """Region III of row k as (lo, hi) label intervals [cm], shape (n, 2)."""
        n = int(self.hist[k, H_NIII])
        flat = np.concatenate((self.hist[k, H_III : H_III + 2], self.spill[k, S_III:S_NC0]))
        return flat[: 2 * n].reshape(n, 2).copy()

    def set_region(self, k: int, intervals: np.ndarray) -> None:
        """Make sorted disjoint (lo, hi) label intervals [cm] the region III of row k."""
        iv = np.asarray(intervals, np.float64).reshape(-1, 2)
        if not 0 < len(iv) <= MAX_INTERVALS:
            raise ValueError(f"a region has 1 to {MAX_INTERVALS} intervals, not {len(iv)}")
        flat = iv.ravel()
        self.hist[k, H_NIII] = len(iv)
        self.hist[k, H_III : H_III + 2] = flat[:2]
        self.spill[k, S_III : S_III + len(flat) - 2] = flat[2:]


@kernel
def element_rows(pi, pj, n):
    """The per-element row lists of :attr:`ContactTable.by_element` (a counting sort)."""
    start = np.zeros(n + 1, np.int64)
    for k in range(pi.shape[0]):
        start[pi[k] + 1] += 1
        start[pj[k] + 1] += 1
    for e in range(n):
        start[e + 1] += start[e]
    fill = start[:-1].copy()
    entries = np.empty(2 * pi.shape[0], np.int64)
    for k in range(pi.shape[0]):
        entries[fill[pi[k]]] = 2 * k
        fill[pi[k]] += 1
        entries[fill[pj[k]]] = 2 * k + 1
        fill[pj[k]] += 1
    return start, entries


@kernel
def _merge_domain(old, runs, keys_new, q, q_end, n_b, room, base):
    """One domain of :func:`merged_rows`: its old rows, runs = (p1, end1, p2, end2) the two
    runs [p1, end1) and [p2, end2) of old = (a_old, b_old, hist_old), and its new keys
    [q, q_end), merged into room = (a, b, rows) from ``base``: the active old rows first, then
    the others. Returns (rows written, active rows)."""
    a_old, b_old, hist_old = old
    a, b, rows = room
    p1, end1, p2, end2 = runs
    first_group = 0  # every active old row is kept: they are the first group
    for p in range(p1, end2):
        if int(hist_old[p, H_FLAGS]) & FLAG_ACTIVE:
            first_group += 1
    lo = base  # where the next row of each group goes
    hi = base + first_group
    while p1 < end1 or p2 < end2 or q < q_end:
        # the old row with the smaller key of the two runs' next rows, if any
        key_1 = a_old[p1] * n_b + b_old[p1] if p1 < end1 else 0
        key_2 = a_old[p2] * n_b + b_old[p2] if p2 < end2 else 0
        first = p1 < end1 and (p2 >= end2 or key_1 < key_2)
        has_p = first or p2 < end2
        p = p1 if first else p2
        key_p = key_1 if first else key_2
        if q < q_end and not (has_p and key_p <= keys_new[q]):  # a new candidate
            a[hi] = keys_new[q] // n_b
            b[hi] = keys_new[q] % n_b
            rows[hi] = -1
            hi += 1
            q += 1
            continue
        # old row p: kept when it is active (first group) or a candidate again (second)
        again = q < q_end and key_p == keys_new[q]
        active = (int(hist_old[p, H_FLAGS]) & FLAG_ACTIVE) != 0
        if active or again:
            at = lo if active else hi
            a[at] = a_old[p]
            b[at] = b_old[p]
            rows[at] = p
            if active:
                lo += 1
            else:
                hi += 1
        if again:
            q += 1
        if first:
            p1 += 1
        else:
            p2 += 1
    return hi - base, first_group


@parallel_kernel
def merged_rows(a_old, b_old, hist_old, dom_start, dom_split, keys_new, n_b):
    """(a, b, rows, dom_start, dom_split) of a rebuilt table: the union of the keys
    ``keys_new`` (ascending) and the old rows that are active, each key as a = key // n_b and
    b = key % n_b, and rows[k] the old row of key k (-1 for a key the old table does not
    have). The rows go domain by domain (the domain of a key is a // DOMAIN); in each, the
    keys of the old rows that are active come first, then the others (new keys among them),
    each group ascending: domain d's rows are [dom_start[d], dom_start[d + 1]), its first group
    [dom_start[d], dom_split[d]).

    The old rows (a_old, b_old, hist_old) are laid out the same way (dom_start, dom_split of
    the old table): in each domain two runs, each ascending by key. The domains merge on
    threads, each in one pass into its room (its old rows and new keys, where they would sit
    side by side); a, b and rows are then copied out of the rooms, so that the table they key
    holds only its own rows."""
    na = a_old.shape[0]
    nb = keys_new.shape[0]
    n_old = dom_split.shape[0]
    n_dom = max(n_old, n_domains(keys_new[nb - 1] // n_b + 1)) if nb > 0 else n_old
    q_lo = np.empty(n_dom + 1, np.int64)  # domain d's new keys: [q_lo[d], q_lo[d + 1])
    q = 0
    for d in range(n_dom):
        q_lo[d] = q
        key_end = (d + 1) * DOMAIN * n_b
        while q < nb and keys_new[q] < key_end:
            q += 1
    q_lo[n_dom] = nb
    old_lo = np.full(n_dom + 1, na, np.int64)  # domain d's old rows start there
    for d in range(n_old):  # a loop: a slice copy compiles Numba's shape-error formatting
        old_lo[d] = dom_start[d]
    room = (np.empty(na + nb, np.int64), np.empty(na + nb, np.int64), np.empty(na + nb, np.int64))
    count = np.empty(n_dom, np.int64)
    first = np.empty(n_dom, np.int64)
    for d in prange(n_dom):
        mid = dom_split[d] if d < n_old else na
        runs = (old_lo[d], mid, mid, old_lo[d + 1])
        count[d], first[d] = _merge_domain(
            (a_old, b_old, hist_old),
            runs,
            keys_new,
            q_lo[d],
            q_lo[d + 1],
            n_b,
            room,
            old_lo[d] + q_lo[d],
        )
    new_start = np.empty(n_dom + 1, np.int64)
    new_split = np.empty(n_dom, np.int64)
    new_start[0] = 0
    for d in range(n_dom):
        new_split[d] = new_start[d] + first[d]
        new_start[d + 1] = new_start[d] + count[d]
    out = new_start[n_dom]
    a = np.empty(out, np.int64)
    b = np.empty(out, np.int64)
    rows = np.empty(out, np.int64)
    for d in prange(n_dom):
        src = old_lo[d] + q_lo[d]
        for k in range(count[d]):
            a[new_start[d] + k] = room[0][src + k]
            b[new_start[d] + k] = room[1][src + k]
            rows[new_start[d] + k] = room[2][src + k]
    return a, b, rows, new_start, new_split


@inline_kernel
def spill_in_use(h):
    """True when the spill row of history row ``h`` holds something a row kernel reads: a
    region III of more than one interval, or a Type 3 C0 (layout)."""
    return h[H_NIII] > 1.0 or (int(h[H_FLAGS]) & FLAG_HAS_C0) != 0


@parallel_kernel
def carry(rows, src, dst):
    """Rows of a rebuilt table from the old one: dst[k] = src[rows[k]] for the history and
    result rows where rows[k] >= 0, else zeros; the spill row only where it is in use (a
    region of more than one interval, or a Type 3 C0); the force rows zero. src = (hist,
    spill, res), dst = (hist, spill, res, fc); one pass, rows in parallel.

    A spill row not in use is left as it is: its content is not defined, and the row kernels
    read a spill row only where the history row says it is in use (layout: H_NIII > 1 or
    FLAG_HAS_C0). Zeroing those rows would double the pass (docs/PERFORMANCE.md)."""
    s_hist, s_spill, s_res = src
    d_hist, d_spill, d_res, d_fc = dst
    for k in prange(rows.shape[0]):
        q = rows[k]
        if q >= 0:
            for c in range(d_hist.shape[1]):
                d_hist[k, c] = s_hist[q, c]
            for c in range(d_res.shape[1]):
                d_res[k, c] = s_res[q, c]
            if spill_in_use(s_hist[q]):
                for c in range(d_spill.shape[1]):
                    d_spill[k, c] = s_spill[q, c]
        else:
            for c in range(d_hist.shape[1]):
                d_hist[k, c] = 0.0
            for c in range(d_res.shape[1]):
                d_res[k, c] = 0.0
        for c in range(d_fc.shape[1]):
            d_fc[k, c] = 0.0


@kernel
def wall_candidates(x, r, w_a, w_n, w_t, w_len, w_on, gap):
    """Keys i*W + w of element-wall pairs within reach: -r_i < h < r_i + gap, foot on the wall."""
    n = x.shape[0]
    nw = w_a.shape[0]
    out = np.empty(n * nw, np.int64)
    k = 0
    for i in range(n):
        for w in range(nw):
            if w_on[w] == 0:
                continue
            rx = x[i, 0] - w_a[w, 0]
            ry = x[i, 1] - w_a[w, 1]
            h = rx * w_n[w, 0] + ry * w_n[w, 1]
            s = rx * w_t[w, 0] + ry * w_t[w, 1]
            along = w_len[w] == np.inf or -gap <= s <= w_len[w] + gap
            if -r[i] < h < r[i] + gap and along:
                out[k] = i * nw + w
                k += 1
    return out[:k]


def pair_candidates(x: np.ndarray, r: np.ndarray, skin: float, threads: bool = True) -> np.ndarray:
    """Keys i*N + j of pairs with d < r_i + r_j + skin [cm] (none, and nothing compiled, for
    fewer than two elements)."""
    if len(r) < 2:
        return np.zeros(0, np.int64)
    pi, pj = threaded(build_pairs, threads)(x, r, skin)
    return pair_keys(pi, pj, len(r))


def freeze_regions(table: ContactTable) -> int:
    """Type 3 bonding instant: C0 := region III of every active row. Returns rows frozen."""
    flags = table.hist[:, H_FLAGS].astype(np.int64)
    active = (flags & FLAG_ACTIVE) != 0
    iii = np.concatenate((table.hist[:, H_III : H_III + 2], table.spill[:, S_III:S_NC0]), axis=1)
    table.spill[:, S_NC0] = np.where(active, table.hist[:, H_NIII], 0.0)
    table.spill[:, S_C0 : S_C0 + 2 * MAX_INTERVALS] = np.where(active[:, None], iii, 0.0)
    table.hist[:, H_FLAGS] = np.where(active, flags | FLAG_HAS_C0, flags & ~FLAG_HAS_C0)
    return int(active.sum())


def restart_records(table: ContactTable) -> int:
    """The bonding instant: every record is cleared, so that each pair in contact starts a
    fresh one at the next step from the geometry of then (region = its compressive width,
    reference angles = today's, no stored shear). Returns the records that were active."""
    active = int(np.count_nonzero(table.hist[:, H_FLAGS].astype(np.int64) & FLAG_ACTIVE))
    table.hist[:] = 0.0
    table.spill[:] = 0.0
    return active
