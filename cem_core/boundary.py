"""The boundary between fast and slow discs under a loading plate (paper sec. 3.3, Fig. 10).

Fig. 10 draws every disc's path from the start of loading on; a boundary between "strongly
moving" and "gently moving" discs runs from the loaded part diagonally down. Measured here:

1. **Speed.** Each disc's mean speed over the window [t0, t1]: |x(t1) - x(t0)| / (t1 - t0)
   [cm/s]. t0 is the start of loading (the frame before the first P-H sample), t1 the last
   frame unless given.
2. **Fast and slow.** Otsu's threshold on log10 of the speed, floored at ``FLOOR`` x the
   loading wall's speed: the speeds span decades, and in one dimension Otsu's split is the
   exact optimum of 2-means (no seed, no start).
3. **The line.** The straight line x . normal = offset that puts the most discs (centres at
   t0) on their side, by an exhaustive scan of orientations (``STEP_DEG``) and offsets; ties
   go to the widest empty gap. It fits the interface without a neighbour rule, and islands
   of the other kind count once each instead of pulling a least-squares line.
4. **Goodness.** ``separated``, the fraction of discs on their side, and ``dip_range``, the
   dips of every orientation whose best line misplaces at most ``TOLERANCE`` of the discs
   more than the best one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cem_core.io import Results

FLOOR = 1.0e-3
"""Speeds below this fraction of the loading wall's speed count as at rest [-]."""

STEP_DEG = 0.25
"""Orientation step of the line scan [degree]."""

TOLERANCE = 0.01
"""Extra misplaced discs, as a fraction of all, of the orientations in ``dip_range`` [-]."""


@dataclass(frozen=True)
class Boundary:
    """The fast/slow split of a loading window and its best separating line
    x . normal = offset (``normal`` a unit vector toward the fast side)."""

    t0: float  # [s] start of the window (of loading)
    t1: float  # [s] end of the window
    x0: np.ndarray  # (N, 2) centres at t0 [cm]
    x1: np.ndarray  # (N, 2) centres at t1 [cm]
    r: np.ndarray  # (N,) radii [cm]
    speed: np.ndarray  # (N,) mean speed over the window [cm/s]
    threshold: float  # [cm/s] Otsu's split
    fast: np.ndarray  # (N,) bool
    normal: np.ndarray  # (2,) [-]
    offset: float  # [cm]
    separated: float  # fraction of discs on their side [-]
    dip_range: tuple[float, float]  # [degree], see TOLERANCE

    @property
    def dip_deg(self) -> float:
        """Angle of the line from the horizontal, 0 .. 90 degrees."""
        return math.degrees(math.atan2(abs(self.normal[0]), abs(self.normal[1])))

    def x_at(self, y: float) -> float:
        """x [cm] of the line at height y [cm] (nan for a horizontal line)."""
        nx, ny = self.normal
        return (self.offset - ny * y) / nx if abs(nx) > 1e-12 else math.nan


def otsu(values: np.ndarray) -> float:
    """Otsu's threshold of 1-D values: the split maximising the between-class variance."""
    z = np.sort(values)
    k = np.arange(1, len(z))
    csum = np.cumsum(z)
    mean_lo = csum[:-1] / k
    mean_hi = (csum[-1] - csum[:-1]) / (len(z) - k)
    w = k / len(z)
    best = int(np.argmax(w * (1.0 - w) * (mean_hi - mean_lo) ** 2))
    return float(0.5 * (z[best] + z[best + 1]))


def _scan(x: np.ndarray, fast: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For every orientation of the scan: (normals (A, 2), fewest misplaced discs (A,),
    offset of the line that has them, in the widest gap (A,), its rank (A,): the best
    orientation has the fewest errors and then the widest gap)."""
    angles = np.radians(np.arange(0.0, 360.0, STEP_DEG))
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    proj = x @ normals.T  # (N, A)
    order = np.argsort(proj, axis=0)
    s = np.take_along_axis(proj, order, axis=0)
    lab = fast[order]
    # a cut before sorted index k (0..N): fast discs below it and slow ones above are wrong
    fast_below = np.vstack([np.zeros((1, lab.shape[1]), int), np.cumsum(lab, axis=0)])
    slow_above = np.vstack([np.cumsum((~lab)[::-1], axis=0)[::-1], np.zeros((1, lab.shape[1]))])
    errors = fast_below + slow_above  # (N + 1, A)
    pad = np.ones((1, lab.shape[1]))
    lo = np.vstack([s[:1] - pad, s])  # projection just below cut k
    hi = np.vstack([s, s[-1:] + pad])  # just above
    key = errors * 1e6 - np.minimum(hi - lo, 1e5)  # fewest errors, then the widest gap
    k = np.argmin(key, axis=0)
    a = np.arange(len(angles))
    return normals, errors[k, a], 0.5 * (lo[k, a] + hi[k, a]), key[k, a]


def measure(
    x0: np.ndarray,
    x1: np.ndarray,
    r: np.ndarray,
    t0: float,
    t1: float,
    wall_speed: float,
) -> Boundary:
    """The boundary of a window: centres x0 at t0 and x1 at t1 [cm, s], radii r [cm], the
    loading wall's speed [cm/s] (sets the floor of speeds at rest)."""
    if not t1 > t0:
        raise ValueError(f"the window must have t1 > t0 (got {t0} .. {t1} s)")
    if not wall_speed > 0.0:
        raise ValueError(f"wall_speed must be > 0 (got {wall_speed} cm/s)")
    speed = np.hypot(*(x1 - x0).T) / (t1 - t0)
    z = np.log10(np.maximum(speed, FLOOR * abs(wall_speed)))
    threshold = otsu(z)
    fast = z > threshold
    normals, errors, offsets, rank = _scan(x0, fast)
    a = int(np.argmin(rank))
    near = errors <= errors[a] + TOLERANCE * len(fast)
    # the dips of the orientations near the best, on the best one's side of the quadrant
    same = near & (np.sign(normals[:, 0]) == np.sign(normals[a, 0]))
    same &= np.sign(normals[:, 1]) == np.sign(normals[a, 1])
    dips = np.degrees(np.arctan2(np.abs(normals[same, 0]), np.abs(normals[same, 1])))
    return Boundary(
        t0=t0,
        t1=t1,
        x0=x0,
        x1=x1,
        r=r,
        speed=speed,
        threshold=float(10.0**threshold),
        fast=fast,
        normal=normals[a],
        offset=float(offsets[a]),
        separated=1.0 - float(errors[a]) / len(fast),
        dip_range=(float(dips.min()), float(dips.max())),
    )


def from_results(path: Path, wall: str, t1: float | None = None) -> Boundary:
    """The boundary of a result file from the start of loading (the frame before its first
    P-H sample) to t1 [s] (the last frame if None), under the named loading wall."""
    with Results(path) as res:
        ph = res.ph()
        if ph is None or len(ph.time) < 2:
            raise ValueError(f"{path} has no P-H record: the loading start is not known")
        times = res.frame_times()
        before = np.flatnonzero(times < ph.time[0] - 1e-12)
        if len(before) == 0:
            raise ValueError(f"{path} has no frame before loading starts")
        k0 = int(before[-1])
        k1 = len(times) - 1 if t1 is None else int(np.argmin(np.abs(times - t1)))
        track = res.wall(wall).position
        x0, x1 = res.frame(k0).position, res.frame(k1).position
        r = res.radius()
    if track is None:
        raise ValueError(f"{path} has no track of the wall {wall!r}")
    during = (track.time >= ph.time[0]) & (track.time <= times[k1] + 1e-12)
    tw, yw = track.time[during], track.value[during]
    speed = float(np.hypot(*(yw[-1] - yw[0])) / (tw[-1] - tw[0])) if len(tw) > 1 else 0.0
    if not speed > 0.0:
        raise ValueError(f"the wall {wall!r} of {path} does not move while it loads")
    return measure(x0, x1, r, float(times[k0]), float(times[k1]), speed)
