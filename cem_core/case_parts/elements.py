"""The discs of a case: the materials they are made of, and what ``elements`` holds: a list
of discs, a generator, or the frame of a result file."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import ConfigDict, Discriminator, Field, Tag

from cem_core.case_parts.fields import Finite, NonNeg, Positive, Strict
from cem_core.case_parts.generators import Chain, Deposition, Generator, Scatter, Slope
from cem_core.units import ANGLE, ANGULAR_VELOCITY, DENSITY, LENGTH, TIME, VELOCITY


class Material(Strict):
    """A material the elements are made of."""

    density: Annotated[Positive, DENSITY] = Field(
        2.5, description="ρ: a disc's mass is ρπr² per unit depth, its moment of inertia m r²/2"
    )


class Element(Strict):
    """One disc: its centre, radius and material, and its motion at the start."""

    x: Annotated[Finite, LENGTH] = Field(description="x of the centre")
    y: Annotated[Finite, LENGTH] = Field(description="y of the centre")
    r: Annotated[Positive, LENGTH] = Field(description="radius")
    material: str = Field("default", description="the material, a name in materials")
    vx: Annotated[Finite, VELOCITY] = Field(0.0, description="velocity at the start, x")
    vy: Annotated[Finite, VELOCITY] = Field(0.0, description="velocity at the start, y")
    omega: Annotated[Finite, ANGULAR_VELOCITY] = Field(
        0.0, description="angular velocity at the start, counter-clockwise positive"
    )
    alpha: Annotated[Finite, ANGLE] = Field(
        0.0, description="rotation angle α at the start, counter-clockwise positive"
    )


class FromFile(Strict):
    """The elements of one frame of a result file: a prepared specimen, taken as it stands
    (positions, radii, velocities, rotations and materials; docs/RESULTS.md, Restart). The
    contacts start afresh at the overlaps of that frame, as at a bonding instant."""

    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)

    source: str = Field(
        alias="from",
        description="a result file written by cem run (a path, from the working directory); "
        "its case's materials name the elements' materials, which this case must define",
    )
    frame: int = Field(
        -1, description="the frame's index; negative counts from the last (-1 = the last)"
    )
    time: Annotated[NonNeg, TIME] | None = Field(
        None,
        description="take the frame nearest this time instead of frame; it must lie within "
        "the file's frames",
    )


def _elements_kind(v: Any) -> str:
    """The member of Elements that ``v`` is written for, so that an error names its fields."""
    if isinstance(v, FromFile) or (isinstance(v, dict) and "from" in v):
        return "file"
    return "generator" if isinstance(v, dict | Deposition | Scatter | Slope | Chain) else "list"


Elements = Annotated[
    Annotated[list[Element], Tag("list")]
    | Annotated[Generator, Tag("generator")]
    | Annotated[FromFile, Tag("file")],
    Discriminator(_elements_kind),
]
