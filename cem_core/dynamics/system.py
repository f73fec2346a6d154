"""The host side of the dynamics: arrays of one scene, rebuilds, and chunked advancing.

:class:`Simulation` owns the state arrays and calls the stateless kernels. Its
:meth:`Simulation.advance` runs ``n`` steps in nopython chunks, stopping only to rebuild the
contact tables (a displacement beyond skin/2) or to drain the event buffer, and returns the
failure bits, if any, for the caller to raise (:func:`cem_core.status.raise_for_status`).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from cem_core import status
from cem_core.arrays import Loads, Walls
from cem_core.contact.layout import N_PARAMS, P_C, P_MU
from cem_core.dynamics.books import N_ENERGY, N_TALLY
from cem_core.dynamics.bundles import (
    Bodies,
    Constraints,
    EventLog,
    Kinematics,
    LoadArrays,
    PairRows,
    Scratch,
    StepConstants,
    WallRows,
    WallState,
)
from cem_core.dynamics.domains import domain_tasks
from cem_core.dynamics.integrate import advance
from cem_core.dynamics.lanes import BONDED, FRICTIONAL, FRICTIONLESS, lane_window, lanes_apply
from cem_core.dynamics.row_law import ROW_WORK
from cem_core.dynamics.scatter import N_EV
from cem_core.dynamics.tables import (
    ContactTable,
    RowStore,
    freeze_regions,
    pair_candidates,
    restart_records,
    rows_array,
    wall_candidates,
)
from cem_core.jit import FULL_BUILD, PARTS, specialize

_NO_ROWS = (np.zeros(1, np.int64), np.zeros(0, np.int64))
"""(start, entries) for the serial step, which adds each pair row's forces as it goes and
needs no per-element rows (:attr:`ContactTable.by_element`, for the threaded gather)."""


class Simulation:
    """One scene's state and the loop that advances it.

    Parameters are per pair class: ``pp[s_i, s_j]`` for element-element and ``pw[s_i, w]``
    for element-wall contacts, each a row of the columns of
    :data:`cem_core.contact.layout.PARAMS` (:func:`~cem_core.contact.layout.pack_params`).
    """

    def __init__(
        self,
        *,
        x: np.ndarray,
        radius: np.ndarray,
        density: np.ndarray,
        species: np.ndarray,
        pp: np.ndarray,
        pw: np.ndarray,
        dt: float,
        walls: Walls | None = None,
        v: np.ndarray | None = None,
        alpha: np.ndarray | None = None,
        omega: np.ndarray | None = None,
        gravity: tuple[float, float] = (0.0, 0.0),
        n_sample: int = 0,
        variant: int = 0,
        use_c0: bool = False,
        theta_max: float = 1.45,
        anchor_bound: float = math.inf,
        anchor_roll: float = math.inf,
        damping_refit: bool = False,
        skin: float | None = None,
        loads: Loads | None = None,
        cons_mask: np.ndarray | None = None,
        cons_vel: np.ndarray | None = None,
        parallel: bool = False,
        book_energy: bool = True,
    ) -> None:
        n = len(radius)
        self.x = np.ascontiguousarray(x, dtype=np.float64).reshape(n, 2).copy()
        self.v = np.zeros((n, 2)) if v is None else np.array(v, dtype=np.float64).reshape(n, 2)
        self.alpha = np.zeros(n) if alpha is None else np.array(alpha, dtype=np.float64)
        self.omega = np.zeros(n) if omega is None else np.array(omega, dtype=np.float64)
        self.radius = np.asarray(radius, dtype=np.float64)
        self.mass = np.asarray(density, dtype=np.float64) * math.pi * self.radius**2
        self.inertia = 0.5 * self.mass * self.radius**2
        self.species = np.asarray(species, dtype=np.int64)
        self.pp = np.ascontiguousarray(pp, dtype=np.float64)
        self.pw = np.ascontiguousarray(pw, dtype=np.float64)
        assert self.pp.shape[-1] == N_PARAMS and self.pw.shape[-1] == N_PARAMS
        self.walls = Walls.none() if walls is None else walls
        self.loads = Loads.none() if loads is None else loads
        self.cons_mask = (  # a copy: stages change it (a rotation lock) and restore it
            np.zeros(n, np.int64) if cons_mask is None else np.array(cons_mask, np.int64)
        )
        self.cons_vel = (
            np.zeros((n, 3)) if cons_vel is None else np.ascontiguousarray(cons_vel, np.float64)
        )
        self.gravity = np.array(gravity, dtype=np.float64)
        self.dt = float(dt)
        self.n_sample = int(n_sample)
        self.variant = int(variant)
        self.use_c0 = bool(use_c0)
        self.theta_max = float(theta_max)
        # the rotation anchor's bound [rad] (inf: off, the paper's law; records.fold_due)
        self.anchor_bound = float(anchor_bound)
        # its roll bound on |theta_j - theta_i| [rad] (inf: off; records.fold_roll)
        self.anchor_roll = float(anchor_roll)
        # refit a row's damping when its region outgrew it (row_law.regrown; off: eq. 5)
        self.damping_refit = bool(damping_refit)
        self.skin = (
            float(skin) if skin is not None else (0.3 * float(self.radius.min()) if n else 0.0)
        )
        self.parallel = bool(parallel)
        # the booked energy terms (dashpots, tension, slip, region; output.energy)
        self.book_energy = bool(book_energy)
        # parts to compile beyond those the step uses now (:meth:`build_parts`)
        self.build: dict[str, bool] = dict.fromkeys(PARTS, True) if FULL_BUILD else {}
        # scratch of the contact law: a row per task of pair rows (a task per thread,
        # cem_core.dynamics.domains) and per block of wall rows (4 blocks per thread)
        blocks = max(4 * numba.get_num_threads(), numba.config.NUMBA_NUM_THREADS)
        self.work = rows_array(blocks if self.parallel else 1, ROW_WORK, zero=False)
        self.clock = np.zeros(2)  # (t [s], step)
        self.F = np.zeros((n, 2))
        self.T = np.zeros(n)
        self.tally = np.zeros(N_TALLY)
        self.energy = np.zeros(N_ENERGY)
        self.e_el = np.zeros((n, 4))  # per-element energies of a step, summed in order
        self.pairs = ContactTable.empty(n)
        self._spare: RowStore | None = None  # the pair rows' store before the last rebuild
        self.wall_rows = ContactTable.empty(len(self.walls))
        self._events: list[np.ndarray] = []
        self._ev = np.zeros((0, N_EV))
        self._n_ev = np.zeros(1, np.int64)
        self.rebuilds = 0
        self.rebuild()

    # -- bookkeeping -------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.clock[0])

    @property
    def step(self) -> int:
        return int(self.clock[1])

    def rebuild(self) -> None:
        """New candidate rows from the current positions; history carried over by key.

        The pair rows go into the store of the table before the last rebuild, which nothing
        holds any more (a caller that keeps ``pairs`` across two rebuilds sees it reused)."""
        old = self.pairs
        threads = self.parallel
        if len(self.x) > 1:  # one element has no pair rows: nothing to build or compile
            keys = pair_candidates(self.x, self.radius, self.skin, threads)
            self.pairs = old.rebuilt(keys, self._spare, threads)
            self._spare = old.store
        w = self.walls
        if len(w):
            keys = wall_candidates(
                self.x, self.radius, w.a, w.normal, w.tangent, w.length, w.active, self.skin
            )
            self.wall_rows = self.wall_rows.rebuilt(keys, threads=threads)
        self.x_ref = self.x.copy()
        self.wall_ref = self.walls.a.copy()
        self._room_for_events()
        self.rebuilds += 1

    def restore_tables(
        self,
        pairs: ContactTable,
        wall_rows: ContactTable,
        x_ref: np.ndarray,
        wall_ref: np.ndarray,
    ) -> None:
        """Take ``pairs`` and ``wall_rows``, built at element positions ``x_ref`` and wall
        positions ``wall_ref`` [cm], as the tables of now, without a rebuild: a continued
        run's (cem_core.restart), whose next rebuild falls where the stopped run's would."""
        self.pairs, self.wall_rows, self._spare = pairs, wall_rows, None
        self.x_ref = np.array(x_ref, dtype=np.float64).reshape(self.x.shape)
        self.wall_ref = np.array(wall_ref, dtype=np.float64).reshape(self.walls.a.shape)
        self._room_for_events()

    def _room_for_events(self) -> None:
        """Drain the event buffer and grow it to hold the rows of the tables of now."""
        rows = len(self.pairs.a) + len(self.wall_rows.a)
        self._drain()
        if self._ev.shape[0] < 4 * rows:  # the step loop writes a row before it is read
            self._ev = np.empty((2 * max(4096, 4 * rows), N_EV))

    def _drain(self) -> None:
        k = int(self._n_ev[0])
        if k:
            self._events.append(self._ev[:k].copy())
        self._n_ev[0] = 0

    def take_events(self) -> np.ndarray:
        """Event rows (step, time, i, j, x, y, mode, width) logged since the last call."""
        self._drain()
        out = np.concatenate(self._events) if self._events else np.zeros((0, N_EV))
        self._events = []
        return out

    def freeze_bonds(self) -> int:
        """Record C0 (the Type 3 bonding instant) for every active contact."""
        return freeze_regions(self.pairs) + freeze_regions(self.wall_rows)

    def restart_records(self) -> int:
        """:func:`~cem_core.dynamics.tables.restart_records` for every pair and wall contact
        (the bonding instant); returns the records that were active."""
        return restart_records(self.pairs) + restart_records(self.wall_rows)

    # -- stepping ----------------------------------------------------------------------
    def _tasks(self) -> tuple[np.ndarray, np.ndarray]:
        """(blk_bounds, el_bounds) of the pair table in use: its domains cut into a task per
        thread, each with its scratch row of ``work``, or one task without ``parallel``
        (:func:`~cem_core.dynamics.domains.domain_tasks`). Cut at every chunk of steps: a
        pass over the domains (40 at N = 1e4), for the table and thread count of the time."""
        p = self.pairs
        n_tasks = min(numba.get_num_threads(), len(self.work)) if self.parallel else 1
        return domain_tasks(p.dom_start, p.dom_split, p.blocks[1], len(self.x), n_tasks)

    def parts(
        self,
        pp: np.ndarray | None = None,
        pw: np.ndarray | None = None,
        use_c0: bool | None = None,
    ) -> dict[str, bool]:
        """The parts of a step that this scene uses now (:data:`cem_core.jit.PARTS`), from
        the arrays the step reads; a stage that changes them selects another build. ``pp``,
        ``pw`` and ``use_c0`` given: the parts of this scene with those instead (a stage's)."""
        pp = self.pp if pp is None else pp
        pw = self.pw if pw is None else pw
        use_c0 = self.use_c0 if use_c0 is None else use_c0
        pairs = len(self.x) > 1
        walls = len(self.walls) > 0
        prm = np.concatenate(  # the classes that can meet
            (
                pp.reshape(-1, N_PARAMS)[: None if pairs else 0],
                pw.reshape(-1, N_PARAMS)[: None if walls else 0],
            )
        )
        cohesion = bool(np.any(prm[:, P_C] != 0.0))
        lanes = pairs and lanes_apply.py_func(self.n_sample, self.variant)
        window = lane_window.py_func(pp)
        if window == BONDED and use_c0:
            lanes = False  # pair_block: Type 3 rows are never one interval of III alone
        return {
            "WITH_THREADS": self.parallel,
            "WITH_PAIRS": pairs,
            "WITH_WALLS": walls,
            "WITH_LOADS": len(self.loads.element) > 0,
            "WITH_COHESION": cohesion,
            "WITH_FRICTION": bool(np.any(prm[:, P_MU] != 0.0)),
            "WITH_SAMPLED": self.n_sample > 0,
            "WITH_LANES": lanes,
            "WITH_LANES_FRICTIONLESS": lanes and window == FRICTIONLESS,
            "WITH_LANES_BONDED": lanes and window == BONDED,
            "WITH_LANES_FRICTIONAL": lanes and window == FRICTIONAL,
            "WITH_ENERGY": self.book_energy,
        }

    def also_build(self, parts: dict[str, bool]) -> None:
        """Add the parts that are True in ``parts`` to those :meth:`build_parts` compiles."""
        for name, used in parts.items():
            self.build[name] = self.build.get(name, False) or used

    def build_parts(self) -> dict[str, bool]:
        """The parts of the build that steps this scene: those it uses now, and those set in
        ``build`` (a run sets every part its stages use, so that one build serves them all;
        a part a scene does not use costs a branch, never a wrong result)."""
        return {name: used or self.build.get(name, False) for name, used in self.parts().items()}

    def step_arguments(self) -> tuple[Any, ...]:
        """The step kernel's bundles (:mod:`cem_core.dynamics.bundles`) of the state and
        tables of now, in :func:`~cem_core.dynamics.integrate.advance`'s order."""
        w = self.walls
        p = self.pairs
        q = self.wall_rows
        start, entries = p.by_element if self.parallel else _NO_ROWS
        blk_bounds, el_bounds = self._tasks()
        return (
            Kinematics(
                x=self.x,
                v=self.v,
                alpha=self.alpha,
                omega=self.omega,
                clock=self.clock,
                x_ref=self.x_ref,
                wall_ref=self.wall_ref,
            ),
            Bodies(r=self.radius, m=self.mass, inertia=self.inertia, species=self.species),
            WallState(
                a=w.a,
                normal=w.normal,
                tangent=w.tangent,
                length=w.length,
                velocity=w.velocity,
                active=w.active,
                force=w.force,
                load=w.load,
            ),
            PairRows(
                pi=p.a,
                pj=p.b,
                hist=p.hist,
                spill=p.spill,
                res=p.res,
                fc=p.fc,
                pp=self.pp,
                start=start,
                entries=entries,
                blk_start=p.blocks[0],
                blk_bounds=blk_bounds,
                el_bounds=el_bounds,
            ),
            WallRows(ei=q.a, wi=q.b, hist=q.hist, spill=q.spill, res=q.res, fc=q.fc, pw=self.pw),
            StepConstants(
                g=self.gravity,
                dt=self.dt,
                n_sample=self.n_sample,
                variant=self.variant,
                use_c0=self.use_c0,
                theta_max=self.theta_max,
                anchor=self.anchor_bound,
                roll=self.anchor_roll,
                refit=self.damping_refit,
                skin=self.skin,
            ),
            LoadArrays(
                element=self.loads.element,
                force=self.loads.force,
                t0=self.loads.t0,
                ramp=self.loads.ramp,
            ),
            Constraints(mask=self.cons_mask, velocity=self.cons_vel),
            EventLog(events=self._ev, count=self._n_ev),
            Scratch(
                F=self.F,
                T=self.T,
                tally=self.tally,
                energy=self.energy,
                work=self.work,
                e_el=self.e_el,
            ),
        )

    def compile(self) -> dict[str, bool]:
        """Compile (or load from the cache) the step build of :meth:`build_parts`, without
        stepping; returns those parts."""
        parts = self.build_parts()
        specialize(advance, parts)(*self.step_arguments(), 0, self.parallel)
        return parts

    def advance(self, n_steps: int) -> int:
        """Run n_steps; return the failure status bits (0 = all steps done and sound).

        The step is the build of :func:`~cem_core.dynamics.integrate.advance` for this
        scene's parts (:meth:`build_parts`): a scene's first run compiles only what it uses."""
        left = int(n_steps)
        step = specialize(advance, self.build_parts())
        while left > 0:
            done, st = step(*self.step_arguments(), left, self.parallel)
            left -= done
            if st & status.FAILURES:
                return st & status.FAILURES
            if st & status.NEEDS_REBUILD:
                self.rebuild()
            if st & status.EVENTS_FULL:
                self._drain()
        return 0
