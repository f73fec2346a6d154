"""Runtime guards and float64 care: each guard a clean, typed failure with the numbers, the
results written so far kept; 1 - cos(theta) without cancellation.

The scene builders and the results-file reader are those of the stability matrix
(:mod:`extremes_common`), imported from it.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from extremes_common import (
    KN_W,
    KS_W,
    RHO,
    M,
    R,
    Run,
    constants,
    file_problems,
    twisted_bond,
    wall_impact,
)

import cem_core
from cem_core.contact import layout as lay
from cem_core.errors import (
    EnergyBlowUp,
    HistoryOverflow,
    NonFiniteState,
    NumericalError,
    RotationTooLarge,
    UnstableTimeStep,
)


# --------------------------------------------------------------------------------------------
# runtime guards: each a clean failure with the numbers, the file kept
# --------------------------------------------------------------------------------------------
def _assert_clean_failure(path: Path, err: NumericalError, min_frames: int = 2) -> Run:
    run = Run({}, path, None)
    assert run.attrs["status"] == "failed"
    assert run.attrs["message"] == str(err)
    assert err.cause in str(err) and "Remedy:" in str(err)
    assert f"at step {err.step}" in str(err) and f"t = {err.time:.6g} s" in str(err)
    frames = run.el("position")
    assert len(frames) >= min_frames, "results up to the failure must be kept"
    assert run.get("particles/elements/position/step")[-1] <= err.step
    assert not run.nonfinite, f"non-finite values written to the file: {run.nonfinite}"
    assert "allow_unstable" in run.provenance
    return run


D0_COLUMN = 2e-4


def _column(dt: float | None, zeta: float) -> dict[str, Any]:
    """Three discs in a column between a floor and a roof, every contact starting at overlap
    D0_COLUMN; the roof moves down at 0.1 cm/s for 0.03 cm, so the contacts stiffen."""
    d0 = D0_COLUMN
    els = [{"x": 0.0, "y": R - d0 + k * (2 * R - d0), "r": R} for k in range(3)]
    cons = constants(1e7, 2.5e6, zeta)
    return {
        "name": "column",
        "dt": "auto" if dt is None else dt,
        "duration": 0.3,
        "elements": els,
        "walls": [
            {"name": "floor", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
            {
                "name": "roof",
                "point": [0.0, 3 * (2 * R - d0) - d0],
                "normal": [0.0, -1.0],
                "velocity": [0.0, -0.1],
            },
        ],
        "contacts": {"element_element": cons, "element_wall": cons},
        "constraints": [{"elements": [0, 1, 2], "fix": ["x", "rotation"]}],
        # the fastest motion is the roof's 0.1 cm/s: no impact at 1 cm/s to resolve
        "guards": {"check_every": 10, "impact_speed": 0.1},
        "output": {"every": 10},
    }


def _column_limit(zeta: float) -> float:
    """The true stable step of the column at its start: Omega_c / the largest eigenfrequency
    of its three masses on four springs k b0 (b0 = 2 sqrt(2 r* d0), tangent stiffness §4a)."""
    kp = 1e7 * 2.0 * math.sqrt(2.0 * 0.5 * R * D0_COLUMN)
    kw = 1e7 * 2.0 * math.sqrt(2.0 * R * D0_COLUMN)
    k = np.array([[kw + kp, -kp, 0.0], [-kp, 2 * kp, -kp], [0.0, -kp, kw + kp]])
    omega = math.sqrt(float(np.linalg.eigvalsh(k / M).max()))
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega


def test_guard_dt_as_contacts_stiffen(tmp_path: Path) -> None:
    """dt = 0.7 x the column's true initial limit (and below critical_dt) is stable at the
    start; squeezing raises the contact stiffness until the limit drops below dt. The guard
    must stop the run with UnstableTimeStep (both numbers in the message) before the state
    blows up, not let an energy blow-up, a flung element or a silent run end it."""
    dt = 0.7 * _column_limit(0.0)
    doc = _column(dt, 0.0)
    assert dt < cem_core.critical_dt(cem_core.load_case(doc))
    with pytest.raises(UnstableTimeStep) as info:
        cem_core.run(doc, tmp_path / "g.h5")
    err = info.value
    assert f"dt = {dt:.4g} s" in str(err)
    limit = float(str(err).split("the limit ")[1].split(" s")[0])
    assert limit < dt
    assert err.step > 10  # not at the start: the limit fell during the run
    _assert_clean_failure(tmp_path / "g.h5", err)


def test_guard_dt_at_auto_is_not_tripped_by_the_same_squeeze(tmp_path: Path) -> None:
    """The same squeeze at dt auto (zeta = 0.5) runs to the end, quasi-statically:
    P(roof) = P(floor) within 1 %."""
    doc = _column(None, 0.5)
    summary = cem_core.run(doc, tmp_path / "a.h5")
    run = Run(doc, tmp_path / "a.h5", summary)
    assert not file_problems(run, None)
    roof = run.obs("walls/roof", "force")[-1, 1]
    floor = run.obs("walls/floor", "force")[-1, 1]
    assert roof > 0.0 and floor < 0.0
    assert roof == pytest.approx(-floor, rel=0.01)


# numpy warns on the way (critical_dt divides by zero for this mass, the host's energy sums
# subtract inf from inf; both reported): the guard is what is tested here
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_guard_non_finite_state(tmp_path: Path) -> None:
    """An element of density 1e-300 (its mass underflows the force balance) in contact:
    accelerations overflow, NonFiniteState stops the run, and no inf/NaN reaches the file."""
    doc = {
        "dt": 1e-5,
        "duration": 1e-3,
        "allow_unstable": True,
        "materials": {"default": {"density": RHO}, "ghost": {"density": 1e-300}},
        "elements": [
            {"x": 0.0, "y": 0.0, "r": R},
            {"x": 2 * R - 1e-3, "y": 0.0, "r": R, "material": "ghost"},
        ],
        "contacts": {"element_element": constants(1e7, 2.5e6, 0.0)},
        "output": {"every": 1},
    }
    with pytest.raises(NonFiniteState) as info:
        cem_core.run(doc, tmp_path / "n.h5")
    run = _assert_clean_failure(tmp_path / "n.h5", info.value, min_frames=1)
    assert bool(run.provenance["allow_unstable"]) is True


def test_guard_energy_blow_up(tmp_path: Path) -> None:
    """dt = 10 critical_dt with allow_unstable, a disc between floor and roof: every bounce
    multiplies its energy; the blow-up detector stops it with the error and the scale."""
    doc = {
        "dt": 10 * 7.078e-4,
        "duration": 10.0,
        "allow_unstable": True,
        "elements": [{"x": 0.0, "y": 0.5, "r": R, "vy": -1.0}],
        "walls": [
            {"name": "floor", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
            {"name": "roof", "point": [0.0, 1.0], "normal": [0.0, -1.0]},
        ],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(KN_W, KS_W, 0.0),
        },
        "guards": {"check_every": 10},
        "output": {"every": 1},
    }
    assert doc["dt"] > cem_core.critical_dt(cem_core.load_case(doc))
    with pytest.raises(EnergyBlowUp) as info:
        cem_core.run(doc, tmp_path / "e.h5")
    text = str(info.value)
    assert "kinetic energy" in text and "energy that entered" in text and " erg/cm" in text
    _assert_clean_failure(tmp_path / "e.h5", info.value)


def test_guard_history_overflow(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Region III fragmented beyond MAX_INTERVALS stops the run (never a silent truncation).

    A fragmented region is rare in practice (docs/AMBIGUITIES.md C3), so it is planted: after
    the first step of a bonded disc on a wall (c = 1e12, every tensile point survives), eight
    disjoint pieces are written into its region III beside region I; the next step's region
    I ∪ (II ∩ III) has nine pieces."""
    from cem_core import runner

    class Fragmented(runner.Simulation):
        planted = False

        def advance(self, n_steps: int) -> int:
            st = super().advance(1)
            if not Fragmented.planted and len(self.wall_rows.a):
                rows = self.wall_rows
                a = float(rows.region(0)[-1, 1])  # right end of region I
                lo = a + 1e-3 * np.arange(1, lay.MAX_INTERVALS + 1)
                rows.set_region(0, np.stack([lo, lo + 5e-4], axis=1))
                Fragmented.planted = True
            return st or (super().advance(n_steps - 1) if n_steps > 1 else 0)

    monkeypatch.setattr(runner, "Simulation", Fragmented)
    doc = {
        "dt": 1e-5,
        "duration": 1e-3,
        "elements": [{"x": 0.0, "y": R - 1e-3, "r": R}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(KN_W, KS_W, 0.0, c=1e12),
        },
        "constraints": [{"elements": [0], "fix": ["x", "y", "rotation"]}],
        "output": {"every": 1},
    }
    with pytest.raises(HistoryOverflow) as info:
        cem_core.run(doc, tmp_path / "h.h5")
    assert Fragmented.planted
    _assert_clean_failure(tmp_path / "h.h5", info.value)
    assert str(lay.MAX_INTERVALS) in str(info.value).split(":", 1)[1], (
        "the message must give the number of intervals the history stores"
    )


def test_guard_rotation(tmp_path: Path) -> None:
    """|theta| > theta_max in a contact: RotationTooLarge at the step where the prescribed
    rotation first exceeds it, the limit in the message, the frames before it kept."""
    doc = twisted_bond(1.50)
    with pytest.raises(RotationTooLarge) as info:
        cem_core.run(doc, tmp_path / "r.h5")
    err = info.value
    omega, dt = 20.0, doc["dt"]
    # theta seen by the contact at step n is omega (n - 1) dt (forces precede the update)
    first = math.floor(1.45 / (omega * dt)) + 2
    assert abs(err.step - first) <= 1, (err.step, first)
    run = _assert_clean_failure(tmp_path / "r.h5", err)
    assert np.abs(run.el("orientation")).max() <= 1.45 + 2 * omega * dt
    assert "1.45" in str(err), "the message must give the limit theta_max"


def test_allow_unstable_is_recorded_in_the_provenance(tmp_path: Path) -> None:
    for allow in (False, True):
        doc = wall_impact(ratio=0.5, allow=allow)
        cem_core.run(doc, tmp_path / f"p{allow}.h5")
        with h5py.File(tmp_path / f"p{allow}.h5", "r") as f:
            assert bool(f["parameters/provenance"].attrs["allow_unstable"]) is allow


def exact_one_minus_cos(theta: float) -> Decimal:
    """1 - cos(theta) to 50 digits from its Taylor series (theta given as a float)."""
    with localcontext() as ctx:
        ctx.prec = 60
        x = Decimal(theta)
        x2 = x * x
        term, total, k = x2 / 2, Decimal(0), 1
        while abs(term) > Decimal(10) ** -80:
            total += term
            term = -term * x2 / ((2 * k + 1) * (2 * k + 2))
            k += 1
        return +total


# --------------------------------------------------------------------------------------------
# float64 and cancellation: 1 - cos(theta) = 2 sin^2(theta/2)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("theta", [1e-8, 3e-8, 1e-7, 2e-6])
def test_one_minus_cos_is_computed_without_cancellation(theta: float) -> None:
    """A0 = delta - r_i'(1 - cos th_i) - r_j'(1 - cos th_j) at delta = 0, th_j = 0 is
    -r_i'(1 - cos th_i). pair_coefficients matches the 50-digit value to 1e-15 relative; the
    naive float64 1 - cos(theta) is wrong by many orders of magnitude more (all digits lost at
    1e-8, where cos rounds to 1)."""
    from cem_core.contact.pair import pair_coefficients

    r_i, r_j = R, 20 * R
    (a0, *_), ri_p, _ = pair_coefficients(0.0, theta, 0.0, r_i, r_j)
    assert ri_p == r_i
    exact = -Decimal(r_i) * exact_one_minus_cos(theta)
    err_code = abs((Decimal(a0) - exact) / exact)
    naive = -r_i * (1.0 - math.cos(theta))
    err_naive = abs((Decimal(naive) - exact) / exact)
    assert err_code <= Decimal("1e-15"), err_code
    assert err_naive >= Decimal("1e-10"), err_naive  # the naive form: >= 1e-10, up to 100 %
    assert err_naive >= Decimal("1e5") * max(err_code, Decimal("1e-17"))
    if theta == 1e-8:
        assert naive == 0.0 and a0 < 0.0  # cos(1e-8) rounds to 1.0: every digit of A0 lost
