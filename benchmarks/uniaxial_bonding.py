"""What the uniaxial specimen is bonded at: ``python benchmarks/uniaxial_bonding.py
[--seeds 1 2 3 4 5 6 7] [--kind 1] [--set KEY=VALUE ...] [--section NAME] [--no-write]``.

Each example ``uniaxial-type{kind}`` (cem_core/examples.py) with its specimen seed set, run
to the start of its first stage (the bonding instant, the end of the preparation) and, again,
to the start of its compress stage (the platen's touch). At the bonding instant: the
preparation's figures (coordination, area fraction, kinetic/elastic, the walls' mean stress,
cem_core.preparation.figures), each wall's normal load, the mean overlap and mean width b of
the element-element contacts, and rho g phi H / 2, the mean hydrostatic stress of the
specimen's own weight over its height H (rho: Table 1, phi: the area fraction). At the touch:
the same overlaps and widths, the base's load, and the distinct pairs broken in tension since
the bonding instant. ``--set`` changes the case as ``cem run --set`` does. The table is
printed and written to the ``uniaxial-bonding`` section of ``benchmarks/RESULTS.md``
(``--section``; unless --no-write). No number here is asserted.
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

from cem_core import results
from cem_core.contact.layout import R_B
from cem_core.dynamics.system import Simulation
from cem_core.examples import uniaxial
from cem_core.loader import apply_overrides
from cem_core.runner import prepare

RHO_G = 2.5 * 980.0  # Table 1: density 2.5 g/cm^3 times gravity 980 cm/s^2 [dyn/cm^3]


def contacts(sim: Simulation) -> tuple[float, float]:
    """Mean overlap [cm] and mean width b [cm] of the element-element contacts."""
    p = sim.pairs
    on = p.res[:, R_B] > 0.0
    i, j = p.a[on], p.b[on]
    overlap = sim.radius[i] + sim.radius[j] - np.hypot(*(sim.x[j] - sim.x[i]).T)
    return float(overlap.mean()), float(p.res[on, R_B].mean())


def loads(sim: Simulation) -> dict[str, float]:
    """Each wall's normal load [dyn/cm]."""
    return {n: float(abs(sim.walls.load[k])) for k, n in enumerate(sim.walls.names)}


def one(seed: int, kind: int, changes: list[str], root: Path) -> list[Any]:
    case = apply_overrides(uniaxial(kind, seed=seed), changes)
    bonded = prepare(case, case["stages"][0]["name"], root / f"s{seed}-bond.h5")
    fig = bonded.loop.figures
    assert fig is not None, "the case has no preparation"
    w = loads(bonded.sim)
    overlap, b = contacts(bonded.sim)
    path = root / f"s{seed}-touch.h5"
    touched = prepare(case, "compress", path)
    overlap_t, b_t = contacts(touched.sim)
    with results.open(path) as res:
        breaks = res.breaks()
    broken = 0 if breaks is None else len(breaks.pairs("tension"))
    hydro = 0.5 * RHO_G * fig["area_fraction"] * fig["height"]
    return [
        seed, f"{fig['coordination']:.2f}", f"{fig['area_fraction']:.4f}",
        f"{fig['kinetic_ratio']:.1e}", f"{fig['mean_stress']:,.0f}", f"{hydro:,.0f}",
        f"{w['top']:,.0f}", f"{w['base']:,.0f}", f"{0.5 * (w['left'] + w['right']):,.0f}",
        f"{overlap:.5f}", f"{b:.4f}", f"{overlap_t:.5f}", f"{b_t:.4f}",
        f"{loads(touched.sim)['base']:,.0f}", broken,
    ]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6, 7])
    ap.add_argument("--kind", type=int, default=1, choices=[1, 2, 3])
    ap.add_argument("--set", dest="changes", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--section", default="uniaxial-bonding", help="RESULTS.md section")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    a = ap.parse_args(argv)
    m = machine()
    root = Path(tempfile.mkdtemp(prefix="uniaxial-bonding-"))
    rows = []
    for seed in a.seeds:
        rows.append(one(seed, a.kind, a.changes, root))
        print(rows[-1], flush=True)
    head = [
        "seed", "coordination", "area fraction", "kinetic/elastic", "mean stress [dyn/cm^2]",
        "rho g phi H / 2", "lid [dyn/cm]", "base", "side walls (mean)", "mean overlap [cm]",
        "mean b [cm]", "at touch: mean overlap", "mean b", "base", "pairs broken",
    ]  # fmt: skip
    seeds = " ".join(str(s) for s in a.seeds)
    changes = "".join(f" --set '{c}'" for c in a.changes)
    text = "\n".join(
        [
            f"## What uniaxial-type{a.kind} is bonded at (`benchmarks/uniaxial_bonding.py`)",
            "",
            f"Command: `python benchmarks/uniaxial_bonding.py --seeds {seeds} --kind {a.kind}"
            f"{changes}`.",
            machine_line(m),
            f"Source: {source_state()}.",
            "",
            "At the bonding instant: the preparation's figures, each wall's normal load, the "
            "element-element contacts' mean overlap and width b. At the platen's touch: the "
            "same, the base's load, and the distinct pairs broken in tension since the "
            "bonding instant. The numbers do not depend on the machine's load.",
            "",
            table(head, rows),
        ]
    )
    print(text)
    if not a.no_write:
        write_section(a.section, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
