"""A stage applied to a Simulation: each starts from the case's own settings, so what a
stage changes ends with it (docs/MODEL.md §3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cem_core.case import Case, Stage
from cem_core.dynamics.integrate import (
    FIX_ROT,
)
from cem_core.dynamics.system import Simulation
from cem_core.scene import Scene, param_tables


def case_stages(case: Case) -> list[Stage]:
    return case.stages or [Stage(name="main", duration=None, stop=None)]


@dataclass
class Settings:
    """What a stage may change, as the case sets it: every stage starts from these, so a
    stage's changes end with it."""

    gravity: np.ndarray
    wall_velocity: np.ndarray
    wall_active: np.ndarray
    cons_mask: np.ndarray

    @classmethod
    def of(cls, sim: Simulation) -> Settings:
        w = sim.walls
        return cls(sim.gravity.copy(), w.velocity.copy(), w.active.copy(), sim.cons_mask.copy())


def stage_tables(stage: Stage, case: Case, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The parameter tables (pp, pw) of ``stage``: the case's constants or the stage's own,
    without cohesion where the stage turns it off."""
    source = (
        case if stage.contacts is None else case.model_copy(update={"contacts": stage.contacts})
    )
    return param_tables(source, scene.materials, cohesion=stage.cohesion)


def stages_parts(stages: list[Stage], case: Case, scene: Scene, sim: Simulation) -> dict[str, bool]:
    """The parts of a step (:meth:`Simulation.parts`) that any of ``stages`` uses, in order:
    a run compiles one build with all of them (``Simulation.build``), not one per stage."""
    union: dict[str, bool] = {}
    use_c0 = sim.use_c0
    for stage in stages:
        pp, pw = stage_tables(stage, case, scene)
        if stage.freeze_bonds:  # from this stage on, as apply_stage sets it
            use_c0 = case.region_policy == "frozen-initial"
        for name, used in sim.parts(pp, pw, use_c0).items():
            union[name] = union.get(name, False) or used
    return union


def apply_stage(stage: Stage, case: Case, scene: Scene, sim: Simulation, base: Settings) -> None:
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
            touch_wall(sim, k)
    sim.pp, sim.pw = stage_tables(stage, case, scene)
    sim.cons_mask[:] = base.cons_mask | (FIX_ROT if stage.lock_rotation else 0)
    if stage.lock_rotation:
        sim.omega[:] = 0.0
    if stage.bond:
        sim.restart_records()
    if stage.freeze_bonds:
        sim.freeze_bonds()
        sim.use_c0 = case.region_policy == "frozen-initial"


def touch_wall(sim: Simulation, k: int) -> None:
    """Translate wall k along its normal until it just touches the nearest element."""
    w = sim.walls
    rel = sim.x - w.a[k]
    s = rel @ w.tangent[k]
    on = np.isinf(w.length[k]) | ((s >= 0.0) & (s <= w.length[k]))
    if on.any():
        gap = float(((rel @ w.normal[k]) - sim.radius)[on].min())
        w.a[k] += gap * w.normal[k]
        sim.rebuild()
