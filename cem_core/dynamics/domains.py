"""Element domains: the runs of elements that the step shares out between its threads.

A run keeps its elements along a Z-order curve (:mod:`cem_core.ordering`), so DOMAIN
consecutive elements are a patch of the packing. A contact table lists its rows domain by
domain, the domain of row (a, b) being a // DOMAIN (:func:`cem_core.dynamics.tables.merged_rows`),
and cuts each domain's rows into blocks of at most ROW_BLOCK rows that never reach into the
next domain (:func:`domain_blocks`). A thread's task is a run of whole domains: their blocks of
pair rows, the force gather of their elements and the update of those elements
(:func:`domain_tasks`). A thread then reads the force rows that it wrote itself, and its rows
read the elements that it moved itself, but for the contacts between two tasks' patches.

Why: a line that one core has read must be taken back from it before the other core can write
it again, which can take tens of ns a line; domain tasks keep most lines on one core
(docs/PERFORMANCE.md).

The layout is the same for any number of threads: blocks, and so the block tallies, the rows'
order and the per-domain energy sums, do not depend on the split, and neither do the results.
"""

from __future__ import annotations

import numpy as np

from cem_core.dynamics.contacts import ROW_BLOCK
from cem_core.jit import inline_kernel, kernel

DOMAIN = 256
"""Elements per domain [-]: the unit of the threads' split, and of the element update's
chunks and energy sums (:mod:`cem_core.dynamics.integrate`)."""

IDLE_COST = 0.4
"""An idle row's time relative to a row in contact [-], as measured (docs/PERFORMANCE.md)."""

ELEMENT_COST = 0.15
"""An element's gather and update relative to a row in contact [-] (about 25 against 160 cycles
at N = 1e4)."""


@inline_kernel
def n_domains(n):
    """Domains that cover n elements."""
    return (n + DOMAIN - 1) // DOMAIN


@inline_kernel
def task_domains(el_bounds, t):
    """(first, end): the domains [first, end) of task t, whose elements are [el_bounds[t],
    el_bounds[t + 1]) (:func:`domain_tasks`); none for a task without elements, which may
    start inside the last domain (el_bounds[t] = n)."""
    lo = el_bounds[t]
    hi = el_bounds[t + 1]
    if hi <= lo:
        return 0, 0
    return lo // DOMAIN, n_domains(hi)


@kernel
def domain_starts(a, n_dom):
    """(dom_start (n_dom + 1,), dom_split (n_dom,)) of rows whose elements ``a`` ascend, none
    of them active: domain d's rows are [dom_start[d], dom_start[d + 1]), and its group of
    active rows [dom_start[d], dom_split[d]) is empty."""
    dom_start = np.zeros(n_dom + 1, np.int64)
    for k in range(a.shape[0]):
        dom_start[a[k] // DOMAIN + 1] += 1
    for d in range(n_dom):
        dom_start[d + 1] += dom_start[d]
    return dom_start, dom_start[:-1].copy()


@kernel
def domain_blocks(dom_start):
    """(blk_start (B + 1,), dom_blk (D + 1,)): block b is rows [blk_start[b], blk_start[b + 1]),
    at most ROW_BLOCK of them, all in one domain; domain d's blocks are [dom_blk[d],
    dom_blk[d + 1])."""
    n_dom = dom_start.shape[0] - 1
    dom_blk = np.zeros(n_dom + 1, np.int64)
    for d in range(n_dom):
        rows = dom_start[d + 1] - dom_start[d]
        dom_blk[d + 1] = dom_blk[d] + (rows + ROW_BLOCK - 1) // ROW_BLOCK
    blk_start = np.empty(dom_blk[n_dom] + 1, np.int64)
    for d in range(n_dom):
        for q in range(dom_blk[d + 1] - dom_blk[d]):
            blk_start[dom_blk[d] + q] = dom_start[d] + q * ROW_BLOCK
    blk_start[dom_blk[n_dom]] = dom_start[n_dom]
    return blk_start, dom_blk


@kernel
def domain_tasks(dom_start, dom_split, dom_blk, n, n_tasks):
    """Cut the domains of n elements into n_tasks runs of about equal cost: (blk_bounds,
    el_bounds), each (n_tasks + 1,): task t has the blocks [blk_bounds[t], blk_bounds[t + 1])
    and the elements [el_bounds[t], el_bounds[t + 1]). A domain costs its rows in contact, its
    idle rows at IDLE_COST and its elements at ELEMENT_COST; a domain that the table does not
    reach (no rows) costs its elements. Each cut is the domain boundary nearest its share."""
    n_all = n_domains(n)
    n_table = dom_split.shape[0]
    cost = np.zeros(n_all + 1)  # cost[d]: the domains before d
    for d in range(n_all):
        c = ELEMENT_COST * (min(n, (d + 1) * DOMAIN) - d * DOMAIN)
        if d < n_table:
            c += (dom_split[d] - dom_start[d]) + IDLE_COST * (dom_start[d + 1] - dom_split[d])
        cost[d + 1] = cost[d] + c
    blk_bounds = np.empty(n_tasks + 1, np.int64)
    el_bounds = np.empty(n_tasks + 1, np.int64)
    d = 0
    cut = 0
    for t in range(1, n_tasks + 1):
        share = cost[n_all] * t / n_tasks
        while d < n_all and cost[d + 1] <= share:
            d += 1
        nearest = d + 1 if d < n_all and cost[d + 1] - share < share - cost[d] else d
        cut = n_all if t == n_tasks else max(cut, nearest)
        blk_bounds[t] = dom_blk[min(cut, n_table)]
        el_bounds[t] = min(n, cut * DOMAIN)
    blk_bounds[0] = 0
    el_bounds[0] = 0
    return blk_bounds, el_bounds
