"""Elements taken from a frame of a result file (``elements: {"from": FILE}``): a specimen
prepared by one run and started by others, each with its own constants and stages.

The frame's positions, velocities, rotations and angular velocities are taken bit for bit,
the radii and materials from the file (a material by the name the file's case gave it).
Contact records are not taken: the new run starts each at the overlaps of the frame, as the
bonding instant does (cem_core.preparation), so that bonds form there under the new case's
constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cem_core.case import Element, FromFile
from cem_core.errors import CaseError, ResultFileError
from cem_core.io.results import Results

__all__ = ["Specimen", "read_specimen"]


@dataclass(frozen=True)
class Specimen:
    """The elements of one frame, in the file's (its case's) numbering."""

    x: np.ndarray  # (N, 2) [cm]
    v: np.ndarray  # (N, 2) [cm/s]
    alpha: np.ndarray  # (N,) [rad]
    omega: np.ndarray  # (N,) [rad/s]
    radius: np.ndarray  # (N,) [cm]
    material: list[str]  # (N,) the material of each element, by name
    step: int
    time: float  # [s]

    def elements(self) -> list[Element]:
        """The explicit element list of the specimen."""
        return [
            Element(
                x=float(x[0]),
                y=float(x[1]),
                r=float(r),
                material=m,
                vx=float(v[0]),
                vy=float(v[1]),
                alpha=float(a),
                omega=float(w),
            )
            for x, v, a, w, r, m in zip(
                self.x, self.v, self.alpha, self.omega, self.radius, self.material, strict=True
            )
        ]


def _frame_index(src: FromFile, times: np.ndarray) -> int:
    """The frame ``src`` names: by time (nearest, within the frames) or by index."""
    n = len(times)
    if n == 0:
        raise CaseError([{"field": "elements.from", "message": f"{src.source} holds no frames"}])
    if src.time is not None:
        interval = float(np.max(np.diff(times))) if n > 1 else 0.0
        if not times[0] - 0.5 * interval <= src.time <= times[-1] + 0.5 * interval:
            raise CaseError(
                [
                    {
                        "field": "elements.time",
                        "message": f"must lie within the frames of {src.source}, "
                        f"{times[0]:.6g} to {times[-1]:.6g} s",
                    }
                ]
            )
        return int(np.argmin(np.abs(times - src.time)))
    if not -n <= src.frame < n:
        raise CaseError(
            [
                {
                    "field": "elements.frame",
                    "message": f"{src.source} has {n} frames: give -{n} to {n - 1}",
                }
            ]
        )
    return src.frame % n


def read_specimen(src: FromFile) -> Specimen:
    """The elements of the frame ``src`` names; a file that cannot give them is a CaseError
    naming ``elements.from``."""
    try:
        with Results(src.source) as res:
            k = _frame_index(src, res.frame_times())
            frame = res.frame(k)
            radius = res.radius()
            species = res.species()
            names = list(res.case().get("materials") or {"default": {}})
    except ResultFileError as exc:
        raise CaseError([{"field": "elements.from", "message": str(exc)}]) from None
    if len(species) and not 0 <= int(species.max()) < len(names):
        raise CaseError(
            [{"field": "elements.from", "message": f"{src.source}: its materials do not match"}]
        )
    n = len(radius)
    return Specimen(
        x=frame.position,
        v=frame.velocity,
        alpha=np.zeros(n) if frame.orientation is None else frame.orientation,
        omega=np.zeros(n) if frame.angular_velocity is None else frame.angular_velocity,
        radius=radius,
        material=[names[s] for s in species],
        step=frame.step,
        time=frame.time,
    )
