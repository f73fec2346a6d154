"""How the discs touch: the constants of the springs, dashpots and strength spread over a
contact surface (docs/MODEL.md, section 1), by material pair and by wall, and the optional
re-anchoring of a contact record (not the paper's)."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field

from cem_core.case_parts.fields import NonNeg, Positive, Strict
from cem_core.units import ANGLE, DIMENSIONLESS, STIFFNESS, STRESS


class ContactConstants(Strict):
    """The constants of one class of contacts: the normal and shear springs and dashpots
    spread over the contact surface, and its strength (docs/MODEL.md, section 1)."""

    kn: Annotated[Positive, STIFFNESS] = Field(
        description="k_n: normal spring constant per unit area of the contact surface (eq. 4)"
    )
    ks: Annotated[NonNeg, STIFFNESS] = Field(
        description="k_s: shear spring constant per unit area of the contact surface (eq. 4)"
    )
    zeta_n: Annotated[NonNeg, DIMENSIONLESS] = Field(
        1.0,
        description="ζ_n: normal damping level; the dashpot is η = ζ_n 2√(m k_n / b), m the "
        "smaller mass and b the region's width (eq. 5); 0 = no damping",
    )
    zeta_s: Annotated[NonNeg, DIMENSIONLESS] = Field(
        1.0, description="ζ_s: shear damping level, as zeta_n for the shear dashpot (eq. 5)"
    )
    mu: Annotated[NonNeg, DIMENSIONLESS] = Field(
        0.0,
        description="μ: friction coefficient; where a point is in compression, |f_s| is capped "
        "at c + μ f_n and the point slips (eq. 6)",
    )
    cohesion: Annotated[NonNeg, STRESS] = Field(
        0.0,
        description="c: the springs' tensile strength; a point in tension fails where "
        "√(f_n² + f_s²) > c (eq. 7), and tension is held only inside the contact region; "
        "0 = no bonds",
    )


class MaterialPair(ContactConstants):
    """The constants of the contacts between two materials, in place of element_element."""

    materials: tuple[str, str] = Field(
        description="the two materials (names in materials), in either order"
    )


class Contacts(Strict):
    """The contact constants: one class for all element pairs and one for walls, with
    exceptions by material pair and by wall."""

    element_element: ContactConstants = Field(
        description="every element-element contact but those of contacts.pairs"
    )
    element_wall: ContactConstants | None = Field(
        None,
        description="every element-wall contact but those of contacts.walls; needed when "
        "contacts.walls does not name every wall",
    )
    pairs: list[MaterialPair] = Field(
        default_factory=list,
        description="the contacts between two given materials, in place of element_element",
    )
    walls: dict[str, ContactConstants] = Field(
        default_factory=dict,
        description="the contacts with one wall, by the wall's name, in place of element_wall",
    )


class RotationAnchor(Strict):
    """Re-anchoring of contact records whose line of centres turns against both discs
    (not the paper's, docs/AMBIGUITIES.md C16)."""

    bound: Annotated[float, Field(gt=0, lt=math.pi / 2), ANGLE] = Field(
        0.01,
        description="the part of θ common to a pair's two discs (the r-weighted mean) beyond "
        "which the record is re-anchored; each re-anchor gives u_n back about "
        "(r_i + r_j) bound² / 2 of overlap at once",
    )
    roll: Annotated[float, Field(gt=0, lt=math.pi / 2), ANGLE] | None = Field(
        None,
        description="[rad] not the paper's (docs/AMBIGUITIES.md C17): null (default) = off; "
        "a bound on |theta_j - theta_i| beyond which a pair whose discs have rolled on each "
        "other restarts its labels at the material points now on the line of centres, each "
        "spring keeping its stretch, region III and C0 moving with their labels",
    )
