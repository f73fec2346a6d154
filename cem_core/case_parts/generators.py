"""The generators that lay the discs of a case, by rule instead of one by one: rows in a
box, a random packing, a slope, a chain (the laying itself is :mod:`cem_core.generators`)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from cem_core.case_parts.fields import Finite, NonNeg, Positive, Strict, Vec2
from cem_core.units import DEGREE, DIMENSIONLESS, LENGTH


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


Generator = Annotated[Deposition | Scatter | Slope | Chain, Field(discriminator="generator")]
