"""A case written in SI runs to the same HDF5 bits as the case written in CGS."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from cem_core import example_case, load_case, run
from cem_core.examples import uniaxial
from cem_core.units import cgs_to_si


def written(obj: Any) -> Any:
    """``obj`` with every float to 15 significant digits, as a person would write it."""
    if isinstance(obj, float):
        return float(f"{obj:.15g}")
    if isinstance(obj, dict):
        return {k: written(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [written(v) for v in obj]
    return obj


# Short versions: the rebound whole, the slow bar until its mid bonds break, and a small
# uniaxial specimen (preparation, gravity, stages, a touching wall, P-H, stop rules). The
# specimen's box is computed, with 16-17 digits that no SI float maps back to; written to
# 15 digits it is exact both ways (cem_core/units.py).
CASES: dict[str, Any] = {
    "rebound": example_case("rebound"),
    "bar-slow": {**example_case("bar-slow"), "duration": 0.045},
    "uniaxial-small": written({**uniaxial(1, count=24), "duration": 0.4}),
}
# Differs between any two runs: the wall-clock time the run took.
VOLATILE = {"parameters/provenance": {"wall_time_s"}}


def contents(path: Path) -> dict[str, Any]:
    """Every dataset's bytes, dtype and shape and every attribute, by HDF5 path."""
    out: dict[str, Any] = {}

    def take(name: str, obj: h5py.Group | h5py.Dataset) -> None:
        attrs = {k: np.asarray(v).tobytes() for k, v in obj.attrs.items()}
        for k in VOLATILE.get(name, set()):
            attrs.pop(k)
        value = obj[()] if isinstance(obj, h5py.Dataset) else None
        if isinstance(value, np.ndarray):
            value = (value.dtype.str, value.shape, value.tobytes())
        out[name] = (attrs, value)

    with h5py.File(path, "r") as f:
        take("/", f)
        f.visititems(take)
    return out


@pytest.mark.parametrize("name", sorted(CASES))
def test_si_and_cgs_runs_write_the_same_bits(name: str, tmp_path: Path) -> None:
    cgs_doc = CASES[name]
    si_doc = cgs_to_si(load_case(cgs_doc))
    assert si_doc["units"] == "si"
    files = {}
    for units, doc in (("cgs", cgs_doc), ("si", si_doc)):
        summary = run(doc, tmp_path / f"{units}.h5")
        assert summary.status == "complete", summary.message
        files[units] = contents(tmp_path / f"{units}.h5")
    assert files["si"].keys() == files["cgs"].keys()
    for key in files["cgs"]:
        assert files["si"][key] == files["cgs"][key], key
    compared = set(files["cgs"])
    assert {"particles/elements/position/value", "observables/energy/kinetic/value"} <= compared
    if name == "uniaxial-small":
        assert any(k.startswith("observables/ph/") for k in compared)


def test_the_si_bar_is_loaded(tmp_path: Path) -> None:
    # the regression: loads[].start (s) was scaled as a length, so the SI bar never loaded
    si_doc = cgs_to_si(load_case(CASES["bar-slow"]))
    assert si_doc["loads"][0]["start"] == 0.01 and si_doc["loads"][0]["force"] == [0.0, -0.15]
    summary = run(si_doc, tmp_path / "si.h5")
    with h5py.File(summary.out_path, "r") as f:
        breaks = len(f["events/breaks/step"])
        sag = f["particles/elements/position/value"][-1, 2, 1]
    assert breaks > 0
    assert sag < -0.01  # cm: the mid element moved down under the load
