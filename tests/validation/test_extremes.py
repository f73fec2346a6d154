"""The stability matrix of issue 7: at the extremes a run is right, or it stops with a reason.

Every cell runs a real case through :func:`cem_core.run` and asserts exactly one of two
outcomes:

* **stable**: the run completes and is accurate to the cell's stated tolerance against a
  reference, analytic wherever one exists (docs/MODEL.md impact closed forms, V'/V = 1 at
  zeta = 0, §4c pull-off, §4e mu g, energy conservation, linear oscillator periods);
* **stopped**: it raises a typed :mod:`cem_core.errors` exception (``CaseError`` for input)
  whose message names the cause and a remedy (and, for the runtime guards, the numbers).

``either`` cells (dt above critical_dt with ``allow_unstable``) accept whichever of the two
happens; a completed run that is inaccurate passes only if the file says so (root attribute
``warnings`` naming critical_dt, and ``allow_unstable`` in the provenance): the escape hatch
may give wrong answers, never silent ones. Whatever the outcome, the HDF5 file of
every cell is opened with h5py: every float dataset must be finite (a NaN or inf in an output
file is always a failure), ``status`` must say ``complete`` or ``failed`` accordingly, and
``/parameters/provenance`` must record ``allow_unstable``.

The cells live in :data:`CELLS` so that ``docs/stability_map.py`` can run the same matrix and
write ``docs/STABILITY.md``. Cells marked ``quick=False`` run only with ``pytest --full``.

Tolerances, stated once:

* energies: within TOL_E = 0.05 of the energy put in. Rebounds (dt, zeta, k_n, speed axes):
  |e^2 - e_ref^2| <= TOL_E, e = V'/V, with e_ref = 1 at zeta = 0 (analytic, §4a), 0.094 at
  zeta = 1 on a wall (docs/MODEL.md plateau), otherwise the same impact at dt = 0.002
  critical_dt (an equal pair has its own plateau: eq. 5 takes the smaller mass, A9);
  released overlaps: |E_kin / U(delta0) - 1| <= TOL_E;
* §4a peak overlap delta_max: 3 % (the peak is sampled at steps: with >= 8 steps per contact
  the sampling alone costs up to (pi/16)^2/2 = 2 %);
* oscillation periods: PERIOD_TOL = 2 %. Leapfrog's phase error at omega dt = 0.5 (the auto
  step, dt_safety 0.25 of the bound 2/omega) is 2 asin(1/4)/0.5 - 1 = 1.1 %; extremes sampled
  at steps: 3 % of the amplitude;
* everything else is written next to its cell.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import cem_core
from cem_core.errors import (
    CaseError,
    CemError,
    NumericalError,
    RotationTooLarge,
)

R = 0.08  # cm, the d = 0.16 cm element of the paper's time-step study
RHO = 2.5
M = RHO * math.pi * R * R
G = 980.0
KN_W, KS_W = 2.0e7, 0.5e7  # the element-wall constants of §4b
TOL_E = 0.05
PERIOD_TOL = 0.02
# t_c = 2 (delta_max / v) int_0^1 (1 - u^{5/2})^{-1/2} du = 2.9433 delta_max / v
TC_FACTOR = 2.0 * math.sqrt(math.pi) * math.gamma(1.4) / math.gamma(0.9)
RATIOS = (0.01, 0.1, 0.5, 0.9, 1.1, 2.0, 10.0)
ZETAS = (0.0, 0.1, 1.0, 2.0)
E_PLATEAU_DOC = {0.0: 1.0, 1.0: 0.094}  # docs/MODEL.md: e(0) = 1, e(1.0) ~ 0.094
REMEDY_WORDS = ("use ", "reduce", "increase", "move", "set ", "enlarge", "lower", "raise", "try")


# --------------------------------------------------------------------------------------------
# closed forms (docs/MODEL.md, §4c)
# --------------------------------------------------------------------------------------------
def delta_max(kn: float, m_eff: float, r_star: float, v: float) -> float:
    """Peak overlap of an elastic normal impact [cm]."""
    return (15.0 * m_eff * v * v / (16.0 * kn * math.sqrt(2.0 * r_star))) ** 0.4


def contact_time(kn: float, m_eff: float, r_star: float, v: float) -> float:
    return TC_FACTOR * delta_max(kn, m_eff, r_star, v) / v


def elastic_energy(kn: float, r_star: float, delta: float) -> float:
    """U(delta) = (8/15) k_n sqrt(2 r*) delta^{5/2} [erg/cm], the potential of F = K delta^{3/2}."""
    return 8.0 / 15.0 * kn * math.sqrt(2.0 * r_star) * delta**2.5


# --------------------------------------------------------------------------------------------
# the cell machinery
# --------------------------------------------------------------------------------------------
@dataclass
class Metric:
    """One accuracy check: |value - ref| <= tol (``kind="abs"``), relative, or a bound."""

    name: str
    value: float
    ref: float
    tol: float
    kind: str = "abs"  # abs | rel | max (value <= ref + tol) | min (value >= ref - tol)

    @property
    def ok(self) -> bool:
        if not math.isfinite(self.value):
            return False
        if self.kind == "rel":
            return abs(self.value - self.ref) <= self.tol * abs(self.ref)
        if self.kind == "max":
            return self.value <= self.ref + self.tol
        if self.kind == "min":
            return self.value >= self.ref - self.tol
        return abs(self.value - self.ref) <= self.tol

    def __str__(self) -> str:
        op = {"abs": "±", "rel": "±rel", "max": "<=", "min": ">="}[self.kind]
        return f"{self.name} = {self.value:.6g} (ref {self.ref:.6g} {op} {self.tol:.3g})"


class Run:
    """A results file: attributes, provenance and its arrays (read on demand, cached)."""

    def __init__(self, doc: dict[str, Any], path: Path, summary: Any) -> None:
        self.doc, self.path, self.summary = doc, path, summary
        self.attrs: dict[str, Any] = {}
        self.provenance: dict[str, Any] = {}
        self.nonfinite: dict[str, int] = {}  # dataset -> count of NaN/inf values
        self._cache: dict[str, np.ndarray] = {}
        if path.exists():
            with h5py.File(path, "r") as f:
                self.attrs = dict(f.attrs)
                self.provenance = dict(f["parameters/provenance"].attrs)

                def visit(name: str, obj: object) -> None:
                    if isinstance(obj, h5py.Dataset) and obj.dtype.kind == "f":
                        bad = int(np.size(obj) - np.isfinite(obj[()]).sum())
                        if bad:
                            self.nonfinite[name] = bad

                f.visititems(visit)  # every object once (step/time are shared hard links)

    def get(self, name: str) -> np.ndarray:
        if name not in self._cache:
            with h5py.File(self.path, "r") as f:
                self._cache[name] = f[name][()]
        return self._cache[name]

    def has(self, name: str) -> bool:
        if not self.path.exists():
            return False
        with h5py.File(self.path, "r") as f:
            return name in f

    def el(self, name: str) -> np.ndarray:
        return self.get(f"particles/elements/{name}/value")

    def el_time(self, name: str = "position") -> np.ndarray:
        return self.get(f"particles/elements/{name}/time")

    def obs(self, group: str, name: str) -> np.ndarray:
        return self.get(f"observables/{group}/{name}/value")

    def obs_time(self, group: str, name: str) -> np.ndarray:
        return self.get(f"observables/{group}/{name}/time")


Check = Callable[[Run], list[Metric]]


@dataclass(frozen=True)
class Cell:
    id: str
    axis: str
    build: Callable[[], dict[str, Any]]
    expect: str  # "stable" | "error" | "either"
    check: Check | None = None
    errors: tuple[type[Exception], ...] = (NumericalError,)
    field: str | None = None  # a CaseError must name this field (prefix)
    contains: tuple[str, ...] = ()  # substrings the error message must contain (numbers)
    quick: bool = True
    note: str = ""


@dataclass
class Result:
    cell: Cell
    outcome: str  # "complete" or the exception class name
    message: str
    metrics: list[Metric] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    seconds: float = 0.0
    dt_ratio: float | None = None

    @property
    def ok(self) -> bool:
        return not self.problems


def _file_problems(run: Run, err: Exception | None) -> list[str]:
    """Finiteness, status and provenance of the results file."""
    out: list[str] = []
    if isinstance(err, CaseError):
        if run.path.exists():
            out.append("a rejected case left a results file")
        return out
    if not run.path.exists():
        return ["no results file"]
    for name, bad in run.nonfinite.items():
        out.append(f"{bad} non-finite value(s) in {name}")
    status = run.attrs.get("status")
    want = "complete" if err is None else "failed"
    if status != want:
        out.append(f"file status {status!r}, expected {want!r}")
    if err is not None and str(run.attrs.get("message", "")) != str(err):
        out.append("file message differs from the raised error")
    allow = bool(run.doc.get("allow_unstable", False))
    if "allow_unstable" not in run.provenance:
        out.append("provenance has no allow_unstable")
    elif bool(run.provenance["allow_unstable"]) != allow:
        out.append(f"provenance allow_unstable = {run.provenance['allow_unstable']}, case {allow}")
    if not run.has("particles/elements/position/value"):
        out.append("no frames kept")
    return out


def _message_problems(cell: Cell, err: Exception) -> list[str]:
    text = str(err)
    out: list[str] = []
    if isinstance(err, NumericalError):
        if err.cause not in text or "Remedy:" not in text or not err.remedy:
            out.append(f"message lacks cause or remedy: {text}")
        if err.step < 0 or f"at step {err.step}" not in text:
            out.append(f"message lacks the step: {text}")
    elif isinstance(err, CaseError):
        fields = [e["field"] for e in err.errors]
        if cell.field is not None and not any(f.startswith(cell.field) for f in fields):
            out.append(f"CaseError names {fields}, expected {cell.field!r}")
        if not any(w in text.lower() for w in REMEDY_WORDS):
            out.append(f"CaseError suggests no remedy: {text}")
    for s in cell.contains:
        if s not in text:
            out.append(f"message does not contain {s!r}: {text}")
    return out


def evaluate(cell: Cell, tmp: Path) -> Result:
    """Run one cell and judge it; ``Result.problems`` is empty when the cell holds."""
    doc = cell.build()
    path = tmp / f"{cell.id}.h5"
    err: Exception | None = None
    summary = None
    started = time.perf_counter()
    try:
        summary = cem_core.run(doc, path)
    except CemError as exc:
        err = exc
    seconds = time.perf_counter() - started
    run = Run(doc, path, summary)
    res = Result(cell, "complete" if err is None else type(err).__name__, str(err or ""))
    res.seconds = seconds
    if "dt_margin" in run.provenance:
        res.dt_ratio = 1.0 / float(run.provenance["dt_margin"])
    res.problems += _file_problems(run, err)
    if err is None:
        if cell.expect == "error":
            names = "/".join(e.__name__ for e in cell.errors)
            res.problems.append(f"expected {names}, but the run completed")
        if cell.check is not None:
            try:
                res.metrics = cell.check(run)
            except (KeyError, IndexError, ValueError) as exc:  # missing or short data
                res.problems.append(f"check failed to read the results: {exc!r}")
            bad = [str(m) for m in res.metrics if not m.ok]
            if bad and cell.expect == "either" and _flagged(path):
                res.outcome = "complete (flagged)"  # allow_unstable: inaccurate, but said so
            elif bad:
                res.problems.append("inaccurate: " + "; ".join(bad))
    elif cell.expect == "stable":
        res.problems.append(f"expected a stable run, got {type(err).__name__}: {err}")
    elif not isinstance(err, cell.errors):
        names = "/".join(e.__name__ for e in cell.errors)
        res.problems.append(f"expected {names}, got {type(err).__name__}: {err}")
    else:
        res.problems += _message_problems(cell, err)
    return res


def _flagged(path: Path) -> bool:
    """The file says the run used dt above critical_dt on purpose (allow_unstable): its root
    attribute ``warnings`` names critical_dt and the provenance records allow_unstable."""
    with h5py.File(path, "r") as f:
        warnings = str(f.attrs.get("warnings", ""))
        allowed = bool(f["parameters/provenance"].attrs.get("allow_unstable", False))
    return allowed and "critical_dt" in warnings


# --------------------------------------------------------------------------------------------
# case builders
# --------------------------------------------------------------------------------------------
def _constants(kn: float, ks: float, zeta: float, mu: float = 0.0, c: float = 0.0) -> dict:
    return {"kn": kn, "ks": ks, "zeta_n": zeta, "zeta_s": zeta, "mu": mu, "cohesion": c}


def _dt_for(doc: dict[str, Any], ratio: float | None) -> float:
    """The dt a case runs with: ``ratio`` x critical_dt, or dt_safety x critical_dt (auto)."""
    probe = {**doc, "dt": "auto"}
    crit = cem_core.critical_dt(cem_core.load_case(probe))
    safety = probe.get("dt_safety", cem_core.Case.model_fields["dt_safety"].default)
    return (ratio if ratio is not None else safety) * crit


def wall_impact(
    *,
    kn: float = KN_W,
    ks_ratio: float = 0.25,
    zeta: float = 0.0,
    v: float = 1.0,
    ratio: float | None = None,
    allow: bool = False,
) -> dict[str, Any]:
    """§4b: a d = 0.16 disc thrown at a wall at v; first contact step at delta = v dt / 2.

    ratio = None: dt 'auto'; else a fixed dt = ratio x critical_dt.
    """
    doc: dict[str, Any] = {
        "name": "wall-impact",
        "dt": "auto",
        "duration": 1.0,
        "allow_unstable": allow,
        "elements": [{"x": 0.0, "y": R, "r": R, "vy": -v}],
        "walls": [{"name": "wall", "point": [0.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, 0.0),
            "element_wall": _constants(kn, kn * ks_ratio, zeta),
        },
    }
    dt = _dt_for(doc, ratio)
    if ratio is not None:
        doc["dt"] = dt
    doc["elements"][0]["y"] = R + 0.5 * v * dt
    # damped discs leave slowly (the region on f empties while they still overlap, A10)
    duration = max((3.0 if zeta == 0.0 else 8.0) * contact_time(kn, M, R, v), 40.0 * dt)
    doc["duration"] = duration
    doc["output"] = {"every": max(1, round(duration / dt / 400))}
    return doc


def pair_impact(
    *, kn: float = 1e7, r2: float = R, v: float = 1.0, zeta: float = 0.0, ratio: float | None = None
) -> dict[str, Any]:
    """Two discs (R and r2) approaching at relative speed v, zero total momentum."""
    m2 = RHO * math.pi * r2 * r2
    doc: dict[str, Any] = {
        "name": "pair-impact",
        "dt": "auto",
        "duration": 1.0,
        "elements": [
            {"x": -R, "y": 0.0, "r": R, "vx": v * m2 / (M + m2)},
            {"x": r2, "y": 0.0, "r": r2, "vx": -v * M / (M + m2)},
        ],
        "contacts": {"element_element": _constants(kn, 0.25 * kn, zeta)},
    }
    dt = _dt_for(doc, ratio)
    if ratio is not None:
        doc["dt"] = dt
    doc["elements"][0]["x"] = -R - 0.25 * v * dt
    doc["elements"][1]["x"] = r2 + 0.25 * v * dt
    m_eff, r_star = M * m2 / (M + m2), R * r2 / (R + r2)
    factor = 3.0 if zeta == 0.0 else 8.0  # damped pairs separate slowly (A10)
    doc["duration"] = max(factor * contact_time(kn, m_eff, r_star, v), 40.0 * dt)
    doc["output"] = {"every": max(1, round(doc["duration"] / dt / 2000))}
    return doc


def _rebound(run: Run, v: float) -> tuple[float, float]:
    """(V'/V, delta_max) of a wall impact from its frames; the disc must have left."""
    y = run.el("position")[:, 0, 1]
    vy = run.el("velocity")[:, 0, 1]
    if not (y[-1] > R and vy[-1] > 0.0 and run.obs("contacts", "count")[-1] == 0):
        raise ValueError(f"the disc has not left the wall (y = {y[-1]:.6g}, v = {vy[-1]:.4g})")
    return vy[-1] / v, R - y.min()


@functools.cache
def plateau(zeta: float, pair: bool = False) -> float:
    """e(zeta) of a wall impact (the doc's plateau where it gives one) or of an equal pair
    (eq. 5 takes the smaller mass, A9, so a pair has its own): else the same impact at
    dt = 0.002 critical_dt."""
    if not pair and zeta in E_PLATEAU_DOC:
        return E_PLATEAU_DOC[zeta]
    if pair and zeta == 0.0:
        return 1.0
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ref.h5"
        doc = pair_impact(zeta=zeta, ratio=0.002) if pair else wall_impact(zeta=zeta, ratio=0.002)
        cem_core.run(doc, path)
        run = Run(doc, path, None)
        if pair:
            assert run.obs("contacts", "count")[-1] == 0
            vx = run.el("velocity")[:, :, 0]
            return float(vx[-1, 1] - vx[-1, 0])
        return _rebound(run, 1.0)[0]


def rebound_check(zeta: float, v: float = 1.0, kn: float = KN_W, peak: bool = False) -> Check:
    def check(run: Run) -> list[Metric]:
        e, d_max = _rebound(run, v)
        e_ref = plateau(zeta)
        out = [Metric("e^2 (rebound energy)", e * e, e_ref * e_ref, TOL_E)]
        if peak and zeta == 0.0:
            out.append(Metric("delta_max", d_max, delta_max(kn, M, R, v), 0.03, "rel"))
        return out

    return check


def pair_check(kn: float, r2: float, v: float) -> Check:
    m2 = RHO * math.pi * r2 * r2
    m_eff, r_star = M * m2 / (M + m2), R * r2 / (R + r2)

    def check(run: Run) -> list[Metric]:
        x = run.el("position")[:, :, 0]
        vx = run.el("velocity")[:, :, 0]
        dist = x[:, 1] - x[:, 0]
        p = M * vx[:, 0] + m2 * vx[:, 1]
        return [
            Metric("delta_max", R + r2 - dist.min(), delta_max(kn, m_eff, r_star, v), 0.03, "rel"),
            # e = 1 (zeta = 0): the relative velocity reversed, energy TOL_E
            Metric("e^2 (rebound energy)", ((vx[-1, 1] - vx[-1, 0]) / v) ** 2, 1.0, TOL_E),
            Metric("momentum / (m_eff v)", float(np.abs(p).max()) / (m_eff * v), 0.0, 1e-12, "max"),
        ]

    return check


# -- dt axis ---------------------------------------------------------------------------------
def _dt_cells() -> list[Cell]:
    cells = []
    for zeta in ZETAS:
        quick = zeta in (0.0, 1.0)
        for ratio in RATIOS:
            rid = f"dt{ratio:g}-zeta{zeta:g}"
            build = functools.partial(wall_impact, zeta=zeta, ratio=ratio)
            if ratio < 1.0:
                cells.append(
                    Cell(f"{rid}", "dt", build, "stable", rebound_check(zeta), quick=quick)
                )
                continue
            cells.append(
                Cell(
                    f"{rid}-refused",
                    "dt",
                    build,
                    "error",
                    errors=(CaseError,),
                    field="dt",
                    contains=("critical_dt",),
                    quick=quick,
                )
            )
            cells.append(
                Cell(
                    f"{rid}-allow_unstable",
                    "dt",
                    functools.partial(wall_impact, zeta=zeta, ratio=ratio, allow=True),
                    "either",
                    rebound_check(zeta),
                    quick=quick,
                    note="allow_unstable: accurate, or a typed NumericalError",
                )
            )
    for zeta in (0.0, 1.0):  # the same fixed steps for an equal pair (element-element class)
        for ratio in RATIOS[:4]:
            cells.append(
                Cell(
                    f"dt{ratio:g}-zeta{zeta:g}-pair",
                    "dt",
                    functools.partial(pair_impact, zeta=zeta, ratio=ratio),
                    "stable",
                    rebound_like_pair(zeta),
                    quick=ratio >= 0.1,
                )
            )
    return cells


# -- k_n, k_s/k_n, impact speed, radius ratio --------------------------------------------
def _impact_cell(axis: str, cid: str, *, kn: float, v: float, zeta: float, quick: bool) -> Cell:
    """A wall impact at dt auto: accurate when §4a keeps delta_max within half the radius
    (the model's range, the same limit the scene check enforces at the start); beyond it the
    case must be refused or stopped, never completed."""
    build = functools.partial(wall_impact, kn=kn, v=v, zeta=zeta)
    if delta_max(kn, M, R, v) > 0.5 * R:
        return Cell(
            cid,
            axis,
            build,
            "error",
            errors=(CaseError, NumericalError),
            quick=quick,
            note=f"delta_max = {delta_max(kn, M, R, v):.3g} cm > r/2",
        )
    return Cell(cid, axis, build, "stable", rebound_check(zeta, v, kn, peak=True), quick=quick)


def _sliding_bond(ks_ratio: float, kn: float = KN_W) -> dict[str, Any]:
    """A disc bonded to a wall (c = 1e12, zeta = 0, rotation locked) by an initial overlap
    delta0 = 1e-4 and given a tangential velocity: two linear oscillators, normal about
    delta0/3 with K_n = k_n b and tangential with K_s = k_s b, b = 2 sqrt(2 r delta0)."""
    d0 = 1e-4
    b = 2.0 * math.sqrt(2.0 * R * d0)
    t_s = 2.0 * math.pi / math.sqrt(kn * ks_ratio * b / M)
    t_n = 2.0 * math.pi / math.sqrt(kn * b / M)
    return {
        "name": "sliding-bond",
        "dt": "auto",
        "duration": 3.0 * max(t_s, t_n),
        "elements": [{"x": 0.0, "y": R - d0, "r": R, "vx": 0.01}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, 0.0),
            "element_wall": _constants(kn, kn * ks_ratio, 0.0, mu=0.0, c=1e12),
        },
        "constraints": [{"elements": [0], "fix": ["rotation"]}],
        "output": {"every": 1},
    }


def _period(t: np.ndarray, y: np.ndarray) -> float:
    """Mean period from the downward crossings of y through its mean (linear interpolation)."""
    y = y - 0.5 * (y.max() + y.min())
    k = np.flatnonzero((y[:-1] > 0.0) & (y[1:] <= 0.0))
    if len(k) < 2:
        raise ValueError("fewer than two periods recorded")
    tc = t[k] + y[k] * (t[k + 1] - t[k]) / (y[k] - y[k + 1])
    return float(np.diff(tc).mean())


def sliding_bond_check(ks_ratio: float, kn: float = KN_W) -> Check:
    d0 = 1e-4
    b = 2.0 * math.sqrt(2.0 * R * d0)

    def check(run: Run) -> list[Metric]:
        t = run.el_time()
        pos = run.el("position")[:, 0]
        return [
            Metric(
                "T_s",
                _period(t, pos[:, 0]),
                2 * math.pi / math.sqrt(kn * ks_ratio * b / M),
                PERIOD_TOL,
                "rel",
            ),
            Metric(
                "T_n", _period(t, pos[:, 1]), 2 * math.pi / math.sqrt(kn * b / M), PERIOD_TOL, "rel"
            ),
        ]

    return check


def _packing(kn: float = 1e7, zeta: float = 1.0) -> dict[str, Any]:
    """Radius ratio 20 in a small packing: a r = 1.6 disc on the floor, r = 0.08 discs on the
    floor beside it (touching the floor exactly), one dropped on its top; side walls; g."""
    big = 1.6
    els = [{"x": 0.0, "y": big, "r": big}]
    for side in (-1.0, 1.0):
        for k in range(13):
            els.append({"x": side * (0.75 + 0.17 * k), "y": R, "r": R})
    els.append({"x": 0.0, "y": 2 * big + R + 1e-3, "r": R})
    wall = _constants(2.0 * kn, 0.5 * kn, zeta, mu=0.89)
    return {
        "name": "packing-ratio-20",
        "dt": "auto",
        "duration": 0.3,
        "gravity": [0.0, -G],
        "elements": els,
        "walls": [
            {"name": "floor", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
            {"name": "left", "point": [-3.0, 0.0], "normal": [1.0, 0.0]},
            {"name": "right", "point": [3.0, 0.0], "normal": [-1.0, 0.0]},
        ],
        "contacts": {
            "element_element": _constants(kn, 0.25 * kn, zeta, mu=0.89),
            "element_wall": wall,
        },
        "output": {"every": 200},
    }


def packing_check(run: Run) -> list[Metric]:
    """At rest the walls carry the whole weight: sum of the wall forces' y = -W."""
    radius = run.get("particles/elements/radius")
    weight = float((RHO * math.pi * radius**2).sum() * G)
    fy = sum(run.obs(f"walls/{w}", "force")[-1, 1] for w in ("floor", "left", "right"))
    ke = run.obs("energy", "kinetic")[-1] + run.obs("energy", "rotational")[-1]
    return [
        Metric("sum F_y(walls) / W", fy / weight, -1.0, 1e-3),
        Metric("E_kin / (W r)", ke / (weight * R), 0.0, 1e-4, "max"),
    ]


# -- zeta, c, mu -----------------------------------------------------------------------------
def _pull(c: float, kn: float = KN_W, d0: float = 0.01) -> dict[str, Any]:
    """§4c on a wall: a fixed disc bonded at overlap d0, the wall retreating at 1 cm/s."""
    travel = d0 + (2.0 * c / kn if c / kn < 0.01 else 0.02) + 0.002
    return {
        "name": "pull-off",
        "dt": "auto",
        "duration": travel,
        "elements": [{"x": 0.0, "y": R - d0, "r": R}],
        "walls": [
            {"name": "wall", "point": [0.0, 0.0], "normal": [0.0, 1.0], "velocity": [0.0, -1.0]}
        ],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, 0.0),
            "element_wall": _constants(kn, 0.25 * kn, 0.0, c=c),
        },
        "constraints": [{"elements": [0], "fix": ["x", "y", "rotation"]}],
        "output": {"every": 1},
    }


def pull_check(c: float, kn: float = KN_W, d0: float = 0.01) -> Check:
    """Tension carried by the bond against §4c (r* = r for a wall). The force of a sample is
    computed at the start of its step, when the wall was one step (v dt) closer."""
    a0 = math.sqrt(2.0 * R * d0)

    def check(run: Run) -> list[Metric]:
        t = run.obs_time("walls/wall", "force")
        dt = float(run.provenance["dt"])
        delta = d0 - (t - dt) * 1.0  # overlap at which each sample's force was computed
        tension = run.obs("walls/wall", "force")[:, 1]  # > 0: the bond pulls the wall up
        out = []
        if c / kn < 0.01:  # breaks: peak (4/3) c sqrt(r c / k_n) at delta = -c/(2 k_n)
            out.append(
                Metric(
                    "peak tension",
                    tension.max(),
                    4.0 / 3.0 * c * math.sqrt(R * c / kn),
                    1e-3,
                    "rel",
                )
                if c > 1.0
                else Metric(
                    "peak tension / (k_n a0 d0)", tension.max() / (kn * a0 * d0), 0.0, 1e-12, "max"
                )
            )
            held = delta[tension > 0.0]
            last = float(held.min()) if len(held) else 0.0
            out.append(Metric("separation delta", last, -c / kn, dt * 1.0 + 1e-12))
        else:  # never breaks: the linear branch F = -2 a0 k_n (delta - d0/3)
            sel = delta < 0.0
            ref = -2.0 * a0 * kn * (delta[sel] - d0 / 3.0)
            out.append(
                Metric(
                    "max |F - F_linear| / F_linear",
                    float(np.abs(tension[sel] / ref - 1.0).max()),
                    0.0,
                    1e-6,
                    "max",
                )
            )
        return out

    return check


def _incline(mu: float, angle: float = 45.0) -> dict[str, Any]:
    """§4e on a 45 degree incline (gravity tilted): rotation locked, c = 0, zeta = 1; the disc
    starts at its static overlap. Down-slope acceleration g (sin a - mu cos a)+."""
    a = math.radians(angle)
    k = 4.0 / 3.0 * KN_W * math.sqrt(2.0 * R)
    d_s = (M * G * math.cos(a) / k) ** (2.0 / 3.0)
    return {
        "name": f"incline-mu{mu:g}",
        "dt": "auto",
        "duration": 0.2,  # 9000 steps: past the guard's checks at steps 1000, 2000, ...
        "gravity": [G * math.sin(a), -G * math.cos(a)],
        "elements": [{"x": 0.0, "y": R - d_s, "r": R}],
        "walls": [{"name": "wall", "point": [-100.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, 1.0),
            "element_wall": _constants(KN_W, KS_W, 1.0, mu=mu),
        },
        "constraints": [{"elements": [0], "fix": ["rotation"]}],
        "output": {"every": 50},
    }


def incline_check(mu: float, angle: float = 45.0) -> Check:
    a = math.radians(angle)
    acc = max(0.0, G * (math.sin(a) - mu * math.cos(a)))
    d_s = (M * G * math.cos(a) / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)

    def check(run: Run) -> list[Metric]:
        t = run.el_time("velocity")
        vx = run.el("velocity")[:, 0, 0]
        half = len(t) // 2  # after the elastic pre-slip
        measured = float(np.polyfit(t[half:], vx[half:], 1)[0])
        out = [Metric("down-slope acceleration", measured, acc, 1e-3 * G)]
        if acc == 0.0:  # sticks: the elastic deflection m g sin(a) / (k_s b), edges slipping
            b = 2.0 * math.sqrt(2.0 * R * d_s)
            elastic = M * G * math.sin(a) / (KS_W * b)
            out.append(
                Metric(
                    "|x_end| / elastic deflection",
                    abs(run.el("position")[-1, 0, 0]) / elastic,
                    0.0,
                    2.0,
                    "max",
                )
            )
        return out

    return check


# -- overlaps, coincident centres, walls -----------------------------------------------------
R_EXACT = 0.0625  # 1/16: r/2 overlaps are exact in binary, so "r/2" means r/2


def _released(frac: float, *, wall: bool = False, kn: float = 1e7) -> dict[str, Any]:
    """A pair (or a disc on a wall) released at rest from overlap frac x r, zeta = 0, c = 0."""
    r = R_EXACT
    d0 = frac * r
    wall_c = _constants(kn, 0.25 * kn, 0.0)
    if wall:
        els = [{"x": 0.0, "y": r - d0, "r": r}]
        m_eff, r_star = RHO * math.pi * r * r, r
    else:
        els = [{"x": 0.0, "y": 0.0, "r": r}, {"x": 2 * r - d0, "y": 0.0, "r": r}]
        m_eff, r_star = 0.5 * RHO * math.pi * r * r, 0.5 * r
    v = math.sqrt(2.0 * elastic_energy(kn, r_star, d0) / m_eff)
    doc: dict[str, Any] = {
        "name": "released",
        "dt": "auto",
        "duration": 20.0 * d0 / v,
        "elements": els,
        "contacts": {"element_element": _constants(kn, 0.25 * kn, 0.0)},
        "output": {"every": 1},
    }
    if wall:
        doc["walls"] = [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}]
        doc["contacts"]["element_wall"] = wall_c
    return doc


def released_check(frac: float, *, wall: bool = False, kn: float = 1e7) -> Check:
    """The stored energy U(delta0) comes out as kinetic energy, within TOL_E of U(delta0)."""
    r = R_EXACT
    d0 = frac * r
    m_eff, r_star = (RHO * math.pi * r * r, r) if wall else (0.5 * RHO * math.pi * r * r, 0.5 * r)
    v_ref = math.sqrt(2.0 * elastic_energy(kn, r_star, d0) / m_eff)

    def check(run: Run) -> list[Metric]:
        v = run.el("velocity")[-1]
        speed = v[0, 1] if wall else v[1, 0] - v[0, 0]
        if run.obs("contacts", "count")[-1] != 0:
            raise ValueError("still in contact at the end")
        return [Metric("E_kin / U(delta0)", (speed / v_ref) ** 2, 1.0, TOL_E)]

    return check


def _resting(x: float, *, segment: bool, zeta: float = 1.0, overlap: float = 0.0) -> dict[str, Any]:
    """A disc at rest exactly touching a wall (gap = r - overlap), under gravity; on a
    segment [0, 1] x {0} its centre is exactly above x (0 and 1 are the segment's ends)."""
    wall: dict[str, Any] = {"name": "wall", "point": [0.0, 0.0]}
    if segment:
        wall["end"] = [1.0, 0.0]
    else:
        wall["normal"] = [0.0, 1.0]
    return {
        "name": "resting",
        "dt": "auto",
        "duration": 0.05,
        "gravity": [0.0, -G],
        "elements": [{"x": x, "y": R - overlap, "r": R}],
        "walls": [wall],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, zeta),
            "element_wall": _constants(KN_W, KS_W, zeta, mu=0.89),
        },
        "output": {"every": 50},
    }


def resting_check(run: Run) -> list[Metric]:
    """Settled: the wall carries m g, at the static overlap of F = K delta^{3/2} (§4e)."""
    k = 4.0 / 3.0 * KN_W * math.sqrt(2.0 * R)
    d_s = (M * G / k) ** (2.0 / 3.0)
    return [
        Metric("P / (m g)", -run.obs("walls/wall", "force")[-1, 1] / (M * G), 1.0, 1e-4),
        Metric("overlap / delta_s", (R - run.el("position")[-1, 0, 1]) / d_s, 1.0, 0.01),
    ]


def _slides_off() -> dict[str, Any]:
    """A disc sliding (mu = 0) along a segment at 10 cm/s, past its end (C5: no end caps)."""
    doc = _resting(0.9, segment=True)
    k = 4.0 / 3.0 * KN_W * math.sqrt(2.0 * R)
    doc["elements"][0].update(y=R - (M * G / k) ** (2.0 / 3.0), vx=10.0)
    doc["contacts"]["element_wall"]["mu"] = 0.0
    doc["duration"] = 0.03
    doc["output"] = {"every": 10}
    return doc


def slides_off_check(run: Run) -> list[Metric]:
    """Once the foot passes the end the disc falls freely: dv_y/dt = -g, v_x = 10."""
    t = run.el_time("velocity")
    x = run.el("position")[:, 0, 0]
    vel = run.el("velocity")[:, 0]
    off = (x > 1.0 + 2 * R) & (t > 0.0)  # well past the end
    acc = float(np.polyfit(t[off], vel[off, 1], 1)[0])
    return [
        Metric("a_y after the end", acc, -G, 1e-9 * G),
        Metric("v_x", float(vel[-1, 0]), 10.0, 1e-9),
    ]


# -- rotations -------------------------------------------------------------------------------
def _spin(w0: float) -> dict[str, Any]:
    """§4e: a disc spun on a frictionless wall (mu = c = zeta = 0) rocks like a pendulum."""
    d_s = (M * G / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)
    return {
        "name": "spin",
        "dt": "auto",
        "duration": 0.2,  # > 1000 steps: the energy guard looks at it at least once
        "gravity": [0.0, -G],
        "elements": [{"x": 0.0, "y": R - d_s, "r": R, "omega": w0}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, 0.0),
            "element_wall": _constants(KN_W, KS_W, 0.0),
        },
        "output": {"every": 1},
    }


def spin_check(w0: float) -> Check:
    """I theta'' = -m g r sin(theta): amplitude from 1 - cos(a) = I w0^2 / (2 m g r) and the
    first reversal of omega at T/4 = K(sin(a/2)) / sqrt(2 g / r); 1 %. The rigid pendulum
    (F_n = m g, r' = r) is the small-rotation reading of §4e: at w0 = 30 (a = 0.19 rad) its
    neglected O(theta^2) coupling to the normal motion is 0.1 %, at w0 = 100 (0.65 rad) 1 %."""
    amp = math.acos(1.0 - (0.5 * R * R) * w0 * w0 / (2.0 * G * R))
    k = math.sin(0.5 * amp)
    kk, ak, bk = 0.0, 1.0, math.sqrt(1.0 - k * k)  # K(k) by the arithmetic-geometric mean
    for _ in range(30):
        ak, bk = 0.5 * (ak + bk), math.sqrt(ak * bk)
    kk = math.pi / (2.0 * ak)
    quarter = kk / math.sqrt(2.0 * G / R)

    def check(run: Run) -> list[Metric]:
        t = run.el_time("angular_velocity")
        om = run.el("angular_velocity")[:, 0]
        k0 = int(np.flatnonzero(om <= 0.0)[0])
        t_rev = t[k0 - 1] + om[k0 - 1] * (t[k0] - t[k0 - 1]) / (om[k0 - 1] - om[k0])
        theta = run.el("orientation")[:, 0]
        return [
            Metric("amplitude", float(np.abs(theta).max()), amp, 0.01, "rel"),
            Metric("first reversal", float(t_rev), quarter, 0.01, "rel"),
        ]

    return check


def _twisted_bond(theta_end: float, omega: float = 20.0) -> dict[str, Any]:
    """A disc bonded to a wall (c = 1e12), held in place and turned at a prescribed omega."""
    dt = 2.0e-5
    return {
        "name": "twisted-bond",
        "dt": dt,
        "duration": theta_end / omega,
        "elements": [{"x": 0.0, "y": R - 1e-3, "r": R}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, 0.0),
            "element_wall": _constants(KN_W, KS_W, 0.0, c=1e12),
        },
        "constraints": [
            {"elements": [0], "fix": ["x", "y", "rotation"], "velocity": [0.0, 0.0, omega]}
        ],
        "output": {"every": 50},
    }


def twisted_check(theta_end: float) -> Check:
    def check(run: Run) -> list[Metric]:
        return [
            Metric("theta at the end", float(run.el("orientation")[-1, 0]), theta_end, 1e-9, "rel")
        ]

    return check


# -- dt auto at the extremes -----------------------------------------------------------------
def _bonded_pair(kn: float, c: float = 1e12, d0: float = 0.01) -> dict[str, Any]:
    """Two discs bonded at overlap d0 and released (zeta = 0): with c large the bond never
    breaks and the pair oscillates linearly about d0/3 (§4c), omega^2 = k_n b0 / m_eff."""
    m_eff = 0.5 * M
    b0 = 2.0 * math.sqrt(2.0 * (0.5 * R) * d0)
    period = 2.0 * math.pi / math.sqrt(kn * b0 / m_eff)
    return {
        "name": "bonded-pair",
        "dt": "auto",
        "duration": 4.0 * period,
        "elements": [{"x": 0.0, "y": 0.0, "r": R}, {"x": 2 * R - d0, "y": 0.0, "r": R}],
        "contacts": {"element_element": _constants(kn, 0.25 * kn, 0.0, c=c)},
        "output": {"every": 1},
    }


def bonded_pair_check(kn: float, d0: float = 0.01) -> Check:
    m_eff = 0.5 * M
    b0 = 2.0 * math.sqrt(2.0 * (0.5 * R) * d0)

    def check(run: Run) -> list[Metric]:
        x = run.el("position")[:, :, 0]
        delta = 2 * R - (x[:, 1] - x[:, 0])
        return [
            Metric(
                "period",
                _period(run.el_time(), delta),
                2.0 * math.pi / math.sqrt(kn * b0 / m_eff),
                PERIOD_TOL,
                "rel",
            ),
            Metric("min overlap / d0", float(delta.min()) / d0, -1.0 / 3.0, 0.03 * 2.0 / 3.0),
        ]

    return check


def _grazing(d0: float, zeta: float = 1.0) -> dict[str, Any]:
    """A pair approaching at 1 cm/s whose contact began at a float-noise overlap d0 (as
    touching elements of a generated lattice do); zeta = 1."""
    doc = pair_impact(zeta=zeta)
    doc["elements"][0]["x"] = -R
    doc["elements"][1]["x"] = R - d0
    return doc


# -- the long run -----------------------------------------------------------------------------
def _long(steps: int, ratio: float = 0.25) -> dict[str, Any]:
    """Normal motion only, zeta = 0: a disc on a wall under gravity, released from half its
    static overlap, oscillates in its contact (never leaves)."""
    d_s = (M * G / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)
    doc = {
        "name": "long",
        "dt": "auto",
        "duration": 1.0,
        "gravity": [0.0, -G],
        "elements": [{"x": 0.0, "y": R - 0.5 * d_s, "r": R}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": _constants(1e7, 2.5e6, 0.0),
            "element_wall": _constants(KN_W, KS_W, 0.0),
        },
        "output": {"every": max(1, steps // 2000), "frames": False},
    }
    dt = _dt_for(doc, ratio)
    doc.update(dt=dt, duration=steps * dt)
    return doc


def _max_energy_error(ratio: float, steps: int, tmp: Path) -> tuple[float, float, Run]:
    doc = _long(steps, ratio)
    path = tmp / f"long-{ratio:g}-{steps}.h5"
    cem_core.run(doc, path)
    run = Run(doc, path, None)
    bal = run.obs("energy", "balance_error")
    scale = float((run.obs("energy", "kinetic") + run.obs("energy", "elastic")).max())
    return float(np.abs(bal).max()), scale, run


# -- the cell list ---------------------------------------------------------------------------
def _cells() -> list[Cell]:
    cells = _dt_cells()
    # k_n from 1e3 to 1e12 (zeta 0 and 1), at dt auto
    for kn in (1e3, 1e5, 1e7, 1e9, 1e12):
        for zeta in (0.0, 1.0):
            cells.append(
                _impact_cell(
                    "kn",
                    f"kn{kn:.0e}-zeta{zeta:g}",
                    kn=kn,
                    v=1.0,
                    zeta=zeta,
                    quick=kn in (1e3, 1e12) or zeta == 0.0,
                )
            )
    # k_s / k_n from 0.01 to 10: a sheared bond (both periods analytic)
    for ratio in (0.01, 0.25, 1.0, 10.0):
        cells.append(
            Cell(
                f"ks-kn{ratio:g}",
                "ks/kn",
                functools.partial(_sliding_bond, ratio),
                "stable",
                sliding_bond_check(ratio),
                quick=ratio in (0.01, 10.0),
            )
        )
    # impact speed up to 1e3 cm/s, on a wall (k_n = 2e7 and 1e12) and between two discs
    for kn in (KN_W, 1e12):
        for v in (1.0, 10.0, 100.0, 1000.0):
            for zeta in (0.0, 1.0):
                cells.append(
                    _impact_cell(
                        "speed",
                        f"v{v:g}-kn{kn:.0e}-zeta{zeta:g}",
                        kn=kn,
                        v=v,
                        zeta=zeta,
                        quick=zeta == 0.0 and v in (1.0, 1000.0),
                    )
                )
    for kn, v in ((1e7, 1000.0), (1e12, 1000.0), (1e3, 1000.0)):
        m_eff, rs = 0.5 * M, 0.5 * R
        build = functools.partial(pair_impact, kn=kn, v=v)
        cid = f"pair-v{v:g}-kn{kn:.0e}"
        if delta_max(kn, m_eff, rs, v) > 0.5 * R:
            cells.append(
                Cell(
                    cid,
                    "speed",
                    build,
                    "error",
                    errors=(CaseError, NumericalError),
                    note=f"delta_max = {delta_max(kn, m_eff, rs, v):.3g} cm > r/2",
                )
            )
        else:
            cells.append(Cell(cid, "speed", build, "stable", pair_check(kn, R, v)))
    # radius ratio 20: one contact, and a small packing
    for r2 in (R, 20 * R):
        cells.append(
            Cell(
                f"ratio{r2 / R:g}-pair",
                "radius ratio",
                functools.partial(pair_impact, r2=r2),
                "stable",
                pair_check(1e7, r2, 1.0),
            )
        )
    cells.append(Cell("ratio20-packing", "radius ratio", _packing, "stable", packing_check))
    # zeta at dt auto (the dt axis has the fixed steps)
    for zeta in ZETAS:
        cells.append(
            Cell(
                f"auto-zeta{zeta:g}",
                "zeta",
                functools.partial(wall_impact, zeta=zeta),
                "stable",
                rebound_check(zeta, peak=True),
            )
        )
    # cohesion
    for c in (0.0, 1e-6, 1e5, 1e12):
        cells.append(
            Cell(f"c{c:g}-pull", "c", functools.partial(_pull, c), "stable", pull_check(c))
        )
    # friction
    for mu in (0.0, 0.89, 10.0):
        cells.append(
            Cell(
                f"mu{mu:g}-incline",
                "mu",
                functools.partial(_incline, mu),
                "stable",
                incline_check(mu),
            )
        )
    # initial overlap
    for frac in (0.01, 0.1, 0.5):
        for wall in (False, True):
            where = "wall" if wall else "pair"
            cells.append(
                Cell(
                    f"overlap{frac:g}r-{where}",
                    "overlap",
                    functools.partial(_released, frac, wall=wall),
                    "stable",
                    released_check(frac, wall=wall),
                )
            )
    for frac, wall in ((0.51, False), (0.51, True), (1.0, True)):
        where = "wall" if wall else "pair"
        note = "centre exactly on the wall" if frac == 1.0 else ""
        cells.append(
            Cell(
                f"overlap{frac:g}r-{where}",
                "overlap",
                functools.partial(_released, frac, wall=wall),
                "error",
                errors=(CaseError,),
                field="elements",
                note=note,
            )
        )
    for r2 in (R, 0.01):
        cells.append(
            Cell(
                f"coincident-r2={r2:g}",
                "overlap",
                lambda r2=r2: {
                    "dt": 1e-6,
                    "duration": 1e-4,
                    "elements": [{"x": 0.0, "y": 0.0, "r": R}, {"x": 0.0, "y": 0.0, "r": r2}],
                    "contacts": {"element_element": _constants(1e7, 2.5e6, 1.0)},
                },
                "error",
                errors=(CaseError,),
                field="elements",
            )
        )
    # walls: exactly on a wall, exactly at a segment's ends, sliding off an end
    cells.append(
        Cell(
            "on-wall",
            "wall",
            functools.partial(_resting, 0.0, segment=False),
            "stable",
            resting_check,
        )
    )
    cells.append(
        Cell(
            "on-wall-float-touch",
            "wall",
            functools.partial(_resting, 0.0, segment=False, overlap=1e-14),
            "stable",
            resting_check,
            note="at rest on a wall at a float-noise overlap of 1e-14 cm, zeta = 1",
        )
    )
    for x in (0.0, 1.0):
        cells.append(
            Cell(
                f"segment-end-x{x:g}",
                "wall",
                functools.partial(_resting, x, segment=True),
                "stable",
                resting_check,
            )
        )
    cells.append(Cell("segment-slide-off", "wall", _slides_off, "stable", slides_off_check))
    # rotations approaching pi/2 (theta_max = 1.45 rad by default)
    cells.append(
        Cell("spin-w30", "rotation", functools.partial(_spin, 30.0), "stable", spin_check(30.0))
    )
    cells.append(
        Cell(
            "twist-1.40rad",
            "rotation",
            functools.partial(_twisted_bond, 1.40),
            "stable",
            twisted_check(1.40),
        )
    )
    cells.append(
        Cell(
            "twist-1.50rad",
            "rotation",
            functools.partial(_twisted_bond, 1.50),
            "error",
            errors=(RotationTooLarge,),
        )
    )
    # dt auto at the extremes: stable wherever a stable dt exists
    for kn in (1e3, 1e7, 1e12):
        cells.append(
            Cell(
                f"auto-bonded-pair-kn{kn:.0e}",
                "dt auto",
                functools.partial(_bonded_pair, kn),
                "stable",
                bonded_pair_check(kn),
            )
        )
    for d0 in (1e-14, 1e-10):
        cells.append(
            Cell(
                f"auto-grazing-{d0:g}",
                "dt auto",
                functools.partial(_grazing, d0),
                "stable",
                rebound_like_pair(1.0),
                note="contact began at a float-noise overlap",
            )
        )
    return cells


def rebound_like_pair(zeta: float) -> Check:
    """An equal-pair impact at 1 cm/s: the rebound energy within TOL_E of the pair plateau."""

    def check(run: Run) -> list[Metric]:
        vx = run.el("velocity")[:, :, 0]
        e = vx[-1, 1] - vx[-1, 0]  # relative speed after / before (1 cm/s)
        if run.obs("contacts", "count")[-1] != 0:
            raise ValueError("the pair has not separated")
        return [Metric("e^2 (rebound energy)", e * e, plateau(zeta, pair=True) ** 2, TOL_E)]

    return check


CELLS: list[Cell] = _cells()
assert len({c.id for c in CELLS}) == len(CELLS)


@pytest.mark.parametrize(
    "cell",
    [pytest.param(c, id=c.id, marks=() if c.quick else pytest.mark.slow) for c in CELLS],
)
def test_matrix(cell: Cell, tmp_path: Path) -> None:
    res = evaluate(cell, tmp_path)
    if not res.ok:
        pytest.fail(f"{cell.id} ({res.outcome}): " + " | ".join(res.problems), pytrace=False)


# --------------------------------------------------------------------------------------------
# energy over a long run: within the O(dt^2) bound, no drift
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "steps",
    [pytest.param(100_000, id="1e5"), pytest.param(1_000_000, id="1e6", marks=pytest.mark.slow)],
)
def test_long_run_energy_stays_within_the_dt2_bound(steps: int, tmp_path: Path) -> None:
    """Leapfrog on a law that derives from U (normal motion, zeta = 0): the energy error is
    bounded by C dt^2 and does not grow. The bound is measured on 1e4 steps at dt and 2 dt (the
    ratio must be 4 +- 1: second order) and is below (omega dt)^2 / 4 of the energy, omega the
    stiffest contact frequency (at 1.5 delta_s); the long run must stay within 2 x the short
    run's error: no drift."""
    e1, scale, run1 = _max_energy_error(0.25, 10_000, tmp_path)
    e2, _, _ = _max_energy_error(0.5, 5_000, tmp_path)
    assert 3.0 <= e2 / e1 <= 5.0, (e1, e2)
    d_s = (M * G / (4.0 / 3.0 * KN_W * math.sqrt(2.0 * R))) ** (2.0 / 3.0)
    omega = math.sqrt(KN_W * 2.0 * math.sqrt(2.0 * R * 1.5 * d_s) / M)
    assert e1 <= (omega * float(run1.provenance["dt"])) ** 2 / 4.0 * scale
    e_long, _, run = _max_energy_error(0.25, steps, tmp_path)
    assert run.provenance["steps"] == steps
    assert not run.nonfinite
    assert e_long <= 2.0 * e1, f"drift: {e_long:.3g} erg/cm over {steps} steps, bound {2 * e1:.3g}"
