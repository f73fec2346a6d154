"""The dropped slope packing (cem_core/drop.py): inside the trapezoid, no overlap, every disc
resting on the base or in a pocket of two supports, one seed one packing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.case import Slope
from cem_core.drop import GAP
from cem_core.generators import slope

SIZES = [{"diameter": d, "fraction": 0.25} for d in (0.75, 0.96, 1.17, 1.39)]


def _packing(seed: int = 3, angle: float = 60.0) -> tuple[np.ndarray, np.ndarray, Slope]:
    g = Slope.model_validate(
        {
            "generator": "slope", "x0": 0.0, "x1": 16.0, "height": 8.0, "angle_deg": angle,
            "seed": seed, "packing": "drop", "sizes": SIZES,
        }
    )  # fmt: skip
    els = slope(g)
    return np.array([[e.x, e.y] for e in els]), np.array([e.r for e in els]), g


@pytest.mark.parametrize("seed", [1, 3])
def test_inside_without_overlap_and_dense(seed: int) -> None:
    x, r, g = _packing(seed)
    cot = 1.0 / math.tan(math.radians(g.angle_deg))
    assert np.all(x[:, 0] - r >= g.x0 - 1e-9) and np.all(x[:, 1] - r >= g.y0 - 1e-9)
    assert np.all(x[:, 1] + r <= g.y0 + g.height + 1e-9)
    assert np.all(x[:, 0] + r <= g.x1 - (x[:, 1] - g.y0) * cot + 1e-9)
    gap = np.hypot(*(x[:, None] - x[None]).transpose(2, 0, 1)) - (r[:, None] + r[None])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= GAP * 1.39 * (1.0 - 1e-6)  # apart by the gap, never overlapping
    area = (g.x1 - g.x0) * g.height - 0.5 * g.height**2 * cot
    assert math.pi * np.sum(r**2) / area > 0.68  # dense: the rows give 0.52-0.53 here


def _holds(normals: list[np.ndarray]) -> bool:
    """Whether contact normals (unit, toward the disc) can carry its weight without friction:
    up = a n1 + b n2 with a, b >= 0 for some pair, or one of them points straight up."""
    up = np.array([0.0, 1.0])
    for k, n1 in enumerate(normals):
        if n1 @ up > 1.0 - 1e-9:
            return True
        for n2 in normals[k + 1 :]:
            m = np.column_stack([n1, n2])
            if abs(np.linalg.det(m)) > 1e-12 and np.all(np.linalg.solve(m, up) >= -1e-9):
                return True
    return False


def test_every_disc_rests_in_a_pocket() -> None:
    """Each disc is held up by the base, a side or two discs it touches (within the gap),
    without friction: the packing is at rest under gravity before any stage runs."""
    x, r, g = _packing()
    reach = GAP * 1.39 * 1.001
    gap = np.hypot(*(x[:, None] - x[None]).transpose(2, 0, 1)) - (r[:, None] + r[None])
    np.fill_diagonal(gap, np.inf)
    for i in range(len(r)):
        touching = np.flatnonzero(gap[i] <= reach)
        normals = [(x[i] - x[j]) / np.hypot(*(x[i] - x[j])) for j in touching]
        if x[i, 1] - r[i] <= g.y0 + reach:
            normals.append(np.array([0.0, 1.0]))
        if x[i, 0] - r[i] <= g.x0 + reach:
            normals.append(np.array([1.0, 0.0]))
        assert _holds(normals), f"disc {i} at {x[i]} is not held up"


def test_one_seed_one_packing() -> None:
    a, ra, _ = _packing(3)
    b, rb, _ = _packing(3)
    c, _, _ = _packing(4)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    assert len(a) != len(c) or not np.array_equal(a, c)
