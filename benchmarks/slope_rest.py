"""Why contacts fail at every step while the slope rests unloaded: ``python
benchmarks/slope_rest.py [--cohesion 1e4] [--steps 50] [--set KEY=VALUE ...] [--section NAME]
[--no-write]``.

The ``slope`` example (cem_core/examples.py) at element-element c = ``--cohesion``, run to
the start of its load stage twice: as the example is (settle 0.1 s with rotations locked,
then bonded) and settled until the kinetic energy has stayed below 1e-4 of the elastic
energy for 0.05 s. For each, per 0.05 s window of the settle and rest stages: the largest
kinetic/elastic ratio and the element-element failures of eq. (7) logged, per step. Then,
over ``--steps`` steps from the start of loading of the example as it is, every row that
fails classified at the label of its failed points (R_XBREAK) by its springs at the step's
displacement: by shear (k_s |u_s| > c, |k_n u_n| < c), by stretch (k_n u_n < -c), or neither
alone (the combined circle of eq. (7), or the dashpots); the rows with no bonded tensile
width; the active contacts that have slid more than c/k_s since the bonding instant (u_s is
the total displacement, A6). ``--set`` changes both runs as ``cem run --set`` does (the
settle stage's rotation lock, the rotation anchor). The tables are printed and written to
the ``slope-rest`` section of ``benchmarks/RESULTS.md`` (``--section``; unless --no-write).
No number here is asserted.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine, machine_line, source_state, table, write_section

from cem_core import example_case
from cem_core.contact.layout import H_A0P, R_B, R_WBREAK, R_WT, R_XBREAK
from cem_core.io.results import Results
from cem_core.loader import apply_overrides
from cem_core.runner import prepare

RESTED = [
    'stages[0].stop={"kinetic_ratio": 1e-4, "kinetic_ratio_for": 0.05}',
    "stages[0].duration=3.0",
    "duration=4.3",
]


def _case(cohesion: float, changes: list[str]) -> dict[str, Any]:
    doc = example_case("slope")
    doc["contacts"]["element_element"]["cohesion"] = cohesion
    return apply_overrides(doc, changes)


def windows(path: Path, dt: float) -> list[list[Any]]:
    """Per 0.05 s of the run so far: kinetic/elastic at most, failures (eq. 7) per step."""
    with Results(path) as res:
        e, breaks = res.energy(), res.breaks()
    if breaks is None:
        raise SystemExit(f"{path}: no break log (output.events is off)")
    t = e["kinetic"].time
    ratio = (e["kinetic"].value + e["rotational"].value) / np.maximum(e["elastic"].value, 1e-300)
    failed = (breaks.mode == breaks.mode_names.index("tension")) & (breaks.j >= 0)
    et, step = breaks.time, breaks.step
    rows = []
    for a in np.arange(0.0, t[-1] - 1e-9, 0.05):
        s = (t >= a) & (t < a + 0.05)
        sel = failed & (et >= a) & (et < a + 0.05)
        n_steps = max(round((min(a + 0.05, t[-1]) - a) / dt), 1)
        rows.append(
            [f"{a:.2f}-{a + 0.05:.2f}", f"{ratio[s].max():.2e}", int(sel.sum()),
             f"{sel.sum() / n_steps:.0f}", len(np.unique(step[sel]))]
        )  # fmt: skip
    return rows


def classify(paused: Any, cohesion: float, steps: int) -> dict[str, float]:
    """The failing rows of ``steps`` steps from the paused state, by cause, per step."""
    sim = paused.sim
    prm = paused.case.contacts.element_element
    kn, ks = prm.kn, prm.ks
    table_ = sim.pairs
    active = table_.res[:, R_B] > 0.0
    slid = np.abs(table_.hist[active, H_A0P + 3])  # B0: u_s at the label origin [cm]
    out = {"shear": 0.0, "stretch": 0.0, "neither": 0.0, "no tensile width": 0.0, "rows": 0.0}
    for _ in range(steps):
        sim.advance(1)
        for k in np.flatnonzero(table_.res[:, R_WBREAK] > 0.0):
            h, o = table_.hist[k], table_.res[k]
            x = o[R_XBREAK]
            u_n = h[H_A0P] + h[H_A0P + 1] * x + h[H_A0P + 2] * x * x
            u_s = h[H_A0P + 3] + h[H_A0P + 4] * x
            shear, stretch = ks * abs(u_s) > cohesion, kn * u_n < -cohesion
            out["rows"] += 1
            out["shear" if shear and not stretch else "stretch" if stretch else "neither"] += 1
            out["no tensile width"] += o[R_WT] == 0.0
    per = {k: v / steps for k, v in out.items()}
    per["active"] = float(active.sum())
    per["slid past c/ks"] = float(np.sum(slid > cohesion / ks))
    per["median slide [cm]"] = float(np.median(slid))
    return per


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cohesion", type=float, default=1.0e4)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--set", dest="changes", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--section", default="slope-rest", help="RESULTS.md section")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    a = ap.parse_args(argv)
    m = machine()
    root = Path(tempfile.mkdtemp(prefix="slope-rest-"))
    parts = []
    for name, changes in (("the example (settle 0.1 s)", []), ("settled until at rest", RESTED)):
        path = root / f"{len(parts)}.h5"
        paused = prepare(_case(a.cohesion, [*a.changes, *changes]), "load", path)
        head = ["window [s]", "kinetic/elastic, max", "failures", "per step", "steps with one"]
        parts += [f"**{name}**, stages: {', '.join(paused.loop.done)}", "",
                  table(head, windows(path, paused.sim.dt)), ""]  # fmt: skip
        if not changes:
            c = classify(paused, a.cohesion, a.steps)
    causes = table(["quantity", "value"], [[k, f"{v:.3g}"] for k, v in c.items()])
    text = "\n".join(
        [
            "## Failures of eq. (7) while the slope rests (`benchmarks/slope_rest.py`)",
            "",
            f"Command: `python benchmarks/slope_rest.py --cohesion {a.cohesion:g} "
            f"--steps {a.steps}" + "".join(f" --set '{c}'" for c in a.changes) + "`.",
            machine_line(m),
            f"Source: {source_state()}.",
            "",
            "Element-element failures of eq. (7) logged per 0.05 s window until the plate "
            "starts to move; then the rows failing in the first steps of loading of the "
            "example, by cause, per step (rows at the label of their failed points, springs "
            "only). The numbers do not depend on the machine's load.",
            "",
            *parts,
            f"**By cause**, {a.steps} steps from the start of loading (the example):",
            "",
            causes,
        ]
    )
    print(text)
    if not a.no_write:
        write_section(a.section, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
