"""run(case, out_path): the Python loop that owns a run.

The loop, in order::

    validate the case, build the scene, choose dt (auto = safety x critical_dt) and check it
    open the HDF5 file (status "running"), write frame 0
    with a preparation: compact, rest, then the bonding instant (cem_core.preparation)
    for each stage:
        start from the case's settings and apply the stage's (gravity, walls, constants,
        cohesion, rotation lock; bond = restart the records; freeze bonds = the Type 3 instant)
        while the stage has steps left:
            advance one chunk (output.every steps) in nopython code
            write samples: frame, walls, P-H, energy, contacts, events
            every guards.check_every steps: dt against the running limit, energy blow-up
            stop conditions; progress(step, total); should_stop() -> cancelled
    close the file with status complete / failed / cancelled (and the message)

A failure raises a NumericalError and a cancellation RunCancelled; either way the file
keeps everything written so far and says why it ended.
"""

from __future__ import annotations

import json
import math
import platform
import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from cem_core import __version__, preparation, restart, status
from cem_core.case import SCHEMA_VERSION, Case, Stage, Stop
from cem_core.checks import check_overlaps
from cem_core.dynamics.books import E_ELASTIC, E_KIN, E_ROT
from cem_core.dynamics.system import Simulation
from cem_core.errors import (
    CaseError,
    EnergyBlowUp,
    NumericalError,
    PreparationIncomplete,
    RunCancelled,
    UnstableTimeStep,
)
from cem_core.io import paths
from cem_core.io.h5md import H5MDWriter
from cem_core.jit import threading_layer
from cem_core.loader import load_case
from cem_core.ordering import inverse, spatial_order
from cem_core.recorder import Recorder, Watch
from cem_core.restart_columns import SLOTS
from cem_core.scene import Scene, build_scene
from cem_core.stability import (
    running_limit,
)
from cem_core.stages import Settings, apply_stage, case_stages, stages_parts
from cem_core.status import raise_for_status
from cem_core.summary import RunSummary, energy_verdict, summarize
from cem_core.timestep import choose_dt

Progress = Callable[[int, int], None]


def build_simulation(case: Case, scene: Scene, dt: float, parallel: bool = False) -> Simulation:
    """The Simulation of a case's scene at step dt [s] (what :func:`run` advances)."""
    return Simulation(
        x=scene.x,
        v=scene.v,
        alpha=scene.alpha,
        omega=scene.omega,
        radius=scene.radius,
        density=scene.density,
        species=scene.species,
        pp=scene.pp,
        pw=scene.pw,
        dt=dt,
        walls=scene.walls,
        gravity=case.gravity,
        n_sample=0 if case.integration == "exact" else case.integration_points,
        variant=scene.variant,
        theta_max=case.guards.theta_max,
        anchor_bound=math.inf if case.rotation_anchor is None else case.rotation_anchor.bound,
        anchor_roll=math.inf
        if case.rotation_anchor is None or case.rotation_anchor.roll is None
        else case.rotation_anchor.roll,
        damping_refit=case.damping_refit,
        loads=scene.loads,
        cons_mask=scene.cons_mask,
        cons_vel=scene.cons_vel,
        parallel=parallel,
        book_energy=case.output.energy,
    )


def _provenance(case: Case, sim: Simulation, dt: float, crit: float, wall: float) -> dict[str, Any]:
    return {
        "cem_version": __version__,
        "numba_version": numba.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "seed": case.seed,
        "threads": case.threads,
        "threading_layer": threading_layer(),
        "dt": dt,
        "critical_dt": crit,
        "dt_margin": crit / dt,
        "steps": sim.step,
        "wall_time_s": wall,
        "allow_unstable": case.allow_unstable,
        "law": case.law,
        "integration": case.integration
        if case.integration == "exact"
        else f"sampled:{case.integration_points}",
        "region_policy": case.region_policy,
        "rebuilds": sim.rebuilds,
    }


def _setup(
    case: Any,
    out_path: str | Path,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    start_from: str | Path | None = None,
) -> tuple[_Loop, list[str], float, float]:
    """Everything before the first step: the case checked, the scene and Simulation built,
    dt chosen, the file opened; with ``start_from``, the state of that file's run put in
    place (cem_core.restart), checked before the file is opened. Returns (loop, warnings,
    dt, critical_dt)."""
    case = load_case(case)
    out_path = Path(out_path)
    state, specimen = None, {}
    if start_from is not None:
        if out_path.resolve() == Path(start_from).resolve():
            raise CaseError(
                [{"field": "out", "message": f"a continued run writes a new file, not {out_path}"}]
            )
        doc, state, specimen = restart.load(start_from)
        restart.check_case(doc, case, start_from)
    scene, order, box, dt, crit, sim = _built(case)
    if state is not None:
        names = [st.name for st in _all_stages(case, sim, box)]
        restart.check_state(state, sim, order, names, round(case.duration / dt))
    out_path.parent.mkdir(parents=True, exist_ok=True)
    rank = inverse(order)  # the case's element u is the simulation's rank[u]
    writer = H5MDWriter(
        out_path,
        radius=sim.radius[rank],
        mass=sim.mass[rank],
        ids=np.arange(len(sim.radius)),
        species=sim.species[rank],
        case_json=json.dumps(case.model_dump(mode="json")),
        schema_version=SCHEMA_VERSION,
        creator_version=__version__,
    )
    rec = Recorder(case, sim, writer, (order, rank))
    warnings = []
    if dt > crit:
        warnings.append(
            f"dt = {dt:.4g} s is above critical_dt = {crit:.4g} s (allow_unstable): "
            "the results may be inaccurate or unstable"
        )
        writer.set_warnings("; ".join(warnings))
    loop = _Loop(case, scene, sim, rec, box, progress, should_stop)
    if state is not None:
        restart.restore(loop, state)
        loop.continued = {
            "continued_from": str(start_from),
            "continued_at_step": sim.step,
            "continued_at_time": sim.time,
        }
        if loop.figures:
            writer.set_preparation(**loop.figures)
        if specimen:  # loading started before: the strains count from its H0
            writer.set_specimen(**specimen)
    return loop, warnings, dt, crit


@dataclass
class Paused:
    """A case run up to the start of one of its stages (:func:`prepare`)."""

    loop: _Loop

    @property
    def sim(self) -> Simulation:
        return self.loop.sim

    @property
    def case(self) -> Case:
        return self.loop.case

    def stage(self, name: str) -> Stage:
        """The case's stage ``name``."""
        return next(st for st in case_stages(self.case) if st.name == name)

    def start(self, name: str, sim: Simulation, case: Case | None = None) -> Stage:
        """Start stage ``name`` on ``sim`` (this state or a copy of it) as a run would, with
        the settings of ``case`` (default: the paused case); returns the stage."""
        stage = self.stage(name)
        self.loop.start(stage, case or self.case, sim)
        return stage


def prepare(case: Any, until: str, out_path: str | Path) -> Paused:
    """Run ``case`` (its preparation and its stages) up to the start of its stage ``until``,
    writing ``out_path`` as :func:`run` does, and return the state there."""
    case = load_case(case)
    if until not in [st.name for st in case_stages(case)]:
        raise CaseError([{"field": "stages", "message": f"the case has no stage {until!r}"}])
    loop, _, dt, crit = _setup(case, out_path)
    started = _time.perf_counter()
    state, message = "failed", "interrupted"
    try:
        if loop.case.output.frames:
            loop.rec.frame()
        message = loop.run(until)
        state = "complete"
    except BaseException as exc:
        message = str(exc) or type(exc).__name__
        raise
    finally:
        loop.rec.events()
        wall = _time.perf_counter() - started
        loop.rec.w.set_provenance(**_provenance(loop.case, loop.sim, dt, crit, wall))
        loop.rec.w.close(state, message)
    return Paused(loop)


def _all_stages(case: Case, sim: Simulation, box: preparation.Box | None) -> list[Stage]:
    """The stages a run of ``case`` goes through: its preparation's, then its own."""
    prep = [] if box is None else preparation.stages(case, sim.walls, box)
    return [*prep, *case_stages(case)]


def _built(
    case: Case,
) -> tuple[Scene, np.ndarray, preparation.Box | None, float, float, Simulation]:
    """The checked scene of ``case`` in the run's element order, that order (run element k
    is the case's order[k]), the preparation's box, dt, critical_dt and the Simulation, set
    to compile one build for every stage (:func:`~cem_core.stages.stages_parts`)."""
    scene = build_scene(case)
    check_overlaps(scene)
    order = spatial_order(scene.x, scene.radius)
    scene = scene.reordered(order)
    box = (
        None
        if case.preparation is None
        else preparation.box_of(case, scene.walls, scene.x, scene.radius)
    )
    dt, crit = choose_dt(case, scene)
    threads = min(case.threads, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(threads)
    sim = build_simulation(case, scene, dt, parallel=threads > 1)
    sim.also_build(stages_parts(_all_stages(case, sim, box), case, scene, sim))
    return scene, order, box, dt, crit, sim


def compile_case(case: Any) -> dict[str, bool]:
    """Compile (or load from the cache) the step build that a run of ``case`` uses, for
    every stage of it and of its preparation, without running it: what ``cem warmup`` does,
    so that a later run starts at once. Returns the build's parts (cem_core.jit.PARTS)."""
    sim = _built(load_case(case))[-1]
    return sim.compile()


def run(
    case: Any,
    out_path: str | Path,
    *,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    watch: Watch | None = None,
    start_from: str | Path | None = None,
) -> RunSummary:
    """Run a case and write ``out_path`` (H5MD) and its ``.xmf`` sidecar; see module doc.
    ``watch`` is told of every sample written (:class:`cem_core.recorder.Sample`).
    ``start_from``: continue the run whose file that is, from the state it stopped in
    (cem_core.restart); ``out_path`` then holds the run from there on."""
    loop, warnings, dt, crit = _setup(case, out_path, progress, should_stop, start_from)
    loop.rec.watch = watch
    case, sim, rec, writer = loop.case, loop.sim, loop.rec, loop.rec.w
    out_path = Path(out_path)
    started = _time.perf_counter()
    state, message = "complete", "finished"
    try:
        if case.output.frames:
            rec.frame()
        message = loop.run()
    except NumericalError as exc:
        state, message = "failed", str(exc)
        raise
    except (RunCancelled, KeyboardInterrupt) as exc:
        state, message = "cancelled", str(exc) or "cancelled by request"
        raise
    except BaseException as exc:
        state, message = "failed", f"{type(exc).__name__}: {exc}"
        raise
    finally:
        wall = _time.perf_counter() - started
        rec.events()
        try:
            if loop.resumable:  # a state to continue from (cem_core.restart)
                writer.write_state(paths.CHECKPOINT, *restart.capture(loop), column_names=SLOTS)
        finally:
            err, relative, verdict = energy_verdict(case, rec)
            balance = {} if relative is None else {"energy_balance_relative": relative}
            writer.set_provenance(
                **_provenance(case, sim, dt, crit, wall),
                **loop.continued,
                energy_balance=verdict,
                **balance,
            )
            writer.close(state, message)
    return summarize(
        loop, out_path, state, message, wall, dt, crit, warnings, (err, relative, verdict)
    )


PREP_RESTART = 10
"""Steps between restarts of every contact record during the preparation [-]. With c = 0
and mu = 0 a record holds only its reference angles, and the paper's theta = -(phi - phi0)
of a contact whose line of centres turns as the discs rearrange (without friction, without
rolling) takes d(1 - cos theta) of overlap out of the springs (docs/MODEL.md): restarted,
the compaction's contacts push with their overlap, as frictionless discs do."""


class _Loop:
    """The stage and chunk loop of :func:`run`."""

    def __init__(
        self,
        case: Case,
        scene: Scene,
        sim: Simulation,
        rec: Recorder,
        box: preparation.Box | None,
        progress: Progress | None,
        should_stop: Callable[[], bool] | None,
    ) -> None:
        self.case, self.scene, self.sim, self.rec, self.box = case, scene, sim, rec, box
        self.progress, self.should_stop = progress, should_stop
        self.base = Settings.of(sim)
        self.total = round(case.duration / sim.dt)
        self.next_check = 0
        self.done: list[str] = []
        self.reasons: list[str] = []  # why stages before the running one ended early
        self.figures: dict[str, float] | None = None
        self.stages = _all_stages(case, sim, box)  # from the state at the start
        self.n_prep = len(self.stages) - len(case_stages(case))
        # the running stage: its index in stages, the step it started at, its walls then
        self.stage_index, self.stage_start = 0, 0
        self.origin: dict[str, np.ndarray] = {}
        # since when a kinetic_ratio rule has held without a break [s], by "case" or "stage"
        self.still_since: dict[str, float] = {}
        # True where the run could stop and be continued (cem_core.restart): after a
        # stage's chunk and its samples, before its checks; a continued run starts there
        self.resumable = False
        self.resumed = False
        self.continued: dict[str, str | int | float] = {}  # provenance of a continued run

    def run(self, until: str | None = None) -> str:
        """Every stage in turn from the running one (the first, or the one a continued
        run resumes), or those before the case's stage ``until``; returns why the run
        ended."""
        case, sim, prep = self.case, self.sim, self.n_prep
        for k in range(self.stage_index, len(self.stages)):
            stage = self.stages[k]
            resumed, self.resumed = self.resumed, False
            self.rec.stage = stage.name
            if not resumed:
                if k == prep and prep:
                    self._bonding_instant()
                if k >= prep and stage.name == until:
                    return f"paused before stage {until}"
                self.start(stage, case, sim)
                if k >= prep:
                    self.rec.loading(stage)
                self.done.append(stage.name)
                self.stage_index, self.stage_start = k, sim.step
                self.origin = {n: sim.walls.a[w].copy() for w, n in enumerate(sim.walls.names)}
                self.still_since.pop("stage", None)
            self.rec.log_events = k >= prep
            why, whole = self._stage(stage, PREP_RESTART if k < prep else 0, resumed)
            if k < prep and not why and sim.step < self.total:
                raise PreparationIncomplete(
                    f"stage {stage.name} ran its {stage.duration} s without reaching "
                    f"{_target(stage.stop)}",
                    "raise preparation.duration or preparation.strain_rate, or lower "
                    "preparation.area_fraction",
                    step=sim.step,
                    time=sim.time,
                )
            if whole:
                return why
            if why:
                self.reasons.append(f"stage {stage.name}: {why}")
            if sim.step >= self.total:
                break
        return "; ".join(self.reasons) if self.reasons else "finished"

    def start(self, stage: Stage, case: Case, sim: Simulation) -> None:
        """Apply ``stage`` of ``case`` to ``sim``, from the case's settings. Gravity switched
        at fixed positions changes the potential -sum m g.x at once: the balance and the
        released potential count from the new field on."""
        g0 = sim.gravity.copy()
        apply_stage(stage, case, self.scene, sim, self.base)
        switch = -float(np.sum(sim.mass * (sim.x @ (sim.gravity - g0))))
        self.rec.balance.shift(switch)

    def _bonding_instant(self) -> None:
        """The end of the preparation: measure the packing, then restart every record."""
        assert self.box is not None
        self.figures = preparation.figures(self.sim, self.box)
        self.rec.w.set_preparation(**self.figures)
        self.sim.restart_records()
        self.rec.balance.restart()

    def _stage(self, stage: Stage, restart: int, resumed: bool = False) -> tuple[str, bool]:
        """Run one stage: (why it stopped early or "", whether the case's own stop fired).
        ``restart`` > 0: the records restart every ``restart`` steps (the preparation).
        ``resumed``: the stage is under way, its last chunk done (a continued run)."""
        case, sim, rec = self.case, self.sim, self.rec
        every = case.output.every
        end = (
            self.total
            if stage.duration is None
            else min(self.total, self.stage_start + round(stage.duration / sim.dt))
        )
        if resumed:
            why, whole = self._checks(stage)
            if why:
                return why, whole
        while sim.step < end:
            self.resumable = False
            first = sim.step == 0
            n = 1 if first else min(every - sim.step % every, end - sim.step)
            if restart:
                n = min(n, restart - sim.step % restart)
            bad = sim.advance(n)
            if restart and sim.step % restart == 0:
                sim.restart_records()
            if first:
                rec.balance()
            if bad:
                if not bad & status.NON_FINITE:  # never write a non-finite sample
                    rec.sample()
                detail = (
                    f"guards.theta_max = {case.guards.theta_max} rad"
                    if bad & status.ROTATION_LIMIT
                    else ""
                )
                raise_for_status(bad, sim.step, sim.time, detail)
            if sim.step % every == 0 or sim.step == end:
                rec.sample()
            why, whole = self._checks(stage)
            if why:
                return why, whole
        return "", False

    def _checks(self, stage: Stage) -> tuple[str, bool]:
        """After a chunk: the guards when due, progress, cancellation and the stop rules;
        returns (why the stage stops or "", whether the case's own stop fired). A continued
        run starts here, at the step its file's state was taken."""
        case, sim = self.case, self.sim
        self.resumable = True
        if sim.step >= self.next_check:
            _guard(case, sim, self.rec)
            self.next_check = sim.step + case.guards.check_every
        if self.progress is not None:
            self.progress(sim.step, self.total)
        if self.should_stop is not None and self.should_stop():
            raise RunCancelled(f"cancelled at step {sim.step} (t = {sim.time:.6g} s)")
        whole = self._stopped(case.stop, "case")
        why = whole or self._stopped(stage.stop, "stage")
        return why, bool(whole)

    def _stopped(self, stop: Stop | None, whose: str) -> str:
        """Why ``stop`` (the case's or the stage's, ``whose``) holds now, or ""."""
        if stop is None:
            return ""
        sim, rec, origin = self.sim, self.rec, self.origin
        if stop.wall_travel is not None:
            name, dist = stop.wall_travel
            k = sim.walls.names.index(name)
            if float(np.hypot(*(sim.walls.a[k] - origin[name]))) >= dist:
                return f"wall {name} travelled {dist} cm"
        dropped = (
            stop.load_drop is not None
            and rec.ph_origin is not None
            and rec.peak[0] > 0.0
            and rec.travel() >= stop.load_drop_after
            and rec.ph()[1] < stop.load_drop * rec.peak[0]
        )
        if dropped:
            return f"load fell below {stop.load_drop} of its peak"
        e = sim.energy
        if stop.kinetic_below is not None and e[E_KIN] < stop.kinetic_below:
            return f"kinetic energy below {stop.kinetic_below} erg/cm"
        if stop.kinetic_ratio is not None and self._still(stop, whose):
            held = f" for {stop.kinetic_ratio_for} s" if stop.kinetic_ratio_for else ""
            return f"kinetic energy below {stop.kinetic_ratio} of the elastic energy{held}"
        if stop.area_fraction is not None and self.box is not None:
            fill = self.box.area_fraction(sim.walls, sim.radius)
            if fill >= stop.area_fraction:
                return f"the elements fill {fill:.4g} of the box"
        return ""

    def _still(self, stop: Stop, whose: str) -> bool:
        """Whether the kinetic energy has been below ``stop.kinetic_ratio`` of the elastic
        energy at every check for ``stop.kinetic_ratio_for``."""
        sim, e = self.sim, self.sim.energy
        assert stop.kinetic_ratio is not None
        if e[E_KIN] + e[E_ROT] >= stop.kinetic_ratio * e[E_ELASTIC]:
            self.still_since.pop(whose, None)
            return False
        since = self.still_since.setdefault(whose, sim.time)
        return sim.time - since >= stop.kinetic_ratio_for - 0.5 * sim.dt


def _target(stop: Stop | None) -> str:
    """What a preparation stage's stop rule waits for, in words."""
    if stop is not None and stop.area_fraction is not None:
        return f"area fraction {stop.area_fraction}"
    if stop is not None and stop.kinetic_ratio is not None:
        held = f" for {stop.kinetic_ratio_for} s" if stop.kinetic_ratio_for else ""
        return f"rest (kinetic below {stop.kinetic_ratio} of the elastic energy{held})"
    return "its target"


def _guard(case: Case, sim: Simulation, rec: Recorder) -> None:
    """Stability checks between chunks: dt as contacts stiffen, and energy blow-up."""
    limit = running_limit(sim)
    if sim.dt > limit and not case.allow_unstable:
        raise UnstableTimeStep(
            f"dt = {sim.dt:.4g} s is above the limit {limit:.4g} s of the current contact "
            "stiffness",
            "reduce dt (or use dt: 'auto' with a smaller dt_safety)",
            step=sim.step,
            time=sim.time,
        )
    rec.balance()
    kinetic = float(sim.energy[E_KIN] + sim.energy[E_ROT])
    source = rec.balance.energy_in()
    if kinetic > case.guards.energy_growth * max(source, 1e-300):
        raise EnergyBlowUp(
            f"kinetic energy {kinetic:.4g} erg/cm exceeds {case.guards.energy_growth} x all the "
            f"energy that entered the system ({source:.4g} erg/cm)",
            "reduce dt (try dt: 'auto')",
            step=sim.step,
            time=sim.time,
        )
