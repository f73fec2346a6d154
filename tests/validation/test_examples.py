"""Every example of the paper runs (reduced where needed); the uniaxial Types are in
test_uniaxial.py."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from cem_core import example_case, list_examples, run
from cem_core.io.h5md_check import check_h5md

# Reductions keep each example's physics and shorten or shrink it for the suite.
REDUCED: dict[str, dict] = {
    "rebound": {},
    "bar-slow": {},
    "bar-sudden": {},
    "tape-ball": {"duration": 0.004},
    "slope": {"duration": 0.06},
}


@pytest.mark.parametrize("name", sorted(REDUCED))
def test_example_runs(name: str, tmp_path: Path) -> None:
    doc = example_case(name)
    doc.update(REDUCED[name])
    summary = run(doc, tmp_path / f"{name}.h5")
    assert summary.status == "complete"
    assert check_h5md(tmp_path / f"{name}.h5") == []
    with h5py.File(tmp_path / f"{name}.h5", "r") as f:
        pos = f["particles/elements/position/value"][:]
        assert np.isfinite(pos).all()


def test_every_example_is_covered() -> None:
    assert set(list_examples()) == set(REDUCED) | {f"uniaxial-type{k}" for k in (1, 2, 3)}


def test_rebound_bounces_back_slower(tmp_path: Path) -> None:
    summary = run(example_case("rebound"), tmp_path / "r.h5")
    with h5py.File(summary.out_path, "r") as f:
        v_end = f["particles/elements/velocity/value"][-1, 0, 1]
    # zeta_n = 1 at dt = 2.5e-5 (phase 1/2): V'/V on the plateau region, 0.06-0.11 (Fig. 6)
    assert 0.06 < v_end / 1.0 < 0.11


def test_bar_sudden_breaks_more_than_slow(tmp_path: Path) -> None:
    counts = {}
    for name in ("bar-slow", "bar-sudden"):
        summary = run(example_case(name), tmp_path / f"{name}.h5")
        with h5py.File(summary.out_path, "r") as f:
            counts[name] = len(f["events/breaks/step"])
            mid = f["particles/elements/position/value"][-1, 2, 1]
        assert mid < -0.01  # the bar bends under the load on element 2
    assert counts["bar-sudden"] > counts["bar-slow"] > 0
