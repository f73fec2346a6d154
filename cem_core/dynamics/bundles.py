"""The named bundles of arrays that the step kernel takes
(:func:`cem_core.dynamics.integrate.advance`) and hands on to the row kernels
(:mod:`cem_core.dynamics.contacts`, :func:`cem_core.dynamics.lanes.gather_lanes`).

Each bundle's fields are declared here once, in the order the kernel reads them, with their
units; Numba compiles a NamedTuple of arrays like a tuple, so naming them costs nothing at run
time. :meth:`cem_core.dynamics.system.Simulation.step_arguments` fills them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "Bodies",
    "Constraints",
    "EventLog",
    "Kinematics",
    "LoadArrays",
    "PairRows",
    "RowForces",
    "Scratch",
    "StepConstants",
    "WallRows",
    "WallState",
]


class Kinematics(NamedTuple):
    """What the step moves, and where it was at the last neighbour rebuild."""

    x: np.ndarray  # (N, 2) centre positions [cm]
    v: np.ndarray  # (N, 2) velocities [cm/s], at the half step
    alpha: np.ndarray  # (N,) orientations [rad]
    omega: np.ndarray  # (N,) angular velocities [rad/s], at the half step
    clock: np.ndarray  # (2,) (t [s], step)
    x_ref: np.ndarray  # (N, 2) positions at the last rebuild [cm]
    wall_ref: np.ndarray  # (W, 2) wall anchor points at the last rebuild [cm]


class Bodies(NamedTuple):
    """What the step does not change about the elements."""

    r: np.ndarray  # (N,) radii [cm]
    m: np.ndarray  # (N,) masses [g] (unit depth)
    inertia: np.ndarray  # (N,) moments of inertia [g cm^2]
    species: np.ndarray  # (N,) material index (int64)


class WallState(NamedTuple):
    """Straight walls (:class:`cem_core.arrays.Walls`) and what the elements do to them."""

    a: np.ndarray  # (W, 2) anchor points [cm]
    normal: np.ndarray  # (W, 2) unit normals, toward the elements
    tangent: np.ndarray  # (W, 2) unit tangents
    length: np.ndarray  # (W,) segment lengths [cm], inf for a line
    velocity: np.ndarray  # (W, 2) [cm/s]
    active: np.ndarray  # (W,) int64, 0 = removed
    force: np.ndarray  # (W, 2) resultant of the elements on the wall [dyn]
    load: np.ndarray  # (W,) its normal part P [dyn]


class PairRows(NamedTuple):
    """The element-element contact table, its parameters and how the tasks share it."""

    pi: np.ndarray  # (P,) element i of each row (i < j)
    pj: np.ndarray  # (P,) element j
    hist: np.ndarray  # (P, N_HIST) the contact records (cem_core.contact.layout H_*)
    spill: np.ndarray  # (P, N_SPILL) region intervals beyond the first (S_*)
    res: np.ndarray  # (P, N_RES) the law's results of the step (R_*)
    fc: np.ndarray  # (P, 4) force and torques of each row (layout.C_*)
    pp: np.ndarray  # (S, S, N_PARAMS) parameters per pair class (P_*)
    start: np.ndarray  # (N + 1,) each element's rows in ``entries`` (threads only)
    entries: np.ndarray  # the rows per element (ContactTable.by_element)
    blk_start: np.ndarray  # (B + 1,) the blocks of rows (ContactTable.blocks)
    blk_bounds: np.ndarray  # (T + 1,) each task's blocks (domains.domain_tasks)
    el_bounds: np.ndarray  # (T + 1,) each task's elements


class WallRows(NamedTuple):
    """The element-wall contact table and its parameters."""

    ei: np.ndarray  # (Q,) element of each row
    wi: np.ndarray  # (Q,) wall of each row
    hist: np.ndarray  # (Q, N_HIST)
    spill: np.ndarray  # (Q, N_SPILL)
    res: np.ndarray  # (Q, N_RES)
    fc: np.ndarray  # (Q, 4)
    pw: np.ndarray  # (S, W, N_PARAMS) parameters per element class and wall


class StepConstants(NamedTuple):
    """The step's scalars and choices."""

    g: np.ndarray  # (2,) gravity [cm/s^2]
    dt: float  # time step [s]
    n_sample: int  # 0: exact integration; N > 0: N sampled cells
    variant: int  # the law (layout.VARIANT_PAPER or VARIANT_CONSISTENT)
    use_c0: bool  # Type 3: region III intersected with the frozen C0
    theta_max: float  # rotation guard [rad]
    anchor: float  # the rotation anchor's bound [rad] (inf: off)
    roll: float  # the rotation anchor's roll bound [rad] (inf: off)
    refit: bool  # refit a row's damping when its region outgrew it (row_law.regrown)
    skin: float  # neighbour-list skin [cm]


class LoadArrays(NamedTuple):
    """External loads (:class:`cem_core.arrays.Loads`)."""

    element: np.ndarray  # (L,) element of each load
    force: np.ndarray  # (L, 3) fx, fy [dyn], torque [dyn cm]
    t0: np.ndarray  # (L,) start [s]
    ramp: np.ndarray  # (L,) ramp time [s] (0: applied at once)


class Constraints(NamedTuple):
    """Fixed and prescribed components (cem_core.arrays.FIX_X and the other bits)."""

    mask: np.ndarray  # (N,) int64 constraint bits
    velocity: np.ndarray  # (N, 3) prescribed vx, vy [cm/s], omega [rad/s]


class EventLog(NamedTuple):
    """Breaks and slip onsets, written by the step and drained by the host."""

    events: np.ndarray  # (E, N_EV) event rows (scatter.N_EV columns)
    count: np.ndarray  # (1,) rows written


class RowForces(NamedTuple):
    """Where the pair rows put their forces (:func:`cem_core.dynamics.contacts.pair_block`)."""

    F: np.ndarray  # (N, 2) forces on the elements [dyn], zeroed by the caller
    T: np.ndarray  # (N,) torques [dyn cm], zeroed by the caller
    add: bool  # each row adds its force and torques onto F, T in row order (serial only)


class Scratch(NamedTuple):
    """Scratch and running sums of the step."""

    F: np.ndarray  # (N, 2) forces on the elements [dyn]
    T: np.ndarray  # (N,) torques [dyn cm]
    tally: np.ndarray  # (N_TALLY,) the step's sums (books.T_*)
    energy: np.ndarray  # (N_ENERGY,) energies, booked terms accumulated over the run
    work: np.ndarray  # (B, row_law.ROW_WORK) a scratch row per task / wall block
    e_el: np.ndarray  # (N, 4) each element's energies of the step
