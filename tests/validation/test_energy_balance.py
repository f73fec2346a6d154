"""The energy balance closes (docs/AMBIGUITIES.md C7): every loss is booked from its own
forces and displacements, and what is left is under 1 % of the energy scale wherever the law
is conservative apart from those terms.

Closed forms of single terms: a normal compression at constant speed books the dashpot work
int eta_n b delta_dot^2 dt, a sliding block books mu N times its slip, and a bond pulled
apart books what failed in tension (tests/validation/test_bond.py). The elastic gas
(zeta = mu = c = 0, discs in a box of walls) conserves energy to O(dt^2) under the
energy-consistent variant.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from cem_core.contact.layout import N_PARAMS
from cem_core.dynamics.books import E_DASHPOT, E_DISS, E_ELASTIC, E_KIN, E_ROT, E_TENSION, E_WORK
from cem_core.dynamics.integrate import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED
from cem_core.dynamics.system import Simulation, Walls
from cem_core.examples import example_case
from cem_core.io.results import Results
from cem_core.runner import run
from cem_core.summary import ENERGY_TOLERANCE, NOT_BOOKED
from tests.params import param_table

FREE = {"kn": 1e7, "ks": 0.25e7, "zeta_n": 0.0, "zeta_s": 0.0, "mu": 0.0, "cohesion": 0.0}
WALL = {"kn": 2e7, "ks": 0.5e7, "zeta_n": 0.0, "zeta_s": 0.0, "mu": 0.0, "cohesion": 0.0}
R = 0.08
M = 2.5 * math.pi * R * R
ALL = FIX_X | FIX_Y | FIX_ROT | PRESCRIBED
WALL_NAME = "wall"  # the rebound example's one wall


def _run(case: dict, tmp_path: Path, law: str | None = None):
    if law is not None:
        case["law"] = law
    case.setdefault("output", {})["frames"] = False
    return run(case, tmp_path / f"{case['name']}.h5")


def _rebound(zeta: float) -> dict:
    case = example_case("rebound")
    case["contacts"]["element_wall"].update(zeta_n=zeta, zeta_s=zeta)
    return case


def _gas(law: str, dt: float, duration: float = 0.2, n: int = 30, seed: int = 1) -> dict:
    """n discs (r 0.08-0.12 cm) on a grid in a 2 cm box of walls, random velocities (10 cm/s
    rms per component), zeta = mu = c = 0 (docs/ENERGY.md: n = 40 for 1 s as well)."""
    rng = np.random.default_rng(seed)
    side, g = 2.0, math.ceil(math.sqrt(n))
    elements = []
    for k in range(n):
        r = rng.uniform(0.08, 0.12)
        vx, vy = rng.normal(0.0, 10.0, 2)
        x, y = (k // g + 0.5) * side / g, (k % g + 0.5) * side / g
        elements.append({"x": x, "y": y, "r": r, "vx": vx, "vy": vy})
    walls = [
        {"name": "s", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
        {"name": "n", "point": [0.0, side], "normal": [0.0, -1.0]},
        {"name": "w", "point": [0.0, 0.0], "normal": [1.0, 0.0]},
        {"name": "e", "point": [side, 0.0], "normal": [-1.0, 0.0]},
    ]
    return {
        "name": f"gas-{law}-{dt:g}",
        "law": law,
        "dt": dt,
        "duration": duration,
        "elements": elements,
        "walls": walls,
        "contacts": {"element_element": FREE, "element_wall": WALL},
        "output": {"every": 200, "frames": False},
    }


def _oblique(law: str, dt: float, b: float) -> dict:
    """A d = 0.16 cm disc at 10 cm/s onto an equal one at rest, impact parameter b (in units
    of r_i + r_j), zeta = mu = c = 0."""
    return {
        "name": f"oblique-{law}-{b:g}",
        "law": law,
        "dt": dt,
        "duration": 0.05,
        "elements": [
            {"x": -3 * R, "y": 2 * R * b, "r": R, "vx": 10.0},
            {"x": 0.0, "y": 0.0, "r": R},
        ],
        "contacts": {"element_element": FREE, "element_wall": WALL},
        "guards": {"impact_speed": 10.0},
        "output": {"every": 100, "frames": False},
    }


def _total(path: Path) -> np.ndarray:
    """Kinetic + rotational + elastic energy [erg/cm] of every sample of a result file."""
    with h5py.File(path) as f:
        e = f["observables/energy"]
        return sum(e[k]["value"][()] for k in ("kinetic", "rotational", "elastic"))


@pytest.mark.parametrize("zeta", [0.0, 1.0])
def test_rebound_closes(tmp_path, zeta):
    s = _run(_rebound(zeta), tmp_path)
    assert s.energy_balance == "closed"
    assert s.energy_balance_relative < ENERGY_TOLERANCE
    if zeta > 0.0:  # the dashpots took most of the impact's energy, and it is booked
        assert s.energy_terms["dashpot"] > 0.5 * 0.5 * M * 1.0**2


def test_a_run_without_the_energy_output_books_nothing_and_moves_the_same(tmp_path):
    """output.energy off: the booking is not compiled, the summary says "not booked" with no
    error figure, no energy is written, and the discs move as in the booked run, to the bit."""
    booked = _run(_rebound(1.0), tmp_path)
    case = _rebound(1.0)
    case["name"] = "unbooked"
    case.setdefault("output", {})["energy"] = False
    s = _run(case, tmp_path)
    assert s.status == "complete" and booked.energy_balance == "closed"
    assert s.energy_balance == NOT_BOOKED
    assert s.energy_balance_error is None and s.energy_balance_relative is None
    assert s.energy_terms == {}
    with Results(tmp_path / "unbooked.h5") as f, Results(tmp_path / "rebound.h5") as g:
        assert f.energy() == {} and g.energy() != {}
        force, reference = f.wall(WALL_NAME).force, g.wall(WALL_NAME).force
        assert force is not None and reference is not None and np.any(force.value)
        assert force.value.tobytes() == reference.value.tobytes()
        assert f.provenance()["energy_balance"] == NOT_BOOKED


def test_pinned_chain_closes(tmp_path):
    """The pinned 5-disc bar under its slowly ramped load, the paper's law: its bonds bend
    little, and the law's own work (docs/MODEL.md section 2.5) stays below the tolerance. (The
    sudden load's remainder under the paper's law is 3.4 %: docs/ENERGY.md.)"""
    s = _run(example_case("bar-slow"), tmp_path)
    assert s.energy_balance == "closed"
    assert s.energy_balance_relative < ENERGY_TOLERANCE
    assert s.energy_terms["dashpot"] > 0.0 and s.energy_terms["external_work"] > 0.0
    assert s.energy_terms["tension"] > 0.0


@pytest.mark.parametrize(
    "name",
    [
        "rebound",
        "bar-slow",
        "bar-sudden",
        "tape-ball",
        "slope",
    ],
)
def test_energy_consistent_examples_close(tmp_path, name):
    """Every example but the uniaxial ones under the energy-consistent variant: with it the
    compacted specimen's frictionless pairs spin up under the variant's own torques, its
    rest is not reached by 0.6 s and Type 1 stops on rotation_too_large at 0.703 s
    (docs/ENERGY.md)."""
    s = _run(example_case(name), tmp_path, law="energy-consistent")
    assert s.status == "complete"
    assert s.energy_balance == "closed", s.energy_terms
    assert s.energy_balance_relative < ENERGY_TOLERANCE


def _pair(zeta: float, cohesion: float) -> Simulation:
    """Two d = 0.16 cm discs moved by prescribed velocities (test_bond.py), kn = 1e7."""
    pp = param_table(kn=1e7, ks=0.25e7, zeta_n=zeta, zeta_s=zeta, mu=0.0, cohesion=cohesion)
    half = R + 2.5e-7
    return Simulation(
        x=np.array([[-half, 0.0], [half, 0.0]]),
        radius=np.array([R, R]),
        density=np.array([2.5, 2.5]),
        species=np.array([0, 0]),
        pp=pp,
        pw=np.zeros((1, 0, N_PARAMS)),
        dt=1e-5,
        cons_mask=np.array([ALL, ALL]),
        cons_vel=np.zeros((2, 3)),
    )


def _balance(e: np.ndarray) -> float:
    return float(e[E_KIN] + e[E_ROT] + e[E_ELASTIC] + e[E_DISS] - e[E_WORK])


@pytest.mark.parametrize("zeta", [0.0, 0.2])
def test_pull_off_closes(zeta):
    """A bond built by compression to delta = 0.002 cm and pulled apart at 0.025 cm/s: the
    work of the prescribed motion is the booked terms, the bond's rupture its tension term."""
    sim = _pair(zeta, 1e5)
    e0 = _balance(sim.energy)
    for direction, steps in ((1.0, 8000), (-1.0, 50000)):
        sim.cons_vel[0, 0] = 0.5 * direction * 0.025
        sim.cons_vel[1, 0] = -0.5 * direction * 0.025
        assert sim.advance(steps) == 0
    e = sim.energy
    assert e[E_ELASTIC] == 0.0  # separated
    assert e[E_TENSION] > 0.1 * e[E_WORK]
    assert (e[E_DASHPOT] > 0.0) == (zeta > 0.0)
    assert abs(_balance(e) - e0) < ENERGY_TOLERANCE * e[E_DISS]


def test_dashpot_work_of_a_constant_speed_compression():
    """A disc pressed into a wall at v: each step's dashpot work is eta_n b v^2 dt with
    eta_n = 2 zeta sqrt(m kn / b) and b = 2 sqrt(2 r delta) (eq. 5; v so small that the
    dashpot hardly widens region I), so the run books
    int 2 zeta sqrt(m kn b) v ddelta = 2 zeta v sqrt(m kn) (8 r)^(1/4) (4/5) delta^(5/4)."""
    kn, zeta, dt, s = 2e7, 1.0, 1e-3, 1e-6  # overlap change s per step: v = 1e-3 cm/s
    pw = param_table(kn=kn, ks=0.5e7, zeta_n=zeta, zeta_s=zeta, mu=0.0, cohesion=0.0)
    walls = Walls(["w"], a=np.array([[-1.0, 0.0]]), normal=np.array([[0.0, 1.0]]),
                  tangent=np.array([[1.0, 0.0]]), length=np.array([np.inf]),
                  velocity=np.zeros((1, 2)), active=np.array([1]))  # fmt: skip
    sim = Simulation(
        x=np.array([[0.0, R]]),
        radius=np.array([R]),
        density=np.array([2.5]),
        species=np.array([0]),
        pp=np.zeros((1, 1, N_PARAMS)),
        pw=pw,
        dt=dt,
        walls=walls,
        cons_mask=np.array([ALL]),
        cons_vel=np.array([[0.0, -s / dt, 0.0]]),
    )
    n = 2000
    assert sim.advance(n) == 0
    delta = (n - 1) * s  # the last step evaluated this overlap
    v = s / dt
    expect = 2 * zeta * v * math.sqrt(M * kn) * (8 * R) ** 0.25 * 0.8 * delta**1.25
    assert sim.energy[E_DASHPOT] == pytest.approx(expect, rel=0.01)
    # the prescribed motion's work is what the spring holds and what the dashpot took
    assert abs(_balance(sim.energy)) < 1e-3 * sim.energy[E_WORK]


def test_slip_work_of_a_sliding_block(tmp_path):
    """A disc with its rotation locked, at its static overlap on a wall (mu = 0.5, zeta = 0),
    thrown along it at 10 cm/s, slides for 0.02 s (it would stop at 0.0204 s): the slip work
    booked is mu m g times the distance slid, and the kinetic energy it lost."""
    mu, g, v0, duration = 0.5, 980.0, 10.0, 0.02
    delta_s = 2.7732e-4  # static overlap of a d = 0.16 cm disc on kn = 2e7 under g
    case = {
        "name": "slide",
        "dt": 1e-5,
        "duration": duration,
        "gravity": [0.0, -g],
        "elements": [{"x": 0.0, "y": R - delta_s, "r": R, "vx": v0}],
        "walls": [{"name": "floor", "point": [-10.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {"element_element": FREE, "element_wall": {**WALL, "mu": mu}},
        "stages": [{"name": "slide", "lock_rotation": True}],
        "output": {"every": 100},
    }
    s = run(case, tmp_path / "slide.h5")
    with h5py.File(tmp_path / "slide.h5") as f:
        x = f["particles/elements/position/value"][-1, 0, 0]
        v = f["particles/elements/velocity/value"][-1, 0, 0]
    assert v == pytest.approx(v0 - mu * g * duration, abs=0.05)  # still sliding
    slip = s.energy_terms["slip"]
    assert slip == pytest.approx(mu * M * g * x, rel=0.01)
    assert slip == pytest.approx(0.5 * M * (v0**2 - v**2), rel=0.01)
    assert s.energy_balance_relative < ENERGY_TOLERANCE


def _drift(law: str, dt: float, tmp_path: Path) -> float:
    case = _gas(law, dt)
    s = _run(case, tmp_path)
    assert s.status == "complete"
    total = _total(tmp_path / f"{case['name']}.h5")
    return float(np.max(np.abs(total / total[0] - 1.0)))


def test_elastic_gas_energy_consistent_is_second_order(tmp_path):
    """The energy-consistent variant conserves the gas's energy to O(dt^2): each halving of
    dt cuts the largest drift about four times (its pair records are re-referenced, not
    restarted, while a pair overlaps with an empty region, C2; first order would halve it)."""
    drift = [_drift("energy-consistent", dt, tmp_path) for dt in (2e-5, 1e-5, 5e-6)]
    assert drift[0] < 1e-3
    assert 3.0 < drift[0] / drift[1] < 6.0
    assert 3.0 < drift[1] / drift[2] < 6.0


def test_elastic_gas_paper_law_loses_energy(tmp_path):
    """The paper's law is not conservative when contacts rotate (docs/MODEL.md section 2.5):
    the same gas loses energy, and the loss does not shrink with dt."""
    coarse = _drift("paper", 2e-5, tmp_path)
    fine = _drift("paper", 1e-5, tmp_path)
    assert coarse > 0.05
    assert fine > 0.8 * coarse


@pytest.mark.parametrize("b", [0.3, 0.6, 0.9])
def test_oblique_collision(tmp_path, b):
    """One oblique collision: the paper's law loses energy (the line of centres turns,
    docs/MODEL.md section 2.5; 0.6 %, 2.0 %, 2.2 % at b = 0.3, 0.6, 0.9), the same at a quarter
    of the step; the energy-consistent variant keeps it."""
    loss = []
    for dt in (1e-5, 2.5e-6):
        case = _oblique("paper", dt, b)
        _run(case, tmp_path)
        total = _total(tmp_path / f"{case['name']}.h5")
        loss.append(1.0 - total[-1] / total[0])
    assert loss[0] > 0.003
    assert loss[1] == pytest.approx(loss[0], rel=0.05)
    case = _oblique("energy-consistent", 1e-5, b)
    _run(case, tmp_path)
    total = _total(tmp_path / f"{case['name']}.h5")
    assert abs(total[-1] / total[0] - 1.0) < 1e-4


def test_platen_work_is_its_force_times_its_velocity():
    """A platen moving down at 1 cm/s onto a disc that rests on a base (zeta = 1): the
    external work booked is the sum over the steps of the platen's force times its velocity
    times dt, read from the wall's force step by step, and the balance closes with it."""
    dt, v = 1e-5, 1.0
    walls = Walls(["base", "top"], a=np.array([[-1.0, 0.0], [-1.0, 2 * R + 0.5 * v * dt]]),
                  normal=np.array([[0.0, 1.0], [0.0, -1.0]]),
                  tangent=np.array([[1.0, 0.0], [1.0, 0.0]]), length=np.array([np.inf, np.inf]),
                  velocity=np.array([[0.0, 0.0], [0.0, -v]]), active=np.array([1, 1]))  # fmt: skip
    pw = np.tile(
        param_table(kn=2e7, ks=0.5e7, zeta_n=1.0, zeta_s=1.0, mu=0.0, cohesion=0.0), (1, 2, 1)
    )
    sim = Simulation(
        x=np.array([[0.0, R]]),
        radius=np.array([R]),
        density=np.array([2.5]),
        species=np.array([0]),
        pp=np.zeros((1, 1, N_PARAMS)),
        pw=pw,
        dt=dt,
        walls=walls,
    )
    work = 0.0
    for _ in range(1500):
        assert sim.advance(1) == 0
        # walls.force is the elements' force on the wall: the wall's on them is its opposite
        work -= float(sim.walls.force[1] @ sim.walls.velocity[1]) * dt
    assert sim.energy[E_WORK] > 0.0
    assert sim.energy[E_WORK] == pytest.approx(work, rel=1e-12)
    assert abs(_balance(sim.energy)) < ENERGY_TOLERANCE * sim.energy[E_WORK]


def test_summary_and_file_say_what_was_booked(tmp_path):
    """The summary carries the booked terms and the verdict, an open paper-law balance says
    what its remainder contains, and the file holds each term beside the old datasets."""
    paper = _run(example_case("bar-sudden"), tmp_path)
    booked = {"dashpot", "tension", "slip", "region", "fold"}
    assert set(paper.energy_terms) == booked | {"external_work"}
    assert paper.energy_balance == "open"  # the law's own work: 3.4 % (docs/ENERGY.md)
    assert "rotate" in paper.energy_note and "docs/ENERGY.md" in paper.energy_note
    case = example_case("bar-sudden")
    case["name"] = "bar-sudden-consistent"
    consistent = _run(case, tmp_path, law="energy-consistent")
    assert consistent.energy_balance == "closed" and consistent.energy_note == ""
    with h5py.File(tmp_path / "bar-sudden-consistent.h5") as f:
        e = f["observables/energy"]
        parts = sum(e[k]["value"][-1] for k in sorted(booked))
        assert parts == pytest.approx(e["dissipated"]["value"][-1], rel=1e-12)
        assert e["dashpot"]["value"][-1] == pytest.approx(consistent.energy_terms["dashpot"])
        assert f["parameters/provenance"].attrs["energy_balance"] == "closed"


def test_the_prepared_specimen_closes_from_the_bonding_instant(tmp_path):
    """The uniaxial specimen, paper's law, through its preparation and self-standing stage:
    the balance starts at the bonding instant (the preparation's record restarts are outside
    the law) and closes with the dashpots, slip and region terms booked."""
    s = _run({**example_case("uniaxial-type1"), "duration": 0.8}, tmp_path)
    assert s.stages[:3] == ["compact", "rest", "self-standing"]
    assert s.energy_balance == "closed", s.energy_terms
    assert s.energy_terms["dashpot"] > 0.0


def _rolling_disc(roll: float | None) -> dict:
    """A disc rolling along a floor without slip (mu = 0.89, c = zeta = 0) at 1 cm/s under
    the energy-consistent law; with the anchor's roll bound its wall record folds every
    ``roll`` rad of rolling (C17)."""
    r, delta = 0.08, 1.3866e-4  # about the static overlap of its weight
    wall = {**WALL, "mu": 0.89}
    case = {
        "name": f"rolling-{roll}",
        "dt": 1.0e-6,
        "duration": 0.05,
        "gravity": [0.0, -980.0],
        "elements": [{"x": 0.0, "y": r - delta, "r": r, "vx": 1.0, "omega": -1.0 / r}],
        "walls": [{"name": "floor", "point": [-10.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {"element_element": FREE, "element_wall": wall},
        "output": {"every": 100},
    }
    if roll is not None:
        case["rotation_anchor"] = {"bound": 1.5, "roll": roll}
    return case


def test_the_folds_change_of_the_springs_energy_is_booked(tmp_path):
    """Each C17 fold of the rolling disc gives its springs back energy that no force
    supplied (docs/ENERGY.md): booked as the fold term, the balance closes to a small part of
    it; left out, or half of it left in the region term (as before it had its own term), the
    error would be that part of the fold term."""
    folded = _run(_rolling_disc(0.01), tmp_path, law="energy-consistent")
    fold = folded.energy_terms["fold"]
    assert fold != 0.0
    assert abs(folded.energy_balance_error) < 0.01 * abs(fold), folded.energy_terms
    assert folded.energy_balance == "closed"
    plain = _run(_rolling_disc(None), tmp_path, law="energy-consistent")
    assert plain.energy_terms["fold"] == 0.0
