"""The whole of a continued run (``cem run CASE --from FILE``; docs/RESULTS.md, Restart).

A continued file holds the run from its source's checkpoint on and names that source in its
provenance (``continued_from``, ``continued_at_step``). The figures a user reads of a run,
its P-H curve and peak, UCS, E50 and broken contacts, are the whole run's: they are read
over the chain of files, the first run's first. From one file alone its curve would start
at the checkpoint, where the E50 secant's start of loading (ε = σ = 0) is not, and its
break log would miss the pairs that failed before.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from cem_core.errors import ResultFileError
from cem_core.io.results import Breaks, PHCurve, Results, broken_counts, strength_figures
from cem_core.strength import StressStrain, peak_reached
from cem_core.strength import stress_strain as curve_of

__all__ = ["Lineage", "breaks", "lineage", "ph", "strength", "stress_strain"]


@dataclass(frozen=True)
class Lineage:
    """The files of one run, the first run's first and the file asked about last.
    ``cuts[k]`` is the step ``files[k + 1]`` continued from (``files[k]``'s rows up to it are
    the run's); ``start`` is the step ``files[0]`` starts at: 0, or the step it continued from
    when that source was not found (the run's start is then missing)."""

    files: tuple[Path, ...]
    cuts: tuple[int, ...]
    start: int


def _source(path: Path, provenance: dict[str, Any]) -> Path | None:
    """The file that ``path`` (with ``provenance``) continued, found as it was named (relative
    to the working directory) or beside ``path``, and only if its run ended at the step
    ``path`` continued from (not another run's file of that name); None when not found."""
    named = str(provenance["continued_from"])
    at = int(provenance["continued_at_step"])
    places = [Path(named), path.parent / named, path.parent / Path(named).name]
    for candidate in dict.fromkeys(places):
        try:
            with Results(candidate) as res:
                steps = res.provenance().get("steps")
        except ResultFileError:
            continue
        if steps is not None and int(steps) == at:
            return candidate
    return None


def lineage(path: str | Path) -> Lineage:
    """The chain of files of the run whose (last) file is ``path``."""
    files, cuts = [Path(path)], []
    while True:
        with Results(files[0]) as res:
            provenance = res.provenance()
        if "continued_from" not in provenance:
            return Lineage(tuple(files), tuple(cuts), 0)
        source = _source(files[0], provenance)
        if source is None or source.resolve() in {f.resolve() for f in files}:
            return Lineage(tuple(files), tuple(cuts), int(provenance["continued_at_step"]))
        files.insert(0, source)
        cuts.insert(0, int(provenance["continued_at_step"]))


def _upto(step: np.ndarray, k: int, line: Lineage) -> np.ndarray:
    """The rows of ``line.files[k]`` that are the run's (a mask over their ``step``)."""
    return step <= line.cuts[k] if k < len(line.cuts) else np.ones(len(step), dtype=bool)


def ph(line: Lineage) -> PHCurve | None:
    """The run's P-H curve over its files (None without a P-H probe)."""
    parts = []
    for k, path in enumerate(line.files):
        with Results(path) as res:
            curve = res.ph()
        if curve is not None:
            parts.append((curve, _upto(curve.step, k, line)))
    if not parts:
        return None
    last = parts[-1][0]

    def joined(name: str) -> np.ndarray:
        return np.concatenate([getattr(c, name)[keep] for c, keep in parts])

    travel = None if any(c.travel is None for c, _ in parts) else joined("travel")
    names = ("step", "time", "height", "load")
    return replace(last, **{n: joined(n) for n in names}, travel=travel)


def breaks(line: Lineage) -> Breaks | None:
    """The run's break log over its files (None when a file has none: output.events off)."""
    tables = []
    for k, path in enumerate(line.files):
        with Results(path) as res:
            table = res.breaks()
        if table is None:
            return None
        tables.append((table, _upto(table.step, k, line)))
    columns = {
        c: np.concatenate([getattr(t, c)[keep] for t, keep in tables]) for c in Breaks.COLUMNS
    }
    return Breaks(**columns, mode_names=tables[-1][0].mode_names)


def stress_strain(path: str | Path, line: Lineage | None = None) -> StressStrain | None:
    """The stress-strain curve of the run whose last file is ``path`` (cem_core.strength),
    over its P-H curve; None without one or a recorded specimen. When the run's start is
    missing (``Lineage.start`` > 0) and loading started before it, the curve is the files
    found, E50 is None (its secant needs the curve from the start of loading) and the UCS is
    the run's peak that the file's checkpoint keeps (None without one). ``line``: the
    run's :func:`lineage`, when the caller has it."""
    line = lineage(path) if line is None else line
    with Results(path) as res:
        specimen = res.specimen()
        partial = int(specimen.get("step", 0)) < line.start
        state = res.checkpoint() if partial else None
    curve = ph(line)
    width, height = specimen.get("width", 0.0), specimen.get("height", 0.0)
    if curve is None or width <= 0.0 or height <= 0.0:
        return None
    ss = curve_of(curve.time, curve.height, curve.load, width, height)
    if not partial:
        return ss
    peak = None if state is None else state[0].get("peak")  # (P, H, t, travel) of the run
    if peak is None or not len(curve.load):
        return replace(ss, ucs=None, strain_at_peak=None, e50=None, peak_reached=None)
    k = int(np.argmax(curve.load))  # the peak is among the file's samples, or before them
    after = curve.load[k:] if curve.load[k] >= peak[0] else curve.load
    return replace(
        ss,
        ucs=float(peak[0]) / width,
        strain_at_peak=float(height - peak[1]) / height,
        e50=None,
        peak_reached=peak_reached(after, float(peak[0])),
    )


def strength(path: str | Path, line: Lineage | None = None) -> dict[str, Any]:
    """The specimen test's figures of the run whose last file is ``path``, under the names of
    :meth:`Results.strength` (docs/RESULTS.md), over the whole run: those of
    :func:`stress_strain`, the broken contacts of its break log, and ``tension`` from the
    tally ``failed`` (which carries across restarts). ``line`` as for :func:`stress_strain`."""
    line = lineage(path) if line is None else line
    with Results(path) as res:
        failed = res.contacts().get("failed")
    return strength_figures(stress_strain(path, line), broken_counts(breaks(line), failed))
