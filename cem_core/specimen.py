"""The specimen at one instant as plain data: discs, walls and the contacts broken by then.

What ``cem plot`` draws (:mod:`cem_core.plot`, matplotlib) and what the job service sends to
its web page (a JSON document, :func:`specimen`) come from these functions, so both show the
same walls and the same cracks. Lengths in cm, times in s. No matplotlib here.

A wall is a dict ``{"name", "a", "tangent", "length", "active"}``: a point ``a`` [cm] on it,
its unit ``tangent``, its ``length`` [cm] (inf for a line through ``a``) and whether it is in
use.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cem_core.io.results import Breaks, Results

__all__ = [
    "broken_pairs",
    "crack_segments",
    "scene_box",
    "specimen",
    "specimen_of",
    "wall_segment",
    "walls_at",
    "walls_of",
]

_DIGITS = 7  # significant digits sent for coordinates: far below a pixel at any zoom


def walls_at(res: Results, case: dict[str, Any], t: float) -> list[dict[str, Any]]:
    """Each wall of a result file at time t [s]. Where the file recorded nothing of a wall,
    the case's point and active flag."""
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
            {"name": w["name"], "a": a, "tangent": tangent, "length": length, "active": active}
        )
    return walls


def walls_of(
    names: list[str], a: np.ndarray, tangent: np.ndarray, length: np.ndarray, active: np.ndarray
) -> list[dict[str, Any]]:
    """The walls of a running simulation (``Simulation.walls`` arrays), as :func:`walls_at`."""
    return [
        {
            "name": name,
            "a": np.array(a[k], dtype=float),
            "tangent": np.array(tangent[k], dtype=float),
            "length": float(length[k]),
            "active": bool(active[k]),
        }
        for k, name in enumerate(names)
    ]


def scene_box(x: np.ndarray, r: np.ndarray, walls: list[dict[str, Any]]) -> np.ndarray:
    """[[xmin, ymin], [xmax, ymax]] [cm] around the discs, segment walls and active line
    walls, padded by 5 %."""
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


def wall_segment(w: dict[str, Any], box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two ends [cm] to draw of wall ``w``: a segment's own, or a line's reaching past
    ``box`` on both sides."""
    if math.isfinite(w["length"]):
        return w["a"], w["a"] + w["length"] * w["tangent"]
    centre, span = box.mean(axis=0), 2.0 * float(np.hypot(*(box[1] - box[0])))
    foot = w["a"] + ((centre - w["a"]) @ w["tangent"]) * w["tangent"]
    return foot - span * w["tangent"], foot + span * w["tangent"]


def broken_pairs(breaks: Breaks | None, t: float, mode: str = "tension") -> np.ndarray:
    """(K, 2) element pairs (i, j) with a point that failed in ``mode`` up to time t [s]."""
    if breaks is None or not len(breaks):
        return np.zeros((0, 2), np.int64)
    return breaks.pairs(mode, until=t)


def crack_segments(x: np.ndarray, r: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(K', 2, 2) segments [cm], one across each broken contact whose discs are still near
    (centres within 1.25 (r_i + r_j)): at the contact plane, normal to the line of centres,
    as long as the smaller radius. Pairs that have flown apart have no place to draw it."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[j] - x[i]
    dist = np.hypot(*d.T)
    near = (dist > 0.0) & (dist < 1.25 * (r[i] + r[j]))
    i, j, d, dist = i[near], j[near], d[near], dist[near]
    n = d / dist[:, None]
    at = x[i] + (r[i] / (r[i] + r[j]))[:, None] * d
    half = 0.5 * np.minimum(r[i], r[j])[:, None] * np.stack([-n[:, 1], n[:, 0]], axis=1)
    return np.stack([at - half, at + half], axis=1)


def _rounded(values: np.ndarray) -> list[float | None]:
    """Plain floats to ``_DIGITS`` digits; None for a non-finite value (JSON has no NaN)."""
    flat = np.asarray(values, dtype=float).reshape(-1)
    return [float(f"{v:.{_DIGITS}g}") if math.isfinite(v) else None for v in flat]


def specimen(
    step: int,
    time: float,
    x: np.ndarray,
    r: np.ndarray,
    walls: list[dict[str, Any]],
    pairs: np.ndarray,
) -> dict[str, Any]:
    """The JSON document of the specimen: ``discs`` ({x, y, r} lists), ``walls`` (name,
    from, to, active), ``cracks`` (segments), ``broken`` (the count of pairs broken in
    tension, drawn or not), ``box`` ([[xmin, ymin], [xmax, ymax]]), ``step``, ``time``."""
    x, r = np.asarray(x, dtype=float), np.asarray(r, dtype=float)
    box = scene_box(x, r, walls)
    segments = [(w, *wall_segment(w, box)) for w in walls]
    return {
        "step": int(step),
        "time": float(time),
        "units": {"length": "cm", "time": "s"},
        "box": [_rounded(box[0]), _rounded(box[1])],
        "discs": {"x": _rounded(x[:, 0]), "y": _rounded(x[:, 1]), "r": _rounded(r)},
        "walls": [
            {"name": w["name"], "from": _rounded(p0), "to": _rounded(p1), "active": w["active"]}
            for w, p0, p1 in segments
        ],
        "cracks": [[_rounded(s[0]), _rounded(s[1])] for s in crack_segments(x, r, pairs)],
        "broken": len(pairs),
    }


def specimen_of(res: Results, k: int = -1) -> dict[str, Any] | None:
    """:func:`specimen` at frame ``k`` of a result file (the last by default); None when the
    run wrote no frames."""
    if not res.n_frames:
        return None
    frame = res.frame(k)
    walls = walls_at(res, res.case(), frame.time)
    pairs = broken_pairs(res.breaks(), frame.time)
    return specimen(frame.step, frame.time, frame.position, res.radius(), walls, pairs)
