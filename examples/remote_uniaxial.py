"""Run the paper's three uniaxial compression tests on a CEM server and overlay their P–H curves.

    cem serve &                                     # or a server elsewhere (see the Dockerfile)
    python examples/remote_uniaxial.py http://127.0.0.1:8000 -o uniaxial.png

The URL may also come from ``CEM_URL``, and the bearer token from ``--token`` or ``CEM_TOKEN``.
The three cases are the examples ``uniaxial-type1``, ``-type2`` and ``-type3`` (``cem example
NAME``). Their trajectories are downloaded (resumable, sha256-checked) next to the PNG.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from cem_client import CemClient, PHCurve
from matplotlib.figure import Figure

TYPES = ("uniaxial-type1", "uniaxial-type2", "uniaxial-type3")


def example_case(name: str) -> dict[str, Any]:
    """The example case ``name``: from cem_core when it is installed, else ``cem example``."""
    try:
        from cem_core import example_case as core_example
    except ImportError:
        done = subprocess.run(["cem", "example", name], capture_output=True, text=True, check=True)
        return json.loads(done.stdout)
    return core_example(name)


def loading_part(curve: PHCurve) -> tuple[np.ndarray, np.ndarray]:
    """The curve from the first sample where the platen carries load: before it (the
    deposition stage) H is the platen's parking height and P = 0."""
    touching = np.flatnonzero(curve.load > 0.0)
    start = int(touching[0]) if touching.size else 0
    return curve.height[start:], curve.load[start:]


def plot(curves: dict[str, PHCurve], out: Path) -> Path:
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")  # no pyplot: no display needed
    ax = fig.add_subplot()
    for name, curve in curves.items():
        (line,) = ax.plot(*loading_part(curve), lw=1.5, label=name)
        if curve.peak is not None:
            ax.plot(curve.peak.height, curve.peak.load, "o", ms=4, color=line.get_color())
    units = next(iter(curves.values())).units
    ax.set_xlabel(f"H [{units.get('height', 'cm')}] (loading proceeds to the right)")
    ax.set_ylabel(f"P [{units.get('load', 'dyn/cm')}]")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Uniaxial compression, Types 1–3 (run remotely)")
    fig.savefig(out, dpi=120)
    return out


def _peak_words(curve: PHCurve) -> str:
    """The peak as cem run words it: P [dyn/cm] and H [cm], or that P has not fallen from it."""
    if curve.peak is None:
        return "no load"
    words = f"peak P = {curve.peak.load:.5g} {curve.units.get('load', 'dyn/cm')} at H = "
    words += f"{curve.peak.height:.5g} {curve.units.get('height', 'cm')}"
    if (curve.strength or {}).get("peak_reached") is False:
        words += " (not reached: P has not fallen to 0.95 of it)"
    return words


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("url", nargs="?", default=os.environ.get("CEM_URL"), help="server ($CEM_URL)")
    p.add_argument("--token", default=os.environ.get("CEM_TOKEN"), help="bearer ($CEM_TOKEN)")
    p.add_argument("-o", "--out", type=Path, default=Path("remote_uniaxial.png"), help="PNG")
    p.add_argument("--duration", type=float, help="shorten each run to this many seconds")
    p.add_argument("--timeout", type=float, default=3600.0, help="give up after [s]")
    args = p.parse_args(argv)
    if not args.url:
        p.error("give the server URL or set CEM_URL")

    with CemClient(args.url, token=args.token) as cem:
        jobs = {}
        for name in TYPES:  # submit all three first: the server runs them side by side
            case = example_case(name)
            if args.duration is not None:
                case["duration"] = args.duration
            jobs[name] = cem.submit(case).job_id
        curves = {}
        for name, job_id in jobs.items():
            cem.wait(job_id, timeout=args.timeout)  # a progress bar per job
            path = cem.download(job_id, path=args.out.with_name(f"{name}.h5"))
            curves[name] = cem.ph_curve(job_id)
            print(f"{name}: job {job_id}, {_peak_words(curves[name])}, trajectory {path}")
    print(f"wrote {plot(curves, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
