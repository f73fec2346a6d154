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

This module holds the machinery, the closed forms and the builders and checks that several
families share; each family of cells (the parameter it drives to its extremes) is a file
``test_extremes_<family>.py`` of :data:`FAMILIES` with its cells in ``CELLS``, and
:func:`matrix` gathers them so that ``docs/stability_map.py`` runs the same matrix and writes
``docs/STABILITY.md``. Cells marked ``quick=False`` run only with ``pytest --full``.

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
import importlib
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import cem_core
from cem_core.errors import CaseError, CemError, NumericalError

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


def file_problems(run: Run, err: Exception | None) -> list[str]:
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
    res.problems += file_problems(run, err)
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
# case builders and checks shared by the families
# --------------------------------------------------------------------------------------------
def constants(kn: float, ks: float, zeta: float, mu: float = 0.0, c: float = 0.0) -> dict:
    return {"kn": kn, "ks": ks, "zeta_n": zeta, "zeta_s": zeta, "mu": mu, "cohesion": c}


def dt_for(doc: dict[str, Any], ratio: float | None) -> float:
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
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(kn, kn * ks_ratio, zeta),
        },
    }
    dt = dt_for(doc, ratio)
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
        "contacts": {"element_element": constants(kn, 0.25 * kn, zeta)},
    }
    dt = dt_for(doc, ratio)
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


def rebound_like_pair(zeta: float) -> Check:
    """An equal-pair impact at 1 cm/s: the rebound energy within TOL_E of the pair plateau."""

    def check(run: Run) -> list[Metric]:
        vx = run.el("velocity")[:, :, 0]
        e = vx[-1, 1] - vx[-1, 0]  # relative speed after / before (1 cm/s)
        if run.obs("contacts", "count")[-1] != 0:
            raise ValueError("the pair has not separated")
        return [Metric("e^2 (rebound energy)", e * e, plateau(zeta, pair=True) ** 2, TOL_E)]

    return check


def impact_cell(axis: str, cid: str, *, kn: float, v: float, zeta: float, quick: bool) -> Cell:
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


def period(t: np.ndarray, y: np.ndarray) -> float:
    """Mean period from the downward crossings of y through its mean (linear interpolation)."""
    y = y - 0.5 * (y.max() + y.min())
    k = np.flatnonzero((y[:-1] > 0.0) & (y[1:] <= 0.0))
    if len(k) < 2:
        raise ValueError("fewer than two periods recorded")
    tc = t[k] + y[k] * (t[k + 1] - t[k]) / (y[k] - y[k + 1])
    return float(np.diff(tc).mean())


def twisted_bond(theta_end: float, omega: float = 20.0) -> dict[str, Any]:
    """A disc bonded to a wall (c = 1e12), held in place and turned at a prescribed omega."""
    dt = 2.0e-5
    return {
        "name": "twisted-bond",
        "dt": dt,
        "duration": theta_end / omega,
        "elements": [{"x": 0.0, "y": R - 1e-3, "r": R}],
        "walls": [{"name": "wall", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": constants(1e7, 2.5e6, 0.0),
            "element_wall": constants(KN_W, KS_W, 0.0, c=1e12),
        },
        "constraints": [
            {"elements": [0], "fix": ["x", "y", "rotation"], "velocity": [0.0, 0.0, omega]}
        ],
        "output": {"every": 50},
    }


# --------------------------------------------------------------------------------------------
# the families and the whole matrix
# --------------------------------------------------------------------------------------------
FAMILIES = (
    "dt",
    "stiffness",
    "speed",
    "radius_ratio",
    "zeta",
    "cohesion",
    "friction",
    "overlap",
    "walls",
    "rotation",
    "dt_auto",
)
"""The files ``test_extremes_<family>.py``, each with its cells in ``CELLS``, in the order of
the map (docs/STABILITY.md lists the axes as they first appear)."""


def matrix() -> list[Cell]:
    """Every cell of the matrix, family by family (what docs/stability_map.py runs)."""
    here = Path(__file__).parent
    found = {p.stem.removeprefix("test_extremes_") for p in here.glob("test_extremes_*.py")}
    assert found == set(FAMILIES), f"FAMILIES {sorted(FAMILIES)} != the files {sorted(found)}"
    cells = [c for name in FAMILIES for c in importlib.import_module(f"test_extremes_{name}").CELLS]
    assert len({c.id for c in cells}) == len(cells), "a cell id is used twice"
    return cells


def sweep(
    axis: str,
    cid: str,
    values: Iterable[float],
    build: Callable[[float], dict[str, Any]],
    check: Callable[[float], Check],
    quick: Callable[[float], bool] = lambda v: True,
    note: str = "",
) -> list[Cell]:
    """The stable cells of ``axis``, one a value v: id ``cid.format(v)``, the case
    ``build(v)`` checked by ``check(v)``, quick where ``quick(v)``."""
    return [
        Cell(
            cid.format(v),
            axis,
            functools.partial(build, v),
            "stable",
            check(v),
            quick=quick(v),
            note=note,
        )
        for v in values
    ]


def matrix_test(cells: list[Cell]) -> Callable[[Cell, Path], None]:
    """A family's ``test_matrix`` over ``cells``: each cell a test by its id (``slow`` where it
    is not quick: run with ``--full``) that fails with the cell's problems unless it holds."""
    assert len({c.id for c in cells}) == len(cells), "a cell id is used twice"
    params = [pytest.param(c, id=c.id, marks=() if c.quick else pytest.mark.slow) for c in cells]

    @pytest.mark.parametrize("cell", params)
    def test_matrix(cell: Cell, tmp_path: Path) -> None:
        res = evaluate(cell, tmp_path)
        if not res.ok:
            pytest.fail(f"{cell.id} ({res.outcome}): " + " | ".join(res.problems), pytrace=False)

    return test_matrix
