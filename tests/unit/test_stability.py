"""critical_dt against docs/MODEL.md, and the typed errors of the guards."""

from __future__ import annotations

import math

import pytest

from cem_core import critical_dt, example_case, load_case, run
from cem_core.errors import CaseError, EnergyBlowUp, RotationTooLarge
from cem_core.stability import (
    STEPS_PER_CONTACT,
    first_step_limit,
    impact_overlap,
    omega_c,
    pair_class_limit,
)

M = 2.5 * math.pi * 0.08**2  # d = 0.16 cm disc [g]


def test_jury_bounds() -> None:
    # Omega_c = 2 (sqrt(1 + zeta^2) - zeta): 2, 1.236, 0.828 (docs/MODEL.md
    assert omega_c(0.0) == pytest.approx(2.0, abs=1e-12)
    assert omega_c(0.5) == pytest.approx(1.2361, abs=1e-4)
    assert omega_c(1.0) == pytest.approx(0.8284, abs=1e-4)


def test_impact_overlap_matches_4a() -> None:
    assert impact_overlap(2.0e7, 0.08, M, 1.0) == pytest.approx(5.1058e-4, rel=1e-4)
    assert impact_overlap(1.0e7, 0.04, M / 2, 1.0) == pytest.approx(5.8650e-4, rel=1e-4)


@pytest.mark.parametrize(
    ("kn", "zeta", "expected"),
    [(2e6, 1.0, 2.2e-4), (2e7, 1.0, 8.8e-5), (2e8, 1.0, 3.5e-5), (2e7, 0.5, 2.8e-4)],
)
def test_first_step_limit_table(kn: float, zeta: float, expected: float) -> None:
    # the "first-step dt_lim" column of the table in docs/MODEL.md (2 digits)
    assert first_step_limit(kn, zeta, M, 0.08, 1.0) == pytest.approx(expected, rel=0.05)


def test_linear_estimate_and_the_smaller_limit_wins() -> None:
    # zeta = 0: the linear estimate 7.5e-4 s (omega = sqrt(k_n b_max / m) = 2682 1/s)
    b_max = 2.0 * math.sqrt(2.0 * 0.08 * impact_overlap(2e7, 0.08, M, 1.0))
    linear = omega_c(0.0) / math.sqrt(2e7 * b_max / M)
    assert linear == pytest.approx(7.5e-4, rel=0.01)
    first = first_step_limit(2e7, 0.0, M, 0.08, 1.0)
    t_c = 2.9433 * impact_overlap(2e7, 0.08, M, 1.0)  # contact time at 1 cm/s, §4a
    assert t_c == pytest.approx(1.5028e-3, rel=1e-4)
    resolution = t_c / STEPS_PER_CONTACT
    assert pair_class_limit(2e7, 0.0, 0.0, M, M, 0.08, 1.0) == min(linear, first, resolution)
    # zeta = 0: the contact-time bound (3.8e-4 s) is what holds, near the simulated ~4e-4 s
    assert resolution < min(linear, first)
    # with zeta = 1 the first-step mechanism is 3.5x tighter than the linear estimate
    lin1 = omega_c(1.0) / math.sqrt(2e7 * b_max / M)
    assert lin1 == pytest.approx(3.1e-4, rel=0.02)
    assert pair_class_limit(2e7, 0.0, 1.0, M, M, 0.08, 1.0) < lin1 / 3


def test_rebound_case_reproduces_the_papers_limit() -> None:
    crit = critical_dt(load_case("rebound"))
    assert 0.8e-4 < crit < 1.5e-4  # the paper: about 1.0e-4 s
    assert crit / 2.5e-5 == pytest.approx(3.5, rel=0.05)  # Table 1's dt has a 3.5x margin


def test_dt_above_limit_is_a_case_error_naming_dt() -> None:
    with pytest.raises(CaseError) as err:
        load_case("rebound", ["dt=3e-4"]) and run(load_case("rebound", ["dt=3e-4"]), "/dev/null")
    assert err.value.errors[0]["field"] == "dt"
    assert "critical_dt" in err.value.errors[0]["message"]


def test_auto_dt_is_safety_times_critical(tmp_path) -> None:
    case = load_case("rebound", ['dt="auto"', "duration=0.002"])
    summary = run(case, tmp_path / "a.h5")
    assert summary.dt == pytest.approx(case.dt_safety * summary.critical_dt, rel=1e-12)


def test_energy_blow_up_stops_the_run_and_keeps_the_file(tmp_path) -> None:
    import h5py

    doc = example_case("rebound")
    doc.update(dt=2e-3, duration=0.2, allow_unstable=True)
    doc["guards"] = {"impact_speed": 1e-8, "check_every": 4}
    with pytest.raises(EnergyBlowUp) as err:
        run(doc, tmp_path / "b.h5")
    assert "reduce dt" in str(err.value)
    with h5py.File(tmp_path / "b.h5", "r") as f:
        assert f.attrs["status"] == "failed"
        assert "energy" in f.attrs["message"]


def test_rotation_guard(tmp_path) -> None:
    doc = example_case("tape-ball")
    doc["guards"] = {"theta_max": 1e-3}
    with pytest.raises(RotationTooLarge) as err:
        run(doc, tmp_path / "c.h5")
    assert "theta" in str(err.value)


@pytest.mark.parametrize(("preset", "safety"), [(None, 0.2), ("fast", 1.0), ("accurate", 0.05)])
def test_presets_set_the_measured_safety_factor(preset: str | None, safety: float) -> None:
    doc = example_case("rebound")
    doc["dt"] = "auto"
    if preset:
        doc["preset"] = preset
    case = load_case(doc)
    assert case.dt_safety == safety
    assert case.integration == "exact"


def test_explicit_fields_win_over_a_preset() -> None:
    doc = {
        **example_case("rebound"),
        "preset": "fast",
        "dt_safety": 0.3,
        "integration": "sampled",
        "integration_points": 8,
    }
    case = load_case(doc)
    assert (case.dt_safety, case.integration, case.integration_points) == (0.3, "sampled", 8)
