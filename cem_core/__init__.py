"""cem_core: the Combined Element Method (Hisatake, Murakami & Mori), standalone.

Public surface: :class:`Case` and :func:`load_case` (the case document), :func:`run` (one run
to an H5MD file), :func:`critical_dt`, :func:`estimate_cost`, and the paper's experiments as
examples (:func:`list_examples`, :func:`example_case`), and :func:`warmup` (compile ahead of
a first run). A run's file is read with ``cem_core.results.open`` (docs/RESULTS.md).
"""

from __future__ import annotations

__version__ = "0.1.0"

from importlib import import_module
from typing import TYPE_CHECKING, Any

# The public names resolve on first use (PEP 562), so that a light module such as
# cem_core.documents can be imported without loading Numba and the engine.
_HOMES = {
    "Case": "cem_core.case",
    "CaseError": "cem_core.errors",
    "NumericalError": "cem_core.errors",
    "RunCancelled": "cem_core.errors",
    "example_case": "cem_core.examples",
    "list_examples": "cem_core.examples",
    "load_case": "cem_core.loader",
    "RunSummary": "cem_core.summary",
    "run": "cem_core.runner",
    "critical_dt": "cem_core.timestep",
    "estimate_cost": "cem_core.timestep",
    "warmup": "cem_core.warmup",
}

if TYPE_CHECKING:
    from cem_core.case import Case
    from cem_core.errors import CaseError, NumericalError, RunCancelled
    from cem_core.examples import example_case, list_examples
    from cem_core.loader import load_case
    from cem_core.runner import run
    from cem_core.summary import RunSummary
    from cem_core.timestep import critical_dt, estimate_cost
    from cem_core.warmup import warmup


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'cem_core' has no attribute {name!r}")
    value = getattr(import_module(home), name)
    globals()[name] = value
    return value


__all__ = [
    "Case",
    "CaseError",
    "NumericalError",
    "RunCancelled",
    "RunSummary",
    "__version__",
    "critical_dt",
    "estimate_cost",
    "example_case",
    "list_examples",
    "load_case",
    "run",
    "warmup",
]
