"""The rotation of the line of centres in a compressed specimen (issue 26; docs/AMBIGUITIES.md
C16): ``python benchmarks/rotation_anchor.py [--bound RAD] [--travel CM] [--set K=V ...]``.

Runs ``uniaxial-type1`` (or ``--case``) with the compress stage's travel cap at ``--travel``
and no load-drop stop, with the paper's law or ``rotation_anchor: {"bound": RAD}``, and
prints, at 0.1, 0.2, ... cm of platen travel and where the run stops: histograms of
|phi - phi0| and max(|theta_i|, |theta_j|) of the active pair records, of delta / r_min, the
deepest overlaps with the share of delta their springs hold (1 - d (1 - cos theta) / delta for
the common rotation), the rows that raised the overlap guard, and the first peak of P (the
largest P before P first falls 20 % below it). ``--out X.npz`` keeps the P-H samples.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from cem_core import examples, runner, status
from cem_core.contact import layout as lay
from cem_core.errors import NumericalError
from cem_core.loader import load_case
from cem_core.recorder import Sample

EDGES = [0.0, 0.01, 0.03, 0.1, 0.2, 0.4, 0.8, 2.0]
DEPTHS = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 1.0]


def records(sim: Any) -> dict[str, np.ndarray]:
    """The active pair records' rotations, overlaps and results."""
    t = sim.pairs
    act = (t.hist[:, lay.H_FLAGS].astype(np.int64) & lay.FLAG_ACTIVE) != 0
    i, j, h, res = t.a[act], t.b[act], t.hist[act], t.res[act]
    dx = sim.x[j, 0] - sim.x[i, 0]
    dy = sim.x[j, 1] - sim.x[i, 1]
    d = np.hypot(dx, dy)
    ex, ey = dx / d, dy / d
    n0x, n0y = h[:, lay.H_N0X], h[:, lay.H_N0Y]
    phi = h[:, lay.H_PHI] + np.arctan2(n0x * ey - n0y * ex, n0x * ex + n0y * ey)
    ti = sim.alpha[i] - h[:, lay.H_ALPHA_I0] - phi
    tj = sim.alpha[j] - h[:, lay.H_ALPHA_J0] - phi
    delta = sim.radius[i] + sim.radius[j] - d
    return {
        "i": i,
        "j": j,
        "phi": phi,
        "ti": ti,
        "tj": tj,
        "depth": delta / np.minimum(sim.radius[i], sim.radius[j]),
        "held": 1.0 - d * (1.0 - np.cos(0.5 * (ti + tj))) / delta,
        "fn": res[:, lay.R_FN],
        "guard": (res[:, lay.R_STATUS].astype(np.int64) & status.OVERLAP_LIMIT) != 0,
    }


def report(name: str, rec: dict[str, np.ndarray]) -> None:
    theta = np.maximum(abs(rec["ti"]), abs(rec["tj"]))
    print(f"[{name}] {len(theta)} active pair records")
    print(f"  |phi - phi0| per {EDGES} rad: {np.histogram(abs(rec['phi']), EDGES)[0]}")
    print(f"  |theta|      per {EDGES} rad: {np.histogram(theta, EDGES)[0]}")
    print(f"  delta/r_min  per {DEPTHS}: {np.histogram(rec['depth'], DEPTHS)[0]}")
    deepest = np.argsort(-rec["depth"])[:4]
    for k in dict.fromkeys([*deepest, *np.flatnonzero(rec["guard"])]):
        print(
            f"  {'GUARD ' if rec['guard'][k] else ''}pair {rec['i'][k]}-{rec['j'][k]}: "
            f"delta/r_min {rec['depth'][k]:.3f}, phi - phi0 {rec['phi'][k]:+.3f}, theta_i "
            f"{rec['ti'][k]:+.3f}, theta_j {rec['tj'][k]:+.3f}, springs hold "
            f"{rec['held'][k]:.2f} of delta, F_n {rec['fn'][k]:.4g} dyn"
        )


def first_peak(ph: np.ndarray) -> tuple[float, float]:
    """(P [dyn], travel [cm]) of the largest P before P first falls 20 % below it."""
    best, at = 0.0, 0.0
    for _, travel, p in ph:
        if p > best:
            best, at = p, travel
        elif p < 0.8 * best and travel > 0.05:
            break
    return best, at


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="uniaxial-type1")
    ap.add_argument("--bound", type=float, help="rotation_anchor bound [rad]; paper's law without")
    ap.add_argument("--travel", type=float, default=1.0, help="travel cap [cm]")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", help="the P-H samples (step, travel [cm], P [dyn]) as .npz")
    a = ap.parse_args(argv)
    base = examples.example_case(a.case)
    compress = next(k for k, st in enumerate(base["stages"]) if st["name"] == "compress")
    sets = [
        f'stages[{compress}].stop.wall_travel=["top",{a.travel}]',
        f"stages[{compress}].stop.load_drop=null",
    ]
    if a.bound is not None:
        sets.append(f'rotation_anchor={{"bound":{a.bound}}}')
    case = load_case(base, sets + a.set)
    samples: list[tuple[int, float, float]] = []
    marks = list(np.arange(1, 1 + int(a.travel * 10 + 1e-9)) / 10)
    seen: dict[str, Any] = {"sim": None}

    def watch(sample: Sample) -> None:
        if sample.stage != "compress" or sample.ph is None or sample.travel is None:
            return
        sim, load, travel = sample.simulation, sample.ph[1], sample.travel
        seen["sim"] = sim
        samples.append((sample.step, travel, load))
        while marks and travel >= marks[0]:
            report(f"travel {marks.pop(0):.1f} cm", records(sim))

    try:
        summary = runner.run(case, "/tmp/rotation_anchor.h5", watch=watch)
        why = f"{summary.message}; energy balance error {summary.energy_balance_error:.4g} erg/cm"
    except NumericalError as exc:  # a guard: the rows that raised it are still in the table
        why = f"{type(exc).__name__}: {exc}"
        if seen["sim"] is not None:
            report(f"stopped by a guard at step {seen['sim'].step}", records(seen["sim"]))
    ph = np.array(samples)
    peak, at = first_peak(ph)
    print(f"bound {a.bound}: {why}")
    print(f"travel {ph[-1, 1]:.4f} cm; first peak P = {peak:.1f} dyn at {at:.4f} cm")
    if a.out:
        np.savez(a.out, ph=ph)
    return 0


if __name__ == "__main__":
    sys.exit(main())
