"""Seeded generators of element sets: deposition boxes, random boxes, slopes and chains.

A generator lays discs without overlap: in rows from the bottom up (deposition, slope), to
be settled by a stage, dropped one by one into pockets (a slope's ``packing: drop``), or at
random (random), to be compacted by the case's preparation.
The same case and seed always give the same elements.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cem_core.case import Case, Chain, Deposition, Element, FromFile, Scatter, SizeClass, Slope
from cem_core.drop import drop
from cem_core.errors import CaseError
from cem_core.prepared import read_specimen


def _rows(
    x_left: Callable[[float], float],
    x_right: Callable[[float], float],
    y0: float,
    y_top: float,
    sizes: list[SizeClass],
    count: int | None,
    rng: np.random.Generator,
) -> list[Element]:
    """Discs laid in rows from the bottom up, each resting on the floor of its row band.

    A band is as tall as the largest diameter (plus a 1% gap), so the band above rests on the
    largest discs below: the settling that follows moves discs by at most a few hundredths of
    a diameter, and nothing falls far enough to spin up (A24: the paper's packing procedure
    is unknown).
    """
    d_max = max(s.diameter for s in sizes)
    gap = 0.01 * d_max
    out: list[Element] = []
    y = y0
    while y + d_max <= y_top and (count is None or len(out) < count):
        xl, xr = x_left(y + d_max), x_right(y + d_max)
        x = xl
        while count is None or len(out) < count:
            sc = _sizes(sizes, 1, rng)[0]
            r = 0.5 * sc.diameter
            if x + 2.0 * r > xr:
                break
            out.append(Element(x=x + r, y=y + r, r=r, material=sc.material))
            x += 2.0 * r + gap
        y += d_max + gap
    return out


def _sizes(sizes: list[SizeClass], n: int, rng: np.random.Generator) -> list[SizeClass]:
    frac = np.array([s.fraction for s in sizes], dtype=float)
    pick = rng.choice(len(sizes), size=n, p=frac / frac.sum())
    return [sizes[k] for k in pick]


def deposition(g: Deposition) -> list[Element]:
    """``count`` discs filling the box from the bottom up, in rows."""
    x0, y0, x1, y1 = g.box
    out = _rows(
        lambda _y: x0, lambda _y: x1, y0, y1, g.sizes, g.count, np.random.default_rng(g.seed)
    )
    if len(out) < g.count:
        raise CaseError(
            [
                {
                    "field": "elements.count",
                    "message": f"the box holds {len(out)} discs in rows; asked for {g.count}: "
                    "enlarge elements.box",
                }
            ]
        )
    return out


def scatter(g: Scatter) -> list[Element]:
    """``count`` discs at uniformly random places in the box, none overlapping another or
    the box's edges: random sequential addition, largest first (a loose packing, area
    fraction at most about 0.5, for a preparation to compact)."""
    x0, y0, x1, y1 = g.box
    rng = np.random.default_rng(g.seed)
    picked = sorted(_sizes(g.sizes, g.count, rng), key=lambda s: -s.diameter)
    radii = [0.5 * s.diameter for s in picked]
    materials = [s.material for s in picked]
    cell = 2.0 * radii[0]
    grid: dict[tuple[int, int], list[int]] = {}
    pos = np.zeros((g.count, 2))
    for k, r in enumerate(radii):
        if x1 - x0 < 2.0 * r or y1 - y0 < 2.0 * r:
            break
        for _ in range(2000):
            p = rng.uniform((x0 + r, y0 + r), (x1 - r, y1 - r))
            cx, cy = int((p[0] - x0) // cell), int((p[1] - y0) // cell)
            near = [
                q
                for ix in (cx - 1, cx, cx + 1)
                for iy in (cy - 1, cy, cy + 1)
                for q in grid.get((ix, iy), ())
            ]
            if all(np.hypot(*(pos[q] - p)) >= radii[q] + r for q in near):
                pos[k] = p
                grid.setdefault((cx, cy), []).append(k)
                break
        else:
            raise CaseError(
                [
                    {
                        "field": "elements.count",
                        "message": f"placed {k} of {g.count} discs at random in the box "
                        "without overlap (2000 tries for the next): enlarge elements.box",
                    }
                ]
            )
    return [
        Element(x=float(p[0]), y=float(p[1]), r=float(r), material=m)
        for p, r, m in zip(pos, radii, materials, strict=True)
    ]


def slope(g: Slope) -> list[Element]:
    """Discs inside the trapezoid: base [x0, x1] at y0, right face rising at angle_deg, in
    rows or dropped (cem_core.drop)."""
    cot = 1.0 / math.tan(math.radians(g.angle_deg))
    rng = np.random.default_rng(g.seed)
    if g.packing == "drop":
        out = drop(g.x0, lambda y: g.x1 - (y - g.y0) * cot, g.y0, g.y0 + g.height, g.sizes, rng)
    else:
        out = _rows(
            lambda _y: g.x0, lambda y: g.x1 - (y - g.y0) * cot, g.y0, g.y0 + g.height,
            g.sizes, None, rng,
        )  # fmt: skip
    if not out:
        raise CaseError([{"field": "elements", "message": "the slope holds no element"}])
    return out


def chain(g: Chain) -> list[Element]:
    """A straight row of n equal discs along +x."""
    step = 2.0 * g.radius - g.overlap
    if step <= 0.0:
        raise CaseError([{"field": "elements.overlap", "message": "must be below 2 r"}])
    x0, y0 = g.start
    return [Element(x=x0 + k * step, y=y0, r=g.radius, material=g.material) for k in range(g.n)]


def element_count(case: Case) -> int:
    """How many elements a case has, without generating them (a slope: an upper bound from
    its area and the smallest diameter)."""
    g = case.elements
    if isinstance(g, list):
        return len(g)
    if isinstance(g, FromFile):
        return len(read_specimen(g).radius)
    if isinstance(g, Deposition | Scatter):
        return g.count
    if isinstance(g, Chain):
        return g.n
    d_min = min(s.diameter for s in g.sizes)
    cot = 1.0 / math.tan(math.radians(g.angle_deg))
    area = (g.x1 - g.x0) * g.height - 0.5 * g.height**2 * cot
    return max(1, math.ceil(max(area, 0.0) / d_min**2))


def size_classes(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """(radius [cm], species) of every distinct element kind, without generating elements."""
    materials = list(case.materials)
    g = case.elements
    if isinstance(g, list):
        kinds = sorted({(e.r, e.material) for e in g})
    elif isinstance(g, FromFile):
        spec = read_specimen(g)
        kinds = sorted(set(zip(spec.radius.tolist(), spec.material, strict=True)))
    elif isinstance(g, Chain):
        kinds = [(g.radius, g.material)]
    else:
        kinds = sorted({(0.5 * s.diameter, s.material) for s in g.sizes})
    for _, m in kinds:
        if m not in case.materials:
            raise CaseError([{"field": "elements", "message": f"unknown material {m!r}"}])
    radius = np.array([r for r, _ in kinds], dtype=float)
    species = np.array([materials.index(m) for _, m in kinds], dtype=np.int64)
    return radius, species


def expand(
    elements: list[Element] | Deposition | Scatter | Slope | Chain | FromFile,
) -> list[Element]:
    """The explicit element list of a case."""
    if isinstance(elements, list):
        return elements
    if isinstance(elements, FromFile):
        return read_specimen(elements).elements()
    make = {"deposition": deposition, "random": scatter, "slope": slope, "chain": chain}
    return make[elements.generator](elements)
