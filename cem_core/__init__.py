"""cem_core: the Combined Element Method (Hisatake, Murakami & Mori), standalone.

Public surface: :class:`Case` and :func:`load_case` (the case document), :func:`run` (one run
to an H5MD file), :func:`critical_dt`, :func:`estimate_cost`, and the paper's experiments as
examples (:func:`list_examples`, :func:`example_case`), and :func:`warmup` (compile ahead of
a first run).
"""

from __future__ import annotations

__version__ = "0.1.0"

from cem_core.case import Case
from cem_core.errors import CaseError, NumericalError, RunCancelled
from cem_core.examples import example_case, list_examples
from cem_core.loader import load_case
from cem_core.runner import RunSummary, run
from cem_core.timestep import critical_dt, estimate_cost
from cem_core.warmup import warmup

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
