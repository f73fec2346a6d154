"""The results reader, the public entry beside the writer: ``cem_core.results.open(path)``.

::

    import cem_core.results

    with cem_core.results.open("run.h5") as res:
        ph = res.ph()                       # P-H curve: numpy arrays (or None)
        ss = res.stress_strain()            # sigma, eps, UCS, E50 (or None)
        res.energy().to_pandas()            # where pandas is installed (the pandas extra)

Every method is :class:`~cem_core.io.results.Results`'s (this module re-exports it and its
records); the file layout and the definitions of stress and strain are docs/RESULTS.md.
"""

from __future__ import annotations

from pathlib import Path

from cem_core.errors import ResultFileError
from cem_core.io.results import (
    Breaks,
    Frame,
    Group,
    PHCurve,
    Results,
    Series,
    StoredArray,
    StressStrain,
    WallRecord,
)

__all__ = [
    "Breaks",
    "Frame",
    "Group",
    "PHCurve",
    "ResultFileError",
    "Results",
    "Series",
    "StoredArray",
    "StressStrain",
    "WallRecord",
    "open",
]


def open(path: str | Path) -> Results:
    """Open the result file ``path`` for reading (a context manager; or call ``close()``).
    Raises ResultFileError, naming the file, when it is missing, damaged or not cem's."""
    return Results(path)
