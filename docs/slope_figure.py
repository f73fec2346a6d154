"""Run the `slope` example at c = 1e4 and draw docs/figures/slope_boundary_c1e4.png.

    python docs/slope_figure.py                     # run the example (c = 1e4), write the figure
    python docs/slope_figure.py --from slope.h5     # draw from a result file instead
    python docs/slope_figure.py --cohesion 0 -o FILE

The measurement is cem_core.boundary's (docs/MODEL.md section 6), the one the validation
test asserts on. The figure: the discs at the start of loading coloured by their mean speed
over the window (log scale), each one's path, the walls at the end, the fitted boundary
with its dip and the band of nearly as good dips.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import LogNorm
from matplotlib.lines import Line2D
from matplotlib.patches import Arc, Circle

from cem_core import boundary, example_case, plot, run
from cem_core.io import Results

ROOT = Path(__file__).resolve().parent.parent
COHESION = 1.0e4  # element-element c [dyn/cm^2] of the figure
WALL = "plate"


def draw(path: Path, out: Path) -> boundary.Boundary:
    """Measure the boundary of ``path`` and draw it to ``out``."""
    b = boundary.from_results(path, WALL)
    with Results(path) as res:
        times = res.frame_times()
        k0 = int(np.argmin(np.abs(times - b.t0)))
        paths = res.positions(slice(k0, None))  # [T][N][2]
        case = res.case()
        walls = plot._walls_at(res, case, b.t1)
        ph = res.ph()
    assert ph is not None
    box = plot._limits(np.concatenate([b.x0, b.x1]), np.concatenate([b.r, b.r]), walls)
    fig, ax = plot._scene_figure(box)
    floor = max(float(b.speed[b.speed > 0].min()), 1e-4 * float(b.speed.max()))
    norm = LogNorm(vmin=floor, vmax=float(b.speed.max()))
    discs = PatchCollection(
        [Circle((float(x), float(y)), float(r)) for (x, y), r in zip(b.x0, b.r, strict=True)],
        array=np.maximum(b.speed, floor),
        cmap="viridis",
        norm=norm,
        edgecolors=np.where(b.fast, "black", "0.75"),
        linewidths=np.where(b.fast, 0.8, 0.4),
        alpha=0.85,
    )
    ax.add_collection(discs)
    ax.add_collection(LineCollection(np.swapaxes(paths, 0, 1), colors="0.15", lw=0.5))
    plot._draw_walls(ax, walls, box)
    top = float(np.max(b.x0[:, 1] + b.r))
    y = np.array([0.0, top])
    ax.plot([b.x_at(v) for v in y], y, "--", color="tab:red", lw=2.0)
    # the dip drawn as an arc where the line meets the base, from the horizontal
    xb = b.x_at(0.0)
    ax.add_patch(
        Arc(
            (xb, 0.0),
            5.0,
            5.0,
            theta1=180.0 - b.dip_deg,
            theta2=180.0,
            color="tab:red",
            lw=2,
            zorder=5,
        )
    )
    ax.text(
        xb - 2.9, 0.45, f"{b.dip_deg:.1f}°", color="tab:red", ha="right", fontsize="large",
        fontweight="bold", bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8},
    )  # fmt: skip
    lo, hi = b.dip_range
    peak = int(np.argmax(ph.load))
    handles = [
        Line2D(
            [], [], ls="--", color="tab:red", lw=2.0,
            label=f"boundary: {b.dip_deg:.1f}° from horizontal ({lo:.1f}–{hi:.1f}°), "
            f"{100 * b.separated:.1f} % of discs on their side",
        ),
        Line2D(
            [], [], ls="", marker="o", mfc="none", mec="black",
            label=f"fast: {int(b.fast.sum())} discs, mean speed > {b.threshold:.3g} cm/s (Otsu)",
        ),
        Line2D(
            [], [], ls="", marker="o", mfc="none", mec="0.75",
            label=f"slow: {int((~b.fast).sum())} discs",
        ),
    ]  # fmt: skip
    ax.legend(handles=handles, loc="upper left", fontsize="small", framealpha=0.9)
    fig.colorbar(discs, ax=ax, label="mean speed over the window [cm/s]")
    ax.set_aspect("equal")
    ax.set_ylim(box[0, 1], box[1, 1] + 0.35 * (box[1, 1] - box[0, 1]))  # room for the legend
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    c = case["contacts"]["element_element"]["cohesion"]
    ax.set_title(
        f"{case.get('name', path.stem)}, c = {c:.3g} dyn/cm²: t = {b.t0:.3g} .. {b.t1:.3g} s; "
        f"peak P {ph.load[peak]:.3g} dyn after {ph.travel[peak]:.2f} cm",
        fontsize="medium",
    )
    fig.savefig(out, dpi=130)
    print(
        f"window {b.t0:.3f} .. {b.t1:.3f} s, threshold {b.threshold:.4g} cm/s, fast "
        f"{int(b.fast.sum())} of {len(b.fast)}, dip {b.dip_deg:.2f} deg ({lo:.2f} .. {hi:.2f}), "
        f"on their side {b.separated:.4f}, line at the top (y = {top:.2f}) x = "
        f"{b.x_at(top):.2f} cm; peak P {ph.load[peak]:.4g} dyn after {ph.travel[peak]:.3f} cm "
        f"-> {out}"
    )
    return b


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="src", type=Path, help="draw from this result file")
    ap.add_argument("--cohesion", type=float, default=COHESION, help="element-element c [dyn/cm²]")
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "docs/figures/slope_boundary_c1e4.png")
    args = ap.parse_args(argv)
    if args.src is not None:
        draw(args.src, args.out)
        return 0
    doc = example_case("slope")
    doc["contacts"]["element_element"]["cohesion"] = args.cohesion
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        summary = run(doc, Path(tmp) / "slope.h5")
        print(f"run: {summary.status}, {time.perf_counter() - started:.1f} s")
        draw(Path(tmp) / "slope.h5", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
