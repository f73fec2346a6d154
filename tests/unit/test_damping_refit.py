"""The damping refit (``damping_refit``, ours, not the paper's: docs/AMBIGUITIES.md C18).

Eq. (5) sets eta per unit length for the width b(t - dt). A bonded pair rolling apart whose
region has shrunk to 4e-4 cm gets, through its dashpots' tilt rate, a region I of 0.28 cm in
one step with the narrow width's eta: 0.34 Mdyn between discs that no longer overlap. With the
refit such a row is evaluated again with eta from the width it found.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cem_core import runner
from cem_core.contact import layout as lay
from cem_core.dynamics.contacts import REFIT_LIMIT, regrown
from cem_core.dynamics.system import Simulation
from cem_core.examples import uniaxial
from tests.params import param_table
from tests.unit.test_rotation_anchor import state_digest

KN, ZETA, DT = 1.0e7, 1.0, 2.5e-5
M_SMALL = 2.5 * np.pi * 0.08**2  # the smaller disc's mass [g]


LAST = (2.0e3, -40.0, 5.0e2, 12.0, 3.1e-2, 2.4e-2)
"""Last step's booked inputs of the row (R_QN [dyn], R_QNX [dyn cm], R_QS, R_QSX, R_U, R_UN
[erg/cm]), which the law reads for this step's booking (contacts._BOOKED)."""


def rolling_apart(refit: bool, b_prev: float = 4.242519e-4) -> Simulation:
    """A bonded pair r = 0.15/0.08 cm, 0.00108 cm apart, rolled 0.61 rad on each other, its
    region III shrunk to 4.3e-4 cm, its u(t - dt) that of a step earlier and the last step's
    booked inputs LAST (the state seed 1 Type 1 reached past its peak): after one step."""
    r = np.array([0.15, 0.08])
    sim = Simulation(
        x=np.array([[0.0, 0.0], [r.sum() + 0.00108, 0.0]]),
        radius=r,
        density=np.full(2, 2.5),
        species=np.zeros(2, np.int64),
        pp=param_table(kn=KN, ks=0.25 * KN, zeta_n=ZETA, zeta_s=ZETA, mu=0.0, cohesion=1.0e5),
        pw=np.zeros((1, 0, lay.N_PARAMS)),
        dt=DT,
        damping_refit=refit,
    )
    sim.rebuild()
    h = sim.pairs.hist[0]
    prev = (-1.015326e-2, -5.887655e-1, -9.583333, 3.686670e-3, -5.180656e-2)  # A0..B1 at t - dt
    h[lay.H_A0P : lay.H_A0P + 5] = prev
    h[lay.H_BPREV] = b_prev
    h[lay.H_N0X] = 1.0
    h[lay.H_SW] = -4.894472e-3
    h[lay.H_FLAGS] = lay.FLAG_ACTIVE
    h[lay.H_NIII] = 1
    h[lay.H_III : lay.H_III + 2] = (-0.04658, -0.04615)
    sim.alpha[:] = (0.2171, -0.3953)
    sim.pairs.res[0, [lay.R_QN, lay.R_QNX, lay.R_QS, lay.R_QSX, lay.R_U, lay.R_UN]] = LAST
    assert sim.advance(1) == 0
    return sim


def test_eq5_with_the_lagged_width_pushes_apart_discs_that_do_not_overlap() -> None:
    res = rolling_apart(False).pairs.res[0]
    assert res[lay.R_FN] > 3e5 and res[lay.R_B] > 0.25


def test_the_refit_is_the_law_with_eta_of_the_width_it_found() -> None:
    """On: the row is what the law gives with b(t - dt) := the first evaluation's b, to the
    bit (result, history and the energy booked, from the last step's booked inputs that the
    first evaluation overwrote); the pair then separates."""
    first = rolling_apart(False).pairs.res[0, lay.R_B]
    on = rolling_apart(True)
    direct = rolling_apart(False, b_prev=first)
    np.testing.assert_array_equal(on.pairs.res[0], direct.pairs.res[0])
    np.testing.assert_array_equal(on.pairs.hist[0], direct.pairs.hist[0])
    assert abs(on.pairs.res[0, lay.R_FN]) < 100.0 and on.pairs.res[0, lay.R_B] < 1e-3
    assert on.pairs.res[0, lay.R_DISS] != rolling_apart(False).pairs.res[0, lay.R_DISS]


@pytest.mark.parametrize(
    ("b", "b_prev", "expected"),
    [(0.277, 4.24e-4, True), (0.0527, 3.28e-4, False), (0.0577, 0.0165, False), (0.3, 0.0, False)],
)
def test_regrown_at_the_limit(b: float, b_prev: float, expected: bool) -> None:
    """eta_n(b(t - dt)) b dt / m past REFIT_LIMIT: 9.6 for the pair above; 2.1 for the
    largest measured in a preparation; a first step (b(t - dt) = 0) has its own rule."""
    ratio = 2 * ZETA * np.sqrt(M_SMALL * KN / b_prev) * b * DT / M_SMALL if b_prev else 0.0
    assert (ratio > REFIT_LIMIT) == expected
    assert regrown(b, b_prev, KN, ZETA, M_SMALL, DT, True) == expected
    assert not regrown(b, b_prev, KN, ZETA, M_SMALL, DT, False)


CASE = {**uniaxial(1, count=24), "duration": 0.3}


@pytest.mark.parametrize(
    "change",
    [{"damping_refit": True}, {"rotation_anchor": {"bound": 0.01, "roll": 1.5}}],
    ids=["refit", "roll"],
)
def test_a_rule_that_never_acts_gives_the_bits_without_it(change: dict, tmp_path: Path) -> None:
    """The refit and a roll bound that no row reaches are inert: the bits of the run without
    them (the examples' 24-disc specimen through its preparation and self-standing)."""
    off = {**CASE, "damping_refit": False, "rotation_anchor": {"bound": 0.01}}
    a = runner.run(off, tmp_path / "off.h5")
    b = runner.run({**off, **change}, tmp_path / "on.h5")
    assert a.status == b.status == "complete"
    assert state_digest(tmp_path / "off.h5") == state_digest(tmp_path / "on.h5")
