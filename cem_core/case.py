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
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ContactConstants(Strict):
    """Constants of one pair class (docs/MODEL.md"""

    kn: Annotated[Positive, STIFFNESS] = Field(
        description="normal spring constant per unit area [dyn/cm^3]"
    )
    ks: Annotated[NonNeg, STIFFNESS] = Field(
        description="shear spring constant per unit area [dyn/cm^3]"
    )
    zeta_n: Annotated[NonNeg, DIMENSIONLESS] = Field(
        1.0, description="normal damping level, eq. (5) [-]"
    )
    zeta_s: Annotated[NonNeg, DIMENSIONLESS] = Field(
        1.0, description="shear damping level, eq. (5) [-]"
    )
    mu: Annotated[NonNeg, DIMENSIONLESS] = Field(
        0.0, description="friction coefficient, eq. (6) [-]"
    )
    cohesion: Annotated[NonNeg, STRESS] = Field(
        0.0, description="cohesion c, tensile limit [dyn/cm^2]"
    )


class MaterialPair(ContactConstants):
    materials: tuple[str, str]


class Contacts(Strict):
    element_element: ContactConstants
    element_wall: ContactConstants | None = None
    pairs: list[MaterialPair] = Field(default_factory=list, description="per material pair")
    walls: dict[str, ContactConstants] = Field(default_factory=dict, description="per wall")


class Material(Strict):
    density: Annotated[Positive, DENSITY] = Field(2.5, description="rho [g/cm^3]")


class Element(Strict):
    x: Annotated[Finite, LENGTH]
    y: Annotated[Finite, LENGTH]
    r: Annotated[Positive, LENGTH] = Field(description="radius [cm]")
    material: str = "default"
    vx: Annotated[Finite, VELOCITY] = 0.0
    vy: Annotated[Finite, VELOCITY] = 0.0
    omega: Annotated[Finite, ANGULAR_VELOCITY] = Field(0.0, description="angular velocity [rad/s]")
    alpha: Annotated[Finite, ANGLE] = Field(0.0, description="rotation angle [rad]")


class SizeClass(Strict):
    diameter: Annotated[Positive, LENGTH] = Field(description="[cm]")
    fraction: Annotated[Positive, DIMENSIONLESS] = Field(description="number fraction (normalised)")
    material: str = "default"


class Deposition(Strict):
    """A loose, non-overlapping polydisperse packing in a box, to be settled by a stage."""

    generator: Literal["deposition"]
    box: Annotated[tuple[Finite, Finite, Finite, Finite], LENGTH] = Field(
        description="x0, y0, x1, y1 [cm]"
    )
    sizes: list[SizeClass] = Field(min_length=1)
    count: int = Field(gt=0, le=2_000_000)
    seed: int = 0


class Scatter(Strict):
    """A loose random packing in a box: discs placed at random without overlap, largest
    first (random sequential addition), to be compacted by ``preparation``."""

    generator: Literal["random"]
    box: Annotated[tuple[Finite, Finite, Finite, Finite], LENGTH] = Field(
        description="x0, y0, x1, y1 [cm]"
    )
    sizes: list[SizeClass] = Field(min_length=1)
    count: int = Field(gt=0, le=200_000)
    seed: int = 0


class Slope(Strict):
    """A loose packing in a trapezoid: base [x0, x1] at y0, crest at height h, face angle."""

    generator: Literal["slope"]
    x0: Annotated[Finite, LENGTH]
    x1: Annotated[Finite, LENGTH]
    y0: Annotated[Finite, LENGTH] = 0.0
    height: Annotated[Positive, LENGTH]
    angle_deg: Annotated[float, Field(gt=5, lt=90), DEGREE] = 60.0
    sizes: list[SizeClass] = Field(min_length=1)
    seed: int = 0


class Chain(Strict):
    """n elements in a straight row along +x, spacing = 2r - overlap."""

    generator: Literal["chain"]
    n: int = Field(ge=1, le=100_000)
    radius: Annotated[Positive, LENGTH]
    start: Annotated[Vec2, LENGTH] = (0.0, 0.0)
    overlap: Annotated[NonNeg, LENGTH] = Field(
        0.0, description="initial overlap of neighbours [cm]"
    )
    material: str = "default"


Generator = Annotated[Deposition | Scatter | Slope | Chain, Field(discriminator="generator")]


def _elements_kind(v: Any) -> str:
    return "generator" if isinstance(v, dict | Deposition | Scatter | Slope | Chain) else "list"


Elements = Annotated[
    Annotated[list[Element], Tag("list")] | Annotated[Generator, Tag("generator")],
    Discriminator(_elements_kind),
]


class Wall(Strict):
    """A line through ``point`` with unit ``normal`` toward the elements, or the segment from
    ``point`` to ``end`` (elements on its left when walking from point to end)."""

    name: str
    point: Annotated[Vec2, LENGTH]
    normal: Annotated[Vec2, DIMENSIONLESS] | None = None  # a direction
    end: Annotated[Vec2, LENGTH] | None = None
    velocity: Annotated[Vec2, VELOCITY] = (0.0, 0.0)
    active: bool = True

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
    element: int = Field(ge=0)
    force: Annotated[Vec2, FORCE] = Field((0.0, 0.0), description="[dyn]")
    torque: Annotated[Finite, TORQUE] = Field(0.0, description="[dyn cm]")
    start: Annotated[NonNeg, TIME] = Field(0.0, description="[s]")
    ramp: Annotated[NonNeg, TIME] = Field(0.0, description="linear ramp time [s]; 0 = sudden")


class Constraint(Strict):
    elements: list[int] = Field(min_length=1)
    fix: list[Literal["x", "y", "rotation"]] = Field(min_length=1)
    velocity: (
        tuple[
            Annotated[Finite, VELOCITY],
            Annotated[Finite, VELOCITY],
            Annotated[Finite, ANGULAR_VELOCITY],
        ]
        | None
    ) = Field(
        None, description="prescribed (vx [cm/s], vy [cm/s], omega [rad/s]) on fixed components"
    )


class WallChange(Strict):
    velocity: Annotated[Vec2, VELOCITY] | None = None
    active: bool | None = None
    touch: bool = Field(
        False, description="move the wall along its normal onto the nearest element"
    )


class Stop(Strict):
    wall_travel: tuple[str, Annotated[Positive, LENGTH]] | None = Field(
        None, description="(wall, distance [cm])"
    )
    load_drop: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] | None = Field(
        None, description="stop when P falls below this fraction of its peak"
    )
    load_drop_after: Annotated[NonNeg, LENGTH] = Field(
        0.0, description="load_drop applies once the P-H wall has travelled this far [cm]"
    )
    kinetic_below: Annotated[Positive, ENERGY] | None = Field(
        None, description="stop when E_kin < this [erg]"
    )
    kinetic_ratio: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] | None = Field(
        None,
        description="stop when the kinetic energy (translation and rotation) falls below "
        "this fraction of the elastic energy held by the contacts [-] (at rest)",
    )
    area_fraction: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] | None = Field(
        None,
        description="stop when the elements' area fills this fraction of the box of "
        "preparation.box [-] (needs a preparation)",
    )


class Stage(Strict):
    name: str
    duration: Annotated[Positive, TIME] | None = Field(
        None, description="[s]; None = until the case ends"
    )
    gravity: Annotated[Vec2, ACCELERATION] | None = None
    walls: dict[str, WallChange] = Field(default_factory=dict)
    cohesion: bool = Field(True, description="false = c is 0 during this stage")
    contacts: Contacts | None = Field(None, description="constants during this stage only")
    freeze_bonds: bool = Field(False, description="record C0 at the start (Type 3)")
    bond: bool = Field(
        False,
        description="the bonding instant: at the start every contact record starts afresh "
        "from the present geometry (region = today's compressive width, no stored shear), "
        "so bonds form at the overlaps of now",
    )
    lock_rotation: bool = Field(False, description="hold every element's rotation fixed")
    stop: Stop | None = None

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

    method: Literal["isotropic-compaction"] = "isotropic-compaction"
    box: tuple[str, str, str, str] = Field(
        ("left", "right", "base", "top"),
        description="names of the walls (left, right, base, top) of an axis-aligned box "
        "around the elements; the base stays put",
    )
    area_fraction: Annotated[float, Field(gt=0.5, le=0.9), DIMENSIONLESS] = Field(
        0.84, description="target fraction of the box filled by the elements [-]"
    )
    strain_rate: Annotated[Positive, RATE] = Field(
        1.0, description="rate at which the box's width and height shrink [1/s]"
    )
    rest: Annotated[float, Field(gt=0, lt=1), DIMENSIONLESS] = Field(
        1e-4, description="at rest when kinetic < rest x elastic energy [-]"
    )
    settle: bool = Field(
        True,
        description="come to rest under the case's gravity (walls still, no cohesion or "
        "friction), so the bonds form at the overlaps of the self-weight; false = at rest "
        "without gravity",
    )
    duration: Annotated[Positive, TIME] = Field(
        1.0,
        description="the most time compaction, and then rest, may each take [s]; a target "
        "not reached by then fails the run",
    )


PEAK_DROP = 0.95
"""A P-H peak counts as reached once P has fallen to this fraction of it [-]; a peak at the
last samples, with P still at its maximum, is "not reached"."""


class PHProbe(Strict):
    """The load P on ``wall`` against its height H over ``base`` (Fig. 8), and its travel.
    Sampled from the first of the case's stages that moves the wall (or from the start, if
    the case gives it a velocity); travel is measured from where it was then."""

    wall: str = Field(description="the loading wall")
    base: str = Field(description="the wall H is measured from")


class Output(Strict):
    every: int = Field(100, ge=1, description="steps between samples")
    frames: bool = True
    energy: bool = True
    contacts: bool = True
    events: bool = True


class Guards(Strict):
    theta_max: Annotated[float, Field(gt=0, lt=math.pi / 2), ANGLE] = 1.45
    energy_growth: Annotated[Positive, DIMENSIONLESS] = Field(
        10.0, description="blow-up when the kinetic energy exceeds this x all energy put in"
    )
    check_every: int = Field(1000, ge=1, description="steps between stability checks")
    impact_speed: Annotated[Positive, VELOCITY] | None = Field(
        None, description="[cm/s] for critical_dt"
    )


class RotationAnchor(Strict):
    bound: Annotated[float, Field(gt=0, lt=math.pi / 2), ANGLE] = Field(
        0.01,
        description="[rad] the part of theta common to a pair's two discs (the r-weighted "
        "mean) beyond which the record is re-anchored (default 0.01); each re-anchor gives "
        "u_n back about (r_i + r_j) bound^2 / 2 [cm] of overlap at once",
    )
    roll: Annotated[float, Field(gt=0, lt=math.pi / 2), ANGLE] | None = Field(
        None,
        description="[rad] not the paper's (docs/AMBIGUITIES.md C17): null (default) = off; "
        "a bound on |theta_j - theta_i| beyond which a pair whose discs have rolled on each "
        "other restarts its labels at the material points now on the line of centres, each "
        "spring keeping its stretch, region III and C0 moving with their labels",
    )


class Case(Strict):
    schema_version: Literal["1"] = SCHEMA_VERSION
    name: str = "case"
    units: Literal["cgs", "si"] = "cgs"
    dt: Annotated[Positive, TIME] | Literal["auto"] = Field(description="time step [s], or 'auto'")
    preset: Literal["fast", "accurate"] | None = Field(
        None,
        description="fast: dt_safety 1.0 (every measured reference error under 5 %); "
        "accurate: dt_safety 0.05 (under 0.1 %); both exact integration. Explicit dt_safety "
        "or integration fields win over the preset (benchmarks/RESULTS.md, tradeoff)",
    )
    dt_safety: Annotated[float, Field(gt=0, le=1), DIMENSIONLESS] = Field(
        0.2,
        description="dt: auto = dt_safety x critical_dt; 0.2 keeps every measured "
        "reference error under 1 % (benchmarks/RESULTS.md, tradeoff)",
    )
    duration: Annotated[Positive, TIME] = Field(description="run length [s]")
    allow_unstable: bool = False
    integration: Literal["exact", "sampled"] = "exact"
    integration_points: int = Field(16, ge=1, le=100_000)
    law: Literal["paper", "energy-consistent"] = "paper"
    region_policy: Literal["history", "frozen-initial"] = "history"
    rotation_anchor: RotationAnchor | None = Field(
        None,
        description="not the paper's (docs/AMBIGUITIES.md C16): null (default) = the paper's "
        "theta_i = (alpha_i - alpha_i0) - (phi - phi0) as printed; {bound [rad]} re-anchors a "
        "pair record when the turn of its line of centres against both discs passes the "
        "bound, keeping delta, the shear stretch u_s, the bending and region III, so that "
        "u_n no longer loses r'(1 - cos theta) of overlap; element-wall rows are unchanged",
    )
    damping_refit: bool = Field(
        False,
        description="not the paper's (docs/AMBIGUITIES.md C18): false (default) = eta of eq. (5) "
        "from b(t - dt); true: a contact region that more than doubles in a step is "
        "evaluated again with eta from its own width",
    )
    gravity: Annotated[Vec2, ACCELERATION] = (0.0, 0.0)
    materials: dict[str, Material] = Field(default_factory=lambda: {"default": Material()})
    elements: Elements
    walls: list[Wall] = Field(default_factory=list)
    contacts: Contacts
    loads: list[Load] = Field(default_factory=list)
    constraints: list[Constraint] = Field(default_factory=list)
    preparation: Compaction | None = Field(
        None, description="compact the elements into a dense packing before the stages"
    )
    stages: list[Stage] = Field(default_factory=list)
    stop: Stop | None = None
    ph: PHProbe | None = None
    output: Output = Field(default_factory=Output)
    guards: Guards = Field(default_factory=Guards)
    threads: int = Field(1, ge=1, le=256)
    seed: int = 0

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("preset") in PRESETS:
            data = {**PRESETS[data["preset"]], **data}
        return data

    @field_validator("elements")
    @classmethod
    def _not_empty(cls, v: list[Element] | Generator) -> list[Element] | Generator:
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
