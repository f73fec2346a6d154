"""Column layout of the packed arrays that the contact kernels share, declared once.

Kernels are stateless: everything a contact remembers between steps lives in one row of a
``hist`` array (and, for a contact region of more than one interval or a Type 3 region C0,
one row of a ``spill`` array), everything a step produces for it lives in one row of a
``res`` array, and its constants in the parameter row of its pair class (``pp``, ``pw``).

Each piece of the law that needs columns declares them in :data:`TERMS` (a :class:`Term`:
its parameters, history and spill columns, in order), as LAMMPS's granular sub-models
declare ``num_coeffs`` and ``size_history``; a row is the terms' columns one after the
other, and the ``P_*``, ``H_*``, ``S_*`` indices and the row widths are computed from them
here, at import (module-level ints: Numba compiles them as constants). A parameter column
is named as the field of :class:`cem_core.case.ContactConstants` it holds, and
:func:`pack_params` packs a class's row from those fields by name. The result row
(:data:`RESULTS`) and the force row (:data:`FORCES`) are written by the law as a whole, not
by a term, and are declared as one list each.

The rows are as short as the step's work allows, because at N = 1e5 a step streams every row
through the cache: ``hist`` (16 floats) holds all that a step reads and writes for a contact
whose region is one interval, ``res`` (24) what it writes; ``spill`` is read only for the
rarer regions. The streamed rows are padded to whole cache lines (:func:`row_width`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import NamedTuple

import numpy as np

MAX_INTERVALS = 8
"""The most intervals a contact region (or C0) holds; more sets status.HISTORY_OVERFLOW."""

CACHE_LINE = 8
"""Floats in a cache line (64 bytes): the streamed rows are whole lines."""


class Column(NamedTuple):
    """One named column, or ``width`` adjacent ones, of a row; ``meaning`` with its unit."""

    name: str
    meaning: str
    width: int = 1


class Term(NamedTuple):
    """A piece of the contact law and the columns it adds to each row (in this order)."""

    name: str
    params: tuple[Column, ...] = ()
    history: tuple[Column, ...] = ()
    spill: tuple[Column, ...] = ()


TERMS = (
    Term(
        "normal spring (eq. 4)",
        params=(Column("kn", "k_n [dyn/cm^3]: normal spring constant per unit area"),),
        history=(
            Column("A0P", "A0 of u_n(t - dt, x) = A0 + A1 x + A2 x^2 [cm]"),
            Column("A1P", "A1 [-]"),
            Column("A2P", "A2 [1/cm]"),
        ),
    ),
    Term(
        "shear spring (eq. 4)",
        params=(Column("ks", "k_s [dyn/cm^3]: shear spring constant per unit area"),),
        history=(
            Column("B0P", "B0 of u_s(t - dt, x) = B0 + B1 x [cm]"),
            Column("B1P", "B1 [-]"),
        ),
    ),
    Term(
        "dashpots (eq. 5)",
        params=(
            Column("zeta_n", "zeta_n [-]: normal damping level"),
            Column("zeta_s", "zeta_s [-]: shear damping level"),
        ),
        history=(Column("BPREV", "b(t - dt) [cm]: the measure of the last step's region"),),
    ),
    Term(
        "rotation anchor (C16, C17)",
        history=(
            Column("ALPHA_I0", "alpha_i at contact start [rad]"),
            Column("ALPHA_J0", "alpha_j at contact start [rad]"),
            Column("N0X", "the anchor: the unit n-axis at contact start, or when last re-anchored"),
            Column("N0Y", "its y component [-]"),
            Column(
                "PHI",
                "phi - phi0 at the anchor [rad]: the rotation of the n-axis from its start "
                "direction to the anchor (unwrapped: it adds the turns between re-anchors)",
            ),
        ),
    ),
    Term(
        "sliding offset",
        history=(
            Column(
                "SW",
                "s_w [cm]: sliding integral of an element-wall contact; of a pair, the "
                "rotation anchor's shear offset, taken from B0 (0 when off: "
                "dynamics.records.fold_rotation)",
            ),
        ),
    ),
    Term("record", history=(Column("FLAGS", "bit field, FLAG_*"),)),
    Term("friction (eq. 6)", params=(Column("mu", "mu [-]: friction coefficient"),)),
    Term(
        "cohesion and the contact region (eqs. 6, 7, 9)",
        params=(Column("cohesion", "c [dyn/cm^2]: tensile limit"),),
        history=(
            Column("NIII", "region III: the count of its (lo, hi) intervals, <= MAX_INTERVALS"),
            Column("III", "its first interval (lo, hi) [cm]", 2),
        ),
        spill=(
            Column(
                "III",
                "region III intervals 2..MAX_INTERVALS, flat (lo, hi) [cm]",
                2 * (MAX_INTERVALS - 1),
            ),
        ),
    ),
    Term(
        "Type 3 bonding instant",
        spill=(
            Column("NC0", "the count of the frozen region C0's intervals, valid when FLAG_HAS_C0"),
            Column("C0", "C0 as MAX_INTERVALS (lo, hi) intervals [cm]", 2 * MAX_INTERVALS),
        ),
    ),
)
"""The terms of the law that keep columns, in row order."""

RESULTS = (
    Column("FN", "F_n [dyn], eq. (10)"),
    Column("FS", "F_s [dyn]"),
    Column("M", "M = M_theta [dyn cm]"),
    Column("MS", "M_s = int f_s x dx [dyn cm] (energy-consistent variant)"),
    Column("U", "elastic energy int 1/2 kn u_n^2 + 1/2 ks u_s^2 dx [erg/cm]"),
    Column(
        "DISS",
        "the dashpot work booked at this step [erg/cm], over the points whose dashpots act "
        "(a capped point's shear dashpot does not: the cap sets f_s) (law.dashpot_work)",
    ),
    Column("WI", "compressive width |I| [cm]"),
    Column("WT", "bonded tensile width |II ∩ III| [cm]"),
    Column("WBREAK", "width that failed in tension this step, eq. (7) [cm]"),
    Column("WSLIP", "width capped by Mohr-Coulomb this step, eq. (6) [cm]"),
    Column("XBREAK", "mean label of the points that failed in tension [cm]"),
    Column("B", "b = |contact region| [cm]"),
    Column("STATUS", "status bits (cem_core.status)"),
    Column("ONSET", "1 on the step the contact starts to slip (set by the tally), else 0"),
    Column(
        "NREG",
        "intervals in the new contact region (eq. 9); the law writes the intervals to its "
        "scratch row, and the caller stores them as region III",
    ),
    Column("TENSION", "elastic energy of the points that failed in tension this step [erg/cm]"),
    Column("SLIP", "work of the capped points' shear forces on their slip this step [erg/cm]"),
    Column(
        "REGION",
        "elastic energy that left the contact this step with the points that left its region "
        "(regions on f, A10), less the energy of the points that entered; all of it when the "
        "record ends [erg/cm] (docs/AMBIGUITIES.md C7): the normal springs' at the mean of "
        "u(t - dt) and u(t), the shear springs' at u(t - dt) (law.store_result)",
    ),
    Column("QN", "int q_n dx [dyn] of the dashpot stress q_n = eta_n D_n / dt, for R_DISS"),
    Column("QNX", "int q_n x dx [dyn cm]"),
    Column("QS", "int q_s dx [dyn], the same for the shear dashpot stress q_s = eta_s D_s / dt"),
    Column("QSX", "int q_s x dx [dyn cm]"),
    Column("UN", "the normal springs' part of R_U [erg/cm], for the next step's R_REGION"),
    Column(
        "OLD",
        "int 1/2 kn u_n(t)^2 dx over the last step's region (region III) [erg/cm]: written "
        "before the law integrates, for this step's R_REGION",
    ),
)
"""The result row (per contact, rewritten every step), in order."""

FORCES = (
    Column("FX", "force on element i, x [dyn]"),
    Column("FY", "y [dyn]"),
    Column("TI", "torque on i [dyn cm]"),
    Column("TJ", "torque on j [dyn cm]"),
)
"""The force row of a contact in the global frame, gathered onto its two elements."""


def offsets(columns: Iterable[Column]) -> dict[str, int]:
    """Each column's first index in a row of ``columns`` laid out in order."""
    out: dict[str, int] = {}
    at = 0
    for c in columns:
        if c.name in out:
            raise ValueError(f"column {c.name!r} is declared twice")
        out[c.name] = at
        at += c.width
    return out


def row_width(columns: Iterable[Column]) -> int:
    """Floats in a streamed row of ``columns``: their widths, padded to whole cache lines."""
    n = sum(c.width for c in columns)
    return -(-n // CACHE_LINE) * CACHE_LINE


PARAMS = tuple(c for t in TERMS for c in t.params)
HISTORY = tuple(c for t in TERMS for c in t.history)
SPILL = tuple(c for t in TERMS for c in t.spill)
PARAM, HIST, SPILL_AT, RESULT = offsets(PARAMS), offsets(HISTORY), offsets(SPILL), offsets(RESULTS)

N_PARAMS = len(PARAMS)  # a table per pair class, not streamed: no padding
N_HIST = row_width(HISTORY)  # 16: two cache lines
N_SPILL = row_width(SPILL)  # 32
N_RES = row_width(RESULTS)  # 24: three cache lines
N_FC = len(FORCES)

P_KN, P_KS = PARAM["kn"], PARAM["ks"]
P_ZETA_N, P_ZETA_S = PARAM["zeta_n"], PARAM["zeta_s"]
P_MU, P_C = PARAM["mu"], PARAM["cohesion"]

H_A0P, H_A1P, H_A2P, H_B0P, H_B1P = (HIST[n] for n in ("A0P", "A1P", "A2P", "B0P", "B1P"))
H_BPREV = HIST["BPREV"]
H_ALPHA_I0, H_ALPHA_J0 = HIST["ALPHA_I0"], HIST["ALPHA_J0"]
H_N0X, H_N0Y, H_PHI = HIST["N0X"], HIST["N0Y"], HIST["PHI"]
H_SW = HIST["SW"]
H_FLAGS = HIST["FLAGS"]
H_NIII, H_III = HIST["NIII"], HIST["III"]

S_III, S_NC0, S_C0 = SPILL_AT["III"], SPILL_AT["NC0"], SPILL_AT["C0"]

R_FN, R_FS, R_M, R_MS, R_U, R_DISS = (RESULT[n] for n in ("FN", "FS", "M", "MS", "U", "DISS"))
R_WI, R_WT, R_WBREAK, R_WSLIP = (RESULT[n] for n in ("WI", "WT", "WBREAK", "WSLIP"))
R_XBREAK, R_B = RESULT["XBREAK"], RESULT["B"]
R_STATUS, R_ONSET, R_NREG = RESULT["STATUS"], RESULT["ONSET"], RESULT["NREG"]
R_TENSION, R_SLIP, R_REGION = RESULT["TENSION"], RESULT["SLIP"], RESULT["REGION"]
R_QN, R_QNX, R_QS, R_QSX = (RESULT[n] for n in ("QN", "QNX", "QS", "QSX"))
R_UN, R_OLD = RESULT["UN"], RESULT["OLD"]

C_FX, C_FY, C_TI, C_TJ = (offsets(FORCES)[n] for n in ("FX", "FY", "TI", "TJ"))

FLAG_ACTIVE = 1
FLAG_HAS_C0 = 2
FLAG_SLIPPING = 4
FLAG_IDLE = 8  # an idle pair row whose result and force rows hold the zeros it last wrote

VARIANT_PAPER = 0
VARIANT_CONSISTENT = 1


def pack_params(constants: Mapping[str, float]) -> np.ndarray:
    """The parameter row (PARAMS' columns) of one class of contacts, each column from the
    entry of ``constants`` of its name (the fields of cem_core.case.ContactConstants)."""
    missing = [c.name for c in PARAMS if c.name not in constants]
    if missing:
        raise KeyError(f"contact constants lack {missing}")
    return np.array([float(constants[c.name]) for c in PARAMS])
