"""Where a cem result file keeps each thing: every path of the layout, declared once.

The writer (:mod:`cem_core.io.h5md`), the recorder's observable names and the reader
(:mod:`cem_core.io.results`) take their paths from here, so that a name is spelled in one
place. The layout is a published format (the job service, the client and users' scripts
rely on it): renaming anything here changes the format. The H5MD metadata under ``/h5md``
and the particle box are fixed by H5MD 1.1 itself and stay with the writer and its checker.

Paths are relative to the file's root, as h5py takes them; a time element (H5MD) is a group
holding ``value``, ``step`` and ``time``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BREAKS",
    "BREAK_COLUMNS",
    "BREAK_MODES",
    "CASE",
    "CHECKPOINT",
    "COLUMN_NAMES",
    "CONTACTS",
    "CONTACT_TALLIES",
    "ELEMENTS",
    "ENERGY",
    "EVENTS",
    "FIXED",
    "FRAME",
    "MESSAGE",
    "MODE_NAMES",
    "NETWORK",
    "NETWORK_COLUMNS",
    "NETWORK_ROWS",
    "NETWORK_STATES",
    "OBSERVABLES",
    "PARTICLES",
    "PH",
    "PH_HEIGHT",
    "PH_LOAD",
    "PH_TRAVEL",
    "PREPARATION",
    "PROVENANCE",
    "SCHEMA_VERSION",
    "SPECIMEN",
    "STATE_NAMES",
    "STATUS",
    "STEP",
    "TIME",
    "UNIT",
    "VALUE",
    "WALL_ACTIVE",
    "WALL_FORCE",
    "WALL_POSITION",
    "WARNINGS",
    "element",
    "observable",
    "wall",
]

# -- attributes ----------------------------------------------------------------------------
STATUS = "status"  # root: "running" | "complete" | "failed" | "cancelled"
MESSAGE = "message"  # root: why the run ended as it did
WARNINGS = "warnings"  # root, only when the results need a caveat (e.g. allow_unstable)
UNIT = "unit"  # on a dataset: its unit string
SCHEMA_VERSION = "schema_version"  # on CASE
MODE_NAMES = "mode_names"  # on BREAKS: the name of each break mode, by code
STATE_NAMES = "state_names"  # on NETWORK: the name of each contact state, by code
COLUMN_NAMES = "column_names"  # on a laid-out CHECKPOINT dataset: its data columns' names

# -- members of a time element (H5MD 1.1) ------------------------------------------------
VALUE, STEP, TIME = "value", "step", "time"

# -- particles ---------------------------------------------------------------------------
PARTICLES = "particles"
ELEMENTS = f"{PARTICLES}/elements"
FIXED = ("radius", "mass", "id", "species")
"""Per-element datasets [N] under ELEMENTS (cm, g, int64, int32)."""
FRAME = ("position", "velocity", "orientation", "angular_velocity")
"""Time elements under ELEMENTS, sampled together: [T][N][2] (cm, cm s-1), [T][N] (rad,
rad s-1)."""


def element(name: str) -> str:
    """A fixed dataset or a frame time element of the elements (one of FIXED or FRAME)."""
    return f"{ELEMENTS}/{name}"


# -- observables -------------------------------------------------------------------------
OBSERVABLES = "observables"
PH = "ph"
"""The P-H probe: the loading wall's gap to the base and its normal load, and how far it
has moved since loading started."""
PH_HEIGHT, PH_LOAD, PH_TRAVEL = "height", "load", "travel"
ENERGY = "energy"
"""Every energy the run accounts for [erg/cm], one member each (the recorder names them)."""
CONTACTS = "contacts"
CONTACT_TALLIES = {
    "count": "contacts in touch",
    "bonded": "contacts holding tension",
    "broken_points": "contacts where points failed in tension in the step",
    "failed": "element pairs that have failed in tension so far, each counted once, at its "
    "first failure (the case's stages after the preparation)",
}
"""The contact tallies under CONTACTS, a time element [T] int64 each: name and meaning."""
WALL_POSITION, WALL_FORCE, WALL_ACTIVE = "position", "force", "active"


def wall(name: str) -> str:
    """The observable group of wall ``name`` (its position, force and active flag)."""
    return f"walls/{name}"


def observable(group: str, name: str) -> str:
    """The time element of observable ``name`` in ``group`` (e.g. PH, ``wall("top")``)."""
    return f"{OBSERVABLES}/{group}/{name}"


# -- events ------------------------------------------------------------------------------
EVENTS = "events"
BREAKS = f"{EVENTS}/breaks"
BREAK_COLUMNS: dict[str, tuple[type, str | None]] = {
    "step": (np.int64, None),
    "time": (np.float64, "s"),
    "i": (np.int64, None),
    "j": (np.int64, None),
    "x": (np.float64, "cm"),
    "y": (np.float64, "cm"),
    "mode": (np.int8, None),
    "width": (np.float64, "cm"),
}
"""The break table's columns under BREAKS (equal-length 1-D datasets): dtype and unit."""
BREAK_MODES = ("tension", "slip")
"""The break modes by code (MODE_NAMES stores them): 0 tension, eq. 7; 1 slip, eq. 6."""

# -- contact network (output.contact_network) ---------------------------------------------
NETWORK = "contact_network"
NETWORK_ROWS = "rows"
"""Time element under NETWORK: value [T][2] int64, (first row, count) of the sample's
contacts in the table below."""
NETWORK_COLUMNS: dict[str, tuple[type, tuple[int, ...], str | None]] = {
    "i": (np.int64, (), None),
    "j": (np.int64, (), None),
    "ends": (np.float64, (2, 2), "cm"),
    "normal_force": (np.float64, (), "dyn/cm"),
    "shear_force": (np.float64, (), "dyn/cm"),
    "moment": (np.float64, (), "dyn cm/cm"),
    "force": (np.float64, (2,), "dyn/cm"),
    "width": (np.float64, (), "cm"),
    "bonded_width": (np.float64, (), "cm"),
    "state": (np.int8, (), None),
}
"""The contact table's columns under NETWORK (datasets of equal first axis, every sample's rows one
after the other): dtype, row shape and unit (forces and moments per unit depth). i and j are
elements in the case's numbering, j = -1 - w for wall w, in the order the contact law takes them
(e_n points from i to j; the force on i is -F_n e_n + F_s e_t, eq. 10). ends: the centre of i,
and the centre of j or i's foot on the wall. normal_force F_n (compression > 0), shear_force
F_s, moment M = int f_n x dx (eq. 10's integrals), force: the force on i as the step applied it
(x, y; eq. 10's -F_n e_n + F_s e_t under the paper's law; the energy-consistent variant adds its
rotation terms), width b = |contact region|, bonded_width |II ∩ III| (tension held)."""
NETWORK_STATES = ("compressive", "bonded", "slipping", "broken")
"""The contact states by code (STATE_NAMES stores them): 0 in compression only; 1 holding
tension (bonded_width > 0); 2 points capped by Mohr-Coulomb in the step (eq. 6); 3 points
failed in tension in the step (eq. 7). The later code wins when several hold."""

# -- parameters --------------------------------------------------------------------------
CASE = "parameters/case"  # the case document, JSON, verbatim
PROVENANCE = "parameters/provenance"  # scalar attributes: versions, dt, seed, wall time...
PREPARATION = "parameters/preparation"  # attributes: the packing at the bonding instant
SPECIMEN = "parameters/specimen"  # attributes: width, height, step, time when loading started

# -- restart state -----------------------------------------------------------------------
CHECKPOINT = "checkpoint"
"""The state a run stopped in (cem_core.restart): datasets in the simulation's element
numbering, and attributes for the loop's clocks. Only files that can be continued have it."""
