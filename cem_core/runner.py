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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np

from cem_core import __version__, preparation, status
from cem_core.case import PEAK_DROP, SCHEMA_VERSION, Case, Stage, Stop
from cem_core.dynamics.integrate import (
    E_DASHPOT,
    E_DISS,
    E_ELASTIC,
    E_GRAV,
    E_KIN,
    E_REGION,
    E_ROT,
    E_SLIP,
    E_TENSION,
    E_WORK,
    FIX_ROT,
)
from cem_core.dynamics.system import Simulation
from cem_core.errors import (
    CaseError,
    EnergyBlowUp,
    NumericalError,
    PreparationIncomplete,
    RunCancelled,
    UnstableTimeStep,
)
from cem_core.generators import element_count
from cem_core.io.h5md import H5MDWriter
from cem_core.jit import threading_layer
from cem_core.loader import load_case
from cem_core.ordering import inverse, spatial_order
from cem_core.scene import Scene, build_scene, param_tables
from cem_core.stability import (
    impact_overlap_ratio,
    initial_limit,
    running_limit,
    static_limit,
)
from cem_core.status import raise_for_status

Progress = Callable[[int, int], None]

ENERGY_TOLERANCE = 0.01
"""|balance error| / energy scale [-] below which a run's energy balance is "closed"."""

BOOKED = {
    "dashpot": E_DASHPOT,
    "tension": E_TENSION,
    "slip": E_SLIP,
    "region": E_REGION,
}
"""The booked energy terms [erg] (docs/AMBIGUITIES.md C7), each summed over the run from its
own forces and displacements: the dashpots' work, the elastic energy of points that failed
in tension, the work of capped shear forces on their slip, and the energy that left with
points leaving a contact region (less what entered with points joining one). Their sum is
``dissipated``."""


PAPER_REMAINDER = (
    "the paper's law does work of its own when contacts rotate, which is not booked "
    "(docs/ENERGY.md); under law: energy-consistent there is no such work"
)


@dataclass
class RunSummary:
    status: str
    message: str
    steps: int
    time: float
    wall_time_s: float
    dt: float
    critical_dt: float
    dt_margin: float
    energy_balance_error: float
    energy_balance_relative: float
    n_elements: int
    peak_load: float | None
    peak_height: float | None
    out_path: str
    peak_travel: float | None = None
    peak_reached: bool | None = None
    final_load_ratio: float | None = None
    preparation: dict[str, float] | None = None
    stages: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    # the booked terms (BOOKED) and the external work [erg]; the balance error is what none
    # of them explains
    energy_terms: dict[str, float] = field(default_factory=dict)
    energy_balance: str = "closed"  # "closed" when energy_balance_relative < energy_tolerance
    energy_tolerance: float = ENERGY_TOLERANCE
    energy_note: str = ""  # what an open balance's remainder is known to contain

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def impact_speed(case: Case, scene: Scene) -> float:
    """Approach speed [cm/s] behind critical_dt: the guard's value, else the fastest motion."""
    if case.guards.impact_speed is not None:
        return case.guards.impact_speed
    speeds = [1.0, float(np.hypot(*scene.v.T).max()) if len(scene.v) else 0.0]
    speeds += [float(np.hypot(*w.velocity)) for w in case.walls]
    speeds += [
        float(np.hypot(*w.velocity))
        for st in case.stages
        for w in st.walls.values()
        if w.velocity is not None
    ]
    if case.preparation is not None:
        box = preparation.box_of(case, scene.walls, scene.x, scene.radius)
        speeds += [
            float(np.hypot(*v)) for v in preparation.wall_speeds(case, scene.walls, box).values()
        ]
    return max(speeds)


def critical_dt(case: Case, scene: Scene | None = None) -> float:
    """The stable-step estimate [s] of a case before it runs (docs/MODEL.md"""
    scene = scene or build_scene(case)
    start = initial_limit(
        scene.x, scene.radius, scene.mass, scene.species, scene.pp, scene.pw, scene.walls
    )
    return min(
        start,
        static_limit(
            scene.radius,
            scene.mass,
            scene.species,
            scene.pp,
            scene.pw,
            len(scene.walls),
            impact_speed(case, scene),
        ),
    )


def choose_dt(case: Case, scene: Scene) -> tuple[float, float]:
    """(dt, critical_dt); raises CaseError when a fixed dt is above the limit."""
    v = impact_speed(case, scene)
    ratio, where = impact_overlap_ratio(
        scene.radius, scene.mass, scene.species, scene.pp, scene.pw, len(scene.walls), v
    )
    if ratio > 0.5:
        raise CaseError(
            [
                {
                    "field": "contacts",
                    "message": f"an impact at {v:.4g} cm/s ({where}) would overlap "
                    f"{ratio:.3g} radii (docs/MODEL.md, but the law holds for overlaps "
                    "below half a radius: raise kn or lower the speeds (guards.impact_speed)",
                }
            ]
        )
    crit = critical_dt(case, scene)
    if case.dt == "auto":
        return case.dt_safety * crit, crit
    if case.dt > crit and not case.allow_unstable:
        raise CaseError(
            [
                {
                    "field": "dt",
                    "message": f"{case.dt:.4g} s is above the stable limit "
                    f"critical_dt = {crit:.4g} s "
                    f"(margin {crit / case.dt:.3g}); use dt <= {crit:.4g}, dt: 'auto', "
                    "or allow_unstable: true",
                }
            ]
        )
    return float(case.dt), crit


def estimate_cost(case: Case) -> dict[str, int]:
    """elements, steps and output bytes of a case, for quotas; raises CaseError.

    Nothing is generated or compiled: the element count comes from the list or the
    generator's own size, and dt: auto is priced with the impact limit of the size classes
    (the overlaps present at the start, which can only lower dt further, are not built).
    """
    try:
        n = element_count(case)
        dt = case.dt_safety * _class_limit(case) if case.dt == "auto" else float(case.dt)
    except (ValueError, ArithmeticError) as exc:
        if isinstance(exc, CaseError):
            raise
        raise CaseError([{"field": "case", "message": f"cannot price the case: {exc}"}]) from None
    if not dt > 0.0 or not math.isfinite(case.duration / dt):
        raise CaseError([{"field": "dt", "message": f"the time step would be {dt:.4g} s"}])
    steps = math.ceil(case.duration / dt)
    frames = steps // case.output.every + 1 if case.output.frames else 1
    return {"elements": n, "steps": steps, "output_bytes": int(frames * n * 6 * 8)}


def _class_limit(case: Case) -> float:
    """critical_dt [s] of the case's size classes at its approach speed, without a scene."""
    from cem_core.generators import size_classes

    radius, species = size_classes(case)
    materials = list(case.materials)
    density = np.array([case.materials[m].density for m in materials])[species]
    pp, pw = param_tables(case, materials)
    speeds = [1.0] + [float(np.hypot(*w.velocity)) for w in case.walls]
    if isinstance(case.elements, list):
        speeds += [float(np.hypot(e.vx, e.vy)) for e in case.elements]
    v = case.guards.impact_speed or max(speeds)
    return static_limit(radius, density * math.pi * radius**2, species, pp, pw, len(case.walls), v)


class _Recorder:
    """Writes the samples a case asked for; absent outputs are never computed."""

    def __init__(
        self, case: Case, sim: Simulation, writer: H5MDWriter, numbering: tuple[np.ndarray, ...]
    ) -> None:
        """numbering = (order, rank): the simulation's element k is the case's element
        order[k], and the case's element u is the simulation's rank[u]. The results are
        written in the case's numbering."""
        self.case, self.sim, self.w = case, sim, writer
        self.order, self.rank = numbering
        self.e0: float | None = None
        self.peak = (0.0, math.nan, math.nan, math.nan)  # (P, H, t, travel)
        self.last_load = math.nan
        self.log_events = True  # off in the preparation, where every point slips (c = mu = 0)
        self.ph_idx = None
        self.ph_origin: np.ndarray | None = None  # the loading wall when loading started
        if case.ph is not None:
            names = sim.walls.names
            self.ph_idx = (names.index(case.ph.wall), names.index(case.ph.base))

    def loading(self, stage: Stage) -> None:
        """P-H samples start with the first of the case's stages that moves the loading
        wall (or with the run, if the case moves it); travel is measured from there."""
        if self.ph_idx is None or self.ph_origin is not None:
            return
        top = self.ph_idx[0]
        change = stage.walls.get(self.case.ph.wall)  # type: ignore[union-attr]
        moved = change is not None and (change.touch or change.velocity is not None)
        if moved or np.any(self.sim.walls.velocity[top] != 0.0):
            self.ph_origin = self.sim.walls.a[top].copy()

    def ph(self) -> tuple[float, float]:
        top, base = self.ph_idx  # type: ignore[misc]
        walls = self.sim.walls
        height = float((walls.a[top] - walls.a[base]) @ walls.normal[base])
        return height, float(walls.load[top])

    def travel(self) -> float:
        """Distance [cm] the loading wall has moved since loading started."""
        a = self.sim.walls.a[self.ph_idx[0]]  # type: ignore[index]
        return float(np.hypot(*(a - self.ph_origin)))

    def balance(self) -> tuple[float, float]:
        """(balance error [erg], energy scale [erg]); the first call fixes E(0)."""
        e = self.sim.energy
        total = e[E_KIN] + e[E_ROT] + e[E_GRAV] + e[E_ELASTIC]
        if self.e0 is None:
            self.e0 = float(total + e[E_DISS] - e[E_WORK])
            self.pe0 = float(e[E_GRAV])
            self.scale0 = float(e[E_KIN] + e[E_ROT] + e[E_ELASTIC])
        err = float(total + e[E_DISS] - e[E_WORK] - self.e0)
        # a region's term is negative where points joined it with energy: that entered too
        return err, self.energy_in() + sum(abs(float(e[c])) for c in BOOKED.values())

    def restart_balance(self) -> None:
        """The balance starts again now (the bonding instant): the preparation's record
        restarts change the springs' energy outside the law, and nothing books them."""
        e = self.sim.energy
        for c in (E_DISS, E_WORK, *BOOKED.values()):
            e[c] = 0.0
        self.e0 = None

    def terms(self) -> dict[str, float]:
        """The booked energies and the external work so far [erg]."""
        e = self.sim.energy
        out = {name: float(e[c]) for name, c in BOOKED.items()}
        out["external_work"] = float(e[E_WORK])
        return out

    def energy_in(self) -> float:
        """Every energy that entered the system [erg]: initial kinetic and elastic energy,
        gravitational energy released, and the work of walls, loads and constraints."""
        e = self.sim.energy
        return self.scale0 + max(0.0, self.pe0 - float(e[E_GRAV])) + max(0.0, float(e[E_WORK]))

    def sample(self) -> None:
        sim, out, w = self.sim, self.case.output, self.w
        step, t = sim.step, sim.time
        if out.frames:
            self.frame()
        for k, name in enumerate(sim.walls.names):
            w.append_observables(
                f"walls/{name}",
                step,
                t,
                {
                    "position": sim.walls.a[k].copy(),
                    "force": sim.walls.force[k].copy(),
                    "active": int(sim.walls.active[k]),
                },
                {"position": "cm", "force": "dyn"},
            )
        if self.ph_idx is not None and self.ph_origin is not None:
            height, load = self.ph()
            travel = self.travel()
            w.append_observables(
                "ph",
                step,
                t,
                {"height": height, "load": load, "travel": travel},
                {"height": "cm", "load": "dyn", "travel": "cm"},
            )
            self.last_load = load
            if load > self.peak[0]:
                self.peak = (load, height, t, travel)
        if out.energy:
            e = sim.energy
            err, _ = self.balance()
            values = {
                "kinetic": float(e[E_KIN]),
                "rotational": float(e[E_ROT]),
                "gravitational": float(e[E_GRAV]),
                "elastic": float(e[E_ELASTIC]),
                "dissipated": float(e[E_DISS]),
                "external_work": float(e[E_WORK]),
                "balance_error": err,
                **{name: float(e[c]) for name, c in BOOKED.items()},
            }
            w.append_observables("energy", step, t, values, dict.fromkeys(values, "erg"))
        if out.contacts:
            tl = sim.tally
            w.append_observables(
                "contacts",
                step,
                t,
                {"count": int(tl[2]), "bonded": int(tl[3]), "broken_points": int(tl[4])},
                {},
            )
        self.events()

    def frame(self) -> None:
        """Positions, velocities and rotations now, in the case's numbering."""
        sim, k = self.sim, self.rank
        self.w.append_frame(sim.step, sim.time, sim.x[k], sim.v[k], sim.alpha[k], sim.omega[k])

    def events(self) -> None:
        ev = self.sim.take_events()
        if self.case.output.events and self.log_events and len(ev):
            a = self.order[ev[:, 2].astype(np.int64)]
            b = ev[:, 3].astype(np.int64)  # -1 - w for a wall
            pair = b >= 0
            b = np.where(pair, self.order[np.maximum(b, 0)], b)
            i = np.where(pair, np.minimum(a, b), a)  # a pair as (i, j), i < j, again
            j = np.where(pair, np.maximum(a, b), b)
            self.w.append_breaks(
                {
                    "step": ev[:, 0].astype(np.int64),
                    "time": ev[:, 1],
                    "i": i,
                    "j": j,
                    "x": ev[:, 4],
                    "y": ev[:, 5],
                    "mode": ev[:, 6].astype(np.int8),
                    "width": ev[:, 7],
                }
            )


def _stages(case: Case) -> list[Stage]:
    return case.stages or [Stage(name="main", duration=None, stop=None)]


@dataclass
class _Settings:
    """What a stage may change, as the case sets it: every stage starts from these, so a
    stage's changes end with it."""

    gravity: np.ndarray
    wall_velocity: np.ndarray
    wall_active: np.ndarray
    cons_mask: np.ndarray

    @classmethod
    def of(cls, sim: Simulation) -> _Settings:
        w = sim.walls
        return cls(sim.gravity.copy(), w.velocity.copy(), w.active.copy(), sim.cons_mask.copy())


def _apply_stage(stage: Stage, case: Case, scene: Scene, sim: Simulation, base: _Settings) -> None:
    sim.gravity[:] = base.gravity if stage.gravity is None else stage.gravity
    sim.walls.velocity[:] = base.wall_velocity
    sim.walls.active[:] = base.wall_active
    for name, change in stage.walls.items():
        k = sim.walls.names.index(name)
        if change.velocity is not None:
            sim.walls.velocity[k] = change.velocity
        if change.active is not None:
            sim.walls.active[k] = int(change.active)
        if change.touch:
            _touch(sim, k)
    source = (
        case if stage.contacts is None else case.model_copy(update={"contacts": stage.contacts})
    )
    sim.pp, sim.pw = param_tables(source, scene.materials, cohesion=stage.cohesion)
    sim.cons_mask[:] = base.cons_mask | (FIX_ROT if stage.lock_rotation else 0)
    if stage.lock_rotation:
        sim.omega[:] = 0.0
    if stage.bond:
        sim.restart_records()
    if stage.freeze_bonds:
        sim.freeze_bonds()
        sim.use_c0 = case.region_policy == "frozen-initial"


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
        loads=scene.loads,
        cons_mask=scene.cons_mask,
        cons_vel=scene.cons_vel,
        parallel=parallel,
    )


def _touch(sim: Simulation, k: int) -> None:
    """Translate wall k along its normal until it just touches the nearest element."""
    w = sim.walls
    rel = sim.x - w.a[k]
    s = rel @ w.tangent[k]
    on = np.isinf(w.length[k]) | ((s >= 0.0) & (s <= w.length[k]))
    if on.any():
        gap = float(((rel @ w.normal[k]) - sim.radius)[on].min())
        w.a[k] += gap * w.normal[k]
        sim.rebuild()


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
) -> tuple[_Loop, list[str], float, float]:
    """Everything before the first step: the case checked, the scene and Simulation built,
    dt chosen, the file opened. Returns (loop, warnings, dt, critical_dt)."""
    case = load_case(case)
    scene = build_scene(case)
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
    out_path = Path(out_path)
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
    rec = _Recorder(case, sim, writer, (order, rank))
    warnings = []
    if dt > crit:
        warnings.append(
            f"dt = {dt:.4g} s is above critical_dt = {crit:.4g} s (allow_unstable): "
            "the results may be inaccurate or unstable"
        )
        writer.set_warnings("; ".join(warnings))
    loop = _Loop(case, scene, sim, rec, box, progress, should_stop)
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
        return next(st for st in _stages(self.case) if st.name == name)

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
    if until not in [st.name for st in _stages(case)]:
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


def run(
    case: Any,
    out_path: str | Path,
    *,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> RunSummary:
    """Run a case and write ``out_path`` (H5MD) and its ``.xmf`` sidecar; see module doc."""
    loop, warnings, dt, crit = _setup(case, out_path, progress, should_stop)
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
        err, scale = rec.balance() if rec.e0 is not None else (0.0, 1.0)
        # an error with nothing else to measure it by is all unexplained: relative 1
        relative = abs(err) / max(scale, abs(err)) if err else 0.0
        verdict = "closed" if relative < ENERGY_TOLERANCE else "open"
        writer.set_provenance(
            **_provenance(case, sim, dt, crit, wall),
            energy_balance=verdict,
            energy_balance_relative=relative,
        )
        writer.close(state, message)
    peak = rec.peak if rec.ph_idx is not None and rec.peak[0] > 0 else None
    return RunSummary(
        status=state,
        message=message,
        steps=sim.step,
        time=sim.time,
        wall_time_s=wall,
        dt=dt,
        critical_dt=crit,
        dt_margin=crit / dt,
        energy_balance_error=err,
        energy_balance_relative=relative,
        n_elements=len(sim.radius),
        peak_load=peak[0] if peak else None,
        peak_height=peak[1] if peak else None,
        peak_travel=peak[3] if peak else None,
        peak_reached=rec.last_load <= PEAK_DROP * peak[0] if peak else None,
        final_load_ratio=rec.last_load / peak[0] if peak else None,
        preparation=loop.figures,
        out_path=str(out_path),
        stages=loop.done,
        warnings=warnings,
        energy_terms=rec.terms(),
        energy_balance=verdict,
        energy_note=PAPER_REMAINDER if verdict == "open" and case.law == "paper" else "",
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
        rec: _Recorder,
        box: preparation.Box | None,
        progress: Progress | None,
        should_stop: Callable[[], bool] | None,
    ) -> None:
        self.case, self.scene, self.sim, self.rec, self.box = case, scene, sim, rec, box
        self.progress, self.should_stop = progress, should_stop
        self.base = _Settings.of(sim)
        self.total = round(case.duration / sim.dt)
        self.next_check = 0
        self.done: list[str] = []
        self.figures: dict[str, float] | None = None

    def run(self, until: str | None = None) -> str:
        """Every stage in turn, or those before the case's stage ``until``; returns why the
        run ended."""
        case, sim = self.case, self.sim
        prep = [] if self.box is None else preparation.stages(case, sim.walls, self.box)
        reasons: list[str] = []
        for k, stage in enumerate([*prep, *_stages(case)]):
            if k == len(prep) and prep:
                self._bonding_instant()
            if k >= len(prep) and stage.name == until:
                return f"paused before stage {until}"
            self.start(stage, case, sim)
            if k >= len(prep):
                self.rec.loading(stage)
            self.rec.log_events = k >= len(prep)
            self.done.append(stage.name)
            why, whole = self._stage(stage, PREP_RESTART if k < len(prep) else 0)
            if k < len(prep) and not why and sim.step < self.total:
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
                reasons.append(f"stage {stage.name}: {why}")
            if sim.step >= self.total:
                break
        return "; ".join(reasons) if reasons else "finished"

    def start(self, stage: Stage, case: Case, sim: Simulation) -> None:
        """Apply ``stage`` of ``case`` to ``sim``, from the case's settings. Gravity switched
        at fixed positions changes the potential -sum m g.x at once: the balance and the
        released potential count from the new field on."""
        g0 = sim.gravity.copy()
        _apply_stage(stage, case, self.scene, sim, self.base)
        switch = -float(np.sum(sim.mass * (sim.x @ (sim.gravity - g0))))
        if switch and self.rec.e0 is not None:
            self.rec.e0 += switch
            self.rec.pe0 += switch

    def _bonding_instant(self) -> None:
        """The end of the preparation: measure the packing, then restart every record."""
        assert self.box is not None
        self.figures = preparation.figures(self.sim, self.box)
        self.rec.w.set_preparation(**self.figures)
        self.sim.restart_records()
        self.rec.restart_balance()

    def _stage(self, stage: Stage, restart: int) -> tuple[str, bool]:
        """Run one stage: (why it stopped early or "", whether the case's own stop fired).
        ``restart`` > 0: the records restart every ``restart`` steps (the preparation)."""
        case, sim, rec = self.case, self.sim, self.rec
        every = case.output.every
        origin = {n: sim.walls.a[k].copy() for k, n in enumerate(sim.walls.names)}
        end = (
            self.total
            if stage.duration is None
            else min(self.total, sim.step + round(stage.duration / sim.dt))
        )
        while sim.step < end:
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
            if sim.step >= self.next_check:
                self.next_check = sim.step + case.guards.check_every
                _guard(case, sim, rec)
            if self.progress is not None:
                self.progress(sim.step, self.total)
            if self.should_stop is not None and self.should_stop():
                raise RunCancelled(f"cancelled at step {sim.step} (t = {sim.time:.6g} s)")
            whole = self._stopped(case.stop, origin)
            why = whole or self._stopped(stage.stop, origin)
            if why:
                return why, bool(whole)
        return "", False

    def _stopped(self, stop: Stop | None, origin: dict[str, np.ndarray]) -> str:
        if stop is None:
            return ""
        sim, rec = self.sim, self.rec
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
            return f"kinetic energy below {stop.kinetic_below} erg"
        if (
            stop.kinetic_ratio is not None
            and e[E_KIN] + e[E_ROT] < stop.kinetic_ratio * e[E_ELASTIC]
        ):
            return f"kinetic energy below {stop.kinetic_ratio} of the elastic energy"
        if stop.area_fraction is not None and self.box is not None:
            fill = self.box.area_fraction(sim.walls, sim.radius)
            if fill >= stop.area_fraction:
                return f"the elements fill {fill:.4g} of the box"
        return ""


def _target(stop: Stop | None) -> str:
    """What a preparation stage's stop rule waits for, in words."""
    if stop is not None and stop.area_fraction is not None:
        return f"area fraction {stop.area_fraction}"
    if stop is not None and stop.kinetic_ratio is not None:
        return f"rest (kinetic below {stop.kinetic_ratio} of the elastic energy)"
    return "its target"


def _guard(case: Case, sim: Simulation, rec: _Recorder) -> None:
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
    source = rec.energy_in()
    if kinetic > case.guards.energy_growth * max(source, 1e-300):
        raise EnergyBlowUp(
            f"kinetic energy {kinetic:.4g} erg exceeds {case.guards.energy_growth} x all the "
            f"energy that entered the system ({source:.4g} erg)",
            "reduce dt (try dt: 'auto')",
            step=sim.step,
            time=sim.time,
        )
