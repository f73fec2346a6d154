"""Per-contact forces onto elements and walls, the tallies, and the break-event log.

Pair forces of threaded rows are gathered per element (:func:`gather_pairs_parallel`): each
element adds its rows in row order, exactly the sums that the serial rows make as they add
each row's forces in row order (:func:`cem_core.dynamics.contacts.pair_block`), so the
result does not depend on the threads. The pair tallies are summed per
block of rows by the row kernels and added here in block order, with the event log
(:func:`tally_pairs`); the few wall rows (:func:`scatter_walls`) stay serial, in row order.
Event rows are (step, time, i, j, x, y, mode, width) with j = -1 - wall for an
element-wall contact and mode 0 = tension failure (eq. 7), 1 = onset of slip (eq. 6).
"""

from __future__ import annotations

from cem_core.contact.layout import (
    C_FX,
    C_FY,
    C_TI,
    C_TJ,
    R_B,
    R_DISS,
    R_ONSET,
    R_REGION,
    R_SLIP,
    R_STATUS,
    R_TENSION,
    R_U,
    R_WBREAK,
    R_WSLIP,
    R_WT,
    R_XBREAK,
)
from cem_core.dynamics.books import (
    T_BONDED,
    T_BROKEN,
    T_COUNT,
    T_DASHPOT,
    T_FOLD,
    T_REGION,
    T_SLIP,
    T_TENSION,
    T_U,
    T_WORK,
)
from cem_core.dynamics.contacts import slip_onset
from cem_core.jit import borrow, inline_kernel, kernel, parallel_kernel, prange, unsigned

EV_STEP, EV_TIME, EV_I, EV_J, EV_X, EV_Y, EV_MODE, EV_WIDTH = range(8)
N_EV = 8
MODE_TENSION = 0
MODE_SLIP = 1


@inline_kernel
def _log(events, n_events, step, time, i, j, px, py, mode, width):
    e = n_events[0]
    if e < events.shape[0]:
        events[e, EV_STEP] = step
        events[e, EV_TIME] = time
        events[e, EV_I] = i
        events[e, EV_J] = j
        events[e, EV_X] = px
        events[e, EV_Y] = py
        events[e, EV_MODE] = mode
        events[e, EV_WIDTH] = width
        n_events[0] = e + 1


def _gather_pairs(start, entries, fc, F, T, el_bounds):
    """F [dyn] and T [dyn cm] of every element from its pair rows, in tasks: task t the
    elements [el_bounds[t], el_bounds[t + 1]) (:func:`cem_core.dynamics.domains.domain_tasks`,
    the elements of the domains whose rows the same task ran).

    Rows without a contact region carry fc = 0 (the row kernel writes zeros), so they are
    added like the others: the gather reads only ``fc`` (one cache line a row), not the
    result rows.

    No branch on the side, two selects: e is the i of half its rows and the j of the
    others, in no order a predictor learns (docs/PERFORMANCE.md). The j side adds -1 times the
    force: f + (-1 x) is f - x to the bit.
    """
    for t in prange(el_bounds.shape[0] - 1):
        for e in range(el_bounds[t], el_bounds[t + 1]):
            fx = 0.0
            fy = 0.0
            tz = 0.0
            for q in range(start[e], start[e + 1]):
                entry = entries[unsigned(q)]
                k = unsigned(entry >> 1)
                j_side = entry & 1 != 0  # e is the row's j, else its i
                sign = -1.0 if j_side else 1.0
                fx += sign * fc[k, C_FX]
                fy += sign * fc[k, C_FY]
                tz += fc[k, C_TJ if j_side else C_TI]
            F[e, 0] = fx
            F[e, 1] = fy
            T[e] = tz


gather_pairs_parallel = parallel_kernel(_gather_pairs)


@kernel
def tally_pairs(ee, x, r, parts, tally, ev, step, time):
    """Sum the block tallies of the pair rows of ``ee`` (PairRows; ``parts`` the
    :class:`cem_core.dynamics.contacts.BlockTallies` of their blocks) into the tally (T_*)
    and log the blocks' break and slip events in row order to ``ev`` (EventLog); x [cm],
    r [cm] the elements'. Returns the OR of the rows' status bits.

    Only the event rows are read. Scanning every result row of a block with an event read
    1,500-1,760 rows a step on the settled N = 1e4 heap without cohesion (8-11 slip onsets
    in 6-7 of its 87 blocks), on the main thread, many of them written by the other
    thread's rows; each such line then had to go back to that thread's cache at its next
    write."""
    ee, ev, x, r, tally = borrow((ee, ev, x, r, tally))  # (cem_core.jit.borrow)
    pi, pj, res, events, n_events = ee.pi, ee.pj, ee.res, ev.events, ev.count
    parts = borrow(parts)
    part, part_st, part_ev, part_rows = parts.sums, parts.status, parts.events, parts.event_rows
    st = 0
    for b in range(part.shape[0]):
        for q in range(5):
            tally[q] += part[b, q]
        tally[T_TENSION] += part[b, 5]
        tally[T_SLIP] += part[b, 6]
        tally[T_REGION] += part[b, 7]
        tally[T_FOLD] += part[b, 8]
        st |= part_st[b]
        for q in range(part_ev[b]):
            k = part_rows[b, q]
            out = res[k]
            onset = out[R_ONSET] > 0.0
            i = pi[k]
            j = pj[k]
            ex = x[j, 0] - x[i, 0]
            ey = x[j, 1] - x[i, 1]
            d = (ex * ex + ey * ey) ** 0.5
            if d > 0.0:
                ex /= d
                ey /= d
            R = r[i] + r[j]
            ri_p = r[i] - (R - d) * r[j] / R  # eq. (1)
            cx = x[i, 0] + ex * ri_p
            cy = x[i, 1] + ey * ri_p
            if out[R_WBREAK] > 0.0:
                xb = out[R_XBREAK]
                _log(
                    events,
                    n_events,
                    step,
                    time,
                    i,
                    j,
                    cx - ey * xb,
                    cy + ex * xb,
                    MODE_TENSION,
                    out[R_WBREAK],
                )
            if onset:
                _log(events, n_events, step, time, i, j, cx, cy, MODE_SLIP, out[R_WSLIP])
    return st


@kernel
def scatter_walls(ew, walls, x, r, acc, ev, step, time, dt):
    """Add the wall rows' forces (ew: WallRows) to the elements (acc: Scratch, F and T),
    their reactions to the walls' force and their normal load to load (walls: WallState),
    and log their breaks and slip onsets to ``ev`` (EventLog); x [cm], r [cm] the
    elements', dt [s].

    acc.tally as T_*, the walls' work that of moving walls [erg/cm]. A row whose region
    emptied this step, or whose record ended, adds the energy that left with it (R_REGION).
    """
    ew, walls, x, r, acc, ev = borrow((ew, walls, x, r, acc, ev))  # (cem_core.jit.borrow)
    ei, wi, hist, res, fc = ew.ei, ew.wi, ew.hist, ew.res, ew.fc
    w_n, w_v, w_force, w_load = walls.normal, walls.velocity, walls.force, walls.load
    F, T, tally, events, n_events = acc.F, acc.T, acc.tally, ev.events, ev.count
    st = 0
    for k in range(ei.shape[0]):
        out = res[k]
        if out[R_B] == 0.0 and out[R_WBREAK] == 0.0:
            st |= int(out[R_STATUS])
            tally[T_REGION] += out[R_REGION]
            continue
        i = ei[k]
        w = wi[k]
        fx = fc[k, C_FX]
        fy = fc[k, C_FY]
        F[i, 0] += fx
        F[i, 1] += fy
        T[i] += fc[k, C_TI]
        w_force[w, 0] -= fx
        w_force[w, 1] -= fy
        w_load[w] += fx * w_n[w, 0] + fy * w_n[w, 1]
        tally[T_U] += out[R_U]
        tally[T_DASHPOT] += out[R_DISS]
        tally[T_TENSION] += out[R_TENSION]
        tally[T_SLIP] += out[R_SLIP]
        tally[T_REGION] += out[R_REGION]
        tally[T_WORK] += dt * (fx * w_v[w, 0] + fy * w_v[w, 1])
        if out[R_B] > 0.0:
            tally[T_COUNT] += 1.0
        if out[R_WT] > 0.0:
            tally[T_BONDED] += 1.0
        st |= int(out[R_STATUS])
        onset = slip_onset(hist[k], out)
        if out[R_WBREAK] > 0.0 or onset:
            nx, ny = w_n[w, 0], w_n[w, 1]
            cx = x[i, 0] - nx * r[i]
            cy = x[i, 1] - ny * r[i]
            if out[R_WBREAK] > 0.0:
                tally[T_BROKEN] += 1.0
                xb = out[R_XBREAK]
                _log(
                    events,
                    n_events,
                    step,
                    time,
                    i,
                    -1 - w,
                    cx + ny * xb,
                    cy - nx * xb,
                    MODE_TENSION,
                    out[R_WBREAK],
                )
            if onset:
                _log(events, n_events, step, time, i, -1 - w, cx, cy, MODE_SLIP, out[R_WSLIP])
    return st
