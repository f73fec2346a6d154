"""Compile time of the kernels: a cold start (empty Numba cache) and a warm one.

Used by ``benchmarks/throughput.py`` (its "Compile time" table): each start is a fresh
interpreter that imports cem_core, takes a first step serially and with 2 threads, and runs
the rebound example.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cem_core.jit

_FIRST_STEP = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from cem_core.dynamics.system import Simulation, Walls
t1 = time.perf_counter()
import numba
prm = np.array([1e7, 0.25e7, 1.0, 1.0, 0.0, 1e5])
def sim(parallel):
    walls = Walls(["base"], np.zeros((1, 2)), np.array([[0.0, 1.0]]), np.array([[1.0, 0.0]]),
                  np.full(1, np.inf), np.zeros((1, 2)), np.ones(1, np.int64))
    return Simulation(x=np.array([[0.0, 0.0799], [0.1599, 0.0799]]), radius=np.full(2, 0.08),
                      density=np.full(2, 2.5), species=np.zeros(2, np.int64),
                      pp=prm.reshape(1, 1, 6), pw=prm.reshape(1, 1, 6), dt=2.5e-5, walls=walls,
                      gravity=(0.0, -980.0), parallel=parallel)
s = sim(False)
st = s.advance(1)
t2 = time.perf_counter()
if "serial-only" not in sys.argv:
    numba.set_num_threads(2)
    p = sim(True)
    st |= p.advance(1)
t3 = time.perf_counter()
from cem_core import example_case, run
import tempfile, pathlib
case = example_case("rebound")
case["duration"] = 4 * case["dt"]
t4 = time.perf_counter()
run(case, pathlib.Path(tempfile.mkdtemp()) / "r.h5")
t5 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "serial": t2 - t1,
                  "parallel": None if "serial-only" in sys.argv else t3 - t2,
                  "run": t5 - t4, "status": st}))
"""


def compile_times(cold_parallel: bool) -> list[list[Any]]:
    """Cold: a fresh, empty NUMBA_CACHE_DIR; warm: the cache this benchmark already filled."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        for label, base, flags in (
            ("cold (empty cache)", cache, [] if cold_parallel else ["serial-only"]),
            ("warm (cached)", _cache_base(), []),
        ):
            env = dict(os.environ, NUMBA_CACHE_DIR=base)
            t = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-c", _FIRST_STEP, *flags],
                env=env,
                capture_output=True,
                text=True,
                check=False,
            )
            total = time.perf_counter() - t
            if proc.returncode:
                raise RuntimeError(proc.stderr[-2000:])
            d = json.loads(proc.stdout.strip().splitlines()[-1])
            warn = "cannot cache" in proc.stderr.lower()
            out.append(
                [
                    label,
                    f"{d['import']:.2f}",
                    f"{d['serial']:.2f}",
                    "not run" if d["parallel"] is None else f"{d['parallel']:.2f}",
                    f"{d['run']:.2f}",
                    f"{total:.2f}",
                    "yes: "
                    + "; ".join(
                        sorted(
                            {
                                ln.split('"')[1]
                                for ln in proc.stderr.splitlines()
                                if "Cannot cache" in ln and '"' in ln
                            }
                        )
                    )
                    if warn
                    else "no",
                ]
            )
            print("  " + " | ".join(str(c) for c in out[-1]))
    return out


def _cache_base() -> str:
    """The NUMBA_CACHE_DIR this process was started with (cem_core.jit appends a digest)."""
    return str(Path(cem_core.jit.CACHE_DIR).parent)
