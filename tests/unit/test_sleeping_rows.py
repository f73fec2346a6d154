"""Idle pair rows that sleep (contacts.pair_row): the step loop leaves a row found apart
unvisited until its elements' shifts since the last rebuild reach its wake. That must change
no bit of any run, and a sleeping row must wake no later than the step its contact starts.

The reference is the same run with every wake cleared before each step (H_SW = 0: no row
sleeps), which is the step loop as it was before rows slept.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.contact.layout import FLAG_ACTIVE, H_FLAGS, H_SW
from cem_core.dynamics.system import Simulation, Walls

STATE = ("x", "v", "alpha", "omega", "F", "T", "tally", "energy")
ROWS = ("res", "fc", "spill")


def shaken_box(parallel: bool) -> Simulation:
    """A square lattice of discs 0.005 cm apart, shaken (random velocities of 50 cm/s and
    spins), on a floor under gravity, between two side walls: contacts start, end and start
    again, and rebuilds come every few dozen steps."""
    rng = np.random.default_rng(11)
    side = 12
    col, row = np.meshgrid(np.arange(side), np.arange(side))
    x = np.stack([col, row], -1).reshape(-1, 2) * 0.205 + 0.1
    n = len(x)
    width = side * 0.205 - 0.005
    walls = Walls(
        ["base", "left", "right"],
        a=np.array([[0.0, 0.0], [0.0, 0.0], [width, 0.0]]),
        normal=np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]]),
        tangent=np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]),
        length=np.array([np.inf, np.inf, np.inf]),
        velocity=np.zeros((3, 2)),
        active=np.array([1, 1, 1]),
    )
    prm = np.array([1e7, 0.25e7, 0.5, 0.5, 0.3, 0.0])
    return Simulation(
        x=x,
        radius=rng.uniform(0.095, 0.1, n),
        density=np.full(n, 2.5),
        species=np.zeros(n, np.int64),
        pp=prm.reshape(1, 1, 6),
        pw=np.tile(prm, (1, 3, 1)),
        dt=2e-6,
        walls=walls,
        v=rng.normal(0.0, 50.0, (n, 2)),
        omega=rng.normal(0.0, 100.0, n),
        gravity=(0.0, -980.0),
        parallel=parallel,
    )


def asleep(sim: Simulation) -> np.ndarray:
    """The pair rows that the next step leaves unvisited."""
    p = sim.pairs
    idle = (p.hist[:, H_FLAGS].astype(np.int64) & FLAG_ACTIVE) == 0
    return idle & (sim.shift[p.a] + sim.shift[p.b] < p.hist[:, H_SW])


def assert_same_run(a: Simulation, b: Simulation) -> None:
    assert a.rebuilds == b.rebuilds and np.array_equal(a.pairs.a, b.pairs.a)
    for name in STATE:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ROWS:
        assert np.array_equal(getattr(a.pairs, name), getattr(b.pairs, name)), name
        assert np.array_equal(getattr(a.wall_rows, name), getattr(b.wall_rows, name)), name
    # the wakes are the one column where the two runs differ
    keep = np.arange(a.pairs.hist.shape[1]) != H_SW
    assert np.array_equal(a.pairs.hist[:, keep], b.pairs.hist[:, keep])
    assert np.array_equal(a.wall_rows.hist, b.wall_rows.hist)


@pytest.mark.parametrize("parallel", [False, True])
def test_sleeping_rows_change_no_bit(parallel: bool) -> None:
    sleeping, awake = shaken_box(parallel), shaken_box(False)
    slept = idle_steps = started = 0
    for _ in range(300):
        before = sleeping.pairs.hist[:, H_FLAGS].copy()
        rebuilds = sleeping.rebuilds
        idle_steps += int(np.count_nonzero(before == 0.0))
        slept += int(np.count_nonzero(asleep(sleeping)))
        assert sleeping.advance(1) == 0
        if sleeping.rebuilds == rebuilds:  # rows keep their numbers
            started += int(
                np.count_nonzero((before == 0.0) & (sleeping.pairs.hist[:, H_FLAGS] != 0))
            )
        awake.pairs.hist[:, H_SW] = 0.0
        assert awake.advance(1) == 0
    assert sleeping.rebuilds > 3 and started > 20  # contacts start all through the run
    assert slept > 0.2 * idle_steps  # and many idle rows slept on the way
    assert_same_run(sleeping, awake)


def test_a_sleeping_row_wakes_on_the_step_its_contact_starts() -> None:
    """Two discs closing at 20 cm/s from a gap of 0.02 cm, no force on them before they touch:
    the contact starts on the first step at whose start r_i + r_j - d > 0 in float64, d from
    the positions that x += dt v gives, as when no row sleeps; and the row slept most of the
    way there."""
    r = np.array([0.1, 0.1])
    x0 = np.array([[0.0, 0.0], [0.22, 0.0]])
    v = np.array([[10.0, 0.0], [-10.0, 0.0]])
    dt = 1e-5

    def pair() -> Simulation:
        return Simulation(x=x0, v=v, radius=r, density=np.full(2, 2.5),
                          species=np.zeros(2, np.int64),
                          pp=np.array([[[1e7, 0.25e7, 0.0, 0.0, 0.0, 0.0]]]),
                          pw=np.zeros((1, 0, 6)), dt=dt, skin=0.05)  # fmt: skip

    x = x0.copy()
    first = 0
    while (r[0] + r[1]) - math.hypot(*(x[1] - x[0])) <= 0.0:
        x = x + dt * v
        first += 1
    sleeping, awake = pair(), pair()
    slept = 0
    started = {}
    for step in range(first + 5):
        slept += int(asleep(sleeping)[0])
        for name, sim in (("sleeping", sleeping), ("awake", awake)):
            if name == "awake":
                sim.pairs.hist[:, H_SW] = 0.0
            assert sim.advance(1) == 0 and sim.rebuilds == 1
            if sim.pairs.hist[0, H_FLAGS] != 0.0:
                started.setdefault(name, step)
    assert started == {"sleeping": first, "awake": first}
    assert first > 90 and slept > 0.8 * first
