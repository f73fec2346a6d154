"""The ph-curve output of a job (:func:`cem_service.outputs.derive`): P-H with its units, and
the stress-strain curve of the specimen, in JSON and in CSV whose headers name the units.

The trajectory is written with the writer (tests/conftest.py's ph_file: a specimen of known
width and height, a known P-H curve), so the output is checked against numbers that do not
come from the reader.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cem_service.outputs import derive

W, H0 = 2.0, 4.0  # cm
LOAD = np.array([100.0, 300.0, 200.0])  # dyn/cm
HEIGHT = np.array([3.99, 3.98, 3.97])  # cm


def test_ph_curve_carries_stress_and_strain_with_units(tmp_path: Path, ph_file: Any) -> None:
    ph_file(tmp_path / "trajectory.h5", HEIGHT, LOAD, specimen=(W, H0))
    derive(tmp_path, run_summary={}, job={"id": "j"})
    ph = json.loads((tmp_path / "ph-curve.json").read_text())
    assert ph["units"] == {
        "time": "s",
        "height": "cm",
        "load": "dyn/cm",
        "strain": "1",
        "stress": "dyn/cm^2",
    }
    np.testing.assert_allclose(ph["stress"], LOAD / W, rtol=1e-15)
    np.testing.assert_allclose(ph["strain"], (H0 - HEIGHT) / H0, rtol=1e-12)
    assert ph["specimen"] == {"width": W, "height": H0}
    assert ph["strength"]["ucs"] == pytest.approx(300.0 / W)
    assert ph["strength"]["strain_at_peak"] == pytest.approx(0.02 / H0)
    assert ph["strength"]["peak_reached"] is True  # P fell to 200, below 0.95 x 300
    # half the peak, 75 dyn/cm^2, lies between the second sample (150 at eps 0.005) and the
    # first (50 at 0.0025): eps50 = 0.0025 + 0.0025 x (75 - 50) / (150 - 50)
    assert ph["strength"]["e50"] == pytest.approx(75.0 / (0.0025 + 0.0025 * 0.25))
    with open(tmp_path / "ph-curve.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [
        "time [s]",
        "height [cm]",
        "load [dyn/cm]",
        "strain [1]",
        "stress [dyn/cm^2]",
    ]
    np.testing.assert_allclose([float(r[4]) for r in rows[1:]], LOAD / W, rtol=1e-15)
