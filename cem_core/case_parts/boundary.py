"""What acts on the discs from outside: rigid walls, external loads and held velocity
components."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, model_validator

from cem_core.case_parts.fields import Finite, NonNeg, Strict, Vec2
from cem_core.units import ANGULAR_VELOCITY, DIMENSIONLESS, FORCE, LENGTH, TIME, TORQUE, VELOCITY


class Wall(Strict):
    """A line through ``point`` with unit ``normal`` toward the elements, or the segment from
    ``point`` to ``end`` (elements on its left when walking from point to end)."""

    name: str = Field(
        description="the wall's name, unique; stages, contacts.walls, ph and stop rules use it"
    )
    point: Annotated[Vec2, LENGTH] = Field(
        description="a point of the line, or the start of the segment"
    )
    normal: Annotated[Vec2, DIMENSIONLESS] | None = Field(
        None, description="a line's normal, toward the elements (any length but 0); or give end"
    )
    end: Annotated[Vec2, LENGTH] | None = Field(
        None, description="the end of a segment; or give normal"
    )
    velocity: Annotated[Vec2, VELOCITY] = Field(
        (0.0, 0.0), description="the wall's velocity: it moves rigidly, without turning"
    )
    active: bool = Field(
        True,
        description="false = removed: the wall touches no element (it still moves); a stage "
        "may change it",
    )

    @model_validator(mode="after")
    def _shape(self) -> Wall:
        if (self.normal is None) == (self.end is None):
            raise ValueError("give exactly one of 'normal' (a line) or 'end' (a segment)")
        if self.normal is not None and math.hypot(*self.normal) == 0.0:
            raise ValueError("normal must be non-zero")
        if self.end is not None and self.end == self.point:
            raise ValueError("degenerate segment: end equals point")
        return self


class Load(Strict):
    """A force and a torque on one element from a start time, held to the end of the run."""

    element: int = Field(
        ge=0, description="the element's index, in the case's order (a generator's, as laid)"
    )
    force: Annotated[Vec2, FORCE] = Field(
        (0.0, 0.0), description="the force (Fx, Fy), per unit depth"
    )
    torque: Annotated[Finite, TORQUE] = Field(
        0.0, description="the torque, counter-clockwise positive, per unit depth"
    )
    start: Annotated[NonNeg, TIME] = Field(0.0, description="when the load begins")
    ramp: Annotated[NonNeg, TIME] = Field(
        0.0, description="the time it takes to rise linearly to its full value; 0 = at once"
    )


class Constraint(Strict):
    """Velocity components of some elements held for the whole run; the work they do is
    booked in the energy balance."""

    elements: list[int] = Field(min_length=1, description="the elements' indices")
    fix: list[Literal["x", "y", "rotation"]] = Field(
        min_length=1, description="the components held"
    )
    velocity: (
        tuple[
            Annotated[Finite, VELOCITY],
            Annotated[Finite, VELOCITY],
            Annotated[Finite, ANGULAR_VELOCITY],
        ]
        | None
    ) = Field(
        None,
        description="the velocity (vx, vy, omega) the held components keep; null = at rest",
    )
