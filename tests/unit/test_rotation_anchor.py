"""The rotation anchor (``rotation_anchor``, ours, not the paper's: docs/AMBIGUITIES.md C16).

A bonded pair whose line of centres turns by dphi while neither disc rotates has
theta_i = theta_j = -dphi in the paper's law, and eqs. (2)-(3) take d (1 - cos dphi) off u_n
although the discs overlap by delta as before. With the anchor on, the record folds the
common rotation away whenever it passes the bound: u_n stays at the overlap's, the shear
spring keeps its stretch. The lanes and the scalar row give the same bits with it on, and a
bound that is never reached gives the bits of the paper's law.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from cem_core import example_case, runner
from cem_core.contact.layout import H_SW, N_PARAMS, P_MU, R_B, R_FN, R_FS
from cem_core.dynamics.system import Simulation
from cem_core.examples import uniaxial
from tests.params import param_table
from tests.unit.test_lanes import active_rows, assert_same_bits, bonded_heap, both, heap

R_DISC, DELTA, KN, KS = 0.1, 0.002, 1.0e7, 0.25e7
D = 2 * R_DISC - DELTA  # the centre distance, held [cm]
R_STAR = 0.5 * R_DISC  # r_i r_j / (r_i + r_j) [cm]
STEP = 2e-3  # turn of the line of centres per step [rad]


def turned_pair(bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The line of centres of a bonded pair turned by STEP a step up to 0.6 rad, the discs
    held at alpha = 0 and the centre distance at D, undamped: (dphi, F_n [dyn], F_s [dyn],
    b [cm]) of every step."""
    sim = Simulation(
        x=np.array([[0.0, 0.0], [D, 0.0]]),
        radius=np.full(2, R_DISC),
        density=np.full(2, 2.5),
        species=np.zeros(2, np.int64),
        # c far beyond any f: all elastic
        pp=param_table(kn=KN, ks=KS, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=1.0e9),
        pw=np.zeros((1, 0, N_PARAMS)),
        dt=1e-6,
        anchor_bound=bound,
    )
    phis = np.arange(301) * STEP
    fn, fs, b = [], [], []
    for phi in phis:
        sim.x[0] = 0.0
        sim.x[1] = D * math.cos(phi), D * math.sin(phi)
        sim.v[:] = 0.0
        sim.alpha[:] = 0.0
        sim.omega[:] = 0.0
        assert sim.advance(1) == 0
        res = sim.pairs.res[0]
        fn.append(res[R_FN])
        fs.append(res[R_FS])
        b.append(res[R_B])
    return phis, np.array(fn), np.array(fs), np.array(b)


def test_paper_law_loses_d_one_minus_cos() -> None:
    """Off (the paper's law): region III keeps its first width b, and
    F_n = kn (A0 b - b^3 / (24 r*)) with A0 = delta - d (1 - cos dphi), to round-off:
    at dphi = 0.6 rad the bond pulls (F_n < 0) although the discs overlap as at the start."""
    phis, fn, fs, b = turned_pair(math.inf)
    np.testing.assert_allclose(b, b[0], rtol=1e-12)
    assert b[0] > 0.0
    a0 = DELTA - D * (1.0 - np.cos(phis))
    expected = KN * (a0 * b[0] - b[0] ** 3 / (24.0 * R_STAR))
    np.testing.assert_allclose(fn, expected, rtol=0, atol=1e-8 * abs(fn[0]) + 1e-9 * KN * b[0])
    assert fn[0] > 0.0 and fn[-1] < -10 * fn[0]
    np.testing.assert_allclose(fs, KS * b[0] * D * np.sin(phis), rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("bound", [0.01, 0.05])
def test_anchor_keeps_the_normal_force(bound: float) -> None:
    """On: F_n stays within the saw-tooth of the bound, kn b (r_i + r_j) (bound + STEP)^2 / 2,
    below the force of the overlap delta, and the shear spring keeps its whole stretch
    (F_s = ks b d dphi to 0.5 %, the sum of the folded turns, where the paper has sin)."""
    phis, fn, fs, b = turned_pair(bound)
    np.testing.assert_allclose(b, b[0], rtol=1e-12)
    tooth = KN * b[0] * 2 * R_DISC * (bound + STEP) ** 2 / 2
    assert np.all(fn <= fn[0] * (1 + 1e-9)) and np.all(fn >= fn[0] - tooth)
    assert fn[-1] > 0.0
    late = phis > 0.1
    np.testing.assert_allclose(fs[late], KS * b[0] * D * phis[late], rtol=5e-3)


def folded_heap(window: str) -> Simulation:
    """The lanes' test heap (frictionless, frictional or bonded) with the anchor at 0.004 rad,
    after 40 steps: its discs spin at 200 rad/s, so records fold and carry shear offsets."""
    sim = bonded_heap(5, 2, 1e6) if window == "bonded" else heap(5, 2)
    if window == "frictional":
        sim.pp[..., P_MU] = 0.5
    sim.anchor_bound = 0.004
    sim.advance(40)
    return sim


@pytest.mark.parametrize("window", ["frictionless", "frictional", "bonded"])
def test_lanes_give_the_scalar_rows_bits_with_the_anchor(window: str) -> None:
    """The rotation anchor on: rows that fold this step go to the scalar row, rows that carry
    an offset from an earlier fold are served by the lanes; the same bits either way."""
    sim = folded_heap(window)
    h = sim.pairs.hist
    active = active_rows(h)
    assert np.count_nonzero(h[active, H_SW]) > 0.1 * len(active)  # folded records
    lane_rows, scalar, served = both(sim)
    assert served > 0.5 * len(active)
    assert_same_bits(lane_rows, scalar)
    folded = np.count_nonzero(lane_rows[2][active, H_SW] != h[active, H_SW])
    assert folded > 0  # ...and some fold in this step


def state_digest(path: Path) -> str:
    """sha256 of a result file's frames, energies and P-H samples."""
    h = hashlib.sha256()
    with h5py.File(path, "r") as f:
        for key in (
            "particles/elements/position/value",
            "particles/elements/angular_velocity/value",
            "observables/energy/elastic/value",
            "observables/energy/dissipated/value",
        ):
            h.update(np.ascontiguousarray(f[key][()]).tobytes())
        if "observables/ph" in f:
            h.update(np.ascontiguousarray(f["observables/ph/load/value"][()]).tobytes())
    return h.hexdigest()


CASES = {
    "bar-slow": {**example_case("bar-slow"), "duration": 0.02},
    "uniaxial-small": {**uniaxial(1, count=24), "duration": 0.3},
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_bound_never_reached_gives_the_paper_law_bits(name: str, tmp_path: Path) -> None:
    """The anchor's machinery is inert until it folds: a bound beyond any rotation of the run
    gives the bits of ``rotation_anchor: null`` (wall rows, bonded and loaded pairs, stages)."""
    off = {**CASES[name], "rotation_anchor": None}
    never = {**CASES[name], "rotation_anchor": {"bound": 1.5}}
    a = runner.run(off, tmp_path / "off.h5")
    b = runner.run(never, tmp_path / "never.h5")
    assert a.status == b.status == "complete"
    assert state_digest(tmp_path / "off.h5") == state_digest(tmp_path / "never.h5")
