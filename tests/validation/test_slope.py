"""Slope (paper sec. 3.3, Fig. 10): under the plate a boundary between fast and slow discs runs
diagonally down from the loaded part toward the free face.

The case is the `slope` example itself (199 discs, the plate's touch at 0.3 s, about 0.4 s of
loading until P has fallen to 0.8 of its peak) with element-element c = 1e4 and, as the
control, c = 0: a smaller slope (8 cm high) has too few rows for a straight boundary to be
told from the face's own motion. The measurement is cem_core.boundary (docs/MODEL.md
section 6) over the window from the plate's touch to the end of the run.

The bands come from the physics and the paper, not from a measured run:
* dip: between the Rankine planes 45 -/+ phi/2 = 24.2 .. 65.8 degrees (phi = atan 0.89,
  Table 2), the flattest and the steepest slip plane of a Coulomb material under a load;
* "from the end of the loaded part": the line crosses the top between one plate width
  behind the plate's inner edge and its outer edge;
* "diagonally down" toward the face: the fast side is above the line and toward the face;
* two kinds of disc, not a gradient: the fast ones move with the plate (median speed at
  least a quarter of its speed) and the slow ones hardly (median below a tenth of it), and
  the line misplaces fewer than half of the smaller set (putting every disc on one side
  misplaces all of it).
c = 0 against c = 1e4, as the paper's law has it (sec. 2: tension up to c on the contact
surface, failure beyond it, the discontinuous behaviour): with c = 1e4 the contacts hold
bonds at the start of loading and lose them as the slope fails, points failing in tension;
with c = 0 no element-element point can fail in tension (no tensile path, AMBIGUITIES C8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from cem_core import example_case, run
from cem_core.boundary import Boundary, from_results
from cem_core.io import Results
from cem_core.summary import RunSummary

PHI = math.degrees(math.atan(0.89))  # Table 2 friction angle
DIP_RANGE = (45.0 - PHI / 2.0, 45.0 + PHI / 2.0)  # the Rankine planes, 24.2 .. 65.8 degrees
TENSION = 0  # index of "tension" in the break table's mode names


@dataclass(frozen=True)
class Loaded:
    summary: RunSummary
    boundary: Boundary
    plate: tuple[float, float, float]  # x of the inner and outer edge, y at the start [cm]
    speed: float  # the plate's speed [cm/s]
    tension_failures: int  # element-element points failed in tension during loading
    bonded: tuple[int, int]  # bonded contacts at the start of loading and at the end


def _run(tmp: Path, cohesion: float) -> Loaded:
    doc = example_case("slope")
    doc["contacts"]["element_element"]["cohesion"] = cohesion
    summary = run(doc, tmp / "slope.h5")
    b = from_results(tmp / "slope.h5", "plate")
    with Results(tmp / "slope.h5") as res:
        ev = res.breaks()
        track = res.wall("plate").position
        bonded = res.contacts()["bonded"]
    assert track is not None and ev is not None
    assert ev.mode_names[TENSION] == "tension"
    plate = next(w for w in doc["walls"] if w["name"] == "plate")
    inner, outer = sorted((plate["point"][0], plate["end"][0]))
    y_top = float(track.value[np.searchsorted(track.time, b.t0 + 1e-9), 1])
    speed = float(np.hypot(*doc["stages"][-1]["walls"]["plate"]["velocity"]))
    failed = int(np.sum((ev.time > b.t0) & (ev.j >= 0) & (ev.mode == TENSION)))
    k0 = int(np.argmin(np.abs(bonded.time - b.t0)))
    return Loaded(
        summary, b, (inner, outer, y_top), speed, failed,
        (int(bonded.value[k0]), int(bonded.value[-1])),
    )  # fmt: skip


@pytest.fixture(scope="module")
def bonded(tmp_path_factory: pytest.TempPathFactory) -> Loaded:
    return _run(tmp_path_factory.mktemp("slope-c1e4"), 1.0e4)


@pytest.fixture(scope="module")
def loose(tmp_path_factory: pytest.TempPathFactory) -> Loaded:
    return _run(tmp_path_factory.mktemp("slope-c0"), 0.0)


def test_boundary_runs_diagonally_down_from_the_loaded_edge(bonded: Loaded) -> None:
    s, b = bonded.summary, bonded.boundary
    assert s.status == "complete", s.message
    assert s.peak_reached, "the plate must pass the peak: the slope has to fail"
    inner, outer, y_top = bonded.plate
    assert b.normal[0] > 0.0 and b.normal[1] > 0.0, b.normal  # fast above, toward the face
    assert DIP_RANGE[0] < b.dip_deg < DIP_RANGE[1], b.dip_deg
    assert inner - (outer - inner) < b.x_at(y_top) < outer, (b.x_at(y_top), bonded.plate)
    assert np.median(b.speed[b.fast]) > 0.25 * bonded.speed
    assert np.median(b.speed[~b.fast]) < 0.1 * bonded.speed
    n_fast = int(b.fast.sum())
    misplaced = round((1.0 - b.separated) * len(b.fast))
    assert misplaced < 0.5 * min(n_fast, len(b.fast) - n_fast), (misplaced, n_fast)


def test_bonds_break_with_cohesion_and_not_without(bonded: Loaded, loose: Loaded) -> None:
    assert loose.summary.status == "complete", loose.summary.message
    assert loose.tension_failures == 0
    assert bonded.tension_failures > 0
    start, end = bonded.bonded
    assert end < start, bonded.bonded
    assert loose.bonded[0] < start  # at c = 0 only the discs' bonds to the walls (c = 1e5)
