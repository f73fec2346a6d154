"""``cem converge`` (cem_core.converge.run_converge) on three problems with references
computed apart from the ladder:

* rebound (ζ = 1, the example): V'/V against its converged plateau, the Richardson
  extrapolation of three much finer runs (dt / 64, / 128, / 256, as benchmarks/tradeoff.py);
* the bonded pull-off of §4c on a wall (the set-up of
  tests/validation/test_extremes_cohesion.py): the peak tension against the closed form
  (4/3) c sqrt(r c / k_n);
* a reduced uniaxial test (40 bonded discs in a hexagonal block, a platen at 1 cm/s for
  0.02 cm): the largest load P against a run at half the finest rung's step, which must land
  in the band.

And the refusals: a ladder whose finest rungs do not converge says why, with no estimate.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest

from cem_core import example_case, run
from cem_core.converge import run_converge
from cem_core.io.results import Results

R = 0.08
PAPER_DT = 2.5e-5


def _restitution(path: Path) -> float:
    with Results(path) as res:
        v0, v1 = res.frame(0).velocity[0], res.frame(-1).velocity[0]
    return float(-(v1 @ v0) / (v0 @ v0))


def test_rebound_restitution_reaches_its_plateau(tmp_path: Path) -> None:
    # the plateau as benchmarks/tradeoff.py computes it: three fine runs, each starting its
    # contact at delta_1 = v dt / 2, extrapolated by hand
    fine = []
    for k in (64, 128, 256):
        case = example_case("rebound")
        dt = PAPER_DT / k
        case.update(dt=dt, output={"every": 1000})
        case["elements"][0]["y"] = R + 0.5 * dt
        fine.append(_restitution(Path(run(case, tmp_path / f"fine{k}.h5").out_path)))
    q = (fine[1] - fine[0]) / (fine[2] - fine[1])
    plateau = fine[2] + (fine[2] - fine[1]) / (q - 1.0)
    assert 0.09 < plateau < 0.1  # docs/MODEL.md: e(zeta = 1) ~ 0.094

    # the example as it is (its start fixed), at dt / 64 ... dt / 512: the exit from the
    # wall falls between steps at a phase that changes with dt, so V'/V jitters by a few
    # 1e-4 about its slow (order ~0.6) approach, and coarser ladders are not yet asymptotic
    report = run_converge(
        "rebound",
        ["restitution"],
        tmp_path / "ladder",
        tol=0.01,
        rungs=4,
        coarsest=PAPER_DT / 64,
        base=['output={"every": 64}'],
    )
    v = report["quantities"]["restitution"]
    assert v["converged"], v["reason"]
    assert 0.3 < v["order"] < 1.5  # the restitution converges slowly (benchmarks/RESULTS.md)
    assert abs(v["estimate"] - plateau) <= v["band"]
    assert v["band"] < 0.05 * plateau
    rows = report["ladders"][0]["rows"]
    assert [r["dt"] for r in rows] == pytest.approx([PAPER_DT / 64 / 2**k for k in range(4)])
    # cost grows as the step shrinks; element-steps are 1 element x steps
    assert all(a["element_steps"] < b["element_steps"] for a, b in itertools.pairwise(rows))
    assert all(r["cpu_s"] > 0.0 for r in rows)
    # no rung within 1 % with its band: the report says what dt would be, if any would
    if v["cheapest"] is None and v["needed_dt"] is not None:
        assert 0.0 < v["needed_dt"] < rows[-1]["dt"]


def _pull(c: float = 1e5, kn: float = 2e7, d0: float = 0.01) -> dict[str, Any]:
    """§4c on a wall (tests/validation/test_extremes_cohesion.py): a fixed disc bonded at
    overlap d0, the wall retreating at 1 cm/s."""

    def constants(k: float, cohesion: float) -> dict[str, float]:
        return {"kn": k, "ks": 0.25 * k, "zeta_n": 0.0, "zeta_s": 0.0, "mu": 0.0,
                "cohesion": cohesion}  # fmt: skip

    return {
        "name": "pull-off",
        "dt": "auto",
        "duration": d0 + 2.0 * c / kn + 0.002,
        "elements": [{"x": 0.0, "y": R - d0, "r": R}],
        "walls": [
            {"name": "wall", "point": [0.0, 0.0], "normal": [0.0, 1.0], "velocity": [0.0, -1.0]}
        ],
        "contacts": {"element_element": constants(1e7, 0.0), "element_wall": constants(kn, c)},
        "constraints": [{"elements": [0], "fix": ["x", "y", "rotation"]}],
        "output": {"every": 1},
    }


def test_pull_off_peak_against_the_closed_form(tmp_path: Path) -> None:
    c, kn = 1e5, 2e7
    closed = 4.0 / 3.0 * c * math.sqrt(R * c / kn)  # r* = r against a wall
    report = run_converge(_pull(c, kn), ["wall.wall.force_y.max"], tmp_path, tol=1e-3, rungs=4)
    v = report["quantities"]["wall.wall.force_y.max"]
    assert v["converged"], v["reason"]
    assert abs(v["estimate"] - closed) <= v["band"]
    assert abs(v["estimate"] - closed) <= 1e-4 * closed
    assert v["cheapest"] is not None  # the sampled peak is within 0.1 % at dt_safety 1 already
    rows = report["ladders"][0]["rows"]
    assert [r["dt_safety"] for r in rows] == [1.0, 0.5, 0.25, 0.125]
    assert rows[0]["dt"] == pytest.approx(rows[0]["critical_dt"])


def _hex_block(cols: int = 5, rows: int = 8, overlap: float = 0.005) -> dict[str, Any]:
    """A bonded hexagonal block of d = 0.16 discs between a base and a platen that moves down
    at 1 cm/s for 0.02 cm: a uniaxial test without the random preparation (whose packing
    would change with dt), over the part where P climbs after the platen's first touch."""
    pitch = 2 * R - overlap
    rise = pitch * math.sqrt(3.0) / 2.0
    elements = [
        {"x": R + c * pitch + (0.5 * pitch if r % 2 else 0.0), "y": R + r * rise, "r": R}
        for r in range(rows)
        for c in range(cols - (r % 2))
    ]
    top = R + (rows - 1) * rise + R
    return {
        "name": "hex-block",
        "dt": PAPER_DT,
        "duration": 0.02,
        "elements": elements,
        "walls": [
            {"name": "base", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
            {"name": "top", "point": [0.0, top], "normal": [0.0, -1.0], "velocity": [0.0, -1.0]},
        ],
        "contacts": {
            "element_element": {
                "kn": 1e7,
                "ks": 0.25e7,
                "zeta_n": 1.0,
                "zeta_s": 1.0,
                "mu": 0.0,
                "cohesion": 1e5,
            },
            "element_wall": {
                "kn": 2e7,
                "ks": 0.5e7,
                "zeta_n": 1.0,
                "zeta_s": 1.0,
                "mu": 0.89,
                "cohesion": 0.0,
            },
        },
        "ph": {"wall": "top", "base": "base"},
        "output": {"every": 4},
    }


def test_reduced_uniaxial_peak_load(tmp_path: Path) -> None:
    case = _hex_block()
    report = run_converge(case, ["peak_load"], tmp_path, tol=0.01, rungs=4)
    v = report["quantities"]["peak_load"]
    rows = report["ladders"][0]["rows"]
    assert all(r["status"] == "complete" for r in rows)
    assert v["converged"], v["reason"]
    # an independent run at half the finest step lands inside the band of the estimate
    finer = {**case, "dt": rows[-1]["dt"] / 2.0}
    summary = run(finer, tmp_path / "finer.h5")
    assert summary.peak_load is not None
    assert abs(summary.peak_load - v["estimate"]) <= v["band"]
    assert v["band"] < 0.01 * v["estimate"]


def test_a_ladder_that_does_not_converge_says_why(tmp_path: Path) -> None:
    # the ladder starts far above the stable step: its coarse rungs are refused or blow up,
    # and with rungs = 3 no three rungs are left
    report = run_converge("rebound", ["restitution"], tmp_path, rungs=3, coarsest=64 * PAPER_DT)
    v = report["quantities"]["restitution"]
    rows = report["ladders"][0]["rows"]
    assert rows[0]["status"] != "complete" and rows[0]["cause"]
    assert not v["converged"] and v["estimate"] is None and v["band"] is None
    assert "rung" in v["reason"] and "dt" in v["reason"]
