"""Run the slope of tests/validation/test_slope.py and draw docs/figures/slope_boundary.png.

    python docs/slope_figure.py                     # run the case (c = 3e4), write the figure
    python docs/slope_figure.py --from slope.h5     # draw from a result file instead
    python docs/slope_figure.py --cohesion 1e8 -o FILE

The classification (Otsu on log displacement) and the line fit are those of the test module,
imported from its file, so the figure and the test cannot disagree. The figure: each disc's
path over the loading stage coloured by its displacement (log scale), the discs at the start
of the stage (black outline: fast), the walls at the end and the fitted boundary.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm
from matplotlib.lines import Line2D

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests" / "validation" / "test_slope.py"


def load_measure() -> ModuleType:
    spec = importlib.util.spec_from_file_location("test_slope", TESTS)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["test_slope"] = mod  # the dataclass looks its module up
    spec.loader.exec_module(mod)
    return mod


def draw(path: Path, out: Path, mod: ModuleType) -> None:
    from cem_core import plot, specimen
    from cem_core.io import Results

    b = mod.measure(path)
    with Results(path) as res:
        times = res.frame_times()
        k0 = int(np.argmin(np.abs(times - b.t0)))
        paths = res.positions(slice(k0, None))  # [T][N][2]
        case = res.case()
        walls = specimen.walls_at(res, case, b.t1)
    box = specimen.scene_box(np.concatenate([b.x0, b.x1]), np.concatenate([b.r, b.r]), walls)
    fig, ax = plot._scene_figure(box)
    plot._discs(ax, b.x0[~b.fast], b.r[~b.fast], facecolors="none", edgecolors="0.7", lw=0.4)
    plot._discs(ax, b.x0[b.fast], b.r[b.fast], facecolors="none", edgecolors="black", lw=0.6)
    # log colours: the two modes are a decade or more apart
    norm = LogNorm(vmin=mod.FLOOR, vmax=max(float(b.displacement.max()), 10 * mod.FLOOR))
    lines = LineCollection(
        np.swapaxes(paths, 0, 1),
        array=np.maximum(b.displacement, mod.FLOOR),
        cmap="plasma",
        norm=norm,
        lw=1.2,
    )
    ax.add_collection(lines)
    ax.plot(b.x1[:, 0], b.x1[:, 1], ".", color="black", ms=1.0)
    plot._draw_walls(ax, walls, box)
    # the boundary between the base and the plate's height at the start of the stage
    nx, ny = b.normal
    y = np.array([0.0, b.plate[2]])
    x = (b.offset - ny * y) / nx
    ax.plot(x, y, "--", color="tab:green", lw=2.0)
    ax.plot([b.plate[0]], [b.plate[2]], "v", color="tab:blue", ms=7)
    handles = [
        Line2D(
            [],
            [],
            ls="--",
            color="tab:green",
            lw=2.0,
            label=f"boundary: {b.dip_deg:.1f}° from horizontal, "
            f"{100 * b.separated:.1f} % of discs on their side",
        ),
        Line2D(
            [], [], ls="", marker="o", mfc="none", mec="black",
            label=f"fast: {int(b.fast.sum())} discs, moved > {b.threshold:.3g} cm (Otsu)",
        ),
        Line2D(
            [], [], ls="", marker="o", mfc="none", mec="0.7",
            label=f"slow: {int((~b.fast).sum())} discs",
        ),
        Line2D(
            [], [], ls="", marker="v", color="tab:blue",
            label=f"plate's inner edge; the line meets its height "
            f"{b.plate[0] - b.x_top:.1f} cm behind it",
        ),
    ]  # fmt: skip
    ax.legend(handles=handles, loc="upper left", fontsize="small", framealpha=0.9)
    fig.colorbar(lines, ax=ax, label="displacement over the loading stage [cm]")
    ax.set_aspect("equal")
    ax.set_ylim(box[0, 1], box[1, 1] + 0.45 * (box[1, 1] - box[0, 1]))  # room for the legend
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    c = case["contacts"]["element_element"]["cohesion"]
    ax.set_title(
        f"{case.get('name', path.stem)}, c = {c:.3g} dyn/cm²: trajectories, "
        f"t = {b.t0:.3g} .. {b.t1:.3g} s, plate travel {b.travel:.2f} cm",
        fontsize="medium",
    )
    fig.savefig(out, dpi=130)
    print(
        f"threshold {b.threshold:.4g} cm, fast {int(b.fast.sum())} of {len(b.fast)}, "
        f"dip {b.dip_deg:.2f} deg, on their side {b.separated:.4f}, line meets the top at "
        f"x = {b.x_top:.2f} cm (plate {b.plate[0]:.2f} .. {b.plate[1]:.2f} cm), "
        f"missed criteria: {mod.failures(b) or 'none'} -> {out}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="src", type=Path, help="draw from this result file")
    ap.add_argument("--cohesion", type=float, default=None, help="element-element c [dyn/cm²]")
    ap.add_argument("--no-load", action="store_true", help="leave the plate where it is")
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "docs/figures/slope_boundary.png")
    args = ap.parse_args(argv)
    mod = load_measure()
    if args.src is not None:
        draw(args.src, args.out, mod)
        return 0
    from cem_core import run

    cohesion = mod.COHESION if args.cohesion is None else args.cohesion
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        run(mod.slope_case(cohesion, not args.no_load), Path(tmp) / "slope.h5")
        print(f"run: {time.perf_counter() - started:.1f} s")
        draw(Path(tmp) / "slope.h5", args.out, mod)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
