"""The tradeoff study's report: its tables, the text of its choices and its figure.

``benchmarks/tradeoff.py`` measures the points and chooses; this module only formats them
(the RESULTS.md section and ``docs/figures/tradeoff.png``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import tradeoff_cases as tc
from common import table
from tradeoff_grid import (
    EXCLUDED_CASES,
    INTEGRATIONS,
    LAWS,
    PAPER_DT,
    TOL,
    by_case,
    ok,
)


def g(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


def pct(v: float) -> str:
    if v is None or math.isnan(v):
        return "-"
    if math.isinf(v):
        return "inf"
    return f"{100 * v:.2g}" if v >= 1e-4 else f"{100 * v:.1e}"


def values_text(p: tc.Point) -> str:
    v = p.values
    if p.case.startswith("rebound"):
        out = f"V'/V {v['v_ratio']:.5g}"
        if not math.isnan(v["t_c"]):
            out += f", t_c {v['t_c'] * 1e3:.5g} ms"
        return out
    if p.case.startswith("pull-off"):
        return f"F {v['peak']:.6g} (closed {v['closed']:.6g} at δ0 {v['d0']:.4g})"
    if p.case.startswith("chain"):
        return f"v3/P {g(v['deflection'], 6)}"
    return f"P {v['peak']:.5g}, H {v['h_peak']:.4f}"


HEADER = [
    "Δt [s]",
    "× paper",
    "/ crit",
    "integration",
    "law",
    "measured",
    "errors [%]",
    "CPU [s]",
    "wall [s]",
    "contact-steps/s",
    "stable",
    "energy bal.",
    "note",
]


def row(p: tc.Point) -> list[str]:
    star = "*" if p.case in EXCLUDED_CASES else ""
    if p.raw_errors and p.stable:
        errs = ", ".join(f"{k} {pct(e)} ({pct(p.errors[k])})" for k, e in p.raw_errors.items())
    else:
        errs = ", ".join(f"{k} {pct(e)}{star}" for k, e in p.errors.items())
    rate = p.contact_steps / p.cpu_s if p.cpu_s > 0 else math.nan
    return [
        g(p.dt),
        g(p.dt / PAPER_DT),
        g(p.dt_frac),
        p.integration,
        "paper" if p.law == "paper" else "consistent",
        values_text(p),
        errs,
        g(p.cpu_s),
        g(p.wall_s),
        f"{rate:.3g}",
        "yes" if p.stable else "**no**",
        g(p.energy_rel, 2),
        p.note,
    ]


def case_tables(pts: list[tc.Point]) -> str:
    parts = []
    for case, ps in by_case(pts).items():
        ps = sorted(ps, key=lambda p: (-p.dt, p.n_sample, p.law))
        main = [p for p in ps if p.n_sample == 0 or p.dt == PAPER_DT]
        parts.append(f"#### {case}\n")
        parts.append(
            f"critical_dt = {g(ps[0].critical_dt, 4)} s. Exact integration at every "
            "Δt, every integration at the paper's Δt:\n"
        )
        parts.append(table(HEADER, [row(p) for p in main]))
        rest = [p for p in ps if p not in main]
        if rest:
            parts.append(
                f"\n<details><summary>the other {len(rest)} points (sampled "
                "integration at every Δt)</summary>\n"
            )
            parts.append(table(HEADER, [row(p) for p in rest]))
            parts.append("\n</details>")
        parts.append("")
    return "\n".join(parts)


def _plotted_error(p: tc.Point) -> float:
    """The largest raw error (before any floor is removed); unstable points at 10."""
    e = max(p.raw_errors.values()) if p.raw_errors else p.max_error
    return max(e, 1e-16) if math.isfinite(e) else 10.0


def plot(pts: list[tc.Point], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(by_case(pts))
    cols = 3
    rows_n = math.ceil(len(cases) / cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(5.2 * cols, 4.2 * rows_n), squeeze=False)
    colors = dict(zip(INTEGRATIONS, ["k", "C0", "C1", "C2", "C3", "C4"], strict=True))
    for ax, case in zip(axes.flat, cases, strict=False):
        cps = by_case(pts)[case]
        for n in INTEGRATIONS:
            for law in LAWS:
                sel = sorted(
                    (
                        p
                        for p in cps
                        if p.n_sample == n and p.law == law and not p.values.get("reference")
                    ),
                    key=lambda p: p.dt,
                )
                if not sel:
                    continue
                x = np.array([p.cpu_s for p in sel])
                y = np.array([_plotted_error(p) for p in sel])
                good = np.array([p.stable for p in sel])
                label = ("exact" if n == 0 else f"sampled {n}") + (
                    "" if law == "paper" else " (consistent)"
                )
                ls = "-" if law == "paper" else "--"
                ax.plot(x, y, ls, color=colors[n], lw=1.2, alpha=0.8, label=label)
                ax.plot(x[good], y[good], "o", color=colors[n], ms=3.5)
                ax.plot(x[~good], y[~good], "x", color="red", ms=7, mew=1.5)
                if n == 0 and law == "paper":
                    for p, xx, yy in zip(sel, x, y, strict=True):
                        ax.annotate(
                            f"{p.dt / PAPER_DT:g}",
                            (xx, yy),
                            fontsize=6.5,
                            xytext=(3, 3),
                            textcoords="offset points",
                        )
        ax.axhline(TOL, color="grey", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(case, fontsize=10)
        ax.set_xlabel("CPU time of the run [s]")
        ax.set_ylabel("largest reference error")
        ax.grid(True, which="major", alpha=0.3)
    for ax in list(axes.flat)[len(cases) :]:
        ax.axis("off")
    legend_ax = (
        axes.flat[cases.index("rebound zeta=0")] if "rebound zeta=0" in cases else axes.flat[0]
    )
    legend_ax.legend(fontsize=7, loc="best")
    fig.suptitle(
        "Largest raw reference error against CPU time. Labels: Δt / paper Δt (exact, paper law);"
        " red x: unstable (drawn at 10); dotted: 1%",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _frac(v: float | None) -> str:
    return "below the grid" if v is None else f"{v:.3g}"


def choice_text(ch: dict[str, Any], pts: list[tc.Point]) -> str:
    lines = []
    for name in ("default", "fast", "accurate"):
        c = ch[name]
        mode = c["integration"]
        per = "; ".join(f"{k} {_frac(v)}" for k, v in c["per_case"].items())
        verified = c.get("verified_safety")
        lines.append(
            f"* **{name}** (every reference error < {100 * c['tol']:g}%): largest passing "
            f"Δt/critical_dt of the grid per case: {per}; the grid brackets dt_safety in "
            f"[{_frac(c['dt_safety'])}, {g(c['upper'])}); modes passing at the lower end: "
            f"{', '.join(mode_name(n) for n in c['passing_modes']) or 'none'} → integration = "
            f"{mode_name(mode)}"
            + ("" if mode is not None else " (exact is verified instead)")
            + (
                f"; verified at dt: auto: dt_safety = {verified:g} "
                + ("passes." if c["verified"] else "**fails** (the last of four tries).")
                if verified is not None
                else "; no round factor below the bracket's top to verify."
            )
        )
    for case in sorted(EXCLUDED_CASES):
        sel = [p for p in pts if p.case == case and p.n_sample == 0 and p.errors]
        if sel:
            fine = min(sel, key=lambda p: p.dt)
            lines.append(
                f"* **{case}** is left out of the rules: its restitution error is "
                f"{pct(fine.max_error)}% even at the finest grid Δt ({g(fine.dt)} s, exact), "
                "and its only other criterion, stability, would admit V'/V = 0.8 against a "
                "plateau of 0.095 (V'/V climbs through the plateau on its way to instability "
                "near 4× the paper's Δt, docs/MODEL.md"
            )
    costs = ch["default"]["costs"]
    lines.append(
        "* CPU per contact-step on the uniaxial case (median over its Δt): "
        + ", ".join(
            f"{'exact' if n == 0 else f'sampled {n}'} {g(1e6 * c, 3)} µs"
            for n, c in costs.items()
            if math.isfinite(c)
        )
        + "."
    )
    return "\n".join(lines)


def mode_name(n: int | None) -> str:
    return "none" if n is None else ("exact" if n == 0 else f"sampled {n}")


def recommended(choice: dict[str, Any]) -> str:
    rows = []
    for name, c in choice.items():
        if c.get("verified_safety") is None:
            rows.append([name, "-", mode_name(c["integration"]), "-", "nothing to verify"])
            continue
        n = c["verified_integration"]
        rows.append(
            [
                name,
                f"{c['verified_safety']:g}",
                "exact" if n == 0 else "sampled",
                "-" if n == 0 else str(n),
                f"every reference error < {100 * c['tol']:g}%: "
                + ("verified" if c["verified"] else "**not verified**")
                + ("" if c["integration"] is not None else "; no mode passes: exact"),
            ]
        )
    return table(["preset", "dt_safety", "integration", "integration_points", "basis"], rows)


def verification_table(checks: dict[str, list[tc.Point]], choice: dict[str, Any]) -> str:
    rows = []
    for name, pts in checks.items():
        for p in pts:
            rows.append(
                [
                    name,
                    p.case,
                    *row(p)[:4],
                    *row(p)[5:7],
                    row(p)[7],
                    row(p)[10],
                    "yes"
                    if ok(p, choice[name]["tol"])
                    else ("excluded" if p.case in EXCLUDED_CASES else "**no**"),
                ]
            )
    return table(
        [
            "preset",
            "case",
            "Δt [s]",
            "× paper",
            "/ crit",
            "integration",
            "measured",
            "errors [%]",
            "CPU [s]",
            "stable",
            "passes",
        ],
        rows,
    )


def rupture_work(pts: list[tc.Point]) -> str:
    p = next(
        (q for q in pts if q.case == "pull-off d0=0.01" and q.dt == PAPER_DT and q.n_sample == 0),
        None,
    )
    if p is None:
        return "?"
    return (
        f"{p.values['work']:.3g} erg/cm at the paper's Δt for δ0 = 0.01, of which "
        f"{p.values['dissipated']:.2g} erg/cm booked as dissipated"
    )
