"""What a run records and what stops it: the file's outputs, the load-height probe, and the
guards on the law's range."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field

from cem_core.case_parts.fields import Positive, Strict
from cem_core.units import ANGLE, DIMENSIONLESS, VELOCITY


class PHProbe(Strict):
    """The load P on ``wall`` against its height H over ``base`` (Fig. 8), and its travel.
    Sampled from the first of the case's stages that moves the wall (or from the start, if
    the case gives it a velocity); travel is measured from where it was then."""

    wall: str = Field(description="the loading wall")
    base: str = Field(description="the wall H is measured from")


class Output(Strict):
    """What a run writes to its H5MD file at each sample."""

    every: int = Field(
        100,
        ge=1,
        description="steps between samples (walls, P-H and the outputs below); also how often "
        "the stop rules are checked",
    )
    frames: bool = Field(
        True,
        description="each element's position, velocity, rotation and angular velocity; false "
        "= no frames",
    )
    energy: bool = Field(
        True,
        description="the energies each sample, with the booked terms (dashpots, tension, slip, "
        "regions, folds) that close the balance; off, the booking is not compiled (a faster "
        "step) and the balance is 'not booked'",
    )
    contacts: bool = Field(
        True,
        description="the number of contacts in touch, of those holding tension (bonded), of "
        "those where points failed in tension in the step, and of the element pairs that "
        "have failed in tension so far (failed: each pair once, from its first failure)",
    )
    events: bool = Field(
        True,
        description="the break log: each tension failure and each onset of slip, with its "
        "time, pair, place, mode and width",
    )
    contact_network: bool = Field(
        False,
        description="each contact in touch as a line (centre to centre, or to the foot on a "
        "wall) with its normal and shear force, moment, widths and state, for ParaView "
        "(docs/PARAVIEW.md); false = not recorded, at no cost to the step",
    )


class Guards(Strict):
    """Limits that stop a run whose state leaves the law's range (docs/MODEL.md, section 2)."""

    theta_max: Annotated[float, Field(gt=0, lt=math.pi / 2), ANGLE] = Field(
        1.45,
        description="stop the run (rotation_too_large) when a contact's |θ| exceeds this; "
        "the law holds for θ well below π/2 (docs/AMBIGUITIES.md A28)",
    )
    energy_growth: Annotated[Positive, DIMENSIONLESS] = Field(
        10.0,
        description="stop the run (energy_blow_up) when the kinetic energy exceeds this x all "
        "the energy that entered it",
    )
    check_every: int = Field(
        1000,
        ge=1,
        description="steps between stability checks: dt against the running limit, and the "
        "energy blow-up",
    )
    impact_speed: Annotated[Positive, VELOCITY] | None = Field(
        None,
        description="the approach speed that critical_dt allows for; null = the fastest motion "
        "the case gives an element or a wall (its stages and preparation too), 1 cm/s at least",
    )
