"""Typed errors raised by the Python hosts.

Kernels never raise: they return status bits (:mod:`cem_core.status`). Hosts turn those
bits into the exceptions below, each carrying the cause, the numbers and a remedy.

    CemError
    ├── CaseError          invalid input; names the field and the limit (CLI exit 2, HTTP 422)
    ├── NumericalError     the run became untrustworthy (CLI exit 3, job status ``failed``)
    │   ├── UnstableTimeStep    Δt above the stable limit
    │   ├── NonFiniteState      NaN or inf in positions, velocities or forces
    │   ├── EnergyBlowUp        kinetic energy grew beyond any physical source
    │   ├── HistoryOverflow     region III needed more intervals than stored
    │   ├── OverlapTooLarge     an overlap beyond half a radius (the law assumes small ones)
    │   ├── RotationTooLarge    |θ| in a contact approached π/2 (docs/AMBIGUITIES.md A28)
    │   └── PreparationIncomplete  the specimen did not come to rest in its time
    └── ResultFileError    a result file is missing, damaged or not one cem wrote

The ``cem`` command's exit codes are these errors' (EXIT_*): 0 ok, 2 invalid input, 3
numerical failure, 1 anything else.
"""

from __future__ import annotations

__all__ = [
    "EXIT_INVALID",
    "EXIT_NUMERICAL",
    "EXIT_OK",
    "EXIT_OTHER",
    "CaseError",
    "CemError",
    "EnergyBlowUp",
    "HistoryOverflow",
    "NonFiniteState",
    "NumericalError",
    "OverlapTooLarge",
    "PreparationIncomplete",
    "ResultFileError",
    "RotationTooLarge",
    "RunCancelled",
    "UnstableTimeStep",
]

EXIT_OK = 0
EXIT_OTHER = 1
EXIT_INVALID = 2  # CaseError: the message names the field
EXIT_NUMERICAL = 3  # NumericalError: the message names the cause and the remedy


class CemError(Exception):
    """Base of every error raised on purpose by cem."""


class CaseError(CemError, ValueError):
    """A case failed validation.

    ``errors`` is a list of ``{"field": dotted.path, "message": text}``; the message of the
    exception joins them so that a user reading a terminal sees every problem at once.
    """

    def __init__(self, errors: list[dict[str, str]]) -> None:
        self.errors = errors
        super().__init__("; ".join(f"{e['field']}: {e['message']}" for e in errors))


class NumericalError(CemError, RuntimeError):
    """The run stopped because its state could no longer be trusted.

    ``cause`` is a short machine-readable code, ``remedy`` a sentence telling the user what
    to change, and ``step``/``time`` where it happened.
    """

    cause = "numerical"

    def __init__(self, detail: str, remedy: str, step: int = -1, time: float = float("nan")):
        self.detail = detail
        self.remedy = remedy
        self.step = step
        self.time = time
        where = f" at step {step} (t = {time:.6g} s)" if step >= 0 else ""
        super().__init__(f"{self.cause}{where}: {detail}. Remedy: {remedy}")


class UnstableTimeStep(NumericalError):
    cause = "unstable_time_step"


class NonFiniteState(NumericalError):
    cause = "non_finite_state"


class EnergyBlowUp(NumericalError):
    cause = "energy_blow_up"


class HistoryOverflow(NumericalError):
    cause = "history_overflow"


class OverlapTooLarge(NumericalError):
    cause = "overlap_too_large"


class RotationTooLarge(NumericalError):
    cause = "rotation_too_large"


class PreparationIncomplete(NumericalError):
    cause = "preparation_incomplete"


class RunCancelled(CemError):
    """Raised inside the runner when ``should_stop()`` answered True between chunks."""


class ResultFileError(CemError, OSError):
    """A result file could not be read as one (:mod:`cem_core.io.results`).

    The message names the file and what was wrong, so that a command line can print it as it
    is; h5py's own exception is left out of the chain, being about HDF5's internals rather
    than the file. It is an OSError, so that handlers of unreadable files catch it too.
    """
