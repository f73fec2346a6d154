"""The columns of the run's energy books and of the step's tally, declared once.

``energy`` (:data:`ENERGY`) holds the energies at the last step's time and, summed over the
run, the booked terms and the external work (docs/ENERGY.md); ``tally`` (:data:`TALLY`)
the sums of the last step's contact rows, from which the step books its energies. Each is
a row of named columns in the style of :mod:`cem_core.contact.layout`: the ``E_*`` and
``T_*`` indices are computed from the declarations at import (module-level ints: Numba
compiles them as constants), a run records the energy columns under their names (HDF5
``observables/energy/NAME``), and a checkpoint records both rows' names and reads them back
by name (:mod:`cem_core.restart_columns`).
"""

from __future__ import annotations

from cem_core.contact.layout import Column, offsets

BOOKED = (
    Column(
        "dashpot",
        "[erg/cm]: work of the dashpot stresses q = eta D / dt of eqs. (4)-(5) where they act",
    ),
    Column("tension", "[erg/cm]: elastic energy of the points that failed in tension (eq. 7)"),
    Column(
        "slip", "[erg/cm]: work f_s D_s of capped points (eq. 6), less the shear springs' change"
    ),
    Column(
        "region",
        "[erg/cm]: elastic energy that left with points leaving a contact region, less the "
        "energy of points joining one (docs/AMBIGUITIES.md C7)",
    ),
    Column(
        "fold",
        "[erg/cm]: what the rotation anchor's folds (C16, C17) took from the normal springs, "
        "less what they gave them",
    ),
)
"""The booked energy terms, each summed over the run from its own forces and displacements
(docs/AMBIGUITIES.md C7, docs/ENERGY.md); ``dissipated`` is their sum."""

ENERGY = (
    Column("kinetic", "E_kin [erg/cm]: translational kinetic energy at time n"),
    Column("rotational", "E_rot [erg/cm]: rotational kinetic energy at time n"),
    Column("gravitational", "E_grav [erg/cm]: potential energy in the gravity field"),
    Column("elastic", "E_el [erg/cm]: the contact springs' energy, the step's tally 'elastic'"),
    Column("dissipated", "E_diss [erg/cm]: the booked terms' sum, over the run"),
    Column("external_work", "W [erg/cm]: work of walls, loads and constraints, over the run"),
    Column("time", "t [s] of the energies"),
    *BOOKED,
)
"""The energy books' row (``Simulation.energy``), in order."""

RECORDED = tuple(c for c in ENERGY if c.name != "time")
"""The energy columns a run records as HDF5 observables (the clock is the sample's own)."""

TALLY = (
    Column("elastic", "sum of R_U [erg/cm]: the springs' energy now"),
    Column("dashpot", "sum of R_DISS [erg/cm]: the dashpots' work this step"),
    Column("count", "contacts with a contact region (b > 0) [-]"),
    Column("bonded", "contacts with a bonded tensile width (|II ∩ III| > 0) [-]"),
    Column("broken_points", "contacts where points failed in tension this step [-]"),
    Column("wall_work", "the walls' work on the elements this step [erg/cm]"),
    Column("tension", "sum of R_TENSION [erg/cm]"),
    Column("slip", "sum of R_SLIP [erg/cm]"),
    Column("region", "sum of R_REGION [erg/cm]"),
    Column("fold", "the rotation anchor's folds (C16, C17): the springs' energy changed [erg/cm]"),
)
"""The step's tally (``Simulation.tally``), in order: a block of pair rows sums its first
five columns in this order (cem_core.dynamics.contacts.BlockTallies)."""

ENERGY_AT, TALLY_AT = offsets(ENERGY), offsets(TALLY)
N_ENERGY, N_TALLY = len(ENERGY), len(TALLY)

E_KIN, E_ROT, E_GRAV = ENERGY_AT["kinetic"], ENERGY_AT["rotational"], ENERGY_AT["gravitational"]
E_ELASTIC, E_DISS, E_WORK = (ENERGY_AT[n] for n in ("elastic", "dissipated", "external_work"))
E_TIME = ENERGY_AT["time"]
E_DASHPOT, E_TENSION, E_SLIP, E_REGION, E_FOLD = (ENERGY_AT[c.name] for c in BOOKED)

T_U, T_DASHPOT, T_COUNT = TALLY_AT["elastic"], TALLY_AT["dashpot"], TALLY_AT["count"]
T_BONDED, T_BROKEN, T_WORK = TALLY_AT["bonded"], TALLY_AT["broken_points"], TALLY_AT["wall_work"]
T_TENSION, T_SLIP, T_REGION, T_FOLD = (TALLY_AT[n] for n in ("tension", "slip", "region", "fold"))
