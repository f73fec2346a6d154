"""The figure of ``cem converge --plot`` (matplotlib, imported only when a plot is asked for):
each rung's relative error against its CPU cost, log-log, one line per quantity and ladder,
dashed with the band added (what the tolerance is held against), and the tolerance across."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from cem_core.ladder import relative_scale

__all__ = ["converge_figure"]


def converge_figure(report: dict[str, Any], out: Path) -> Path:
    """Error against cost of every converged quantity of ``report`` (run_converge's)."""
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    drawn = 0
    for name, verdict in report["quantities"].items():
        if not verdict["converged"]:
            continue
        scale = relative_scale(verdict["estimate"], [verdict["estimate"]])
        band = verdict["band"] / scale
        for lad in report["ladders"]:
            pts = [
                (row["cpu_s"], err / scale)
                for row, err in zip(lad["rows"], lad["errors"][name], strict=True)
                if err is not None and err > 0.0 and row["cpu_s"] > 0.0
            ]
            if not pts:
                continue
            cost, err = zip(*pts, strict=True)
            (line,) = ax.loglog(cost, err, "o-", label=f"{name} ({lad['integration']})")
            upper = [e + band for e in err]
            ax.loglog(cost, upper, "--", color=line.get_color(), lw=1.0, label="  + its band")
            drawn += 1
    ax.axhline(report["tol"], color="k", ls="--", lw=1.0, label=f"tol {100 * report['tol']:g} %")
    ax.set_xlabel("CPU time of the rung [s]")
    ax.set_ylabel("|value - Richardson estimate| / |estimate|")
    ax.grid(alpha=0.3, which="both")
    title = f"{report['case']}: error against cost"
    ax.set_title(title if drawn else f"{title} (no quantity converged)")
    ax.legend()
    fig.savefig(out, dpi=120)
    return out
