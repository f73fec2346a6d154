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
* :func:`stress_strain_curves`: sigma against eps of one or more specimen tests, with UCS
  and the E50 secant (:mod:`cem_core.strength`).
* :func:`cracks`: the specimen at a frame with its broken contacts by mode (tension, slip)
  and the contacts still intact.
* :func:`forces`: force chains, a line per contact as wide as its normal force
  (:mod:`cem_core.chains`).
* :func:`series`: energy, wall force or velocity against time.
* :func:`movie`: the frames as a GIF (Pillow) or MP4 (ffmpeg, where installed).

A time outside the run's frames is an error (PlotInputError), never the nearest frame.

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
from matplotlib import animation
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure

from cem_core import lineage
from cem_core.chains import normal_forces
from cem_core.dynamics.neighbours import touching_pairs
from cem_core.loader import load_case
from cem_core.results import Results
from cem_core.scene import build_scene, build_walls, param_tables
from cem_core.specimen import broken_pairs, crack_segments, scene_box, wall_segment, walls_at
from cem_core.strength import peak_reached

__all__ = [
    "MOVIE_SUFFIXES",
    "SERIES",
    "PlotInputError",
    "cracks",
    "forces",
    "frame_index",
    "image_suffixes",
    "movie",
    "ph_curves",
    "series",
    "snapshot",
    "stress_strain_curves",
    "trajectories",
]

SERIES = ("energy", "wall-force", "velocity")
"""The quantities :func:`series` plots against time."""
MOVIE_SUFFIXES = {".gif": "pillow", ".mp4": "ffmpeg"}
"""A movie's file suffix and the matplotlib animation writer that encodes it."""
_MAX_MOVIE_FRAMES = 200
_DPI = 120


def image_suffixes() -> list[str]:
    """The file suffixes matplotlib can write a figure to (.png, .pdf, .svg, ...)."""
    return sorted(f".{k}" for k in Figure().canvas.get_supported_filetypes())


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
    name; a continued run's file draws the whole run's, cem_core.lineage); write ``out`` and
    return it."""
    curves, names = [], []
    for path in paths:
        ph = lineage.ph(lineage.lineage(path))
        with Results(path) as res:
            if ph is None:
                raise PlotInputError(f"{path} has no P-H curve (its case has no ph probe)")
            units = (ph.height_unit, ph.load_unit)
            names.append(str(res.case().get("name", "")))
        part = _loading_part(ph.height, ph.load)
        height = ph.height[part]
        # the recorded travel counts from where loading started, before the first sample;
        # files without it fall back to the sampled drop in H
        travel = height[:1] - height if ph.travel is None else ph.travel[part]
        curves.append((height, ph.load[part], travel))
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    for (height, load, travel), label in zip(curves, labels or _labels(paths, names), strict=True):
        if not len(load):
            ax.plot([], [], label=f"{label}: no load")
            continue
        k = int(np.argmax(load))
        reached = peak_reached(load[k:], load[k])
        what = (
            f"peak {load[k]:.4g} {units[1]} at {travel[k]:.3g} {units[0]} travel"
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
    fig.savefig(out, dpi=_DPI)
    return out


# -- walls -------------------------------------------------------------------------------
def _draw_walls(ax: Any, walls: list[dict[str, Any]], box: np.ndarray) -> None:
    for w in walls:
        p0, p1 = wall_segment(w, box)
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


def frame_index(res: Results, t: float | None) -> int:
    """The frame nearest ``t`` [s] (None: the last); PlotInputError for a time outside the
    frames by more than half their spacing."""
    times = _frame_times(res)
    if t is None:
        return len(times) - 1
    tol = 0.5 * float(np.max(np.diff(times))) if len(times) > 1 else 0.0
    if not times[0] - tol <= t <= times[-1] + tol:
        raise PlotInputError(
            f"{res.path}: t = {t:g} s is outside the run (frames at {times[0]:.6g} .. "
            f"{times[-1]:.6g} s)"
        )
    return int(np.argmin(np.abs(times - t)))


# -- snapshot and trajectories -----------------------------------------------------------
def snapshot(path: Path, t: float, out: Path) -> Path:
    """Discs at the frame nearest ``t`` [s] coloured by speed [cm/s], with the walls."""
    with Results(path) as res:
        times = _frame_times(res)
        k = frame_index(res, t)
        frame = res.frame(k)
        x, v, alpha = frame.position, frame.velocity, frame.orientation
        r = res.radius()
        case = res.case()
        walls = walls_at(res, case, float(times[k]))
        broken = broken_pairs(res.breaks(), float(times[k]))
    box = scene_box(x, r, walls)
    fig, ax = _scene_figure(box)
    speed = np.hypot(v[:, 0], v[:, 1])
    coll = _discs(ax, x, r, array=speed, cmap="viridis", edgecolors="black", linewidths=0.3)
    if alpha is not None:
        tips = x + r[:, None] * np.stack([np.cos(alpha), np.sin(alpha)], axis=1)
        ax.add_collection(LineCollection(np.stack([x, tips], axis=1), colors="white", lw=0.6))
    ax.add_collection(LineCollection(crack_segments(x, r, broken), colors="red", lw=1.5))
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
    fig.savefig(out, dpi=_DPI)
    return out


def trajectories(path: Path, out: Path, since: float = 0.0) -> Path:
    """Element-centre paths from the frame nearest ``since`` [s] to the last, coloured by
    the total displacement [cm], over the discs at the start."""
    with Results(path) as res:
        times = _frame_times(res)
        k0 = frame_index(res, since)
        stride = max(1, math.ceil((len(times) - k0) / _MAX_PATH_POINTS))
        idx = np.unique(np.r_[np.arange(k0, len(times), stride), len(times) - 1])
        x = res.positions(idx)  # [T'][N][2]
        r = res.radius()
        case = res.case()
        walls = walls_at(res, case, float(times[-1]))
    disp = np.hypot(*(x[-1] - x[0]).T)
    box = scene_box(np.concatenate([x[0], x[-1]]), np.concatenate([r, r]), walls)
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
    fig.savefig(out, dpi=_DPI)
    return out


# -- stress-strain -----------------------------------------------------------------------
def stress_strain_curves(paths: list[Path], out: Path) -> Path:
    """Overlay sigma against eps of ``paths`` (specimen tests), each with its UCS and the
    E50 secant (a continued run's file: the whole run's, cem_core.lineage); write ``out`` and
    return it."""
    curves, names = [], []
    for path in paths:
        curve = lineage.stress_strain(path)
        with Results(path) as res:
            if curve is None:
                raise PlotInputError(
                    f"{path} has no stress-strain curve (no P-H probe, or a file written "
                    "before the specimen was recorded)"
                )
            curves.append(curve)
            names.append(str(res.case().get("name", "")))
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    for curve, label in zip(curves, _labels(paths, names), strict=True):
        if curve.ucs is None:
            ax.plot(curve.strain, curve.stress, label=f"{label}: no load")
            continue
        what = f"UCS {curve.ucs:.4g} dyn/cm² at ε = {curve.strain_at_peak:.3g}"
        if not curve.peak_reached:
            what = f"{curve.ucs:.4g} dyn/cm², peak not reached"
        (line,) = ax.plot(curve.strain, curve.stress, lw=1.5, label=f"{label}: {what}")
        ax.plot(curve.strain_at_peak, curve.ucs, "o", color=line.get_color(), ms=5)
        if curve.e50 is not None:
            eps = np.array([0.0, curve.ucs / curve.e50])
            ax.plot(
                eps,
                curve.e50 * eps,
                ":",
                color=line.get_color(),
                lw=1.0,
                label=f"  E50 {curve.e50:.4g} dyn/cm²",
            )
    ax.set_xlabel("ε = ΔH / H₀ [-]")
    ax.set_ylabel("σ = P / w [dyn/cm²]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title("stress–strain (dotted: the E50 secant)")
    fig.savefig(out, dpi=_DPI)
    return out


# -- cracks and force chains -------------------------------------------------------------
def _scene_at(res: Results, k: int) -> tuple[Any, np.ndarray, np.ndarray, list, np.ndarray]:
    """(frame, x, r, walls at its time, the box) of frame ``k``."""
    frame = res.frame(k)
    r = res.radius()
    walls = walls_at(res, res.case(), frame.time)
    return frame, frame.position, r, walls, scene_box(frame.position, r, walls)


def _finish_scene(ax: Any, walls: list, box: np.ndarray, title: str) -> None:
    _draw_walls(ax, walls, box)
    ax.set_aspect("equal")
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    ax.set_title(title, fontsize="medium")


def cracks(path: Path, t: float | None, out: Path) -> Path:
    """The specimen at the frame nearest ``t`` [s] (None: the last): the contacts broken by
    then, across the contact plane, red in tension and blue in slip, and grey centre lines
    where discs touch without a point failed in tension (the bonds intact; a bond whose
    points slipped, eq. 6, still holds tension, so it is drawn in both)."""
    with Results(path) as res:
        k = frame_index(res, t)
        frame, x, r, walls, box = _scene_at(res, k)
        breaks, name = res.breaks(), res.case().get("name", path.stem)
    if breaks is None:
        raise PlotInputError(f"{path} has no break log (output.events was false?)")
    tension, slip = (broken_pairs(breaks, frame.time, m) for m in ("tension", "slip"))
    pi, pj = touching_pairs(x, r)
    broken = {tuple(p) for p in tension.tolist()}  # a slipped bond still holds tension
    intact = [(i, j) for i, j in zip(pi.tolist(), pj.tolist(), strict=True) if (i, j) not in broken]
    fig, ax = _scene_figure(box)
    _discs(ax, x, r, facecolors="0.92", edgecolors="0.55", linewidths=0.3)
    if intact:
        ii = np.asarray(intact)
        ax.add_collection(
            LineCollection(
                np.stack([x[ii[:, 0]], x[ii[:, 1]]], axis=1),
                colors="0.45",
                lw=0.6,
                label=f"bonds intact ({len(ii)})",
            )
        )
    ax.add_collection(
        LineCollection(
            crack_segments(x, r, slip), colors="tab:blue", lw=1.6, label=f"slip ({len(slip)})"
        )
    )
    ax.add_collection(
        LineCollection(
            crack_segments(x, r, tension),
            colors="tab:red",
            lw=1.6,
            label=f"tension ({len(tension)})",
        )
    )
    ax.legend(loc="upper right", fontsize="small", title="contacts")
    _finish_scene(
        ax,
        walls,
        box,
        f"{name}: cracks at t = {frame.time:.6g} s (frame {k})\n"
        f"{len(tension)} broken in tension, {len(slip)} in slip",
    )
    fig.savefig(out, dpi=_DPI)
    return out


def _recorded_forces(res: Results, step: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(segments, F_n) of the contact network sampled at ``step``, if the file holds one."""
    samples = res.network_samples()
    hit = [] if samples is None else np.flatnonzero(samples.step == step)
    if not len(hit):
        return None
    network = res.contact_network(int(hit[0]))
    return network.ends, network.normal_force


def forces(path: Path, t: float | None, out: Path) -> Path:
    """Force chains at the frame nearest ``t`` [s] (None: the last): a line per contact
    whose width and colour follow its compressive normal force: the one the run recorded
    (output.contact_network), or else the elastic one of each overlap computed from the
    positions (:func:`cem_core.chains.normal_forces`)."""
    with Results(path) as res:
        k = frame_index(res, t)
        frame, x, r, walls, box = _scene_at(res, k)
        species, case = res.species(), load_case(res.case())
        recorded = _recorded_forces(res, frame.step)
    if recorded is None:
        scene = build_scene(case)
        pp, pw = param_tables(case, scene.materials)
        now = build_walls(case)
        for w, wall in enumerate(walls):
            now.a[w], now.active[w] = wall["a"], int(wall["active"])
        segments, fn = normal_forces(x, r, species, pp, now, pw)
        how = "elastic F_n = kn ∫ u_n dx of each overlap (computed)"
    else:
        segments, fn = recorded
        how = "F_n as the run recorded it (output.contact_network)"
    fig, ax = _scene_figure(box)
    _discs(ax, x, r, facecolors="none", edgecolors="0.7", linewidths=0.3)
    push = np.maximum(fn, 0.0)  # chains carry compression; a bond in tension draws thin
    top = float(push.max()) if len(push) and push.max() > 0 else 1.0
    chains = LineCollection(
        segments, array=push, cmap="inferno_r", linewidths=0.3 + 4.0 * push / top
    )
    chains.set_clim(0.0, top)
    ax.add_collection(chains)
    fig.colorbar(chains, ax=ax, label="normal force F_n [dyn/cm]")
    _finish_scene(
        ax,
        walls,
        box,
        f"{case.name}: force chains at t = {frame.time:.6g} s (frame {k}), {len(fn)} contacts"
        f"\n{how}, width ∝ F_n",
    )
    fig.savefig(out, dpi=_DPI)
    return out


# -- quantities against time -------------------------------------------------------------
def _energy(res: Results, ax: Any) -> None:
    terms = res.energy()
    if not terms:
        raise PlotInputError(f"{res.path} has no energies (output.energy was false?)")
    for name, s in terms.items():
        ax.plot(s.time, s.value, lw=1.2, label=name, ls="--" if name == "balance_error" else "-")
    ax.set_ylabel("energy [erg/cm]")


def _wall_force(res: Results, ax: Any) -> None:
    walls = build_walls(load_case(res.case()))
    records = res.walls()
    if not records:
        raise PlotInputError(f"{res.path} has no walls")
    for name, rec in records.items():
        if rec.force is not None and name in walls.names:
            n = walls.normal[walls.names.index(name)]
            ax.plot(rec.force.time, -(rec.force.value @ n), lw=1.2, label=name)
    ax.set_ylabel("normal load on the wall, −F·n [dyn/cm]")


def _velocity(res: Results, ax: Any) -> None:
    times = _frame_times(res)
    v = res.velocities()
    if v.shape[1] == 1:
        ax.plot(times, v[:, 0, 0], label="vx")
        ax.plot(times, v[:, 0, 1], label="vy")
        ax.set_ylabel("velocity [cm/s]")
        return
    speed = np.hypot(v[..., 0], v[..., 1])
    ax.plot(times, speed.mean(axis=1), label="mean speed")
    ax.plot(times, speed.max(axis=1), label="largest speed", lw=0.8)
    ax.set_ylabel("speed [cm/s]")


def series(path: Path, what: str, out: Path) -> Path:
    """``what`` (one of SERIES) against time: every energy term, each wall's normal load
    (-F.n: the elements' resultant F against the wall's normal n, which points at them), or
    the elements' velocity (vx, vy of a single element; the mean and largest speed of
    several)."""
    if what not in SERIES:
        raise PlotInputError(f"--series {what!r}: expected one of {', '.join(SERIES)}")
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    with Results(path) as res:
        {"energy": _energy, "wall-force": _wall_force, "velocity": _velocity}[what](res, ax)
        name = res.case().get("name", path.stem)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"{name}: {what}", fontsize="medium")
    fig.savefig(out, dpi=_DPI)
    return out


# -- movie -------------------------------------------------------------------------------
def movie_writer(out: Path, fps: int) -> tuple[Any, str]:
    """The animation writer for ``out`` by its suffix (MOVIE_SUFFIXES) and its name;
    PlotInputError when the suffix is not a movie's or its encoder is not installed."""
    name = MOVIE_SUFFIXES.get(out.suffix.lower())
    if name is None:
        raise PlotInputError(
            f"--movie {out}: unknown movie format {out.suffix!r} (known: "
            f"{', '.join(MOVIE_SUFFIXES)})"
        )
    if not animation.writers.is_available(name):
        raise PlotInputError(
            f"--movie {out}: {out.suffix} needs the {name} encoder, which is not installed "
            "(install ffmpeg, or write a .gif)"
        )
    return animation.writers[name](fps=fps), name


def movie(path: Path, out: Path, fps: int = 20) -> str:
    """The frames (at most 200, evenly spaced) as discs coloured by speed with the walls,
    written to ``out`` (.gif with Pillow, .mp4 with ffmpeg); returns the encoder's name."""
    writer, name = movie_writer(out, fps)
    with Results(path) as res:
        times = _frame_times(res)
        idx = np.unique(
            np.linspace(0, len(times) - 1, min(len(times), _MAX_MOVIE_FRAMES)).astype(int)
        )
        x, v, r = res.positions(idx), res.velocities(idx), res.radius()
        walls = [walls_at(res, res.case(), float(times[k])) for k in idx]
        title = res.case().get("name", path.stem)
    box = scene_box(np.concatenate([x[0], x[-1]]), np.concatenate([r, r]), walls[0] + walls[-1])
    speed = np.hypot(v[..., 0], v[..., 1])
    fig, ax = _scene_figure(box)
    coll = _discs(ax, x[0], r, array=speed[0], cmap="viridis", edgecolors="black", linewidths=0.3)
    coll.set_clim(0.0, max(float(speed.max()), 1e-12))
    fig.colorbar(coll, ax=ax, label="speed [cm/s]")
    ax.set_aspect("equal")
    with writer.saving(fig, str(out), dpi=_DPI // 2):
        for n, k in enumerate(idx):
            for line in list(ax.lines):
                line.remove()
            coll.set_offsets(x[n])
            coll.set_array(speed[n])
            _draw_walls(ax, walls[n], box)
            ax.set_title(f"{title}: t = {times[k]:.5g} s", fontsize="medium")
            writer.grab_frame()
    return name
