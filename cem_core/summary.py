"""What a run reports when it ends (:class:`RunSummary`): how it ended, its time step, the
peak of its P-H curve, the specimen-test figures, the broken contacts and the verdict on its
energy balance."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cem_core import lineage
from cem_core.case import Case
from cem_core.recorder import Recorder
from cem_core.strength import peak_reached

if TYPE_CHECKING:
    from cem_core.runner import _Loop

ENERGY_TOLERANCE = 0.01
"""|balance error| / energy scale [-] below which a run's energy balance is "closed"."""

NOT_BOOKED = "not booked"
"""The verdict of a run with output.energy off."""

PAPER_REMAINDER = (
    "the paper's law does work of its own when contacts rotate, which is not booked "
    "(docs/ENERGY.md); under law: energy-consistent there is no such work"
)


@dataclass
class RunSummary:
    status: str
    message: str
    steps: int
    time: float
    wall_time_s: float
    dt: float
    critical_dt: float
    dt_margin: float
    energy_balance_error: float | None  # None: not booked (output.energy off)
    energy_balance_relative: float | None
    n_elements: int
    peak_load: float | None
    peak_height: float | None
    out_path: str
    peak_travel: float | None = None
    peak_reached: bool | None = None
    final_load_ratio: float | None = None
    preparation: dict[str, float] | None = None
    stages: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    # the booked terms (BOOKED) and the external work [erg/cm]; the balance error is what none
    # of them explains
    energy_terms: dict[str, float] = field(default_factory=dict)
    # "closed" when energy_balance_relative < energy_tolerance, else "open"; or NOT_BOOKED
    energy_balance: str = "closed"
    energy_tolerance: float = ENERGY_TOLERANCE
    energy_note: str = ""  # what an open balance's remainder is known to contain
    # a specimen test (docs/RESULTS.md, "Stress and strain"): sigma = P / specimen_width
    # [dyn/cm^2], eps = dH / specimen_height [-]; None without a P-H probe or a rising load
    specimen_width: float | None = None
    specimen_height: float | None = None
    ucs: float | None = None
    strain_at_peak: float | None = None
    e50: float | None = None
    # element pairs with a failed point, by mode (tension, slip) and in all (contacts): the
    # file's Results.broken_contacts, tension from the tally "failed" (alone without the log)
    broken_contacts: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _strength(path: Path) -> dict[str, Any]:
    """The specimen-test figures of RunSummary, read back from the closed file, and from
    those it continued (the numbers ``cem info`` gives for it)."""
    figures = lineage.strength(path)
    figures.pop("peak_reached", None)  # RunSummary's own, of the P-H curve without a specimen
    return figures


def _reached(path: Path) -> bool | None:
    """Whether the run's P-H curve passed its peak (cem_core.strength.peak_reached), over
    the files of a continued run too; None without a load."""
    curve = lineage.ph(lineage.lineage(path))
    if curve is None or not len(curve.load):
        return None
    k = int(np.argmax(curve.load))
    return peak_reached(curve.load[k:], float(curve.load[k]))


def energy_verdict(case: Case, rec: Recorder) -> tuple[float | None, float | None, str]:
    """(balance error [erg/cm], relative error [-], verdict) at the end of a run: "closed" or
    "open" at ENERGY_TOLERANCE, or "not booked" (output.energy off: the terms that close the
    balance were not computed, so there is nothing to judge)."""
    if not case.output.energy:
        return None, None, NOT_BOOKED
    if not rec.balance.started:
        return 0.0, 0.0, "closed"
    err, _ = rec.balance()
    relative = rec.balance.relative()
    return err, relative, "closed" if relative < ENERGY_TOLERANCE else "open"


def summarize(
    loop: _Loop,
    out_path: Path,
    state: str,
    message: str,
    wall: float,
    dt: float,
    crit: float,
    warnings: list[str],
    balance: tuple[float | None, float | None, str],
) -> RunSummary:
    """The summary of the run ``loop`` ran, whose file ``out_path`` is closed: ``state`` and
    ``message`` say how it ended, ``wall`` [s] what it took, ``dt`` and ``crit`` [s] its
    time step and the critical one, ``balance`` is :func:`energy_verdict`'s."""
    case, sim, rec = loop.case, loop.sim, loop.rec
    err, relative, verdict = balance
    peak = rec.peak if rec.ph_idx is not None and rec.peak[0] > 0 else None
    return RunSummary(
        **_strength(out_path),
        status=state,
        message=message,
        steps=sim.step,
        time=sim.time,
        wall_time_s=wall,
        dt=dt,
        critical_dt=crit,
        dt_margin=crit / dt,
        energy_balance_error=err,
        energy_balance_relative=relative,
        n_elements=len(sim.radius),
        peak_load=peak[0] if peak else None,
        peak_height=peak[1] if peak else None,
        peak_travel=peak[3] if peak else None,
        peak_reached=_reached(out_path) if peak else None,
        final_load_ratio=rec.last_load / peak[0] if peak else None,
        preparation=loop.figures,
        out_path=str(out_path),
        stages=loop.done,
        warnings=warnings,
        energy_terms=rec.balance.terms() if case.output.energy else {},
        energy_balance=verdict,
        energy_note=PAPER_REMAINDER if verdict == "open" and case.law == "paper" else "",
    )
