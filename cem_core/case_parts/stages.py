"""The run in time: the stages and what each changes, the stop rules that end a stage or
the run early, and the compaction that prepares a packing before the stages."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from cem_core.case_parts.contacts import Contacts
from cem_core.case_parts.fields import NonNeg, Positive, Strict, Vec2
from cem_core.units import ACCELERATION, DIMENSIONLESS, ENERGY, LENGTH, RATE, TIME, VELOCITY


class WallChange(Strict):
    """What a stage changes on one wall, for that stage only."""

    velocity: Annotated[Vec2, VELOCITY] | None = Field(
        None, description="the wall's velocity in this stage; null = the case's"
    )
    active: bool | None = Field(
        None, description="false = removed in this stage; null = as the case has it"
    )
    touch: bool = Field(
        False,
        description="at the stage's start, move the wall along its normal until it just "
        "touches the nearest element",
    )


class Stop(Strict):
    """When a stage (stages[].stop) or the whole run (stop) ends early: the first of its
    rules that holds, checked after every output.every steps."""

    wall_travel: tuple[str, Annotated[Positive, LENGTH]] | None = Field(
        None,
        description="(wall, distance): stop once that wall has moved this far since the "
        "running stage began",
    )
    load_drop: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] | None = Field(
        None, description="stop when P (the ph probe) falls below this fraction of its peak"
    )
    load_drop_after: Annotated[NonNeg, LENGTH] = Field(
        0.0, description="load_drop applies once the loading wall has travelled this far"
    )
    kinetic_below: Annotated[Positive, ENERGY] | None = Field(
        None, description="stop when the translational kinetic energy falls below this"
    )
    kinetic_ratio: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] | None = Field(
        None,
        description="stop when the kinetic energy (translation and rotation) falls below "
        "this fraction of the elastic energy held by the contacts (at rest)",
    )
    kinetic_ratio_for: Annotated[NonNeg, TIME] = Field(
        0.0,
        description="kinetic_ratio holds only once it has held at every check for this "
        "long: a packing that still oscillates passes below it at each turning point",
    )
    area_fraction: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] | None = Field(
        None,
        description="stop when the elements' area fills this fraction of the box of "
        "preparation.box (needs a preparation)",
    )


class Stage(Strict):
    """One stage of the run. It starts from the case's own settings, changes some of them
    while it runs, and ends when its duration has run or its stop rule holds; positions,
    velocities and contact records carry over (docs/MODEL.md, section 3)."""

    name: str = Field(description="the stage's name, in the run's summary")
    duration: Annotated[Positive, TIME] | None = Field(
        None, description="how long the stage runs; null = until the case's duration ends"
    )
    gravity: Annotated[Vec2, ACCELERATION] | None = Field(
        None, description="gravity in this stage; null = the case's"
    )
    walls: dict[str, WallChange] = Field(
        default_factory=dict, description="changes to walls in this stage, by wall name"
    )
    cohesion: bool = Field(True, description="false = c is 0 in every contact in this stage")
    contacts: Contacts | None = Field(
        None, description="contact constants for this stage only; null = the case's"
    )
    freeze_bonds: bool = Field(
        False,
        description="the Type 3 instant: record each contact's region as C₀ at the start; "
        "under region_policy frozen-initial, tension is then held only inside it",
    )
    bond: bool = Field(
        False,
        description="the bonding instant: at the start every contact record starts afresh "
        "from the present geometry (region = today's compressive width, no stored shear), "
        "so bonds form at the overlaps of now",
    )
    lock_rotation: bool = Field(
        False, description="hold every element's rotation fixed (and at rest) in this stage"
    )
    stop: Stop | None = Field(
        None, description="a rule that ends this stage early; the next stage follows"
    )

    @model_validator(mode="after")
    def _one_instant(self) -> Stage:
        if self.bond and self.freeze_bonds:
            raise ValueError(
                "bond: a stage cannot both restart the records and freeze them (C0 would be "
                "empty); bond in one stage, freeze_bonds in a later one"
            )
        return self


class Compaction(Strict):
    """Isotropic compaction before the stages: cohesion and friction off, no gravity; the
    box's left, right and top walls move in until the elements fill ``area_fraction`` of it,
    then stand still until the packing is at rest (docs/MODEL.md, specimen preparation), and
    the bonds form there."""

    method: Literal["isotropic-compaction"] = Field(
        "isotropic-compaction", description="how the packing is made; this is the one method"
    )
    box: tuple[str, str, str, str] = Field(
        ("left", "right", "base", "top"),
        description="names of the walls (left, right, base, top) of an axis-aligned box "
        "around the elements; the base stays put",
    )
    area_fraction: Annotated[float, Field(gt=0.5, le=0.9), DIMENSIONLESS] = Field(
        0.84, description="target fraction of the box filled by the elements"
    )
    strain_rate: Annotated[Positive, RATE] = Field(
        1.0, description="rate at which the box's width and height shrink"
    )
    rest: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] = Field(
        1e-4, description="at rest when the kinetic energy is below rest x the elastic energy"
    )
    rest_for: Annotated[NonNeg, TIME] = Field(
        0.05,
        description="for this long: longer than a period of the packing's slowest oscillation "
        "(docs/MODEL.md, specimen preparation), which passes below rest at each turning point",
    )
    settle: bool = Field(
        True,
        description="come to rest under the case's gravity (walls still, no cohesion or "
        "friction), so the bonds form at the overlaps of the self-weight; false = at rest "
        "without gravity",
    )
    duration: Annotated[Positive, TIME] = Field(
        1.0,
        description="the most time compaction, and then rest, may each take; a target "
        "not reached by then fails the run",
    )
