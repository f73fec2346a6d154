"""Figs. 6-7 of the paper: rebound velocity V'/V of a d = 0.16 cm disc against the time step.

    python examples/rebound_sweep.py -o docs/figures/rebound_dt.png

Sweeps dt for zeta_n in {0, 0.5, 1} at k_n = 2e7 (Fig. 6) and k_n in {2e6, 2e7, 2e8} at
zeta_n = 1 (Fig. 7), each run being the `rebound` example with the disc started v dt / 2 from
the wall (so the first contact step has delta = v dt / 2), and marks critical_dt of each
curve. Runs above the limit use allow_unstable, which is what the study is about.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import cem_core.results
from cem_core import critical_dt, example_case, load_case, run

DTS = np.geomspace(2e-6, 4e-4, 14)


def rebound_ratio(dt: float, zeta: float, kn: float, workdir: Path) -> float:
    """V'/V of one run."""
    doc = example_case("rebound")
    r = doc["elements"][0]["r"]
    doc.update(dt=float(dt), duration=max(0.01, 40 * dt), allow_unstable=True)
    doc["elements"][0]["y"] = r + 0.5 * dt * 1.0
    doc["contacts"]["element_wall"].update(zeta_n=zeta, zeta_s=zeta, kn=kn)
    doc["output"] = {"every": 10**9, "frames": True, "energy": False, "contacts": False}
    out = workdir / f"r-{dt:.3e}-{zeta}-{kn:.0e}.h5"
    run(doc, out)
    with cem_core.results.open(out) as res:
        return float(res.frame(-1).velocity[0, 1])


def sweep(workdir: Path) -> dict[str, tuple[np.ndarray, float]]:
    curves = {}
    for zeta, kn in ((0.0, 2e7), (0.5, 2e7), (1.0, 2e7), (1.0, 2e6), (1.0, 2e8)):
        doc = example_case("rebound")
        doc["contacts"]["element_wall"].update(zeta_n=zeta, zeta_s=zeta, kn=kn)
        crit = critical_dt(load_case(doc))
        ratios = np.array([rebound_ratio(dt, zeta, kn, workdir) for dt in DTS])
        curves[f"zeta={zeta}, kn={kn:.0e}"] = (ratios, crit)
        print(
            f"zeta={zeta} kn={kn:.0e} critical_dt={crit:.3g}: "
            + " ".join(f"{v:.3f}" for v in ratios)
        )
    return curves


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", type=Path, default=Path("rebound_dt.png"))
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with tempfile.TemporaryDirectory() as tmp:
        curves = sweep(Path(tmp))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for label, (ratios, crit) in curves.items():
        ax = axes[0] if "kn=2e+07" in label else axes[1]
        (line,) = ax.semilogx(DTS, ratios, "o-", ms=3, label=label)
        ax.axvline(crit, color=line.get_color(), ls=":", lw=1)
    for ax, title in zip(
        axes, ("Fig. 6: damping (k_n = 2e7)", "Fig. 7: stiffness (zeta = 1)"), strict=True
    ):
        ax.set_xlabel("dt [s]  (dotted: critical_dt)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("V'/V")
    axes[0].set_ylim(0, 2)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
