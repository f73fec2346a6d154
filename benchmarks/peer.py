"""Our side of the peer benchmark (``benchmarks/peer_lammps.sh``), on the packing of
``benchmarks/throughput.py``:

``python benchmarks/peer.py --export-lammps N PATH [--quick]`` writes the settled N packing as
a LAMMPS data file and prints its constants as JSON; ``python benchmarks/peer.py --figures N
[--quick] [--reps R] [--steps S]`` prints one JSON line with our particle-steps/s and
contact-steps/s on it: serial and 2 threads, c = 0 and c = 1e5, exact integration, without
and with the energy booking.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from common import COHESION, DENSITY, DT, KN, KS, ZETA, settled_state
from throughput import serial_and_parallel, settle_steps, steps_for


def export_lammps(n: int, path: Path, settle: int) -> dict[str, Any]:
    """The settled N packing as a LAMMPS data file (atom_style sphere, 2-D, cgs)."""
    state = settled_state(n, settle)
    x, r, width = state["x"], state["r"], float(state["width"])
    top = float((x[:, 1] + r).max())
    # LAMMPS gives a sphere the mass 4/3 pi r^3 rho: pick rho so that it is our disc's pi r^2 rho
    rho = 3.0 * DENSITY / (4.0 * r)
    lines = [
        f"CEM throughput packing N={n} (cgs; disc mass = {DENSITY} pi r^2)",
        "",
        f"{n} atoms",
        "1 atom types",
        "",
        f"0.0 {width:.10g} xlo xhi",
        f"-0.5 {top + 2.0:.10g} ylo yhi",
        "-0.5 0.5 zlo zhi",
        "",
        "Atoms # sphere",
        "",
    ]
    lines += [
        f"{k + 1} 1 {2.0 * r[k]:.12g} {rho[k]:.12g} {x[k, 0]:.12g} {x[k, 1]:.12g} 0.0"
        for k in range(n)
    ]
    path.write_text("\n".join(lines) + "\n")
    # linear stiffness equal to our secant stiffness (4/3) kn sqrt(2 r*) delta^(1/2) at the
    # median overlap of the active contacts
    from cem_core.dynamics.neighbours import build_pairs

    pi, pj = build_pairs(x, r, 0.0)
    d = np.hypot(*(x[pj] - x[pi]).T)
    delta = r[pi] + r[pj] - d
    rs = r[pi] * r[pj] / (r[pi] + r[pj])
    k_sec = float(np.median(4.0 / 3.0 * KN * np.sqrt(2.0 * rs) * np.sqrt(delta)))
    m_eff = float(np.median(DENSITY * math.pi * r**2)) / 2.0
    return {
        "n": n,
        "width": width,
        "top": top,
        "contacts_per_disc": len(pi) / n,
        "kn": k_sec,
        "kt": k_sec * KS / KN,
        "gamma_n": 2.0 * ZETA * math.sqrt(k_sec / m_eff),
        "skin": 0.3 * float(r.min()),
        "dt": DT,
    }


def peer(n: int, settle: int, quick: bool, reps: int, steps: int | None) -> dict[str, Any]:
    """Our figures on the N packing for the peer benchmark, each run ``steps`` long (the
    peer's own step count; default :func:`steps_for`)."""
    state = settled_state(n, settle)
    steps = steps or steps_for(n, quick)
    out: dict[str, Any] = {"n": n, "steps": steps}
    # without the energy booking (output.energy off) ours does the work LAMMPS does; with it
    # (the default) it also books the dashpots', tension's, slip's and regions' energy
    for cohesion, book in itertools.product((0.0, COHESION), (False, True)):
        runs = serial_and_parallel(
            state, cohesion=cohesion, n_sample=0, steps=steps, reps=reps, book_energy=book
        )
        for threads, r in runs.items():
            kind = "bonded" if cohesion > 0 else "cohesionless"
            key = f"{kind}{'_booked' if book else ''}_{threads}"
            out[key] = r["particle_steps"]
            out[key + "_contacts_per_disc"] = r["contacts_per_disc"]
            out[key + "_contact_steps"] = r["contact_steps"]
            out["layer"] = r["layer"] if threads > 1 else out.get("layer", "-")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the throughput benchmark's quick settle")
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--export-lammps", nargs=2, metavar=("N", "PATH"))
    what.add_argument("--figures", type=int, metavar="N", help="JSON of our figures")
    ap.add_argument("--reps", type=int, metavar="R", help="runs per figure (3; 2 with --quick)")
    ap.add_argument("--steps", type=int, metavar="S", help="steps of each run (the peer's count)")
    a = ap.parse_args(argv)
    settle = settle_steps(a.quick)
    if a.export_lammps:
        info = export_lammps(int(a.export_lammps[0]), Path(a.export_lammps[1]), settle)
        print(json.dumps(info))
        return 0
    reps = a.reps or (2 if a.quick else 3)
    print(json.dumps(peer(a.figures, settle, a.quick, reps, a.steps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
