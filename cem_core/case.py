"""The case: one JSON document that describes a run (pydantic v2, unknown fields forbidden).

Units are CGS (cm, g, s, dyn) unless ``units`` is ``"si"``, in which case every dimensional
value is converted to CGS on load. Forces are per unit depth. Every float field declares its
unit in its annotation, ``Annotated[Positive, LENGTH]``; the rule is in :mod:`cem_core.units`.

A scene declares only what it needs. Walls, gravity, loads, constraints, probes and stages
are optional, and whatever is absent costs nothing at run time.

This module is the root, :class:`Case`, with the checks that span its parts; the parts are
in :mod:`cem_core.case_parts`, and every name of theirs is imported from here.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from cem_core.case_parts.boundary import Constraint, Load, Wall
from cem_core.case_parts.contacts import ContactConstants, Contacts, MaterialPair, RotationAnchor
from cem_core.case_parts.elements import Element, Elements, FromFile, Material
from cem_core.case_parts.fields import Finite, NonNeg, Positive, Strict, Vec2
from cem_core.case_parts.generators import Chain, Deposition, Generator, Scatter, SizeClass, Slope
from cem_core.case_parts.output import Guards, Output, PHProbe
from cem_core.case_parts.stages import Compaction, Stage, Stop, WallChange
from cem_core.units import ACCELERATION, DIMENSIONLESS, TIME

__all__ = [
    "PRESETS",
    "SCHEMA_VERSION",
    "Case",
    "Chain",
    "Compaction",
    "Constraint",
    "ContactConstants",
    "Contacts",
    "Deposition",
    "Element",
    "Elements",
    "Finite",
    "FromFile",
    "Generator",
    "Guards",
    "Load",
    "Material",
    "MaterialPair",
    "NonNeg",
    "Output",
    "PHProbe",
    "Positive",
    "RotationAnchor",
    "Scatter",
    "SizeClass",
    "Slope",
    "Stage",
    "Stop",
    "Strict",
    "Vec2",
    "Wall",
    "WallChange",
]

SCHEMA_VERSION = "1"

# The two ends of the measured speed-accuracy trade (benchmarks/tradeoff.py): sampled
# integration never kept every reference error under 1 %, so both presets integrate exactly.
PRESETS: dict[str, dict[str, object]] = {
    "fast": {"dt_safety": 1.0, "integration": "exact"},
    "accurate": {"dt_safety": 0.05, "integration": "exact"},
}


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
            self._check_stop(st.stop, f"stages[{k}].stop", [st], self.stages[: k + 1])
        self._check_stop(self.stop, "stop", self.stages, self.stages)
        return self

    def _loading_by(self, stages: list[Stage]) -> bool:
        """Whether loading (the P-H samples, cem_core.recorder.Recorder.loading) has started
        by the end of ``stages``: the ph wall moves from the start, or one of them moves it."""
        assert self.ph is not None
        wall = next(w for w in self.walls if w.name == self.ph.wall)
        changes = [st.walls.get(self.ph.wall) for st in stages]
        return any(v != 0.0 for v in wall.velocity) or any(
            ch is not None and (ch.touch or ch.velocity is not None) for ch in changes
        )

    def _check_stop(
        self, stop: Stop | None, where: str, stages: list[Stage], by_then: list[Stage]
    ) -> None:
        """A stop rule that can never fire is an error before the run: ``stages`` are those
        it is checked in, ``by_then`` those run by the last of them."""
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
        if stop.load_drop is not None and not self._loading_by(by_then):
            raise ValueError(
                f"{where}.load_drop: P is sampled from the first stage that moves the ph "
                f"wall {self.ph.wall!r} (touch or velocity), and none does by then, so it "
                "can never fire"
            )
        if stop.area_fraction is not None and self.preparation is None:
            raise ValueError(f"{where}.area_fraction: needs a preparation box")
