"""The case: one JSON document that describes a run (pydantic v2, unknown fields forbidden).

Units are CGS (cm, g, s, dyn) unless ``units`` is ``"si"``, in which case every dimensional
value is converted to CGS on load. Forces are per unit depth. Every float field declares its
unit in its annotation, ``Annotated[Positive, LENGTH]``; the rule is in :mod:`cem_core.units`.

A scene declares only what it needs. Walls, gravity, loads, constraints, probes and stages
are optional, and whatever is absent costs nothing at run time.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    field_validator,
    model_validator,
)

from cem_core.field_docs import describe_fields
from cem_core.units import (
    ACCELERATION,
    ANGLE,
    ANGULAR_VELOCITY,
    DEGREE,
    DENSITY,
    DIMENSIONLESS,
    ENERGY,
    FORCE,
    LENGTH,
    RATE,
    STIFFNESS,
    STRESS,
    TIME,
    TORQUE,
    VELOCITY,
)

SCHEMA_VERSION = "1"

# The two ends of the measured speed-accuracy trade (benchmarks/tradeoff.py): sampled
# integration never kept every reference error under 1 %, so both presets integrate exactly.
PRESETS: dict[str, dict[str, object]] = {
    "fast": {"dt_safety": 1.0, "integration": "exact"},
    "accurate": {"dt_safety": 0.05, "integration": "exact"},
}

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Vec2 = tuple[Finite, Finite]


class Strict(BaseModel):
    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, json_schema_extra=describe_fields
    )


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


class SizeClass(Strict):
    """One class of disc sizes of a generator."""

    diameter: Annotated[Positive, LENGTH] = Field(description="the discs' diameter")
    fraction: Annotated[Positive, DIMENSIONLESS] = Field(
        description="the share of the discs drawn from this class, by number; a generator's "
        "shares are normalised to sum to 1"
    )
    material: str = Field("default", description="the discs' material, a name in materials")


class Deposition(Strict):
    """A loose, non-overlapping polydisperse packing in a box, to be settled by a stage."""

    generator: Literal["deposition"] = Field(description="this generator")
    box: Annotated[tuple[Finite, Finite, Finite, Finite], LENGTH] = Field(
        description="(x0, y0, x1, y1), filled in rows from y0 upwards"
    )
    sizes: list[SizeClass] = Field(min_length=1, description="the size classes, drawn at random")
    count: int = Field(
        gt=0, le=2_000_000, description="how many discs; the box must hold them in rows"
    )
    seed: int = Field(0, description="seed of the draw of sizes: one seed, one packing")


class Scatter(Strict):
    """A loose random packing in a box: discs placed at random without overlap, largest
    first (random sequential addition), to be compacted by ``preparation``."""

    generator: Literal["random"] = Field(description="this generator")
    box: Annotated[tuple[Finite, Finite, Finite, Finite], LENGTH] = Field(
        description="(x0, y0, x1, y1); no disc crosses its edges"
    )
    sizes: list[SizeClass] = Field(min_length=1, description="the size classes, drawn at random")
    count: int = Field(
        gt=0,
        le=200_000,
        description="how many discs; a disc that finds no free place in 2000 tries is an error",
    )
    seed: int = Field(0, description="seed of the draws of sizes and places: one seed, one packing")


class Slope(Strict):
    """A packing in a trapezoid: base [x0, x1] at y0, crest at height h, face angle."""

    generator: Literal["slope"] = Field(description="this generator")
    x0: Annotated[Finite, LENGTH] = Field(description="left end of the base")
    x1: Annotated[Finite, LENGTH] = Field(description="right end of the base, the toe of the face")
    y0: Annotated[Finite, LENGTH] = Field(0.0, description="height of the base")
    height: Annotated[Positive, LENGTH] = Field(description="height of the crest over the base")
    angle_deg: Annotated[float, Field(gt=5, lt=90), DEGREE] = Field(
        60.0, description="the face's angle from the horizontal"
    )
    sizes: list[SizeClass] = Field(min_length=1, description="the size classes, drawn at random")
    seed: int = Field(0, description="seed of the draw of sizes: one seed, one packing")
    packing: Literal["rows", "drop"] = Field(
        "rows",
        description="rows = loose rows resting on the largest discs below, to be settled by "
        "a stage (discs fall up to d_max - d_min); drop = each disc dropped and rolled into "
        "a pocket of the ones before (a dense packing at rest, nothing falls)",
    )


class Chain(Strict):
    """n elements in a straight row along +x, spacing = 2r - overlap."""

    generator: Literal["chain"] = Field(description="this generator")
    n: int = Field(ge=1, le=100_000, description="how many discs")
    radius: Annotated[Positive, LENGTH] = Field(description="every disc's radius")
    start: Annotated[Vec2, LENGTH] = Field((0.0, 0.0), description="centre of the first disc")
    overlap: Annotated[NonNeg, LENGTH] = Field(
        0.0, description="overlap of neighbours at the start, below 2 radius"
    )
    material: str = Field("default", description="the discs' material, a name in materials")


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


Generator = Annotated[Deposition | Scatter | Slope | Chain, Field(discriminator="generator")]


def _elements_kind(v: Any) -> str:
    if isinstance(v, FromFile) or (isinstance(v, dict) and "from" in v):
        return "file"
    return "generator" if isinstance(v, dict | Deposition | Scatter | Slope | Chain) else "list"


Elements = Annotated[
    Annotated[list[Element], Tag("list")]
    | Annotated[Generator, Tag("generator")]
    | Annotated[FromFile, Tag("file")],
    Discriminator(_elements_kind),
]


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


class Case(Strict):
    """A case: one document (JSON, YAML or TOML) that describes a run: the elements, the
    walls and the contact constants, the stages, what to write and when to stop."""

    schema_version: Literal["1"] = Field(
        SCHEMA_VERSION, description="the version of the case format"
    )
    name: str = Field("case", description="the case's name, in the summary and the result file")
    units: Literal["cgs", "si"] = Field(
        "cgs",
        description="the units the document is written in: cgs (cm, g, s, dyn) or si (m, kg, "
        "s, N); forces, torques and energies per unit depth; si values are converted to CGS "
        "when the case is loaded, and the units given here are the CGS ones",
    )
    dt: Annotated[Positive, TIME] | Literal["auto"] = Field(
        description='the time step, or "auto" for dt_safety x critical_dt (cem check-dt '
        "prints both)"
    )
    preset: Literal["fast", "accurate"] | None = Field(
        None,
        description="fast: dt_safety 1.0 (every measured reference error under 5 %); "
        "accurate: dt_safety 0.05 (under 0.1 %); both exact integration. Explicit dt_safety "
        "or integration fields win over the preset (benchmarks/RESULTS.md, tradeoff)",
    )
    dt_safety: Annotated[float, Field(gt=0, le=1), DIMENSIONLESS] = Field(
        0.2,
        description="dt auto is dt_safety x critical_dt; 0.2 keeps every measured "
        "reference error under 1 % (benchmarks/RESULTS.md, tradeoff)",
    )
    duration: Annotated[Positive, TIME] = Field(
        description="the run's length in simulated time; the stages end with it"
    )
    allow_unstable: bool = Field(
        False,
        description="run even with dt above critical_dt; the file and the summary then carry "
        "a warning, and the other guards stay on (docs/AMBIGUITIES.md C14)",
    )
    integration: Literal["exact", "sampled"] = Field(
        "exact",
        description="how the spread forces are integrated over the contact region: exact "
        "(closed form, split at the caps' roots and the region's edges) or sampled "
        "(integration_points points)",
    )
    integration_points: int = Field(
        16, ge=1, le=100_000, description="points of sampled integration"
    )
    law: Literal["paper", "energy-consistent"] = Field(
        "paper",
        description="the contact law: paper (eqs. 2-10 as printed) or energy-consistent (not "
        "the paper's: forces and torques are derivatives of the elastic energy, which is then "
        "conserved to O(dt²); docs/MODEL.md, section 5)",
    )
    region_policy: Literal["history", "frozen-initial"] = Field(
        "history",
        description="where tension may be held: history (Types 1 and 2: all of region III, "
        "which grows as a compressed contact widens) or frozen-initial (Type 3: only in "
        "III ∩ C₀, C₀ recorded by a stage's freeze_bonds)",
    )
    rotation_anchor: RotationAnchor | None = Field(
        None,
        description="not the paper's (docs/AMBIGUITIES.md C16): null = the paper's "
        "theta_i = (alpha_i - alpha_i0) - (phi - phi0) as printed; a RotationAnchor re-anchors a "
        "pair record when the turn of its line of centres against both discs passes the "
        "bound, keeping delta, the shear stretch u_s, the bending and region III, so that "
        "u_n no longer loses r'(1 - cos theta) of overlap; element-wall rows are unchanged",
    )
    damping_refit: bool = Field(
        False,
        description="not the paper's (docs/AMBIGUITIES.md C18): false (default) = eta of eq. (5) "
        "from b(t - dt); true: a contact whose normal dashpot over the region it found passes "
        "eta_n b dt / m > 4 (twice a lone dashpot's explicit limit) is evaluated again with "
        "eta from that region's width",
    )
    gravity: Annotated[Vec2, ACCELERATION] = Field(
        (0.0, 0.0), description="gravitational acceleration (gx, gy); a stage may change it"
    )
    materials: dict[str, Material] = Field(
        default_factory=lambda: {"default": Material()},
        description="the materials by name; elements and size classes name theirs",
    )
    elements: Elements = Field(
        description="the discs: a list of elements, a generator that lays them "
        '(deposition, random, slope or chain), or {"from": FILE} for those of a frame of '
        "a result file (a prepared specimen)"
    )
    walls: list[Wall] = Field(default_factory=list, description="rigid walls: lines or segments")
    contacts: Contacts = Field(description="the contact constants")
    loads: list[Load] = Field(
        default_factory=list, description="external forces and torques on elements"
    )
    constraints: list[Constraint] = Field(
        default_factory=list, description="velocity components of elements that are held"
    )
    preparation: Compaction | None = Field(
        None, description="compact the elements into a dense packing before the stages"
    )
    stages: list[Stage] = Field(
        default_factory=list,
        description="the stages, run in order; none = one stage, main, for the whole duration",
    )
    stop: Stop | None = Field(
        None, description="a rule that ends the whole run early, checked in every stage"
    )
    ph: PHProbe | None = Field(
        None,
        description="the load-height probe: the load P on a wall against its height H over "
        "another (Fig. 8); load_drop needs it",
    )
    output: Output = Field(default_factory=Output, description="what the run writes")
    guards: Guards = Field(default_factory=Guards, description="limits that stop a run")
    threads: int = Field(
        1,
        ge=1,
        le=256,
        description="numba threads of the run (at most NUMBA_NUM_THREADS); the results do "
        "not depend on it",
    )
    seed: int = Field(
        0,
        description="recorded in the run's provenance; a generator draws from its own "
        "elements.seed",
    )

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("preset") in PRESETS:
            data = {**PRESETS[data["preset"]], **data}
        return data

    @field_validator("elements")
    @classmethod
    def _not_empty(
        cls, v: list[Element] | Generator | FromFile
    ) -> list[Element] | Generator | FromFile:
        if isinstance(v, list) and not v:
            raise ValueError("the scene is empty: give at least one element")
        return v

    @model_validator(mode="after")
    def _references(self) -> Case:
        """Names that must exist and stop rules that must be able to fire. Each message
        starts with the field's path (``stages[2].walls.top: ...``), which the loader
        reports as the field."""
        for k, mp in enumerate(self.contacts.pairs):
            for m in mp.materials:
                if m not in self.materials:
                    raise ValueError(f"contacts.pairs[{k}].materials: unknown material {m!r}")
        names = [w.name for w in self.walls]
        if len(set(names)) != len(names):
            raise ValueError("walls: wall names must be unique")
        known = set(names)
        for k, st in enumerate(self.stages):
            for w in st.walls:
                if w not in known:
                    raise ValueError(f"stages[{k}].walls.{w}: no wall is named {w!r}")
        if self.ph is not None:
            for part in ("wall", "base"):
                if getattr(self.ph, part) not in known:
                    raise ValueError(f"ph.{part}: no wall is named {getattr(self.ph, part)!r}")
        for w in self.contacts.walls:
            if w not in known:
                raise ValueError(f"contacts.walls.{w}: no wall is named {w!r}")
        if self.walls and self.contacts.element_wall is None and set(self.contacts.walls) != known:
            raise ValueError("contacts.element_wall: walls are present: give its constants")
        if self.preparation is not None:
            box = self.preparation.box
            if len(set(box)) != 4 or not set(box) <= known:
                raise ValueError(
                    f"preparation.box: needs four distinct walls of {sorted(known)}, got {box}"
                )
        for k, st in enumerate(self.stages):
            self._check_stop(st.stop, f"stages[{k}].stop", [st])
        self._check_stop(self.stop, "stop", self.stages)
        return self

    def _check_stop(self, stop: Stop | None, where: str, stages: list[Stage]) -> None:
        """A stop rule that can never fire is an error before the run."""
        if stop is None:
            return
        if stop.wall_travel is not None:
            name = stop.wall_travel[0]
            wall = next((w for w in self.walls if w.name == name), None)
            if wall is None:
                raise ValueError(f"{where}.wall_travel: no wall is named {name!r}")
            moves = any(v != 0.0 for v in wall.velocity) or any(
                ch.velocity is not None and any(v != 0.0 for v in ch.velocity)
                for st in stages
                for n, ch in st.walls.items()
                if n == name
            )
            if not moves:
                raise ValueError(
                    f"{where}.wall_travel: wall {name!r} never moves there (give it a "
                    "velocity), so the rule can never fire"
                )
        if stop.load_drop is not None and self.ph is None:
            raise ValueError(
                f"{where}.load_drop: needs a ph probe (the load P), so it can never fire"
            )
        if stop.area_fraction is not None and self.preparation is None:
            raise ValueError(f"{where}.area_fraction: needs a preparation box")
