"""The case: one JSON document that describes a run (pydantic v2, unknown fields forbidden).

Units are CGS (cm, g, s, dyn) unless ``units`` is ``"si"``, in which case every dimensional
value is converted to CGS on load (:mod:`cem_core.units`). Forces are per unit depth.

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
    """Constants of one pair class (CEM_MODEL.md §1.7)."""

    kn: Positive = Field(description="normal spring constant per unit area [dyn/cm^3]")
    ks: NonNeg = Field(description="shear spring constant per unit area [dyn/cm^3]")
    zeta_n: NonNeg = Field(1.0, description="normal damping level, eq. (5) [-]")
    zeta_s: NonNeg = Field(1.0, description="shear damping level, eq. (5) [-]")
    mu: NonNeg = Field(0.0, description="friction coefficient, eq. (6) [-]")
    cohesion: NonNeg = Field(0.0, description="cohesion c, tensile limit [dyn/cm^2]")


class MaterialPair(ContactConstants):
    materials: tuple[str, str]


class Contacts(Strict):
    element_element: ContactConstants
    element_wall: ContactConstants | None = None
    pairs: list[MaterialPair] = Field(default_factory=list, description="per material pair")
    walls: dict[str, ContactConstants] = Field(default_factory=dict, description="per wall")


class Material(Strict):
    density: Positive = Field(2.5, description="rho [g/cm^3]")


class Element(Strict):
    x: Finite
    y: Finite
    r: Positive = Field(description="radius [cm]")
    material: str = "default"
    vx: Finite = 0.0
    vy: Finite = 0.0
    omega: Finite = Field(0.0, description="angular velocity [rad/s]")
    alpha: Finite = Field(0.0, description="rotation angle [rad]")


class SizeClass(Strict):
    diameter: Positive = Field(description="[cm]")
    fraction: Positive = Field(description="number fraction (normalised)")
    material: str = "default"


class Deposition(Strict):
    """A loose, non-overlapping polydisperse packing in a box, to be settled by a stage."""

    generator: Literal["deposition"]
    box: tuple[Finite, Finite, Finite, Finite] = Field(description="x0, y0, x1, y1 [cm]")
    sizes: list[SizeClass] = Field(min_length=1)
    count: int = Field(gt=0, le=2_000_000)
    seed: int = 0


class Slope(Strict):
    """A loose packing in a trapezoid: base [x0, x1] at y0, crest at height h, face angle."""

    generator: Literal["slope"]
    x0: Finite
    x1: Finite
    y0: Finite = 0.0
    height: Positive
    angle_deg: Annotated[float, Field(gt=5, lt=90)] = 60.0
    sizes: list[SizeClass] = Field(min_length=1)
    seed: int = 0


class Chain(Strict):
    """n elements in a straight row along +x, spacing = 2r - overlap."""

    generator: Literal["chain"]
    n: int = Field(ge=1, le=100_000)
    radius: Positive
    start: Vec2 = (0.0, 0.0)
    overlap: NonNeg = Field(0.0, description="initial overlap of neighbours [cm]")
    material: str = "default"


Generator = Annotated[Deposition | Slope | Chain, Field(discriminator="generator")]


def _elements_kind(v: Any) -> str:
    return "generator" if isinstance(v, dict | Deposition | Slope | Chain) else "list"


Elements = Annotated[
    Annotated[list[Element], Tag("list")] | Annotated[Generator, Tag("generator")],
    Discriminator(_elements_kind),
]


class Wall(Strict):
    """A line through ``point`` with unit ``normal`` toward the elements, or the segment from
    ``point`` to ``end`` (elements on its left when walking from point to end)."""

    name: str
    point: Vec2
    normal: Vec2 | None = None
    end: Vec2 | None = None
    velocity: Vec2 = (0.0, 0.0)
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
    force: Vec2 = Field((0.0, 0.0), description="[dyn]")
    torque: Finite = Field(0.0, description="[dyn cm]")
    start: NonNeg = Field(0.0, description="[s]")
    ramp: NonNeg = Field(0.0, description="linear ramp time [s]; 0 = sudden")


class Constraint(Strict):
    elements: list[int] = Field(min_length=1)
    fix: list[Literal["x", "y", "rotation"]] = Field(min_length=1)
    velocity: tuple[Finite, Finite, Finite] | None = Field(
        None, description="prescribed (vx [cm/s], vy [cm/s], omega [rad/s]) on fixed components"
    )


class WallChange(Strict):
    velocity: Vec2 | None = None
    active: bool | None = None
    touch: bool = Field(
        False, description="move the wall along its normal onto the nearest element"
    )


class Stop(Strict):
    wall_travel: tuple[str, Positive] | None = Field(None, description="(wall, distance [cm])")
    load_drop: Annotated[float, Field(gt=0, lt=1)] | None = Field(
        None, description="stop when P falls below this fraction of its peak"
    )
    load_drop_after: NonNeg = Field(
        0.0, description="load_drop applies once the P-H wall has travelled this far [cm]"
    )
    kinetic_below: Positive | None = Field(None, description="stop when E_kin < this [erg]")


class Stage(Strict):
    name: str
    duration: Positive | None = Field(None, description="[s]; None = until the case ends")
    gravity: Vec2 | None = None
    walls: dict[str, WallChange] = Field(default_factory=dict)
    cohesion: bool = Field(True, description="false = c is 0 during this stage")
    contacts: Contacts | None = Field(None, description="constants during this stage only")
    freeze_bonds: bool = Field(False, description="record C0 at the start (Type 3)")
    lock_rotation: bool = Field(False, description="hold every element's rotation fixed")
    stop: Stop | None = None


class PHProbe(Strict):
    wall: str = Field(description="the loading wall")
    base: str = Field(description="the wall H is measured from")


class Output(Strict):
    every: int = Field(100, ge=1, description="steps between samples")
    frames: bool = True
    energy: bool = True
    contacts: bool = True
    events: bool = True


class Guards(Strict):
    theta_max: Annotated[float, Field(gt=0, lt=math.pi / 2)] = 1.45
    energy_growth: Positive = Field(
        10.0, description="blow-up when the kinetic energy exceeds this x all energy put in"
    )
    check_every: int = Field(1000, ge=1, description="steps between stability checks")
    impact_speed: Positive | None = Field(None, description="[cm/s] for critical_dt")


class RotationAnchor(Strict):
    bound: Annotated[float, Field(gt=0, lt=math.pi / 2)] = Field(
        0.01,
        description="[rad] the part of theta common to a pair's two discs (the r-weighted "
        "mean) beyond which the record is re-anchored (default 0.01); each re-anchor gives "
        "u_n back about (r_i + r_j) bound^2 / 2 [cm] of overlap at once",
    )


class Case(Strict):
    schema_version: Literal["1"] = SCHEMA_VERSION
    name: str = "case"
    units: Literal["cgs", "si"] = "cgs"
    dt: Positive | Literal["auto"] = Field(description="time step [s], or 'auto'")
    preset: Literal["fast", "accurate"] | None = Field(
        None,
        description="fast: dt_safety 1.0 (every measured reference error under 5 %); "
        "accurate: dt_safety 0.05 (under 0.1 %); both exact integration. Explicit dt_safety "
        "or integration fields win over the preset (benchmarks/RESULTS.md, tradeoff)",
    )
    dt_safety: Annotated[float, Field(gt=0, le=1)] = Field(
        0.2,
        description="dt: auto = dt_safety x critical_dt; 0.2 keeps every measured "
        "reference error under 1 % (benchmarks/RESULTS.md, tradeoff)",
    )
    duration: Positive = Field(description="run length [s]")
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
    gravity: Vec2 = (0.0, 0.0)
    materials: dict[str, Material] = Field(default_factory=lambda: {"default": Material()})
    elements: Elements
    walls: list[Wall] = Field(default_factory=list)
    contacts: Contacts
    loads: list[Load] = Field(default_factory=list)
    constraints: list[Constraint] = Field(default_factory=list)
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
        for k, mp in enumerate(self.contacts.pairs):
            for m in mp.materials:
                if m not in self.materials:
                    raise ValueError(f"contacts.pairs[{k}] names unknown material {m!r}")
        names = [w.name for w in self.walls]
        if len(set(names)) != len(names):
            raise ValueError("wall names must be unique")
        known = set(names)
        for st in self.stages:
            for w in st.walls:
                if w not in known:
                    raise ValueError(f"stage {st.name!r} changes unknown wall {w!r}")
        if self.ph is not None and not {self.ph.wall, self.ph.base} <= known:
            raise ValueError("ph probe names a wall that does not exist")
        for w in self.contacts.walls:
            if w not in known:
                raise ValueError(f"contacts.walls names unknown wall {w!r}")
        if self.walls and self.contacts.element_wall is None and set(self.contacts.walls) != known:
            raise ValueError("walls are present: give contacts.element_wall")
        return self
