"""Builds for a scene's parts (cem_core.jit.specialize): the parts a scene uses, the same
results to the bit as the build that runs any scene, and nothing compiled for a part the
scene lacks."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cem_core.contact import law
from cem_core.contact import layout as lay
from cem_core.contact.pair import pair_coefficients
from cem_core.dynamics.books import E_DISS, E_ELASTIC
from cem_core.dynamics.system import Simulation, Walls
from cem_core.jit import PARTS, specialize

ROOT = Path(__file__).resolve().parents[2]
PRM = dict(kn=1e7, ks=2.5e6, zeta_n=0.5, zeta_s=0.5)  # the constants but mu and cohesion


def _floor(n_walls: int = 1) -> Walls:
    """n_walls horizontal lines y = 0 (normal +y)."""
    a = np.zeros((n_walls, 2))
    normal = np.tile([0.0, 1.0], (n_walls, 1))
    tangent = np.tile([1.0, 0.0], (n_walls, 1))
    return Walls(
        [f"w{k}" for k in range(n_walls)],
        a,
        normal,
        tangent,
        np.full(n_walls, np.inf),
        np.zeros((n_walls, 2)),
        np.ones(n_walls, np.int64),
    )


def _sim(n: int, mu: float, c: float, walls: bool, **kw: object) -> Simulation:
    """n discs of r = 0.1 cm in a row, just touching, above a floor."""
    row = lay.pack_params(dict(PRM, mu=mu, cohesion=c))
    x = np.stack([0.2 * np.arange(n) * 0.999, np.full(n, 0.0999)], axis=1)
    return Simulation(
        x=x,
        radius=np.full(n, 0.1),
        density=np.full(n, 2.5),
        species=np.zeros(n, np.int64),
        pp=row.reshape(1, 1, -1),
        pw=row.reshape(1, 1, -1) if walls else np.zeros((1, 0, lay.N_PARAMS)),
        dt=1e-6,
        walls=_floor() if walls else None,
        gravity=(0.0, -980.0),
        **kw,  # type: ignore[arg-type]
    )


def _off(parts: dict[str, bool]) -> set[str]:
    return {name for name, on in parts.items() if not on}


def test_parts_follow_the_scene() -> None:
    assert set(_sim(2, 0.3, 1e5, True).parts()) == set(PARTS)
    one = _sim(1, 0.0, 0.0, True)
    assert _off(one.parts()) == set(PARTS) - {"WITH_WALLS", "WITH_ENERGY"}
    # a disc alone meets no other: the pair class's cohesion and friction are not used
    assert _off(_sim(1, 0.5, 1e5, False).parts()) == set(PARTS) - {"WITH_ENERGY"}
    # ... but the walls' are
    assert _off(_sim(1, 0.5, 1e5, True).parts()) == set(PARTS) - {
        "WITH_WALLS",
        "WITH_COHESION",
        "WITH_FRICTION",
        "WITH_ENERGY",
    }
    booked = _off(_sim(2, 0.3, 1e5, True).parts())
    assert _off(_sim(2, 0.3, 1e5, True, book_energy=False).parts()) == booked | {"WITH_ENERGY"}
    bonded = _sim(3, 0.0, 1e5, False, parallel=True)
    assert _off(bonded.parts()) == {
        "WITH_WALLS",
        "WITH_LOADS",
        "WITH_FRICTION",
        "WITH_SAMPLED",
        "WITH_LANES_FRICTIONLESS",
        "WITH_LANES_FRICTIONAL",
    }
    frictional = _sim(3, 0.4, 0.0, True)
    assert frictional.parts()["WITH_LANES_FRICTIONAL"]
    assert not frictional.parts()["WITH_COHESION"]
    # lanes serve exact integration under the paper's law only, and no Type 3 bonded rows
    for kw in ({"n_sample": 8}, {"variant": lay.VARIANT_CONSISTENT}, {"use_c0": True}):
        parts = _sim(3, 0.0, 1e5, True, **kw).parts()
        assert not parts["WITH_LANES"] and not parts["WITH_LANES_BONDED"], kw
    assert _sim(3, 0.0, 0.0, True, n_sample=8).parts()["WITH_SAMPLED"]


def test_a_stage_that_adds_cohesion_selects_its_build() -> None:
    sim = _sim(3, 0.0, 0.0, True)
    assert not sim.parts()["WITH_COHESION"]
    sim.pp[..., lay.P_C] = 1e5
    assert sim.parts()["WITH_COHESION"] and sim.parts()["WITH_LANES_BONDED"]


def _states(rng: np.random.Generator, n: int) -> list[tuple[tuple[float, ...], float]]:
    """(coefficients now and at t - dt, b_prev) of random pair contacts."""
    out = []
    for _ in range(n):
        r_i, r_j = rng.uniform(0.05, 0.2, 2)
        delta = rng.uniform(-5e-4, 3e-3)
        th = rng.uniform(-0.05, 0.05, 2)
        cur, _, _ = pair_coefficients(delta, th[0], th[1], r_i, r_j)
        prev, _, _ = pair_coefficients(
            delta - rng.uniform(-3e-5, 3e-5), *(th - rng.uniform(-1e-3, 1e-3, 2)), r_i, r_j
        )
        w = math.sqrt(2 * r_i * r_j / (r_i + r_j) * 3e-3)
        out.append((tuple(cur) + tuple(prev), float(rng.choice([0.0, w]))))
    return out


@pytest.mark.parametrize(
    ("mu", "c", "n_sample"),
    [(0.0, 0.0, 0), (0.5, 0.0, 0), (0.0, 1e5, 0), (0.0, 0.0, 16)],
    ids=["frictionless", "frictional", "bonded", "sampled"],
)
def test_the_law_of_a_build_gives_the_same_bits(mu: float, c: float, n_sample: int) -> None:
    """law.evaluate against its twin for the parts these constants use, on random states
    (region III = the compressive width for a bonded contact)."""
    parts = {
        "WITH_COHESION": c != 0.0,
        "WITH_FRICTION": mu != 0.0,
        "WITH_SAMPLED": n_sample > 0,
    }
    twin = specialize(law.evaluate, parts)
    assert twin is not law.evaluate
    prm = lay.pack_params(dict(PRM, mu=mu, cohesion=c))
    rng = np.random.default_rng(11)
    for coef, b_prev in _states(rng, 300):
        iii = np.zeros(2 * lay.MAX_INTERVALS)
        n_iii = 0
        if c and b_prev > 0.0:
            iii[:2] = (-0.6 * b_prev, 0.6 * b_prev)
            n_iii = 1
        prior = law.RegionInputs(b_prev, iii, n_iii, np.zeros(2 * lay.MAX_INTERVALS), 0, False)
        results = []
        for fn in (law.evaluate, twin):
            res = np.zeros(lay.N_RES)
            work = np.zeros(law.WORK)
            fn(coef, prm, 0.08, 1e-5, prior, n_sample, res, work)
            results.append((res.tobytes(), work[law.W_REGION :].tobytes()))
        assert results[0] == results[1]


BOOKED_COLUMNS = (
    lay.R_DISS,
    lay.R_TENSION,
    lay.R_SLIP,
    lay.R_REGION,
    lay.R_QN,
    lay.R_QNX,
    lay.R_QS,
    lay.R_QSX,
    lay.R_UN,
    lay.R_OLD,
)
"""The result columns that only the energy booking writes (WITH_ENERGY)."""


@pytest.mark.parametrize(("mu", "c"), [(0.0, 0.0), (0.5, 0.0), (0.0, 1e5)])
def test_the_law_without_the_booking_gives_the_same_forces(mu: float, c: float) -> None:
    """law.evaluate without WITH_ENERGY: the forces, moments, U, widths and the new region
    are the full law's bits; the booked columns stay 0 (and are not all 0 in the full law)."""
    parts = {"WITH_COHESION": c != 0.0, "WITH_FRICTION": mu != 0.0, "WITH_SAMPLED": False}
    booked = specialize(law.evaluate, parts)
    unbooked = specialize(law.evaluate, {**parts, "WITH_ENERGY": False})
    assert unbooked is not booked
    prm = lay.pack_params(dict(PRM, mu=mu, cohesion=c))
    kept = [k for k in range(lay.N_RES) if k not in BOOKED_COLUMNS]
    some_booked = 0
    for coef, b_prev in _states(np.random.default_rng(5), 300):
        iii = np.zeros(2 * lay.MAX_INTERVALS)
        n_iii = 0
        if c and b_prev > 0.0:
            iii[:2] = (-0.6 * b_prev, 0.6 * b_prev)
            n_iii = 1
        prior = law.RegionInputs(b_prev, iii, n_iii, np.zeros(2 * lay.MAX_INTERVALS), 0, False)
        out = []
        for fn in (booked, unbooked):
            res = np.zeros(lay.N_RES)
            work = np.zeros(law.WORK)
            fn(coef, prm, 0.08, 1e-5, prior, 0, res, work)
            out.append((res, work[law.W_REGION :].copy()))
        (res_b, reg_b), (res_u, reg_u) = out
        assert res_b[kept].tobytes() == res_u[kept].tobytes()
        assert reg_b.tobytes() == reg_u.tobytes()
        assert not np.any(res_u[list(BOOKED_COLUMNS)])
        some_booked += bool(np.any(res_b[list(BOOKED_COLUMNS)]))
    assert some_booked > 0


def _moving(n: int, mu: float, c: float, walls: bool, **kw: object) -> Simulation:
    """:func:`_sim` at dt = 2e-5 s with the discs thrown down and towards each other,
    spinning, so that the contacts load, shear and (with friction) slip."""
    sim = _sim(n, mu, c, walls, **kw)
    sim.dt = 2e-5
    sim.v[:, 0] = np.linspace(6.0, -4.0, n)
    sim.v[:, 1] = -3.0
    sim.omega[:] = np.linspace(20.0, -10.0, n)
    return sim


MOVING_SCENES = pytest.mark.parametrize(
    ("n", "mu", "c", "walls"),
    [(4, 0.4, 1e5, True), (4, 0.0, 0.0, False)],
    ids=["bonded-frictional-walls", "frictionless-pairs"],
)
"""The scenes of :func:`_moving` that the build comparisons step: bonded, frictional and with
walls, and frictionless pairs alone."""


@MOVING_SCENES
def test_a_scene_s_own_build_gives_the_bits_of_the_full_build(
    n: int, mu: float, c: float, walls: bool
) -> None:
    """The same steps with the build of all parts and with the scene's own (pruned) build:
    positions, velocities, rotations, contact histories and results agree to the bit."""
    full, own = _moving(n, mu, c, walls), _moving(n, mu, c, walls)
    full.build = dict.fromkeys(PARTS, True)
    own.build = {}
    assert _off(own.build_parts()) and not _off(full.build_parts())
    touching = 0
    for _ in range(10):
        for sim in (full, own):
            assert sim.advance(50) == 0
        touching = max(touching, int(np.count_nonzero(own.pairs.res[:, lay.R_B])))
    for name in ("x", "v", "alpha", "omega", "energy"):
        assert getattr(full, name).tobytes() == getattr(own, name).tobytes(), name
    for table in ("pairs", "wall_rows"):
        a, b = getattr(full, table), getattr(own, table)
        assert a.hist.tobytes() == b.hist.tobytes() and a.res.tobytes() == b.res.tobytes()
    assert touching > 0  # the discs met


@MOVING_SCENES
def test_a_scene_without_the_booking_moves_as_with_it(
    n: int, mu: float, c: float, walls: bool
) -> None:
    """The same steps with and without the energy booking (output.energy off): the same
    positions, velocities and rotations to the bit, and nothing booked without it."""
    booked, unbooked = _moving(n, mu, c, walls), _moving(n, mu, c, walls, book_energy=False)
    unbooked.build = {}  # its own build, not the suite's build of all parts
    assert not unbooked.build_parts()["WITH_ENERGY"]
    for _ in range(10):
        for sim in (booked, unbooked):
            assert sim.advance(50) == 0
    for name in ("x", "v", "alpha", "omega"):
        assert getattr(booked, name).tobytes() == getattr(unbooked, name).tobytes(), name
    assert booked.energy[E_DISS] > 0.0
    assert unbooked.energy[E_DISS] == 0.0
    assert unbooked.energy[E_ELASTIC] == booked.energy[E_ELASTIC]


_PROBE = """
import json, sys
import numpy as np
from numba.core import event
from tests.unit.test_parts import _sim

compiled = []

class Record(event.Listener):
    def on_start(self, ev):
        d = ev.data["dispatcher"]
        compiled.append([d.py_func.__qualname__, bool(d.targetoptions.get("parallel"))])

    def on_end(self, ev):
        pass

event.register("numba:compile", Record())
sim = _sim(1, 0.0, 0.0, True)
sim.v[0, 1] = -1.0
assert sim.advance(20) == 0
assert sim.wall_rows.res[0, 0] != 0.0 or sim.x[0, 1] < 0.1  # the disc met the floor
print(json.dumps(compiled))
"""


def test_a_disc_on_a_wall_compiles_no_other_part(tmp_path: Path) -> None:
    """With an empty cache, one frictionless disc on a wall compiles the wall rows and the
    step, and none of the pair rows, lanes, split, sampled law, pair search or threads."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}
    env.pop("CEM_BUILD", None)  # the scene's own build, not the suite's build of all parts
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(_PROBE)],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    compiled = json.loads(out.stdout.strip().splitlines()[-1])
    names = {name.split("__")[0] for name, _ in compiled}
    assert {"wall_block", "advance", "row_law"} <= names, names
    absent = {
        "pair_block",
        "gather_lanes",
        "lane_law",
        "bonded_lane_law",
        "frictional_lane_law",
        "_split",
        "_frictional",
        "_pieces",
        "_sampled",
        "build_pairs_parallel",
        "tally_pairs",
    }
    assert not names & absent, names & absent
    assert not [name for name, parallel in compiled if parallel]


def test_a_subprocess_shares_its_parent_s_kernel_cache(tmp_path: Path) -> None:
    """A process started with the NUMBA_CACHE_DIR that cem_core.jit set (the kernel cache
    itself) uses that directory, not a second cache nested inside it."""
    show = "import cem_core.jit as j; print(j.CACHE_DIR)"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(ROOT)}
    first = subprocess.run(
        [sys.executable, "-c", show], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert Path(first).parent == tmp_path and Path(first).name.startswith("cem-")
    env["NUMBA_CACHE_DIR"] = first
    child = subprocess.run(
        [sys.executable, "-c", show], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert child == first
