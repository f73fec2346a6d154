"""Status bits returned by kernels, and their translation into typed errors.

A kernel ORs these into its status word; :func:`raise_for_status` (host side) turns the
first set bit into the matching :mod:`cem_core.errors` exception with a remedy.
"""

from __future__ import annotations

from cem_core import errors
from cem_core.contact.layout import MAX_INTERVALS

OK = 0
NON_FINITE = 1
HISTORY_OVERFLOW = 2
ROTATION_LIMIT = 4
ENERGY_BLOWUP = 8
DT_ABOVE_LIMIT = 16
NEEDS_REBUILD = 32
EVENTS_FULL = 64
OVERLAP_LIMIT = 128

FAILURES = (
    NON_FINITE | HISTORY_OVERFLOW | ROTATION_LIMIT | ENERGY_BLOWUP | DT_ABOVE_LIMIT | OVERLAP_LIMIT
)

_MESSAGES: dict[int, tuple[type[errors.NumericalError], str, str]] = {
    NON_FINITE: (
        errors.NonFiniteState,
        "a position, velocity or contact force became NaN or infinite",
        "reduce dt (try dt: auto) or check the constants for extreme values",
    ),
    HISTORY_OVERFLOW: (
        errors.HistoryOverflow,
        f"a contact region split into more intervals than the history stores ({MAX_INTERVALS})",
        "use integration 'exact' or a coarser 'sampled' N; a region this ragged means the "
        "state is noisy, so also reduce dt",
    ),
    ROTATION_LIMIT: (
        errors.RotationTooLarge,
        "a contact rotation |theta| exceeded the limit of the contact formulas (docs/MODEL.md "
        "A28: sin(theta) is periodic, the law is meaningful only for |theta| < pi/2)",
        "this is a rolling contact; use law 'energy-consistent' with small rotations, add "
        "friction or cohesion, or raise guards.theta_max if you accept the error",
    ),
    ENERGY_BLOWUP: (
        errors.EnergyBlowUp,
        "the total energy grew beyond every physical source (energy created by the integrator)",
        "reduce dt (try dt: auto); a blow-up usually means dt is above the stable limit",
    ),
    OVERLAP_LIMIT: (
        errors.OverlapTooLarge,
        "a contact overlap exceeded half the smaller radius: the parabolic overlap and the "
        "contact-plane formulas (eqs. 1-2) assume small overlaps",
        "raise kn or lower the impact speed (or the loads) so that overlaps stay small",
    ),
    DT_ABOVE_LIMIT: (
        errors.UnstableTimeStep,
        "dt is above the stable limit for the current contact stiffness",
        "reduce dt below critical_dt (see `cem check-dt`) or use dt: auto",
    ),
}


def raise_for_status(status: int, step: int, time: float, detail: str = "") -> None:
    """Raise the typed error of the first failure bit in ``status`` (no-op when none)."""
    for bit, (cls, what, remedy) in _MESSAGES.items():
        if status & bit:
            raise cls(what + (f" ({detail})" if detail else ""), remedy, step=step, time=time)
