"""The ph-curve output of a job (:func:`cem_service.outputs.derive`): P-H with its units, and
the stress-strain curve of the specimen, in JSON and in CSV whose headers name the units.

The trajectory is written here with the writer (a specimen of known width and height and a
known P-H curve), so the output is checked against numbers that do not come from the reader.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from cem_core.io.h5md import H5MDWriter
from cem_service.outputs import derive

W, H0 = 2.0, 4.0  # cm
LOAD = np.array([100.0, 300.0, 200.0])  # dyn/cm
HEIGHT = np.array([3.99, 3.98, 3.97])  # cm


def trajectory(path: Path) -> None:
    with H5MDWriter(
        path,
        radius=np.ones(1),
        mass=np.ones(1),
        ids=np.arange(1),
        species=np.zeros(1),
        case_json='{"name": "specimen"}',
        schema_version="1",
        creator_version="0.1.0",
    ) as w:
        w.set_specimen(width=W, height=H0, step=0, time=0.0)
        for k, (h, p) in enumerate(zip(HEIGHT, LOAD, strict=True)):
            values = {"height": h, "load": p, "travel": H0 - h}
            w.append_observables("ph", k + 1, 1e-3 * (k + 1), values, {"load": "dyn/cm"})


def test_ph_curve_carries_stress_and_strain_with_units(tmp_path: Path) -> None:
    trajectory(tmp_path / "trajectory.h5")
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
