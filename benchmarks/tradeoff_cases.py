"""The cases of the speed-accuracy benchmark (``benchmarks/tradeoff.py``, issue 6).

Each ``*_point`` function runs one point of the grid (time step ``dt``, integration
``n_sample``: 0 = exact, N = N sampled cells; ``law``: "paper" or "energy-consistent") and
returns a :class:`Point` with the measured values, the cost and the stability of the run.
Errors against references are filled in by the caller (the references are runs or closed
forms, see each function).

Cost is CPU time (``time.process_time``) of the stepping alone, single thread
(``parallel=False``), after a warm-up that loads every kernel; wall time is recorded next to
it, as the machine is shared. Set-ups are copied from the validation tests (named at each
function) rather than imported, because the tests' helpers assert as they go.
"""

from __future__ import annotations

import copy
import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cem_core import example_case, run
from cem_core.balance import EnergyBalance
from cem_core.contact import layout as lay
from cem_core.contact.layout import VARIANT_CONSISTENT, VARIANT_PAPER
from cem_core.dynamics.books import E_DISS, E_WORK, T_COUNT
from cem_core.dynamics.integrate import FIX_ROT, FIX_X, FIX_Y, PRESCRIBED
from cem_core.dynamics.system import Loads, Simulation
from cem_core.errors import NumericalError
from cem_core.examples import uniaxial
from cem_core.io import Results
from cem_core.loader import load_case
from cem_core.runner import build_simulation, prepare
from cem_core.scene import build_scene
from cem_core.stability import running_limit
from cem_core.status import raise_for_status
from cem_core.timestep import critical_dt

PAPER_DT = 2.5e-5  # s, the paper's step for the Table 1 constants
R = 0.08  # cm, d = 0.16 discs in the rebound, pull-off and chain cases
M_EL = 2.5 * math.pi * R * R
# t_c = 2 (delta_max / v) int_0^1 (1 - u^{5/2})^{-1/2} du = 2.9433 delta_max / v (§4a)
TC_FACTOR = 2.0 * math.sqrt(math.pi) * math.gamma(1.4) / math.gamma(0.9)
ENERGY_GROWTH = 10.0  # the runner's default guards.energy_growth
UNSTABLE_BALANCE = 0.5  # an energy balance error above half the energy scale: unstable


@dataclass
class Point:
    case: str
    law: str
    dt: float
    critical_dt: float
    n_sample: int
    values: dict[str, float]
    cpu_s: float
    wall_s: float
    steps: int
    contact_steps: float
    stable: bool
    note: str = ""
    energy_rel: float = math.nan
    errors: dict[str, float] = field(default_factory=dict)
    raw_errors: dict[str, float] = field(default_factory=dict)  # before a floor is removed

    @property
    def integration(self) -> str:
        return "exact" if self.n_sample == 0 else f"sampled {self.n_sample}"

    @property
    def dt_frac(self) -> float:
        return self.dt / self.critical_dt

    @property
    def max_error(self) -> float:
        return max(self.errors.values()) if self.errors else math.nan


def variant_of(law: str) -> int:
    return VARIANT_CONSISTENT if law == "energy-consistent" else VARIANT_PAPER


def _clock() -> tuple[float, float]:
    return time.process_time(), time.perf_counter()


def balance_from_now(sim: Simulation) -> EnergyBalance:
    """The runner's energy balance (:class:`cem_core.balance.EnergyBalance`), its origin now."""
    bal = EnergyBalance(sim)
    bal()
    return bal


def sim_from_scene(case: Any, scene: Any, dt: float) -> Simulation:
    """The Simulation ``cem_core.runner.run`` builds for a case, serial."""
    return build_simulation(case, scene, dt, parallel=False)


def _integration(case: dict[str, Any], n_sample: int) -> None:
    case["integration"] = "exact" if n_sample == 0 else "sampled"
    if n_sample:
        case["integration_points"] = n_sample


# --------------------------------------------------------------------------------------------
# rebound: the `rebound` example through cem_core.run (docs/MODEL.md, §4b)
# --------------------------------------------------------------------------------------------
def rebound_case(zeta: float, dt: float, n_sample: int, law: str, every: int = 1) -> dict[str, Any]:
    """The ``rebound`` example (d = 0.16 disc at 1 cm/s onto a wall, kn = 2e7, c = mu = g = 0)
    with wall zeta_n = zeta_s = zeta, the first contact step at delta_1 = v dt / 2 (as in the
    example and tests/validation/test_impact.py), and a frame every ``every`` steps (and at
    the end)."""
    case = example_case("rebound")
    case["dt"] = dt
    case["elements"][0]["y"] = R + 0.5 * dt
    ew = case["contacts"]["element_wall"]
    ew["zeta_n"] = ew["zeta_s"] = zeta
    _integration(case, n_sample)
    case["law"] = law
    case["duration"] = max(0.006, 12 * dt)  # time to leave the wall after V'/V >= 0.03
    case["output"] = {"every": every, "events": False}
    return case


def contact_time(deltas: np.ndarray, dt: float) -> float:
    """Time with delta > 0: enters at dt/2 by construction, exit by linear interpolation
    (copied from tests/validation/test_impact.py)."""
    pos = np.flatnonzero(deltas > 0.0)
    if len(pos) == 0 or pos[-1] + 1 >= len(deltas):
        return math.nan
    k = pos[-1]
    t_out = (k + deltas[k] / (deltas[k] - deltas[k + 1])) * dt
    return t_out - 0.5 * dt


def closed_form_impact(kn: float = 2e7, m_eff: float = M_EL, r_star: float = R, v: float = 1.0):
    """(delta_max [cm], t_c [s]) of an elastic normal impact (docs/MODEL.md"""
    delta_max = (15.0 * m_eff * v * v / (16.0 * kn * math.sqrt(2.0 * r_star))) ** 0.4
    return delta_max, TC_FACTOR * delta_max / v


def rebound_point(
    zeta: float, dt: float, n_sample: int, law: str, tmp: Path, every: int = 1, timed: bool = True
) -> Point:
    """V'/V, contact time and delta_max of one wall impact, run by ``cem_core.run``.

    dt above critical_dt runs with ``allow_unstable: true`` (the runner refuses it otherwise).
    With ``every = 1`` the run writes a frame every step (for the contact time), so its own
    wall time is mostly output; the cost is timed separately on the same Simulation
    (``advance(steps)`` in one call, repeated to at least 20 ms of CPU)."""
    case = rebound_case(zeta, dt, n_sample, law, every)
    crit = float(critical_dt(load_case(case)))
    case["allow_unstable"] = bool(dt > crit)
    out = tmp / "rebound.h5"
    stable, note, summary = True, "", None
    try:
        summary = run(case, out)
    except NumericalError as exc:
        stable, note = False, f"{type(exc).__name__}"
    with Results(out) as res:
        y = res.positions()[:, 0, 1]
        vy = res.velocities()[:, 0, 1]
        count = res.contacts()["count"].value
        bal = res.energy()["balance_error"].value
    deltas = R - y
    v_ratio = float(vy[-1])
    t_c = contact_time(deltas, dt) if every == 1 else math.nan
    if not (deltas[-1] < 0.0 and vy[-1] > 0.0):
        note = (note + "; " if note else "") + "disc still on the wall at the end"
    energy = summary.energy_balance_relative if summary else abs(float(bal[-1])) / 0.5 / M_EL
    if v_ratio > 1.0 + (1e-2 if zeta == 0.0 else 0.0):
        stable = False
        note = (note + "; " if note else "") + "V'/V > 1: energy created"
    steps = summary.steps if summary else len(y) - 1
    # cost: the same scene stepped without output
    loaded = load_case(case)
    scene = build_scene(loaded)
    cpu = wall = 0.0
    reps = 0
    while timed and cpu < 0.02 and reps < 1000:
        sim = sim_from_scene(loaded, scene, dt)
        c0, w0 = _clock()
        sim.advance(steps)
        c1, w1 = _clock()
        cpu, wall, reps = cpu + c1 - c0, wall + w1 - w0, reps + 1
    return Point(
        case=f"rebound zeta={zeta:g}",
        law=law,
        dt=dt,
        critical_dt=crit,
        n_sample=n_sample,
        values={"v_ratio": v_ratio, "t_c": t_c, "delta_max": float(deltas.max())},
        cpu_s=cpu / max(reps, 1),
        wall_s=wall / max(reps, 1),
        steps=steps,
        contact_steps=float(count[1:].sum()) * every,
        stable=stable,
        note=note,
        energy_rel=energy,
    )


# --------------------------------------------------------------------------------------------
# bonded pull-off (docs/MODEL.md, set-up of tests/validation/test_bond.py
# --------------------------------------------------------------------------------------------
KN, KS, C = 1e7, 0.25e7, 1e5
RS = R / 2
# cm/s relative speed: about the platen speed of the paper's compression tests (1 cm/s), and
# deliberately not commensurate with c/kn: the peak then falls between two steps, as in a run
V_PULL = 0.9
ALL = FIX_X | FIX_Y | FIX_ROT | PRESCRIBED


def pull_off_closed_form(d0: float) -> float:
    """Peak tension [dyn] of a bond built at d0 and pulled monotonically (§4c)."""
    if d0 >= C / (2 * KN):  # ductile: (4/3) c sqrt(r* c / kn) at delta = -c/(2 kn)
        return 4.0 / 3.0 * C * math.sqrt(RS * C / KN)
    a0 = math.sqrt(2 * RS * d0)  # brittle: the onset of edge failure
    return 2 * a0 * (C - 2.0 / 3.0 * KN * d0)


def pull_off_critical_dt() -> float:
    """critical_dt of the pair as a case (two free d = 0.16 discs closing at V_PULL, zeta 0)."""
    case = {
        "dt": "auto",
        "duration": 1.0,
        "elements": [
            {"x": -R - 1e-3, "y": 0.0, "r": R, "vx": 0.5 * V_PULL},
            {"x": R + 1e-3, "y": 0.0, "r": R, "vx": -0.5 * V_PULL},
        ],
        "contacts": {
            "element_element": {
                "kn": KN,
                "ks": KS,
                "zeta_n": 0.0,
                "zeta_s": 0.0,
                "mu": 0.0,
                "cohesion": C,
            }
        },
    }
    return float(critical_dt(load_case(case)))


def _pair(dt: float, n_sample: int, law: str) -> Simulation:
    s = V_PULL * dt
    pp = np.array([[[KN, KS, 0.0, 0.0, 0.0, C]]])
    half = R + s  # delta(0) = -2 s: every evaluated delta is a multiple of s
    return Simulation(
        x=np.array([[-half, 0.0], [half, 0.0]]),
        radius=np.array([R, R]),
        density=np.array([2.5, 2.5]),
        species=np.array([0, 0]),
        pp=pp,
        pw=np.zeros((1, 0, 6)),
        dt=dt,
        cons_mask=np.array([ALL, ALL]),
        cons_vel=np.zeros((2, 3)),
        n_sample=n_sample,
        variant=variant_of(law),
    )


def _pair_delta(sim: Simulation) -> float:
    return 2 * R - (sim.x[1, 0] - sim.x[0, 0])


def _drive(sim: Simulation, direction: float) -> None:
    sim.cons_vel[0, 0] = 0.5 * direction * V_PULL
    sim.cons_vel[1, 0] = -0.5 * direction * V_PULL


def pull_off_point(d0: float, dt: float, n_sample: int, law: str, crit: float) -> Point:
    """Build a bond at delta0 ~ d0 with prescribed velocities, pull at V_PULL until the contact
    region vanishes; the peak tension and the delta0 reached (the last evaluated overlap, within
    s/2 of d0; the closed form is taken at it). Every degree of freedom is prescribed, so dt
    enters only through the overlap change per step s = V_PULL dt (stability is not at stake)."""
    s = V_PULL * dt
    n_in = round((d0 + 2 * s) / s)
    n_out = round((d0 + 2 * C / KN) / s)  # far enough past -c/kn

    def go(stepwise: bool) -> tuple[Simulation, float, int, float, float]:
        sim = _pair(dt, n_sample, law)
        bal = balance_from_now(sim)
        peak, contact_steps, bad = 0.0, 0, 0
        _drive(sim, +1.0)
        if not stepwise:
            bad |= sim.advance(n_in)
            _drive(sim, -1.0)
            bad |= sim.advance(n_out)
            return sim, 0.0, 0, bal.relative(), bad
        for k in range(n_in + n_out):
            if k == n_in:
                _drive(sim, -1.0)
                reached[0] = _pair_delta(sim)  # evaluated by the next step
            bad |= sim.advance(1)
            res = sim.pairs.res[0] if len(sim.pairs.res) else None
            if res is not None and res[lay.R_B] > 0.0:
                contact_steps += 1
                peak = max(peak, -res[lay.R_FN])
        return sim, peak, contact_steps, bal.relative(), bad

    reached = [math.nan]
    sim, peak, contact_steps, energy, bad = go(True)
    cpu = wall = 0.0
    reps = 0
    while cpu < 0.02 and reps < 1000:
        c0, w0 = _clock()
        go(False)
        c1, w1 = _clock()
        cpu, wall, reps = cpu + c1 - c0, wall + w1 - w0, reps + 1
    return Point(
        case=f"pull-off d0={d0:g}",
        law=law,
        dt=dt,
        critical_dt=crit,
        n_sample=n_sample,
        values={
            "peak": peak,
            "d0": reached[0],
            "work": float(sim.energy[E_WORK]),  # erg/cm, done on the pair from the start
            "dissipated": float(sim.energy[E_DISS]),
            "separated": float(len(sim.pairs.res) == 0 or sim.pairs.res[0, lay.R_B] == 0.0),
        },
        cpu_s=cpu / reps,
        wall_s=wall / reps,
        steps=n_in + n_out,
        contact_steps=float(contact_steps),
        stable=bad == 0,
        note="" if bad == 0 else f"status {bad}",
        energy_rel=energy,
    )


# --------------------------------------------------------------------------------------------
# 5-disc chain (docs/MODEL.md, set-up of tests/validation/test_bar.py
# --------------------------------------------------------------------------------------------
D0 = 0.005
B = 2 * math.sqrt(2 * (R / 2) * D0)  # 0.04 cm
K_THETA = KN * B**3 / 12  # 53.333 dyn cm/rad
K_S = KS * B  # 1.0e5 dyn/cm
CHAIN_D = 2 * R - D0 / 3
CHAIN_CLOSED = 5 * CHAIN_D**2 / (4 * K_THETA) + 1 / K_S  # pinned: 5.9757e-4 cm/dyn
CHAIN_P = 0.1  # dyn
CHAIN_SETTLE = 2.0  # s, as the test (the pinned chain's slowest mode is lightly damped)
BUILD_DT = 5e-5  # s, of the prescribed bond build (zeta = 0: dt only labels the steps)


def _verdict(bad: int, guard: str, sim: Simulation, bal: EnergyBalance) -> tuple[bool, str]:
    """(stable, note) of a run: its status bits, the energy guard, then the balance error."""
    if bad:
        try:
            raise_for_status(bad, sim.step, sim.time)
        except NumericalError as exc:
            return False, type(exc).__name__
        return False, ""
    if guard:
        return False, guard
    if bal.relative() > UNSTABLE_BALANCE:
        return False, f"energy balance error > {UNSTABLE_BALANCE}"
    return True, ""


def chain_critical_dt() -> float:
    """critical_dt of the ``bar-slow`` example (the same 5 bonded discs, Table 1, zeta 1)."""
    return float(critical_dt(load_case(example_case("bar-slow"))))


def _bonded_row(n: int, n_sample: int, law: str) -> Simulation:
    """n discs in a row, each neighbour pair bonded at delta0 and relaxed to delta0/3 by
    prescribed motion (copied from tests/validation/test_bar.py, without its asserts)."""
    s = D0 / 9000
    start = 2 * R + 2 * s  # delta = -2 s
    pp = np.array([[[KN, KS, 0.0, 0.0, 0.0, C]]])
    mid = 0.5 * (n - 1)
    sim = Simulation(
        x=np.array([[k * start, 0.0] for k in range(n)]),
        radius=np.full(n, R),
        density=np.full(n, 2.5),
        species=np.zeros(n, np.int64),
        pp=pp,
        pw=np.zeros((1, 0, 6)),
        dt=BUILD_DT,
        cons_mask=np.full(n, ALL),
        cons_vel=np.zeros((n, 3)),
        n_sample=n_sample,
        variant=variant_of(law),
    )
    speed = s / BUILD_DT

    def move(direction: float, steps: int) -> None:
        sim.cons_vel[:, 0] = -direction * speed * (np.arange(n) - mid)
        if sim.advance(steps):
            raise RuntimeError("bond build failed")

    move(+1.0, 9002)
    move(-1.0, 6000)
    sim.cons_vel[:] = 0.0
    if sim.advance(1):
        raise RuntimeError("bond build failed")
    return sim


def chain_point(dt: float, n_sample: int, law: str, crit: float) -> Point:
    """Pinned 5-disc chain, P = 0.1 dyn on the middle disc (ramp 0.05 s), zeta = 1, settled for
    2 s at step dt; the mid deflection per unit load. The bond build (prescribed motion, zeta 0)
    runs at a fixed 5e-5 s in the same integration mode and law."""
    sim = _bonded_row(5, n_sample, law)
    b_built = float(np.mean(sim.pairs.res[sim.pairs.res[:, lay.R_B] > 0.0, lay.R_B]))
    sim.pp[..., lay.P_ZETA_N] = 1.0
    sim.pp[..., lay.P_ZETA_S] = 1.0
    end = FIX_X | FIX_Y
    sim.cons_mask[:] = [end, 0, 0, 0, end]
    sim.cons_vel[:] = 0.0
    sim.v[:] = 0.0
    sim.omega[:] = 0.0
    sim.dt = dt
    y0 = sim.x[2, 1]
    sim.loads = Loads(
        element=np.array([2]),
        force=np.array([[0.0, -CHAIN_P, 0.0]]),
        t0=np.array([sim.time]),
        ramp=np.array([0.05]),
    )
    limit = running_limit(sim)
    bal = balance_from_now(sim)
    steps = round(CHAIN_SETTLE / dt)
    chunks = 20
    trace, bad, guard = [], 0, ""
    cpu = wall = 0.0
    start = sim.step
    for k in range(chunks):
        n = steps * (k + 1) // chunks - steps * k // chunks
        c0, w0 = _clock()
        bad = sim.advance(n)
        c1, w1 = _clock()
        cpu, wall = cpu + c1 - c0, wall + w1 - w0
        if bad:
            break
        trace.append((y0 - sim.x[2, 1]) / CHAIN_P)
        err, scale = bal()
        if not math.isfinite(err) or err > ENERGY_GROWTH * max(scale, 1e-300):
            guard = "EnergyBlowUp"
            break
    stable, note = _verdict(bad, guard, sim, bal)
    if dt > limit:
        note = (note + "; " if note else "") + f"dt > running limit {limit:.3g} s"
    last = trace[-5:] if len(trace) >= 5 else [math.nan]
    res = sim.pairs.res
    broken = bool(np.any(res[:, lay.R_WBREAK] > 0.0))
    return Point(
        case="chain 5 pinned",
        law=law,
        dt=dt,
        critical_dt=crit,
        n_sample=n_sample,
        values={
            "deflection": trace[-1] if trace and stable else math.nan,
            "wander": float(np.ptp(last) / CHAIN_CLOSED) if stable else math.nan,
            "b": b_built,
            "broken": float(broken),
            "running_limit": limit,
        },
        cpu_s=cpu,
        wall_s=wall,
        steps=sim.step,
        contact_steps=4.0 * (sim.step - start),
        stable=stable,
        note=note,
        energy_rel=bal.relative(),
    )


# --------------------------------------------------------------------------------------------
# uniaxial Type 1, reduced specimen (the `uniaxial-type1` example, 60 discs)
# --------------------------------------------------------------------------------------------
UNIAXIAL = {"kind": 1, "count": 60}
PH_SAMPLE = 1e-4  # s between P-H samples (1e-4 cm of platen travel)


@dataclass
class Specimen:
    """The prepared specimen: the state at the start of the compress stage."""

    paused: Any
    critical_dt: float
    prep_cpu_s: float

    @property
    def case(self) -> Any:
        return self.paused.case

    @property
    def sim(self) -> Simulation:
        return self.paused.sim


def prepare_specimen() -> Specimen:
    """Preparation and self-standing stage of ``uniaxial(1, count=60)`` at the paper's dt with
    exact integration and the paper's law, by ``cem_core.runner.prepare`` (as ``run`` does
    them). Every grid point starts its compression from this one state: the packing is
    chaotic, so a per-point preparation would compare different packings."""
    case = load_case(uniaxial(**UNIAXIAL))
    c0, _ = _clock()
    with tempfile.TemporaryDirectory() as tmp:
        paused = prepare(case, "compress", Path(tmp) / "prepared.h5")
    crit = float(critical_dt(case, build_scene(case)))
    return Specimen(paused, crit, _clock()[0] - c0)


def uniaxial_point(spec: Specimen, dt: float, n_sample: int, law: str) -> Point:
    """The compress stage (platen touch, 1 cm/s; the example's stop: the platen travel, or P
    below a fraction of its peak after some travel) at step dt, integration n_sample and law,
    from the prepared state.
    The runner's guards are applied between chunks: a failure status or an energy error above
    10x the energy scale stops the run (unstable); dt above the running limit of the current
    contacts is noted (the runner stops there unless ``allow_unstable: true``)."""
    sim = copy.deepcopy(spec.sim)
    sim.dt = dt
    sim.n_sample = n_sample
    sim.variant = variant_of(law)
    stage = spec.paused.start("compress", sim, spec.case.model_copy(update={"law": law}))
    top, base = sim.walls.names.index("top"), sim.walls.names.index("base")
    a0 = sim.walls.a[top].copy()
    h0 = float((sim.walls.a[top] - sim.walls.a[base]) @ sim.walls.normal[base])
    bal = balance_from_now(sim)
    every = max(1, round(PH_SAMPLE / dt))
    stop = stage.stop
    wall_travel = stop.wall_travel[1] if stop and stop.wall_travel else math.inf
    drop = stop.load_drop if stop and stop.load_drop else 0.0
    drop_after = stop.load_drop_after if stop else 0.0
    speed = float(np.hypot(*sim.walls.velocity[top]))
    max_steps = round(min(wall_travel / speed, spec.case.duration) / dt) + every
    H, P = [h0], [0.0]
    peak, contact_steps, steps = 0.0, 0.0, 0
    cpu = wall = 0.0
    bad, guard, over_limit, next_check = 0, "", math.inf, 0
    while steps < max_steps:
        c0, w0 = _clock()
        bad = sim.advance(every)
        c1, w1 = _clock()
        cpu, wall = cpu + c1 - c0, wall + w1 - w0
        steps += every
        contact_steps += every * float(sim.tally[T_COUNT])
        if bad:
            break
        h = float((sim.walls.a[top] - sim.walls.a[base]) @ sim.walls.normal[base])
        p = float(sim.walls.load[top])
        H.append(h)
        P.append(p)
        peak = max(peak, p)
        if steps >= next_check:
            next_check = steps + 1000
            over_limit = min(over_limit, running_limit(sim) / dt)
            err, scale = bal()
            if not math.isfinite(err) or err > ENERGY_GROWTH * max(scale, 1e-300):
                guard = "EnergyBlowUp"
                break
        travel = float(np.hypot(*(sim.walls.a[top] - a0)))
        if travel >= wall_travel or (travel >= drop_after and p < drop * peak):
            break
    stable, note = _verdict(bad, guard, sim, bal)
    if over_limit < 1.0:
        note = (note + "; " if note else "") + "dt > running limit"
    H_arr, P_arr = np.array(H), np.array(P)
    k = int(np.argmax(P_arr))
    # the overlap guard (delta > r/2, the law's range) ends a crushed specimen; the caller
    # counts it as the end of the test when the curve has passed the reference peak
    overlap_end = bad != 0 and note.startswith("OverlapTooLarge")
    return Point(
        case="uniaxial type1 (1.5 cm, 60 discs)",
        law=law,
        dt=dt,
        critical_dt=spec.critical_dt,
        n_sample=n_sample,
        values={
            "peak": float(P_arr[k]),
            "h_peak": float(H_arr[k]),
            "h0": h0,
            "h_end": float(H_arr[-1]),
            "overlap_end": float(overlap_end),
            "H": H_arr,
            "P": P_arr,
        },
        cpu_s=cpu,
        wall_s=wall,
        steps=steps,
        contact_steps=contact_steps,
        stable=stable,
        note=note,
        energy_rel=bal.relative(),
    )


def ph_rms(h: np.ndarray, p: np.ndarray, h_ref: np.ndarray, p_ref: np.ndarray) -> float:
    """RMS of P - P_ref on the reference's H samples over the H range both curves cover,
    relative to the reference peak (H decreases during the test)."""
    lo = max(h.min(), h_ref.min())
    sel = h_ref >= lo
    if sel.sum() < 2:
        return math.nan
    hr = h_ref[sel]
    order = np.argsort(h)
    p_on = np.interp(hr, h[order], p[order])
    return float(np.sqrt(np.mean((p_on - p_ref[sel]) ** 2)) / p_ref.max())


def scratch_dir() -> Path:
    return Path(tempfile.mkdtemp(prefix="cem-tradeoff-"))
