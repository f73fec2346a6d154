"""Stress and strain of a specimen test, from its P-H curve (docs/RESULTS.md, "Stress and
strain").

At the instant loading starts (the start of the first of the case's stages that moves the
P-H probe's wall, after ``touch`` placed it on the specimen), the run records the specimen:

    width  w   [cm]  the elements' extent across the base's normal, r included; where the
                     loading wall is a segment, only the part of it that the segment spans
    height H0  [cm]  the loading wall's gap to the base (the P-H probe's H) then

and from every P-H sample (P [dyn/cm], per unit depth; H [cm]):

    sigma = P / w            [dyn/cm^2]  nominal axial stress (per unit depth, over w)
    eps   = (H0 - H) / H0    [-]         nominal axial strain, positive in compression

UCS is the largest sigma, ``strain_at_peak`` its eps, and E50 the secant modulus
sigma_50 / eps_50 at half the peak on the branch before it (the first sample at or above
sigma_50 and the one before it, the start of loading (0, 0) included, interpolated
linearly): for a linear elastic specimen it is its modulus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cem_core.arrays import Walls

__all__ = [
    "NOT_REACHED",
    "PEAK_DROP",
    "StressStrain",
    "peak_reached",
    "specimen_figures",
    "stress_strain",
]

PEAK_DROP = 0.95
"""A P-H peak counts as reached once P has fallen to this fraction of it [-] (at any sample
after it: a load that fell and rose again towards the peak had passed it); a peak that P has
not fallen from, as at the last samples of a rising load, is "not reached"."""

NOT_REACHED = f"P has not fallen to {PEAK_DROP} of it"
"""How cem words a peak that is not reached (:func:`peak_reached`)."""


def peak_reached(after: np.ndarray, peak: float) -> bool:
    """Whether the largest load (or stress) ``peak`` is a peak: a sample of ``after`` (the
    samples from the peak on) has fallen to PEAK_DROP of it."""
    return bool(np.min(after) <= PEAK_DROP * peak)


def specimen_figures(x: np.ndarray, r: np.ndarray, walls: Walls, top: int, base: int) -> dict:
    """The specimen of elements ``x`` [cm] (N, 2), radii ``r`` [cm], loaded by wall ``top``
    against wall ``base``: ``width`` w and ``height`` H0 [cm] (module docstring)."""
    t = walls.tangent[base]
    s = x @ t
    lo, hi = float(np.min(s - r)), float(np.max(s + r))
    if math.isfinite(walls.length[top]):
        ends = [walls.a[top] @ t, (walls.a[top] + walls.length[top] * walls.tangent[top]) @ t]
        lo, hi = max(lo, float(min(ends))), min(hi, float(max(ends)))
    height = float((walls.a[top] - walls.a[base]) @ walls.normal[base])
    return {"width": max(hi - lo, 0.0), "height": height}


@dataclass(frozen=True, eq=False)
class StressStrain:
    """sigma [dyn/cm^2] against eps [-] at each P-H sample ``time`` [s], over the specimen's
    ``width`` and ``height`` H0 [cm]; ``ucs`` [dyn/cm^2] at ``strain_at_peak`` [-], ``e50``
    [dyn/cm^2] (None without a rising branch), and whether P fell past the peak (to
    PEAK_DROP of it, at any sample after it) so the peak is the specimen's strength, not the
    largest load so far."""

    time: np.ndarray
    strain: np.ndarray
    stress: np.ndarray
    width: float
    height: float
    ucs: float | None
    strain_at_peak: float | None
    e50: float | None
    peak_reached: bool | None

    def __len__(self) -> int:
        return len(self.time)

    def figures(self) -> dict[str, float | bool | None]:
        """The scalars (width, height, ucs, strain_at_peak, e50, peak_reached)."""
        names = ("width", "height", "ucs", "strain_at_peak", "e50", "peak_reached")
        return {n: getattr(self, n) for n in names}

    def to_pandas(self):  # type: ignore[no-untyped-def]
        """The curve as a DataFrame: time [s], strain [1], stress [dyn/cm^2]."""
        from cem_core.io.results import pandas

        return pandas().DataFrame({"time": self.time, "strain": self.strain, "stress": self.stress})


def _e50(strain: np.ndarray, stress: np.ndarray, k: int) -> float | None:
    """Secant modulus at half of stress[k] on samples 0..k, from (0, 0) (module docstring)."""
    half = 0.5 * float(stress[k])
    if half <= 0.0:
        return None
    eps = np.r_[0.0, strain[: k + 1]]
    sig = np.r_[0.0, stress[: k + 1]]
    m = int(np.argmax(sig >= half))  # first at or above half; m >= 1 since sig[0] = 0 < half
    frac = (half - sig[m - 1]) / (sig[m] - sig[m - 1])
    eps50 = float(eps[m - 1] + frac * (eps[m] - eps[m - 1]))
    return half / eps50 if eps50 > 0.0 else None


def stress_strain(
    time: np.ndarray, height: np.ndarray, load: np.ndarray, width: float, h0: float
) -> StressStrain:
    """The stress-strain curve of P-H samples (``time`` [s], H ``height`` [cm], P ``load``
    [dyn/cm]) over a specimen of ``width`` and height ``h0`` [cm]."""
    strain = (h0 - np.asarray(height, dtype=float)) / h0
    stress = np.asarray(load, dtype=float) / width
    ucs = eps_peak = e50 = reached = None
    if len(stress) and float(np.max(stress)) > 0.0:
        k = int(np.argmax(stress))
        ucs, eps_peak = float(stress[k]), float(strain[k])
        e50 = _e50(strain, stress, k)
        reached = peak_reached(stress[k:], stress[k])
    return StressStrain(
        time=np.asarray(time, dtype=float),
        strain=strain,
        stress=stress,
        width=float(width),
        height=float(h0),
        ucs=ucs,
        strain_at_peak=eps_peak,
        e50=e50,
        peak_reached=reached,
    )
