"""The leapfrog step loop, run in chunks inside nopython code.

One step, in this order (written once, here):

1. contact rows (pairs, then walls) -> law -> per-row forces (``contacts``);
2. pair forces onto elements (added by the serial rows in row order, gathered per element
   after threaded rows), then the wall rows, tallies, break/slip events (``scatter``);
3. external loads F_ext(t) = F0 * ramp(t);
4. kick: v(n+1/2) = v(n-1/2) + dt a(n) (translation and rotation), then constraints;
5. energy snapshot at time n (velocities averaged over the two half steps);
6. drift: x(n+1) = x(n) + dt v(n+1/2), alpha likewise; walls move with their velocity;
7. guards: non-finite state, a displacement beyond skin/2 since the last neighbour rebuild.

The chunk stops early when the host must act (rebuild, event buffer nearly full, a failure).

Constraint bits per element (``cons_mask``): :data:`cem_core.arrays.FIX_X` and the others.
"""

from __future__ import annotations

import math

import numpy as np

from cem_core import status
from cem_core.arrays import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED
from cem_core.dynamics.books import (
    E_DASHPOT,
    E_DISS,
    E_ELASTIC,
    E_FOLD,
    E_GRAV,
    E_KIN,
    E_REGION,
    E_ROT,
    E_SLIP,
    E_TENSION,
    E_TIME,
    E_WORK,
    T_DASHPOT,
    T_FOLD,
    T_REGION,
    T_SLIP,
    T_TENSION,
    T_U,
    T_WORK,
)
from cem_core.dynamics.bundles import RowForces
from cem_core.dynamics.contacts import (
    block_parts,
    pair_rows_parallel,
    pair_rows_serial,
    wall_rows_parallel,
    wall_rows_serial,
)
from cem_core.dynamics.domains import DOMAIN, n_domains, task_domains
from cem_core.dynamics.row_law import W_FOLD
from cem_core.dynamics.scatter import gather_pairs_parallel, scatter_walls, tally_pairs
from cem_core.jit import (
    WITH_LOADS,
    WITH_PAIRS,
    WITH_THREADS,
    WITH_WALLS,
    borrow,
    inline_kernel,
    kernel,
    parallel_kernel,
    prange,
)


@inline_kernel
def _constrain(mask, presc, new, fixbit):
    """The velocity component after the constraint bits ``mask``: ``new``, or 0 or ``presc``
    where ``fixbit`` is set. Two selects: no branch, so that the element loop vectorizes."""
    given = presc if mask & PRESCRIBED else 0.0
    return given if mask & fixbit else new


@inline_kernel
def _loads(loads, F, T, t, v, dt, work_rate_only):
    """Add ramped external loads (LoadArrays); return their power at velocity v
    [erg/(cm s)]."""
    l_elem, l_force, l_t0, l_ramp = loads.element, loads.force, loads.t0, loads.ramp
    p = 0.0
    for q in range(l_elem.shape[0]):
        if t < l_t0[q]:
            continue
        fac = 1.0 if l_ramp[q] <= 0.0 else min(1.0, (t - l_t0[q]) / l_ramp[q])
        e = l_elem[q]
        if not work_rate_only:
            F[e, 0] += fac * l_force[q, 0]
            F[e, 1] += fac * l_force[q, 1]
            T[e] += fac * l_force[q, 2]
        else:
            p += fac * (l_force[q, 0] * v[e, 0] + l_force[q, 1] * v[e, 1])
    return p


@kernel
def _kick_drift_flat(state, fixed, g, dt, cons, f, T, e, half_skin_sq):
    """Steps 4-6 for the elements of flat views (:func:`_kick_drift_chunk`): every (N, k)
    array is read as k floats per element, so that with constant strides LLVM vectorizes the
    loop, which the 2-D arrays' run-time strides kept it from ("unsafe dependent memory
    operations").
    e[4 i:4 i + 4] = (kinetic, rotational, -gravitational energy at time n, constraint work of
    the step) [erg/cm], summed by the caller in element order. Returns (elements moved beyond
    skin/2 since the rebuild, elements not finite).

    The body has no branch either (the constraints are selects, the counts non-short-circuit
    ``&``): with the constraint branch and the short-circuit tests LLVM kept the loop scalar
    (docs/PERFORMANCE.md)."""
    x, v, alpha, omega, x_ref = state
    m, inertia = fixed
    c_mask, c_vel = cons
    moved = 0
    bad = 0
    for i in range(alpha.shape[0]):
        vx0 = v[2 * i]
        vy0 = v[2 * i + 1]
        w0 = omega[i]
        vx = vx0 + dt * (f[2 * i] / m[i] + g[0])
        vy = vy0 + dt * (f[2 * i + 1] / m[i] + g[1])
        wz = w0 + dt * T[i] / inertia[i]
        mask = c_mask[i]
        vx_c = _constrain(mask, c_vel[3 * i], vx, FIX_X)
        vy_c = _constrain(mask, c_vel[3 * i + 1], vy, FIX_Y)
        wz_c = _constrain(mask, c_vel[3 * i + 2], wz, FIX_ROT)
        # work of the reaction that enforces the constraint (exactly 0 for a free element)
        w_cons = m[i] * (
            (vx_c - vx) * 0.5 * (vx0 + vx_c) + (vy_c - vy) * 0.5 * (vy0 + vy_c)
        ) + inertia[i] * (wz_c - wz) * 0.5 * (w0 + wz_c)
        w_cons = w_cons if mask else 0.0
        vx, vy, wz = vx_c, vy_c, wz_c
        ax = 0.5 * (vx0 + vx)
        ay = 0.5 * (vy0 + vy)
        aw = 0.5 * (w0 + wz)
        px = x[2 * i]
        py = x[2 * i + 1]
        e[4 * i] = 0.5 * m[i] * (ax * ax + ay * ay)
        e[4 * i + 1] = 0.5 * inertia[i] * aw * aw
        e[4 * i + 2] = m[i] * (g[0] * px + g[1] * py)
        e[4 * i + 3] = w_cons
        v[2 * i] = vx
        v[2 * i + 1] = vy
        omega[i] = wz
        px += dt * vx
        py += dt * vy
        x[2 * i] = px
        x[2 * i + 1] = py
        alpha[i] += dt * wz
        ddx = px - x_ref[2 * i]
        ddy = py - x_ref[2 * i + 1]
        moved += 1 if ddx * ddx + ddy * ddy > half_skin_sq else 0
        finite = (
            math.isfinite(px)
            & math.isfinite(py)
            & math.isfinite(wz)
            & math.isfinite(vx)
            & math.isfinite(vy)
        )
        bad += 0 if finite else 1
    return moved, bad


@kernel
def _kick_drift_chunk(lo, hi, state, fixed, g, dt, cons, F, T, e_el, half_skin_sq):
    """Steps 4-6 for the elements lo <= i < hi: :func:`_kick_drift_flat` on flat views of
    their rows (C-contiguous arrays), each starting at element lo."""
    x, v, alpha, omega, x_ref = state
    m, inertia = fixed
    c_mask, c_vel = cons
    flat_state = (
        x.reshape(-1)[2 * lo : 2 * hi],
        v.reshape(-1)[2 * lo : 2 * hi],
        alpha[lo:hi],
        omega[lo:hi],
        x_ref.reshape(-1)[2 * lo : 2 * hi],
    )
    return _kick_drift_flat(
        flat_state,
        (m[lo:hi], inertia[lo:hi]),
        g,
        dt,
        (c_mask[lo:hi], c_vel.reshape(-1)[3 * lo : 3 * hi]),
        F.reshape(-1)[2 * lo : 2 * hi],
        T[lo:hi],
        e_el.reshape(-1)[4 * lo : 4 * hi],
        half_skin_sq,
    )


@inline_kernel
def _domain_energies(c, e_el, e_part):
    """The energies of domain c's elements summed in element order into e_part[c, :4]
    (kinetic, rotational, -gravitational, constraint work [erg/cm]): four sums in one pass, so
    that their chains of adds overlap."""
    lo = c * DOMAIN
    hi = min(e_el.shape[0], lo + DOMAIN)
    kinetic = 0.0
    rotational = 0.0
    gravitational = 0.0
    work = 0.0
    for i in range(lo, hi):
        kinetic += e_el[i, 0]
        rotational += e_el[i, 1]
        gravitational += e_el[i, 2]
        work += e_el[i, 3]
    e_part[c, 0] = kinetic
    e_part[c, 1] = rotational
    e_part[c, 2] = gravitational
    e_part[c, 3] = work


@kernel
def kick_drift_serial(state, fixed, g, dt, cons, F, T, e_el, e_part, half_skin_sq):
    """Steps 4-6 for every element; state = (x, v, alpha, omega, x_ref), fixed = (m,
    inertia), cons = (mask, velocity), e_el (N, 4) the energies (:func:`_kick_drift_flat`),
    e_part (domains, 8) their sums per domain of DOMAIN elements (:func:`_domain_energies`,
    the sums that :func:`kick_drift_parallel` makes). Returns (elements moved beyond
    skin/2, elements not finite)."""
    n = state[2].shape[0]
    counts = _kick_drift_chunk(0, n, state, fixed, g, dt, cons, F, T, e_el, half_skin_sq)
    for c in range(n_domains(n)):
        _domain_energies(c, e_el, e_part)
    return counts


def _kick_drift_tasks(state, fixed, g, dt, cons, F, T, e_el, e_part, half_skin_sq, el_bounds):
    """Steps 4-6 for every element, as :func:`kick_drift_serial`, in tasks of whole domains
    on threads (task t the elements [el_bounds[t], el_bounds[t + 1]),
    :func:`cem_core.dynamics.domains.domain_tasks`), domain by domain, each summing its own
    energies.

    Each domain runs the serial kernel: the element loop as a prange body did not vectorize
    (docs/PERFORMANCE.md).
    The step then adds a few sums per domain instead of reading every element's energies:
    after the threaded update half of those rows were in the other thread's cache, and each
    went back there at its next write."""
    n = state[2].shape[0]
    moved = 0
    bad = 0
    for t in prange(el_bounds.shape[0] - 1):
        moved_t = 0
        bad_t = 0
        first, end = task_domains(el_bounds, t)
        for c in range(first, end):
            lo = c * DOMAIN
            moved_c, bad_c = _kick_drift_chunk(
                lo, min(n, lo + DOMAIN), state, fixed, g, dt, cons, F, T, e_el, half_skin_sq
            )
            _domain_energies(c, e_el, e_part)
            moved_t += moved_c
            bad_t += bad_c
        moved += moved_t
        bad += bad_t
    return moved, bad


kick_drift_parallel = parallel_kernel(_kick_drift_tasks)


@kernel
def advance(state, fixed, walls, ee, ew, consts, loads, cons, ev, acc, n_steps, parallel):
    """Run up to n_steps leapfrog steps; return (steps done, status bits).

    The arguments are the bundles of :mod:`cem_core.dynamics.bundles`, in this order: state
    (Kinematics), fixed (Bodies), walls (WallState), ee (PairRows: the rows per element are
    read only with ``parallel``, for the threaded gather; one task without it), ew
    (WallRows), consts (StepConstants), loads (LoadArrays), cons (Constraints), ev
    (EventLog), acc (Scratch: energy[E_DISS], its terms E_DASHPOT..E_FOLD and
    energy[E_WORK] accumulate over the whole run; each task of pair rows has its own scratch
    row of ``work``, and so does each block of wall rows). Their members are read by name.
    """
    state, fixed, walls, ee, ew, consts, loads, cons, ev, acc = borrow(
        (state, fixed, walls, ee, ew, consts, loads, cons, ev, acc)
    )
    x, v, alpha, omega, clock = state.x, state.v, state.alpha, state.omega, state.clock
    r, m, inertia = fixed.r, fixed.m, fixed.inertia
    w_a, w_v, w_force, w_load = walls.a, walls.velocity, walls.force, walls.load
    blk_start, el_bounds = ee.blk_start, ee.el_bounds
    g, dt, skin = consts.g, consts.dt, consts.skin
    events, n_events = ev.events, ev.count
    F, T, tally, energy, work, e_el = acc.F, acc.T, acc.tally, acc.energy, acc.work, acc.e_el
    n = x.shape[0]
    half_skin_sq = 0.25 * skin * skin
    n_rows = ee.pi.shape[0] + ew.ei.shape[0]
    e_part = np.empty((n_domains(n), 8))  # a cache line per domain
    parts = block_parts(blk_start.shape[0] - 1)
    st = 0
    done = 0
    while done < n_steps:
        if events.shape[0] - n_events[0] < 2 * n_rows:
            st |= status.EVENTS_FULL
            break
        t = clock[0]
        step = clock[1]
        w_force[:, :] = 0.0
        w_load[:] = 0.0
        tally[:] = 0.0
        # each part's branch opens with its flag (cem_core.jit.PARTS): a scene's build
        # without it prunes the branch, so a part the scene lacks is never compiled
        if WITH_PAIRS and ee.pi.shape[0] > 0:
            # serial: each row adds its forces as it is done; threads: gathered afterwards
            forces = RowForces(F, T, not parallel)
            if WITH_THREADS and parallel:
                pair_rows_parallel(ee, state, fixed, consts, work, parts, forces)
                gather_pairs_parallel(ee.start, ee.entries, ee.fc, F, T, el_bounds)
            else:
                F[:, :] = 0.0
                T[:] = 0.0
                pair_rows_serial(ee, state, fixed, consts, work, parts, forces)
            st |= tally_pairs(ee, x, r, parts, tally, ev, step, t)
        else:
            F[:, :] = 0.0
            T[:] = 0.0
        if WITH_WALLS and ew.ei.shape[0] > 0:
            if WITH_THREADS and parallel:
                wall_rows_parallel(ew, state, fixed, walls, consts, work)
                n_wb = work.shape[0]
            else:
                wall_rows_serial(ew, state, fixed, walls, consts, work[:1])
                n_wb = 1
            for b in range(n_wb):  # each wall block left its folds' energy in its row
                tally[T_FOLD] += work[b, W_FOLD]
            st |= scatter_walls(ew, walls, x, r, acc, ev, step, t, dt)
        has_loads = loads.element.shape[0] > 0
        if WITH_LOADS and has_loads:
            _loads(loads, F, T, t, v, dt, False)
        kd_state = (x, v, alpha, omega, state.x_ref)
        if WITH_THREADS and parallel:
            n_moved, n_bad = kick_drift_parallel(
                kd_state, (m, inertia), g, dt, cons, F, T, e_el, e_part, half_skin_sq, el_bounds
            )
        else:
            n_moved, n_bad = kick_drift_serial(
                kd_state, (m, inertia), g, dt, cons, F, T, e_el, e_part, half_skin_sq
            )
        moved = n_moved > 0
        if n_bad > 0:
            st |= status.NON_FINITE
        ke = 0.0
        re = 0.0
        pe = 0.0
        w_cons = 0.0
        for c in range(e_part.shape[0]):
            ke += e_part[c, 0]
            re += e_part[c, 1]
            pe -= e_part[c, 2]
            w_cons += e_part[c, 3]
        w_loads = 0.0
        if WITH_LOADS and has_loads:
            w_loads = _loads(loads, F, T, t, v, dt, True) * dt
        if not (math.isfinite(ke) and math.isfinite(re) and math.isfinite(tally[T_U])):
            st |= status.NON_FINITE
        energy[E_KIN] = ke
        energy[E_ROT] = re
        energy[E_GRAV] = pe
        energy[E_ELASTIC] = tally[T_U]
        booked = tally[T_DASHPOT] + tally[T_TENSION] + tally[T_SLIP] + tally[T_REGION]
        energy[E_DISS] += booked + tally[T_FOLD]
        energy[E_DASHPOT] += tally[T_DASHPOT]
        energy[E_TENSION] += tally[T_TENSION]
        energy[E_SLIP] += tally[T_SLIP]
        energy[E_REGION] += tally[T_REGION]
        energy[E_FOLD] += tally[T_FOLD]
        energy[E_WORK] += tally[T_WORK] + w_loads + w_cons
        energy[E_TIME] = t
        for w in range(w_a.shape[0]):
            w_a[w, 0] += dt * w_v[w, 0]
            w_a[w, 1] += dt * w_v[w, 1]
            ddx = w_a[w, 0] - state.wall_ref[w, 0]
            ddy = w_a[w, 1] - state.wall_ref[w, 1]
            if ddx * ddx + ddy * ddy > half_skin_sq:
                moved = True
        clock[0] = t + dt
        clock[1] = step + 1.0
        done += 1
        if moved:
            st |= status.NEEDS_REBUILD
        if st != 0:
            break
    return done, st
