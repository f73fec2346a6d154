"""The outputs of a job: derived from the run's HDF5, written once, hashed into a manifest.

A worker calls :func:`derive` after ``cem_core.run`` closed the trajectory, then
:func:`manifest` hashes every file. The API serves only files listed in the manifest of a
``successful`` job, so a partial file is never served.

Internal manifest (stored in the job table)::

    {"<output>": {"file": "trajectory.h5", "type": "application/x-hdf5", "size": n,
                  "sha256": hex, "alternates": [{"file", "type", "size", "sha256"}]}}
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from cem_core.io.xdmf import write_xdmf
from cem_core.results import Breaks, PHCurve, Results, StressStrain
from cem_core.specimen import specimen_of

__all__ = [
    "NO_FRAMES",
    "OUTPUTS",
    "PH_COLUMNS",
    "STUDY_OUTPUTS",
    "derive",
    "manifest",
    "ph_curve",
    "served_name",
    "sha256_file",
]

# output id -> (title, [(file name, media type), ...]); the first representation is the default
OUTPUTS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "trajectory": ("H5MD 1.1 trajectory (HDF5)", [("trajectory.h5", "application/x-hdf5")]),
    "trajectory-xdmf": (
        "XDMF sidecar for ParaView (refers to the trajectory by the name it is served as)",
        [("trajectory.xmf", "application/xml")],
    ),
    "ph-curve": (
        "Load-height (P-H) curve, cm and dyn/cm (per unit depth), with stress [dyn/cm^2] and "
        "strain over the specimen (docs/RESULTS.md)",
        [("ph-curve.json", "application/json"), ("ph-curve.csv", "text/csv")],
    ),
    "events": (
        "Bond breaks: step, time, i, j, x, y, mode, width",
        [("events.json", "application/json"), ("events.csv", "text/csv")],
    ),
    "summary": (
        "Run summary: provenance, energy balance, time-step margin, wall time",
        [("summary.json", "application/json")],
    ),
    "snapshot": (
        "The specimen at the last frame: discs, walls, broken contacts (cm; JSON)",
        [("snapshot.json", "application/json")],
    ),
}
# the outputs of a study (cem-sweep, cem-converge): those its files hold, in its manifest
STUDY_OUTPUTS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "table": (
        "The sweep's table, as cem sweep writes it: one row per member (its values, status, "
        "cause, cost, peak and energy balance; file: the member's trajectory)",
        [("sweep.json", "application/json"), ("sweep.csv", "text/csv")],
    ),
    "overlay": ("The members' P-H curves on one axes (PNG)", [("overlay.png", "image/png")]),
    "report": (
        "The converge report, as cem converge --json prints it",
        [("converge.json", "application/json")],
    ),
    "plot": (
        "Each rung's error against its CPU cost, log-log (PNG), as cem converge --plot",
        [("converge.png", "image/png")],
    ),
    "members": (
        "Each member job: its number, status, cause, attempts (where each ran) and links",
        [("members.json", "application/json")],
    ),
}
NO_FRAMES = {"discs": None, "reason": "the run wrote no frames (output.frames is false)"}


def served_name(job_id: str, file: str) -> str:
    """The name a job's output file is served as (Content-Disposition): ``<job>-<file>``,
    the name the cem client saves it under by default, which the XDMF sidecar refers to."""
    return f"{job_id}-{file}"


def sha256_file(path: Path, block: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _text(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [_text(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def ph_curve(ph: PHCurve | None, curve: StressStrain | None = None) -> dict[str, Any]:
    """The ph-curve output of a trajectory's P–H curve (empty arrays and ``peak: None``
    without a probe), with its stress-strain curve (``stress``, ``strain``, ``specimen`` and
    ``strength``; nulls without one)."""
    height = np.asarray(ph.height, dtype=float) if ph is not None else np.empty(0)
    load = np.asarray(ph.load, dtype=float) if ph is not None else np.empty(0)
    time = np.asarray(ph.time, dtype=float) if ph is not None else np.empty(0)
    peak = None
    if load.size:
        k = int(np.nanargmax(np.abs(load)))
        peak = {"load": _finite(load[k]), "height": _finite(height[k]), "time": _finite(time[k])}
    nothing = [None] * len(load)
    figures = None if curve is None else {k: _text(v) for k, v in curve.figures().items()}
    return {
        "height": [_finite(v) for v in height.reshape(-1)],
        "load": [_finite(v) for v in load.reshape(-1)],
        "time": [_finite(v) for v in time.reshape(-1)],
        "strain": nothing if curve is None else [_finite(v) for v in curve.strain],
        "stress": nothing if curve is None else [_finite(v) for v in curve.stress],
        "units": {
            "time": "s",
            "height": "cm",
            "load": "dyn/cm",
            "strain": "1",
            "stress": "dyn/cm^2",
        },
        "peak": peak,
        "specimen": None if figures is None else {k: figures[k] for k in ("width", "height")},
        "strength": None
        if figures is None
        else {k: figures[k] for k in ("ucs", "strain_at_peak", "e50", "peak_reached")},
    }


PH_COLUMNS = ("time", "height", "load", "strain", "stress")
"""The ph-curve CSV's columns; each header names its unit, ``load [dyn/cm]``."""


def _events(breaks: Breaks | None) -> dict[str, Any]:
    names = list(breaks.mode_names) if breaks is not None else []
    cols = Breaks.COLUMNS
    data = {c: v.tolist() for c, v in breaks.columns().items()} if breaks is not None else {}
    n = len(data.get("step", []))
    rows = []
    for k in range(n):
        row = {c: _text(data[c][k]) for c in cols}
        m = int(row["mode"])
        row["mode"] = names[m] if 0 <= m < len(names) else str(m)
        rows.append(row)
    counts = {name: sum(1 for r in rows if r["mode"] == name) for name in names}
    return {
        "count": n,
        "mode_names": names,
        "counts_by_mode": counts,
        "breaks": rows,
        "units": {"time": "s", "x": "cm", "y": "cm", "width": "cm"},
    }


def _csv(header: list[str], rows: list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def derive(out_dir: Path, *, run_summary: dict[str, Any], job: dict[str, Any]) -> None:
    """Write ph-curve, events, summary and snapshot (JSON and CSV) next to ``trajectory.h5``,
    and the XDMF sidecar again, naming the trajectory as it is served (:func:`served_name`)."""
    trajectory = out_dir / "trajectory.h5"
    write_xdmf(trajectory, h5_name=served_name(str(job["id"]), trajectory.name))
    with Results(trajectory) as res:
        snapshot = specimen_of(res) or NO_FRAMES
        ph = ph_curve(res.ph(), res.stress_strain())
        ev = _events(res.breaks())
        provenance = {k: _text(v) for k, v in res.provenance().items()}
        root = {"status": res.status, "message": res.message}
    _write(out_dir / "ph-curve.json", json.dumps(ph))
    _write(
        out_dir / "ph-curve.csv",
        _csv(
            [f"{c} [{ph['units'][c]}]" for c in PH_COLUMNS],
            [list(r) for r in zip(*(ph[c] for c in PH_COLUMNS), strict=True)],
        ),
    )
    _write(out_dir / "events.json", json.dumps(ev))
    cols = list(Breaks.COLUMNS)
    _write(out_dir / "events.csv", _csv(cols, [[r[c] for c in cols] for r in ev["breaks"]]))
    run_info = {k: _text(v) for k, v in run_summary.items()}
    run_info["out_path"] = "trajectory.h5"  # the worker's temporary path means nothing here
    summary = {
        "job": job,
        "run": run_info,
        "provenance": provenance,
        "file_status": root,
        "energy_balance_error": _text(run_summary.get("energy_balance_error")),
        "dt_margin": _text(run_summary.get("dt_margin")),
        "wall_time_s": _text(run_summary.get("wall_time_s")),
        "breaks": ev["counts_by_mode"],
        "peak": ph["peak"],
    }
    _write(out_dir / "summary.json", json.dumps(summary, indent=1))
    _write(out_dir / "snapshot.json", json.dumps(snapshot))


def _write(path: Path, text: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def manifest(
    out_dir: Path, outputs: dict[str, tuple[str, list[tuple[str, str]]]] = OUTPUTS
) -> dict[str, Any]:
    """Hash every output file of ``out_dir`` (all must exist and be closed); a study's
    outputs (:data:`STUDY_OUTPUTS`) are those whose first file it wrote."""
    result: dict[str, Any] = {}
    for name, (_title, reps) in outputs.items():
        if outputs is STUDY_OUTPUTS and not (out_dir / reps[0][0]).exists():
            continue
        entries = []
        for file, media in reps:
            p = out_dir / file
            entries.append(
                {"file": file, "type": media, "size": p.stat().st_size, "sha256": sha256_file(p)}
            )
        result[name] = {**entries[0], "alternates": entries[1:]}
    return result
