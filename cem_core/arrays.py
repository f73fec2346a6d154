"""The arrays of a scene's boundary parts, as the engine reads them: walls, external loads
and the constraint bits. Plain data, no kernels: the model (:mod:`cem_core.scene`) builds
them and the engine (:mod:`cem_core.dynamics`) steps them, so neither imports the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FIX_ROT", "FIX_X", "FIX_Y", "PRESCRIBED", "Loads", "Walls"]

FIX_X, FIX_Y, FIX_ROT, PRESCRIBED = 1, 2, 4, 8
"""Constraint bits per element (``cons_mask``): fix x, fix y, fix the rotation, and prescribe
the velocity ``cons_vel`` = (vx [cm/s], vy [cm/s], omega [rad/s]) on the fixed components
instead of zero (docs/MODEL.md)."""


@dataclass
class Walls:
    """Straight walls: segment a + s t, 0 <= s <= length, normal N_w toward the elements."""

    names: list[str]
    a: np.ndarray  # (W,2) [cm]
    normal: np.ndarray  # (W,2) unit
    tangent: np.ndarray  # (W,2) unit
    length: np.ndarray  # (W,) [cm], inf for an infinite line
    velocity: np.ndarray  # (W,2) [cm/s]
    active: np.ndarray  # (W,) int64, 0 = removed
    force: np.ndarray = field(init=False)  # (W,2) [dyn] resultant of the elements on the wall
    load: np.ndarray = field(init=False)  # (W,) [dyn] normal resultant P on the wall

    def __post_init__(self) -> None:
        self.force = np.zeros((len(self.names), 2))
        self.load = np.zeros(len(self.names))

    @classmethod
    def none(cls) -> Walls:
        z2 = np.zeros((0, 2))
        return cls([], z2, z2.copy(), z2.copy(), np.zeros(0), z2.copy(), np.zeros(0, np.int64))

    def __len__(self) -> int:
        return len(self.names)


@dataclass
class Loads:
    """External loads: force (fx, fy [dyn], torque [dyn cm]) on ``element``, from t0 [s],
    ramped linearly over ``ramp`` [s] (0 = applied suddenly)."""

    element: np.ndarray
    force: np.ndarray
    t0: np.ndarray
    ramp: np.ndarray

    @classmethod
    def none(cls) -> Loads:
        return cls(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
