"""The order in which a run keeps its elements: along a Z-order (Morton) curve of cells.

A contact row reads the positions, velocities and constants of its two elements, and a step
visits the rows in the order of their first element. When the elements are numbered as a
user happened to list them (a heap in deposition order, say), the second element of a row
lies anywhere in memory, and at N = 1e5 a step waits on those reads (benchmarks/RESULTS.md,
"Element numbering"). Numbered along a Z-order curve of cells one largest diameter wide,
elements that touch sit close in memory. :func:`cem_core.runner.run` keeps its elements in
this order and writes every result in the case's own numbering.
"""

from __future__ import annotations

import numpy as np

_MASKS = (
    (16, 0x0000FFFF0000FFFF),
    (8, 0x00FF00FF00FF00FF),
    (4, 0x0F0F0F0F0F0F0F0F),
    (2, 0x3333333333333333),
    (1, 0x5555555555555555),
)


def _spread(v: np.ndarray) -> np.ndarray:
    """The bits of 32-bit cell indices moved to the even bit positions of 64-bit words."""
    out = v.astype(np.uint64)
    for shift, mask in _MASKS:
        out = (out | (out << np.uint64(shift))) & np.uint64(mask)
    return out


def spatial_order(x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Element indices in Z-order of their cells (side 2 max r [cm]); ties keep their order.

    x (N, 2) centres [cm], r (N,) radii [cm]. Returns ``order``: the element placed k-th is
    the case's element order[k].
    """
    n = len(r)
    if n < 2:
        return np.arange(n)
    side = 2.0 * float(np.max(r))
    limit = float(2**32 - 1)
    cell = np.clip(np.floor((x - x.min(axis=0)) / side), 0.0, limit)
    key = _spread(cell[:, 0]) | (_spread(cell[:, 1]) << np.uint64(1))
    return np.argsort(key, kind="stable")


def inverse(order: np.ndarray) -> np.ndarray:
    """rank with rank[order[k]] = k: where each of the case's elements sits."""
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank
