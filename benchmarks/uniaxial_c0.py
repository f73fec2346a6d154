"""How much of Type 1's tension lies outside C0, the region Type 3 keeps:
``python benchmarks/uniaxial_c0.py --seed 2 [--kind 1] [--every 10] [--set KEY=VALUE ...]``.

Runs the example ``uniaxial-type{kind}`` (cem_core/examples.py) with ``elements.seed`` set
(and ``--set`` changes, as ``cem run --set`` makes them).
Every example freezes C0 at the start of its compress stage (freeze_bonds), so a Type 1 run
holds each contact's C0 although its law does not read it. At every ``--every``-th sample of
the compress stage, over the bonded element-element contacts (region III recorded, c > 0):
the contacts whose region III has grown past C0 (|III \\ C0| > 1e-6 cm), those that
started after C0 was frozen (no C0: Type 3 holds no tension there at all), the mean b_III/b_C0,
the tensile width |II ∩ III| and the part of it outside C0, and the tension carried there,
int kn max(-u_n, 0) dx over (III \\ C0) with u_n the record's last u (the dashpot part left
out), each point capped at c as the law caps it. That is the tension Type 3's rule forbids.
The table is printed and written to the ``uniaxial-c0-seed{seed}`` section of
``benchmarks/RESULTS.md`` (unless --no-write). No number here is asserted.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine, machine_line, source_state, table, write_section

from cem_core.contact.layout import (
    FLAG_ACTIVE,
    FLAG_HAS_C0,
    H_A0P,
    H_FLAGS,
    H_III,
    H_NIII,
    P_C,
    P_KN,
    S_C0,
    S_III,
    S_NC0,
)
from cem_core.dynamics.system import Simulation
from cem_core.examples import uniaxial
from cem_core.loader import apply_overrides
from cem_core.recorder import Sample
from cem_core.runner import run

GRID = 200  # points across a contact's region III for the integrals
TENSION_ROW = 1.0  # [dyn/cm]: a row counts as tensile outside C0 above this (grid edges hold less)


def _intervals(first: np.ndarray, rest: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate((first, rest))[: 2 * n].reshape(n, 2)


def _inside(x: np.ndarray, iv: np.ndarray) -> np.ndarray:
    return np.any((x[:, None] >= iv[None, :, 0]) & (x[:, None] <= iv[None, :, 1]), axis=1)


def contact_figures(sim: Simulation) -> dict[str, float]:
    """The figures of the module doc over the pair table of ``sim`` now."""
    t = sim.pairs
    kn, c = float(sim.pp[0, 0, P_KN]), float(sim.pp[0, 0, P_C])
    rows = 0
    grown = 0
    new = 0
    ratio = []
    wt_all = wt_out = f_out = f_in = 0.0
    tension_out_rows = 0
    for k in range(len(t.a)):
        h, s = t.hist[k], t.spill[k]
        flags = int(h[H_FLAGS])
        if not flags & FLAG_ACTIVE or h[H_NIII] < 1:
            continue
        rows += 1
        new += not flags & FLAG_HAS_C0
        iii = _intervals(h[H_III : H_III + 2], s[S_III:S_NC0], int(h[H_NIII]))
        n0 = int(s[S_NC0]) if flags & FLAG_HAS_C0 else 0
        c0 = s[S_C0 : S_C0 + 2 * n0].reshape(n0, 2)
        b_iii = float(np.sum(iii[:, 1] - iii[:, 0]))
        b_c0 = float(np.sum(c0[:, 1] - c0[:, 0])) if n0 else 0.0
        x = np.linspace(iii[0, 0], iii[-1, 1], GRID)
        dx = x[1] - x[0]
        in3 = _inside(x, iii)
        out = in3 & ~_inside(x, c0) if n0 else in3
        un = h[H_A0P] + x * (h[H_A0P + 1] + x * h[H_A0P + 2])
        ft = np.minimum(np.maximum(-kn * un, 0.0), c)
        if out.sum() * dx > 1e-6:
            grown += 1
        if b_c0 > 0:
            ratio.append(b_iii / b_c0)
        wt_all += float(np.sum(in3 & (ft > 0))) * dx
        wt_out += float(np.sum(out & (ft > 0))) * dx
        fo = float(np.sum(ft[out])) * dx
        f_out += fo
        f_in += float(np.sum(ft[in3 & ~out])) * dx
        tension_out_rows += fo > TENSION_ROW
    return {
        "bonded": rows,
        "grown": grown,
        "new since C0": new,
        "b/bC0": float(np.mean(ratio)) if ratio else float("nan"),
        "rows with tension outside C0": tension_out_rows,
        "tensile width in III [cm]": wt_all,
        "of it outside C0 [cm]": wt_out,
        "tension inside C0 [dyn/cm]": f_in,
        "tension outside C0 [dyn/cm]": f_out,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--kind", type=int, default=1, choices=[1, 2, 3])
    ap.add_argument("--every", type=int, default=10, help="every n-th sample of compress")
    ap.add_argument("--set", dest="changes", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--section", help="RESULTS.md section (uniaxial-c0-seed{seed})")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    a = ap.parse_args(argv)
    m = machine()
    case = apply_overrides(uniaxial(a.kind, seed=a.seed), a.changes)
    out = Path(tempfile.mkdtemp(prefix="uniaxial-c0-")) / "run.h5"
    seen = [0]
    peak = [0.0]
    rows: list[list[object]] = []

    def watch(sample: Sample) -> None:
        if sample.stage != "compress" or sample.ph is None:
            return
        seen[0] += 1
        load = sample.ph[1]
        peak[0] = max(peak[0], load)
        if seen[0] % a.every:
            return
        fig = contact_figures(sample.simulation)
        rows.append(
            [f"{sample.time:.3f}", f"{load:,.0f}", f"{peak[0]:,.0f}"]
            + [f"{v:.4g}" for v in fig.values()]
        )
        print(rows[-1], flush=True)
        header[:] = ["t [s]", "P [dyn/cm]", "peak so far", *fig]

    header: list[str] = []
    message = run(case, out, watch=watch).message
    text = "\n".join(
        [
            f"## Tension outside C0, uniaxial-type{a.kind} seed {a.seed} "
            "(`benchmarks/uniaxial_c0.py`)",
            "",
            f"Command: `python benchmarks/uniaxial_c0.py --seed {a.seed} --kind {a.kind} "
            f"--every {a.every}" + "".join(f" --set '{c}'" for c in a.changes) + "`.",
            machine_line(m),
            f"Source: {source_state()}.",
            f"Ended: {message.rsplit('; ', 1)[-1]}; peak {peak[0]:,.0f} dyn/cm. "
            "The numbers do not depend on the machine's load.",
            "",
            table(header, rows),
        ]
    )
    print(text)
    if not a.no_write:
        write_section(a.section or f"uniaxial-c0-seed{a.seed}", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
