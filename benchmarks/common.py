"""Shared helpers of the benchmarks: settled packings, scenes on them, machine facts, RESULTS.md.

The packing (:func:`packing`) is built geometrically, not by dynamics: discs are deposited one
at a time by "drop and roll" (Visscher & Bolsterli 1972). Each disc falls vertically from
above the heap at a random x, and on its first contact rolls down around the disc it hit
(without friction) until it rests on two supports that straddle its centre, on the floor, or
against a side wall; rolling past the horizontal it falls again. Every disc therefore ends
statically supported under gravity: the packing is settled as a rigid, frictionless heap,
with about two supporting contacts per disc (a frictionless heap is isostatic at z = 4).

Contact distances are shortened by the overlap that carries the weight above (a Hertz-like
(4/3) kn sqrt(2 r*) delta^1.5 = load x depth, calibrated so that the floor carries the heap's
weight at the first step; at least ``squeeze`` (r_i + r_j)), so every supporting contact is
active from the first step and near its equilibrium overlap. Side-wall contacts start at an
overlap of ``squeeze`` r_i: a contact whose first step has a round-off overlap gets b(t-dt) ~ 0
and, through eta ~ b^-1/2 (eq. 5), a force of 1e6 dyn on a 0.1 g disc (seen while building
this). A short settle under gravity (:func:`settled_state`) then builds the contact histories.

The box has a fixed height and a width proportional to N (N = 1e3 is about square), so the
pressure profile, and hence the contact count per disc, is the same at every N: that is what
the fitted cost exponent needs.

The discs are numbered as ``cem run`` numbers every case's elements internally, along a Z-order
curve (:func:`cem_core.ordering.spatial_order`), unless ``numbering="deposited"`` asks for
the order of deposition (the throughput benchmark measures what that costs).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "RESULTS.md"

# The scene of issues 2 and 6: d uniform in 0.16-0.30 cm, rho = 2.5, Table 1 constants.
D_MIN, D_MAX = 0.16, 0.30
DENSITY = 2.5
KN, KS, ZETA, MU = 1.0e7, 0.25e7, 1.0, 0.0
COHESION = 1.0e5
GRAVITY = (0.0, -980.0)
DT = 2.5e-5  # the paper's step for the Table 1 constants (uniaxial tests)
PHI = 0.80  # packing fraction assumed to size the box
SIDE_1E3 = math.sqrt(1000 * math.pi / 4 * (D_MAX**3 - D_MIN**3) / (3 * (D_MAX - D_MIN)) / PHI)

import numba  # noqa: E402  (after cem_core.jit may have set NUMBA_CACHE_DIR)


@numba.njit(cache=True)
def _overlap(ri, rk, yk, squeeze, height, load):
    """Initial overlap [cm] of a contact with disc k at height yk: the squeeze, or the Hertz-like
    overlap (4/3) kn sqrt(2 r*) delta^1.5 = load * depth that carries the weight above."""
    rs = ri * rk / (ri + rk) if rk > 0.0 else ri
    f = load * max(height - yk, 0.0)
    d = (f / (4.0 / 3.0 * KN * math.sqrt(2.0 * rs))) ** (2.0 / 3.0)
    return max(squeeze * (ri + max(rk, 0.0)), d)


@numba.njit(cache=True)
def _deposit(r, width, squeeze, xs, height, load):
    """Drop-and-roll deposition of discs r[k] at start abscissae xs[k]; returns centres.

    Contact distances are r_i + r_k - _overlap(...), so the heap is pre-compressed by the
    overlaps that carry its weight (estimated from the depth below ``height``).
    """
    n = r.shape[0]
    x = np.zeros((n, 2))
    rmax = r.max()
    cell = 2.0 * rmax
    ncx = int(width / cell) + 1
    cap = 16
    ncy_max = 64
    grid = -np.ones((ncx, ncy_max, cap), np.int64)
    fill = np.zeros((ncx, ncy_max), np.int64)
    top = 0.0
    for i in range(n):
        ri = r[i]
        dw = squeeze * ri  # overlap with a side wall: never a contact at round-off overlap
        cx = min(max(xs[i], ri - dw), width - ri + dw)
        cy = top + 2.0 * rmax + ri
        pivot = -1
        direction = 0.0
        placed = False
        for _it in range(200):
            if pivot < 0:
                # fall vertically from (cx, cy): the highest contact below
                best = ri - _overlap(ri, -1.0, 0.0, squeeze, height, load)
                hit = -1
                c0 = max(int((cx - 2.0 * rmax) / cell), 0)
                c1 = min(int((cx + 2.0 * rmax) / cell), ncx - 1)
                ctop = min(int(cy / cell) + 1, ncy_max - 1)
                for gx in range(c0, c1 + 1):
                    for gy in range(ctop + 1):
                        for q in range(fill[gx, gy]):
                            k = grid[gx, gy, q]
                            rr = ri + r[k] - _overlap(ri, r[k], x[k, 1], squeeze, height, load)
                            dx = cx - x[k, 0]
                            if abs(dx) >= rr:
                                continue
                            yc = x[k, 1] + math.sqrt(rr * rr - dx * dx)
                            if yc <= cy + 1e-12 and yc > best:
                                best = yc
                                hit = k
                cy = best
                if hit < 0:  # on the floor
                    placed = True
                    break
                pivot = hit
                dxp = cx - x[hit, 0]
                if dxp == 0.0:
                    dxp = 1e-9 if (i % 2) == 0 else -1e-9
                direction = 1.0 if dxp > 0.0 else -1.0
            # already against a wall or on the floor (after a change of pivot): at rest
            yfloor = ri - _overlap(ri, -1.0, 0.0, squeeze, height, load)
            if cy <= yfloor + 1e-9 or (direction < 0.0 and cx <= ri - dw + 1e-9):
                placed = True
                break
            if direction > 0.0 and cx >= width - ri + dw - 1e-9:
                placed = True
                break
            # roll around pivot in ``direction`` (x increasing = angle decreasing to 0)
            px, py = x[pivot, 0], x[pivot, 1]
            A = ri + r[pivot] - _overlap(ri, r[pivot], py, squeeze, height, load)
            th0 = math.atan2(cy - py, cx - px)
            th_end = 0.0 if direction > 0.0 else math.pi
            best_th = th_end
            what = 0  # 0 horizontal reached, 1 disc, 2 floor, 3 wall
            other = -1
            # floor: py + A sin(th) = ri * f
            s = (yfloor - py) / A
            if -1.0 <= s <= 1.0:
                thf = math.asin(s)
                if direction < 0.0:
                    thf = math.pi - thf
                if _between(thf, th0, best_th, direction):
                    best_th, what = thf, 2
            # side walls: px + A cos(th) = ri or width - ri
            xw = width - ri + dw if direction > 0.0 else ri - dw
            cth = (xw - px) / A
            if -1.0 <= cth <= 1.0:
                thw = math.acos(cth)
                if _between(thw, th0, best_th, direction):
                    best_th, what = thw, 3
            gx0 = max(int((px - 4.0 * rmax) / cell), 0)
            gx1 = min(int((px + 4.0 * rmax) / cell), ncx - 1)
            gy0 = max(int((py - 4.0 * rmax) / cell), 0)
            gy1 = min(int((py + 4.0 * rmax) / cell), ncy_max - 1)
            for gx in range(gx0, gx1 + 1):
                for gy in range(gy0, gy1 + 1):
                    for q in range(fill[gx, gy]):
                        k = grid[gx, gy, q]
                        if k == pivot:
                            continue
                        B = ri + r[k] - _overlap(ri, r[k], x[k, 1], squeeze, height, load)
                        qx, qy = x[k, 0] - px, x[k, 1] - py
                        d = math.sqrt(qx * qx + qy * qy)
                        if d >= A + B or d <= abs(A - B) or d == 0.0:
                            continue
                        a = (A * A - B * B + d * d) / (2.0 * d)
                        h = math.sqrt(max(A * A - a * a, 0.0))
                        bx, by = a * qx / d, a * qy / d
                        for sg in (1.0, -1.0):
                            ex = bx - sg * h * qy / d
                            ey = by + sg * h * qx / d
                            th = math.atan2(ey, ex)
                            if th < -0.5 * math.pi:
                                th += 2.0 * math.pi
                            if _between(th, th0, best_th, direction):
                                best_th, what, other = th, 1, k
            cx = px + A * math.cos(best_th)
            cy = py + A * math.sin(best_th)
            if what == 2 or what == 3:
                placed = True
                break
            if what == 0:  # rolled off: fall again
                pivot = -1
                continue
            lo = min(px, x[other, 0])
            hi = max(px, x[other, 0])
            if lo < cx < hi:
                placed = True
                break
            pivot = other  # both supports on one side: roll on around the nearer one
        if not placed:
            pass  # (never seen) leave it where the last move put it
        x[i, 0] = cx
        x[i, 1] = cy
        gx = min(int(cx / cell), ncx - 1)
        gy = min(int(cy / cell), ncy_max - 1)
        if fill[gx, gy] < cap:
            grid[gx, gy, fill[gx, gy]] = i
            fill[gx, gy] += 1
        top = max(top, cy)
    return x


@numba.njit(cache=True)
def _between(th, th0, th_end, direction):
    """th strictly beyond th0 and not beyond th_end along the rolling direction."""
    if direction > 0.0:
        return th_end <= th < th0 - 1e-12
    return th0 + 1e-12 < th <= th_end


def box_width(n: int) -> float:
    """Width [cm] of the box for n discs: the N = 1e3 box is square, the height is fixed."""
    return SIDE_1E3 * n / 1000.0


def packing(
    n: int, seed: int = 1, squeeze: float = 1e-3, preload: bool = True, numbering: str = "spatial"
) -> tuple[np.ndarray, np.ndarray, float]:
    """(x [cm] (n,2), r [cm] (n,), box width [cm]) of a settled drop-and-roll heap.

    With ``preload`` the contacts start at the overlaps that carry the weight above them
    (a first deposition gives the heap's height; the second one is squeezed by depth), so the
    short dynamic settle moves the discs by little; else every overlap is squeeze (r_i+r_j).
    """
    rng = np.random.default_rng(seed)
    d = rng.uniform(D_MIN, D_MAX, n)
    r = 0.5 * d
    width = box_width(n)
    xs = rng.uniform(0.0, width, n)
    x = _deposit(r, width, squeeze, xs, 0.0, 0.0)
    if preload:
        height = float(np.percentile(x[:, 1] + r, 99.0))
        area = float(np.pi * (r**2).sum())
        # contact force per unit depth: the weight of a column one mean diameter wide, x 1.15
        # (calibrated so that the floor carries the heap's weight at the first step)
        load = DENSITY * -GRAVITY[1] * area / (width * height) * 2.0 * float(r.mean()) * 1.15
        x = _deposit(r, width, squeeze, xs, height, load)
    if numbering == "spatial":
        from cem_core.ordering import spatial_order

        order = spatial_order(x, r)
        x, r = x[order], r[order]
    return x, r, width


def walls_for(width: float, height: float):
    """Base and two side walls as cem_core Walls (lines)."""
    from cem_core.dynamics.system import Walls

    a = np.array([[0.0, 0.0], [0.0, 0.0], [width, 0.0]])
    normal = np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]])
    tangent = np.stack([normal[:, 1], -normal[:, 0]], axis=1)
    return Walls(
        ["base", "left", "right"],
        a,
        normal,
        tangent,
        np.full(3, np.inf),
        np.zeros((3, 2)),
        np.ones(3, np.int64),
    )


def params(cohesion: float) -> np.ndarray:
    return np.array([KN, KS, ZETA, ZETA, MU, cohesion])


def make_sim(
    x: np.ndarray,
    r: np.ndarray,
    width: float,
    *,
    cohesion: float = COHESION,
    walls: bool = True,
    gravity: bool = True,
    parallel: bool = False,
    n_sample: int = 0,
    dt: float = DT,
    book_energy: bool = True,
):
    from cem_core.dynamics.system import Simulation

    n = len(r)
    return Simulation(
        x=x,
        radius=r,
        density=np.full(n, DENSITY),
        species=np.zeros(n, np.int64),
        pp=params(cohesion).reshape(1, 1, -1),
        pw=np.tile(params(cohesion), (1, 3, 1)) if walls else np.zeros((1, 0, 6)),
        dt=dt,
        walls=walls_for(width, float(x[:, 1].max())) if walls else None,
        gravity=GRAVITY if gravity else (0.0, 0.0),
        n_sample=n_sample,
        parallel=parallel,
        book_energy=book_energy,
    )


def set_cohesion(sim: Any, c: float) -> None:
    sim.pp[..., 5] = c
    sim.pw[..., 5] = c


def active_contacts(sim: Any) -> tuple[int, int]:
    """(element-element, element-wall) rows with b > 0 after the last step."""
    from cem_core.contact.layout import R_B

    return int((sim.pairs.res[:, R_B] > 0).sum()), int((sim.wall_rows.res[:, R_B] > 0).sum())


def settled_state(
    n: int, steps: int, cohesion: float = COHESION, seed: int = 1, numbering: str = "spatial"
) -> dict:
    """The packing after ``steps`` steps under gravity with walls (c = cohesion), as arrays.

    Cached under ~/.cache/cem/bench (keyed on the arguments, this file and the kernel
    sources), so repeated benchmark runs skip the settle; the cache is an accelerator only.
    """
    import hashlib

    from cem_core.jit import CACHE_DIR

    key = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:10]
    kernels = Path(CACHE_DIR).name
    name = f"settled-{n}-{steps}-{cohesion:g}-{seed}-{numbering}-{key}-{kernels}.npz"
    cache = Path(os.environ.get("CEM_BENCH_CACHE", Path.home() / ".cache" / "cem" / "bench")) / name
    if cache.exists():
        z = np.load(cache)
        return {k: z[k] for k in z.files}
    x, r, width = packing(n, seed, numbering=numbering)
    sim = make_sim(x, r, width, cohesion=cohesion, parallel=numba.get_num_threads() > 1)
    bad = sim.advance(steps)
    if bad:
        raise RuntimeError(f"settle failed with status {bad}")
    sim.rebuild()
    state = {
        "x": sim.x,
        "v": sim.v,
        "alpha": sim.alpha,
        "omega": sim.omega,
        "r": sim.radius,
        "width": np.array(width),
        "x0": x,
        "pairs_keys": sim.pairs.keys,
        "pairs_hist": sim.pairs.hist,
        "pairs_spill": sim.pairs.spill,
        "walls_keys": sim.wall_rows.keys,
        "walls_hist": sim.wall_rows.hist,
        "walls_spill": sim.wall_rows.spill,
    }
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, **state)
    return state


def sim_from_state(state: dict, **kw: Any):
    """A Simulation at a settled state (positions, velocities and contact histories)."""
    from cem_core.dynamics.tables import ContactTable

    walls = kw.get("walls", True)
    sim = make_sim(state["x"], state["r"], float(state["width"]), **kw)
    sim.v[:] = state["v"]
    sim.alpha[:] = state["alpha"]
    sim.omega[:] = state["omega"]

    def saved(kind: str, n_b: int) -> ContactTable:
        order = np.argsort(state[f"{kind}_keys"], kind="stable")  # a table's rows: by key
        table = ContactTable.from_keys(state[f"{kind}_keys"][order], n_b)
        table.hist[:] = state[f"{kind}_hist"][order]
        table.spill[:] = state[f"{kind}_spill"][order]
        return table

    sim.pairs = saved("pairs", len(state["r"])).rebuilt(np.sort(sim.pairs.keys))
    if walls:
        sim.wall_rows = saved("walls", 3).rebuilt(np.sort(sim.wall_rows.keys))
    sim.rebuild()
    return sim


# -- machine and RESULTS.md ------------------------------------------------------------------
def machine() -> dict[str, str]:
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    except OSError:
        nproc = str(os.cpu_count())
    try:
        load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        load = "?"
    return {
        "nproc": nproc,
        "cpu": cpu,
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "load": load,
    }


def machine_line(m: dict[str, str]) -> str:
    return (
        f"Machine: {m['nproc']} CPUs ({m['cpu']}), Python {m['python']}, numba {m['numba']}, "
        f"numpy {m['numpy']}; {m['date']}; load average at start {m['load']}."
    )


def table(header: list[str], rows: list[list[Any]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "/") for c in row) + " |" for row in rows]
    return "\n".join(out)


def source_state() -> str:
    """The cem_core the numbers were measured with: the commit of this work tree and any
    uncommitted change to cem_core/, or the other tree that was imported."""
    import subprocess

    import cem_core

    root = Path(__file__).resolve().parents[1]
    where = Path(cem_core.__file__).resolve().parents[1]
    if where != root:
        label = os.environ.get("CEM_BENCH_SOURCE", "")
        return f"{where / 'cem_core'}" + (f" ({label})" if label else "") + ", not this work tree"

    def git(*a: str) -> str:
        try:
            return subprocess.run(
                ["git", *a], cwd=root, capture_output=True, text=True, timeout=30
            ).stdout.rstrip("\n")
        except (OSError, subprocess.SubprocessError):
            return ""

    head = git("rev-parse", "--short", "HEAD").strip() or "?"
    dirty = [ln[3:] for ln in git("status", "--porcelain", "--", "cem_core").splitlines()]
    return f"commit {head}" + (
        f" with uncommitted changes to {', '.join(dirty)}" if dirty else ", cem_core clean"
    )


def write_section(name: str, body: str) -> None:
    """Replace (or append) the section between <!-- name:start --> and <!-- name:end -->."""
    begin, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    text = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n"
    block = f"{begin}\n{body.rstrip()}\n{end}"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = head + block + tail
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    RESULTS.write_text(text)


def fmt(v: float, digits: int = 3) -> str:
    if v == 0 or not math.isfinite(v):
        return str(v)
    return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.{digits - 1}e}".replace("e+0", "e")
