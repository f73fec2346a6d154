"""Figures from result files (matplotlib, imported only by ``cem plot``).

* :func:`ph_curves`: the P-H curves of one or more files on one axes (Fig. 9); the legend is
  each file's case name. P is the normal resultant on the loading wall, H its gap to the
  base (the file's P-H probe); samples before the load first rises are left out, so a
  preparation stage (deposit, settle) does not stretch the H axis.
* :func:`snapshot`: the discs of the frame nearest a time, coloured by speed, each with a
  tick from its centre showing its rotation angle, the contacts broken in tension by then
  (red, centre to centre) and the walls at that time.
* :func:`trajectories`: element-centre paths (Fig. 10) coloured by total displacement, over
  the initial discs.

Walls are drawn from the case stored in the file (shape) and each wall's recorded position
and active flag (where it was, whether it was in use); a wall switched off is drawn dashed.
Files are read through :class:`cem_core.io.results.Results`.
Figures are built with :class:`matplotlib.figure.Figure`, never pyplot, so no GUI backend or
global state is involved.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure

from cem_core.case import PEAK_DROP
from cem_core.io.results import Breaks, Results

__all__ = ["PlotInputError", "ph_curves", "snapshot", "trajectories"]

_MAX_PATH_POINTS = 2000


class PlotInputError(ValueError):
    """A file lacks what the requested figure needs (the message says what). A file that
    cannot be read at all raises :class:`~cem_core.errors.ResultFileError`."""


# -- P-H ---------------------------------------------------------------------------------
def _loading_part(height: np.ndarray, load: np.ndarray) -> slice:
    """From the sample before the load first rises (if it is not a jump in H) to the end."""
    rising = np.flatnonzero(load > 0.0)
    if not len(rising) or rising[0] == 0:
        return slice(0, len(load))
    i0 = int(rising[0])
    steps = np.abs(np.diff(height[i0:]))
    typical = float(steps.max()) if len(steps) else 0.0
    return slice(i0 - 1 if abs(height[i0 - 1] - height[i0]) <= 2.0 * typical else i0, len(load))


def _labels(paths: list[Path], names: list[str]) -> list[str]:
    """Case names, with the file stem added where two files share a name."""
    return [
        f"{n or p.stem} ({p.stem})" if names.count(n) > 1 or not n else n
        for p, n in zip(paths, names, strict=True)
    ]


def ph_curves(paths: list[Path], out: Path, labels: list[str] | None = None) -> Path:
    """Overlay the P-H curves of ``paths`` (legend: ``labels``, default each file's case
    name); write ``out`` and return it."""
    curves, names = [], []
    for path in paths:
        with Results(path) as res:
            ph = res.ph()
            if ph is None:
                raise PlotInputError(f"{path} has no P-H curve (its case has no ph probe)")
            height, load = ph.height, ph.load
            units = (ph.height_unit, ph.load_unit)
            names.append(str(res.case().get("name", "")))
        part = _loading_part(height, load)
        curves.append((height[part], load[part]))
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    for (height, load), label in zip(curves, labels or _labels(paths, names), strict=True):
        if not len(load):
            ax.plot([], [], label=f"{label}: no load")
            continue
        k = int(np.argmax(load))
        reached = load[-1] <= PEAK_DROP * load[k]
        what = (
            f"peak {load[k]:.4g} {units[1]} at {height[0] - height[k]:.3g} {units[0]} travel"
            if reached
            else "peak not reached"
        )
        (line,) = ax.plot(height[: k + 1], load[: k + 1], label=f"{label}: {what}", lw=1.5)
        ax.plot(height[k:], load[k:], color=line.get_color(), lw=1.0, ls="--")
        ax.plot(height[k], load[k], "o", color=line.get_color(), ms=5)
    ax.set_xlabel(f"H [{units[0]}] (loading proceeds to the right)")
    ax.set_ylabel(f"P [{units[1]}]")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("P–H (dashed: after the peak)")
    fig.savefig(out, dpi=120)
    return out


# -- walls -------------------------------------------------------------------------------
def _walls_at(res: Results, case: dict[str, Any], t: float) -> list[dict[str, Any]]:
    """Each wall's shape at time t: point a, direction, length (inf for a line), active.
    Where the file recorded nothing of a wall, the case's point and active flag."""
    walls = []
    for w in case.get("walls", []):
        record = res.wall(w["name"])
        a = np.asarray(w["point"], dtype=float)
        if record.position is not None and len(record.position):
            a = record.position.at(t)
        active = bool(w.get("active", True))
        if record.active is not None and len(record.active):
            active = bool(record.active.at(t))
        if w.get("end") is not None:
            d = np.subtract(w["end"], w["point"])
            length = float(np.hypot(*d))
            tangent = d / length
        else:
            n = np.asarray(w["normal"], dtype=float)
            tangent, length = np.array([n[1], -n[0]]) / np.hypot(*n), math.inf
        walls.append(
            {
                "name": w["name"],
                "a": a,
                "tangent": tangent,
                "length": length,
                "active": active,
            }
        )
    return walls


def _limits(x: np.ndarray, r: np.ndarray, walls: list[dict[str, Any]]) -> np.ndarray:
    """[[xmin, ymin], [xmax, ymax]] around the discs, segment walls and active line walls."""
    lo, hi = (x - r[:, None]).min(axis=0), (x + r[:, None]).max(axis=0)
    centre, pts = 0.5 * (lo + hi), [lo, hi]
    for w in walls:
        if math.isfinite(w["length"]):
            pts += [w["a"], w["a"] + w["length"] * w["tangent"]]
        elif w["active"]:
            pts.append(w["a"] + ((centre - w["a"]) @ w["tangent"]) * w["tangent"])
    box = np.array([np.min(pts, axis=0), np.max(pts, axis=0)])
    pad = 0.05 * max(float(np.max(box[1] - box[0])), float(r.max()))
    return box + np.array([[-pad, -pad], [pad, pad]])


def _draw_walls(ax: Any, walls: list[dict[str, Any]], box: np.ndarray) -> None:
    centre, span = box.mean(axis=0), 2.0 * float(np.hypot(*(box[1] - box[0])))
    for w in walls:
        if math.isfinite(w["length"]):
            p0, p1 = w["a"], w["a"] + w["length"] * w["tangent"]
        else:
            foot = w["a"] + ((centre - w["a"]) @ w["tangent"]) * w["tangent"]
            p0, p1 = foot - span * w["tangent"], foot + span * w["tangent"]
        style = (
            {"color": "black", "lw": 2.0}
            if w["active"]
            else {"color": "grey", "lw": 1.0, "ls": "--", "alpha": 0.6}
        )
        ax.plot([p0[0], p1[0]], [p0[1], p1[1]], **style)
    ax.set_xlim(box[0, 0], box[1, 0])
    ax.set_ylim(box[0, 1], box[1, 1])


def _scene_figure(box: np.ndarray) -> tuple[Figure, Any]:
    """A figure whose shape follows the aspect of the scene box (room for a colour bar)."""
    w, h = box[1] - box[0]
    ratio = float(w / h) if h > 0 else 1.0
    height = float(np.clip(6.0 / max(ratio, 1e-9), 2.5, 7.0))
    width = float(np.clip(height * ratio + 1.8, 4.5, 12.0))
    fig = Figure(figsize=(width, height + 0.6), layout="constrained")
    ax = fig.add_subplot()
    ax.locator_params(axis="x", nbins=max(3, int(width - 1.8)))
    return fig, ax


def _discs(ax: Any, x: np.ndarray, r: np.ndarray, **kw: Any) -> EllipseCollection:
    coll = EllipseCollection(
        2.0 * r,
        2.0 * r,
        np.zeros_like(r),
        units="xy",
        offsets=x,
        offset_transform=ax.transData,
        **kw,
    )
    ax.add_collection(coll)
    return coll


def _frame_times(res: Results) -> np.ndarray:
    times = res.frame_times()
    if not len(times):
        raise PlotInputError(f"{res.path} has no frames (output.frames was false?)")
    return times


def broken_pairs(breaks: Breaks | None, t: float) -> np.ndarray:
    """(K, 2) element pairs (i, j) with a point that failed in tension up to time t [s]."""
    if breaks is None or not len(breaks):
        return np.zeros((0, 2), np.int64)
    tension = (breaks.mode == 0) & (breaks.time <= t) & (breaks.j >= 0)
    pairs = np.stack([breaks.i[tension], breaks.j[tension]], axis=1)
    return np.unique(pairs, axis=0) if len(pairs) else np.zeros((0, 2), np.int64)


def _cracks(x: np.ndarray, r: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """A segment across each broken contact whose discs are still near (centres within
    1.25 (r_i + r_j)): at the contact plane, normal to the line of centres, as long as the
    smaller radius. Pairs that have flown apart have no place to draw it."""
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[j] - x[i]
    dist = np.hypot(*d.T)
    near = (dist > 0.0) & (dist < 1.25 * (r[i] + r[j]))
    i, j, d, dist = i[near], j[near], d[near], dist[near]
    n = d / dist[:, None]
    at = x[i] + (r[i] / (r[i] + r[j]))[:, None] * d
    half = 0.5 * np.minimum(r[i], r[j])[:, None] * np.stack([-n[:, 1], n[:, 0]], axis=1)
    return np.stack([at - half, at + half], axis=1)


# -- snapshot and trajectories -----------------------------------------------------------
def snapshot(path: Path, t: float, out: Path) -> Path:
    """Discs at the frame nearest ``t`` [s] coloured by speed [cm/s], with the walls."""
    with Results(path) as res:
        times = _frame_times(res)
        k = int(np.argmin(np.abs(times - t)))
        frame = res.frame(k)
        x, v, alpha = frame.position, frame.velocity, frame.orientation
        r = res.radius()
        case = res.case()
        walls = _walls_at(res, case, float(times[k]))
        broken = broken_pairs(res.breaks(), float(times[k]))
    box = _limits(x, r, walls)
    fig, ax = _scene_figure(box)
    speed = np.hypot(v[:, 0], v[:, 1])
    coll = _discs(ax, x, r, array=speed, cmap="viridis", edgecolors="black", linewidths=0.3)
    if alpha is not None:
        tips = x + r[:, None] * np.stack([np.cos(alpha), np.sin(alpha)], axis=1)
        ax.add_collection(LineCollection(np.stack([x, tips], axis=1), colors="white", lw=0.6))
    ax.add_collection(LineCollection(_cracks(x, r, broken), colors="red", lw=1.5))
    _draw_walls(ax, walls, box)
    fig.colorbar(coll, ax=ax, label="speed [cm/s]")
    ax.set_aspect("equal")
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    ax.set_title(
        f"{case.get('name', path.stem)}: t = {times[k]:.6g} s (frame {k})\n"
        f"{len(broken)} contacts broken in tension (red: those still near)",
        fontsize="medium",
    )
    fig.savefig(out, dpi=120)
    return out


def trajectories(path: Path, out: Path, since: float = 0.0) -> Path:
    """Element-centre paths from the frame nearest ``since`` [s] to the last, coloured by
    the total displacement [cm], over the discs at the start."""
    with Results(path) as res:
        times = _frame_times(res)
        k0 = int(np.argmin(np.abs(times - since)))
        stride = max(1, math.ceil((len(times) - k0) / _MAX_PATH_POINTS))
        idx = np.unique(np.r_[np.arange(k0, len(times), stride), len(times) - 1])
        x = res.positions(idx)  # [T'][N][2]
        r = res.radius()
        case = res.case()
        walls = _walls_at(res, case, float(times[-1]))
    disp = np.hypot(*(x[-1] - x[0]).T)
    box = _limits(np.concatenate([x[0], x[-1]]), np.concatenate([r, r]), walls)
    fig, ax = _scene_figure(box)
    _discs(ax, x[0], r, facecolors="none", edgecolors="0.75", linewidths=0.4)
    paths = LineCollection(np.swapaxes(x, 0, 1), array=disp, cmap="plasma", lw=1.0)
    ax.add_collection(paths)
    ax.plot(x[-1, :, 0], x[-1, :, 1], ".", color="black", ms=1.0)
    _draw_walls(ax, walls, box)
    fig.colorbar(paths, ax=ax, label="displacement [cm]")
    ax.set_aspect("equal")
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    ax.set_title(
        f"{case.get('name', path.stem)}: trajectories, t = {times[k0]:.4g} .. {times[-1]:.4g} s",
        fontsize="medium",
    )
    fig.savefig(out, dpi=120)
    return out
