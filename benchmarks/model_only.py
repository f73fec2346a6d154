"""Model only what a scene requires: the runner's own share of a run with parts absent.

Used by ``benchmarks/throughput.py`` (its "Model only what a scene requires" table): the
same settled packing through ``cem_core.run`` with walls, cohesion, gravity and outputs
present or absent, timing the stepping loop and, in the same run, the time spent inside
``Simulation.advance``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from common import COHESION, DENSITY, DT, GRAVITY, KN, KS, MU, ZETA, settled_state


def _constants(cohesion: float) -> dict[str, float]:
    return {"kn": KN, "ks": KS, "zeta_n": ZETA, "zeta_s": ZETA, "mu": MU, "cohesion": cohesion}


def scene_case(
    state: dict, steps: int, *, walls: bool, gravity: bool, cohesion: float, outputs: bool
) -> dict[str, Any]:
    x, r, width = state["x"], state["r"], float(state["width"])
    case: dict[str, Any] = {
        "name": "throughput-scene",
        "dt": DT,
        "duration": steps * DT,
        "gravity": list(GRAVITY) if gravity else [0.0, 0.0],
        "materials": {"default": {"density": DENSITY}},
        "elements": [
            {"x": float(a), "y": float(b), "r": float(c)} for (a, b), c in zip(x, r, strict=True)
        ],
        "contacts": {"element_element": _constants(cohesion)},
        "output": {
            "every": 50,
            "frames": outputs,
            "energy": outputs,
            "contacts": outputs,
            "events": outputs,
        },
        "threads": 1,
    }
    if walls:
        case["walls"] = [
            {"name": "base", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
            {"name": "left", "point": [0.0, 0.0], "normal": [1.0, 0.0]},
            {"name": "right", "point": [width, 0.0], "normal": [-1.0, 0.0]},
        ]
        case["contacts"]["element_wall"] = _constants(cohesion)
    return case


MODEL_VARIANTS = [
    ("full scene: walls, gravity, c = 1e5, outputs on", True, True, COHESION, True),
    ("without walls", False, True, COHESION, True),
    ("with c = 0", True, True, 0.0, True),
    ("outputs (frames, energy, contacts, events) off", True, True, COHESION, False),
    ("everything absent: no walls, g = 0, c = 0, outputs off", False, False, 0.0, False),
]


class _AdvanceClock:
    """Times every ``Simulation.advance`` call while installed (the stepping kernels)."""

    def __init__(self) -> None:
        from cem_core.dynamics.system import Simulation

        self.cls = Simulation
        self.inner = Simulation.advance
        self.seconds = 0.0

    def __enter__(self) -> _AdvanceClock:
        inner = self.inner

        def timed(sim: Any, n_steps: int) -> int:
            t = time.perf_counter()
            try:
                return inner(sim, n_steps)
            finally:
                self.seconds += time.perf_counter() - t

        self.cls.advance = timed  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        self.cls.advance = self.inner  # type: ignore[method-assign]


def model_only(n: int, settle: int, steps: int, reps: int) -> list[list[Any]]:
    """Each variant through ``cem_core.run``: its stepping loop, the time inside the
    stepping kernels (``Simulation.advance``) in the same run, and the start-up."""
    from cem_core import run

    state = settled_state(n, settle)
    out = []
    loops: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, walls, gravity, cohesion, outputs in MODEL_VARIANTS:
            case = scene_case(
                state, steps, walls=walls, gravity=gravity, cohesion=cohesion, outputs=outputs
            )
            best = None
            for k in range(reps):
                with _AdvanceClock() as clock:
                    t = time.perf_counter()
                    summary = run(case, Path(tmp) / f"s{k}.h5")
                    total = time.perf_counter() - t
                if best is None or summary.wall_time_s < best[0]:
                    best = (summary.wall_time_s, clock.seconds, total)
            loop, stepping, total = best  # type: ignore[misc]
            loops[label] = loop
            share = (loop - stepping) / loop * 100
            verdict = "" if outputs else (" (<= 2%)" if share <= 2.0 else " (**> 2%**)")
            out.append(
                [
                    label,
                    f"{loop / steps * 1e3:.3f}",
                    f"{stepping / steps * 1e3:.3f}",
                    f"{share:.2f}%{verdict}",
                    f"{total - loop:.3f}",
                ]
            )
            print("  " + " | ".join(out[-1]))
    full = loops[MODEL_VARIANTS[0][0]]
    for row, (label, *_) in zip(out, MODEL_VARIANTS, strict=True):
        row.append("" if row is out[0] else f"{(full - loops[label]) / full * 100:+.1f}%")
    return out
