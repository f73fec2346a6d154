"""What a run writes as it goes: frames, walls, P-H, energies and the balance, contacts and
events, in the case's numbering (absent outputs are never computed)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cem_core.balance import EnergyBalance
from cem_core.case import Case, Stage
from cem_core.dynamics.books import ENERGY_AT, RECORDED, TALLY_AT
from cem_core.dynamics.scatter import MODE_TENSION
from cem_core.dynamics.system import Simulation
from cem_core.io import paths
from cem_core.io.h5md import H5MDWriter
from cem_core.network import contact_network
from cem_core.specimen import specimen, walls_of
from cem_core.strength import specimen_figures


@dataclass(frozen=True)
class Sample:
    """One sample of a running case, as handed to ``run(watch=...)``: the step, the time
    [s], the P-H point (H [cm], P [dyn/cm]) and the loading wall's travel [cm] when the probe
    is sampling, the running stage's name, and ``specimen()``, which builds
    :func:`cem_core.specimen.specimen` of this instant. ``simulation`` is the live state, for
    studies that read the contact tables; both hold only during the call: the simulation
    moves on after it."""

    step: int
    time: float
    ph: tuple[float, float] | None
    travel: float | None
    stage: str
    specimen: Callable[[], dict[str, Any]]
    simulation: Simulation


Watch = Callable[[Sample], None]


class Recorder:
    """Writes the samples a case asked for; absent outputs are never computed."""

    def __init__(
        self, case: Case, sim: Simulation, writer: H5MDWriter, numbering: tuple[np.ndarray, ...]
    ) -> None:
        """numbering = (order, rank): the simulation's element k is the case's element
        order[k], and the case's element u is the simulation's rank[u]. The results are
        written in the case's numbering."""
        self.case, self.sim, self.w = case, sim, writer
        self.order, self.rank = numbering
        self.balance = EnergyBalance(sim)
        self.peak = (0.0, math.nan, math.nan, math.nan)  # (P, H, t, travel)
        self.last_load = math.nan
        self.log_events = True  # off in the preparation, where every point slips (c = mu = 0)
        self.ph_idx = None
        self.ph_origin: np.ndarray | None = None  # the loading wall when loading started
        self.watch: Watch | None = None  # told of every sample (run's ``watch``)
        self.stage = ""  # the running stage's name, for the watch
        # pairs (i, j) failed in tension so far, in the case's numbering (the tally "failed",
        # and the cracks of ``watch``'s specimen)
        self.broken: set[tuple[int, int]] = set()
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
            self._specimen()

    def _specimen(self) -> None:
        """The specimen as loading starts: its width and height H0 (cem_core.strength)."""
        sim = self.sim
        figures = specimen_figures(sim.x, sim.radius, sim.walls, *self.ph_idx)  # type: ignore[misc]
        self.w.set_specimen(**figures, step=sim.step, time=sim.time)

    def ph(self) -> tuple[float, float]:
        top, base = self.ph_idx  # type: ignore[misc]
        walls = self.sim.walls
        height = float((walls.a[top] - walls.a[base]) @ walls.normal[base])
        return height, float(walls.load[top])

    def travel(self) -> float:
        """Distance [cm] the loading wall has moved since loading started."""
        a = self.sim.walls.a[self.ph_idx[0]]  # type: ignore[index]
        return float(np.hypot(*(a - self.ph_origin)))

    def sample(self) -> None:
        sim, out, w = self.sim, self.case.output, self.w
        step, t = sim.step, sim.time
        if out.frames:
            self.frame()
        for k, name in enumerate(sim.walls.names):
            w.append_observables(
                paths.wall(name),
                step,
                t,
                {
                    paths.WALL_POSITION: sim.walls.a[k].copy(),
                    paths.WALL_FORCE: sim.walls.force[k].copy(),
                    paths.WALL_ACTIVE: int(sim.walls.active[k]),
                },
                {paths.WALL_POSITION: "cm", paths.WALL_FORCE: "dyn/cm"},
            )
        point, travel = None, None
        if self.ph_idx is not None and self.ph_origin is not None:
            height, load = self.ph()
            point = (height, load)
            travel = self.travel()
            w.append_observables(
                paths.PH,
                step,
                t,
                {paths.PH_HEIGHT: height, paths.PH_LOAD: load, paths.PH_TRAVEL: travel},
                {paths.PH_HEIGHT: "cm", paths.PH_LOAD: "dyn/cm", paths.PH_TRAVEL: "cm"},
            )
            self.last_load = load
            if load > self.peak[0]:
                self.peak = (load, height, t, travel)
        if out.energy:
            e = sim.energy
            err, _ = self.balance()
            values = {c.name: float(e[ENERGY_AT[c.name]]) for c in RECORDED}
            values["balance_error"] = err
            w.append_observables(paths.ENERGY, step, t, values, dict.fromkeys(values, "erg/cm"))
        self.events()  # first: the failures up to now count in this sample's tallies
        if out.contacts:
            w.append_observables(paths.CONTACTS, step, t, self.contact_tallies(), {})
        if out.contact_network:
            w.append_contact_network(step, t, contact_network(sim, self.order))
        if self.watch is not None:
            self.watch(Sample(step, t, point, travel, self.stage, self.specimen, sim))

    def contact_tallies(self) -> dict[str, int]:
        """The tallies of :data:`cem_core.io.paths.CONTACT_TALLIES` now: the last step's
        counts, and the element pairs failed in tension so far."""
        tl = self.sim.tally
        out = {name: int(tl[TALLY_AT[name]]) for name in ("count", "bonded", "broken_points")}
        out["failed"] = len(self.broken)
        return out

    def specimen(self) -> dict[str, Any]:
        """The specimen now (:func:`cem_core.specimen.specimen`), in the case's numbering."""
        sim, walls = self.sim, self.sim.walls
        pairs = np.array(sorted(self.broken), dtype=np.int64).reshape(-1, 2)
        return specimen(
            sim.step,
            sim.time,
            sim.x[self.rank],
            sim.radius[self.rank],
            walls_of(walls.names, walls.a, walls.tangent, walls.length, walls.active),
            pairs,
        )

    def frame(self) -> None:
        """Positions, velocities and rotations now, in the case's numbering."""
        sim, k = self.sim, self.rank
        self.w.append_frame(sim.step, sim.time, sim.x[k], sim.v[k], sim.alpha[k], sim.omega[k])

    def events(self) -> None:
        """The events logged since the last call: tension failures to ``broken``, and all to
        the break log with output.events."""
        ev = self.sim.take_events()
        if not (self.log_events and len(ev)):
            return
        a = self.order[ev[:, 2].astype(np.int64)]
        b = ev[:, 3].astype(np.int64)  # -1 - w for a wall
        pair = b >= 0
        b = np.where(pair, self.order[np.maximum(b, 0)], b)
        i = np.where(pair, np.minimum(a, b), a)  # a pair as (i, j), i < j, again
        j = np.where(pair, np.maximum(a, b), b)
        tension = pair & (ev[:, 6] == MODE_TENSION)
        self.broken.update(zip(i[tension].tolist(), j[tension].tolist(), strict=True))
        if self.case.output.events:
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
