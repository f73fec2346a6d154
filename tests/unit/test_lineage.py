"""A continued run's figures are the whole run's (cem_core.lineage): a specimen test's P-H
curve of a known closed form, written once as one file and once split into a file and its
continuation (as ``cem run CASE --from FILE`` writes them), gives the same UCS, strain at
the peak, E50, peak and broken contacts in ``cem info`` and the run summary's reader;
without the source, E50 is not given rather than taken from a curve that starts mid-way, and
the UCS is the peak the checkpoint keeps.
"""

from __future__ import annotations

import math
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cem_core import commands, lineage

W, H0 = 2.5, 5.0  # cm: the synthetic specimen
WritePH = Callable[..., None]  # tests/conftest.py: ph_file
Write = Callable[..., None]  # the fixture write below
S_P, EPS_P = 8.0e3, 0.01  # dyn/cm^2, -: sigma = S_P (2u - u^2), u = eps / EPS_P, to the peak
N = 60  # samples; the peak at sample 40, then a fall to 0.7 of it


def curve() -> tuple[np.ndarray, np.ndarray]:
    """(strain, stress) at steps 1..N: the curved rise, then a linear fall."""
    strain = EPS_P * np.arange(1, N + 1) / 40.0
    u = np.minimum(strain / EPS_P, 1.0)
    fall = np.clip((strain - EPS_P) / EPS_P, 0.0, None)  # 0 up to the peak
    return strain, S_P * (2.0 * u - u * u) * (1.0 - 1.5 * fall)


def breaks(steps: np.ndarray) -> dict[str, np.ndarray]:
    """Pair (0, k % 3 + 1) fails at every step in ``steps``, in tension at even steps, in
    slip at odd ones; element 0 slips on wall 0 at step 5."""
    i = np.zeros(len(steps), np.int64)
    j = np.where(steps == 5, -1, steps % 3 + 1).astype(np.int64)
    n = len(steps)
    return {
        "step": steps,
        "time": 1e-3 * steps,
        "i": i,
        "j": j,
        "x": np.zeros(n),
        "y": np.zeros(n),
        "mode": (steps % 2).astype(np.int8),
        "width": np.full(n, 0.01),
    }


@pytest.fixture
def write(ph_file: WritePH) -> Write:
    """``write(path, first, last, continued_from=None, peak=False)``: the file of a run that
    sampled the curve at steps first..last and ended at ``last``; with ``continued_from``,
    it continued that file from step first - 1; with ``peak``, its checkpoint keeps the
    run's P-H peak (P, H, t, travel), as cem_core.restart writes it."""
    strain, stress = curve()

    def written(
        path: Path, first: int, last: int, continued_from: str | None = None, peak: bool = False
    ) -> None:
        steps = np.arange(first, last + 1)
        # the pairs that failed in tension by each step (the tally "failed")
        failed = [len({s2 % 3 + 1 for s2 in range(2, s + 1, 2)}) for s in steps]
        provenance: dict[str, str | int | float] = {"steps": last}
        if continued_from is not None:
            provenance |= {"continued_from": continued_from, "continued_at_step": first - 1}
        k = int(np.argmax(stress))
        at = np.array([S_P * W, H0 * (1.0 - strain[k]), 1e-3 * (k + 1), H0 * strain[k]])
        ph_file(
            path,
            H0 * (1.0 - strain[steps - 1]),
            stress[steps - 1] * W,
            specimen=(W, H0),
            breaks=breaks(steps),
            failed=failed,
            first=first,
            provenance=provenance,
            checkpoint={"peak": at} if peak else None,
        )

    return written


@pytest.mark.parametrize("cut", [20, 45])  # after half the peak, before the peak; after it
def test_a_split_run_reads_as_the_unsplit_one(tmp_path: Path, write: Write, cut: int) -> None:
    write(tmp_path / "whole.h5", 1, N)
    write(tmp_path / "head.h5", 1, cut)
    write(tmp_path / "tail.h5", cut + 1, N, continued_from=str(tmp_path / "head.h5"))
    whole = commands.read_info(tmp_path / "whole.h5")
    tail = commands.read_info(tmp_path / "tail.h5")
    for key in ("ph_peak", "events", "strength"):
        assert tail[key] == whole[key], key
    exact = 0.5 * S_P / ((1.0 - math.sqrt(0.5)) * EPS_P)  # the secant to half the peak
    assert whole["strength"]["e50"] == pytest.approx(exact, rel=2e-3)
    assert whole["strength"]["ucs"] == pytest.approx(S_P)
    assert whole["strength"]["broken_contacts"] == {"tension": 3, "slip": 3, "contacts": 3}


def test_a_chain_of_continuations_is_followed_beside_the_file(tmp_path: Path, write: Write) -> None:
    """Sources named relative to another working directory are found beside the file."""
    write(tmp_path / "a.h5", 1, 12)
    write(tmp_path / "b.h5", 13, 30, continued_from="elsewhere/a.h5")
    write(tmp_path / "c.h5", 31, N, continued_from="elsewhere/b.h5")
    write(tmp_path / "whole.h5", 1, N)
    line = lineage.lineage(tmp_path / "c.h5")
    assert [p.name for p in line.files] == ["a.h5", "b.h5", "c.h5"] and line.start == 0
    assert lineage.strength(tmp_path / "c.h5") == lineage.strength(tmp_path / "whole.h5")


@pytest.mark.parametrize("checkpoint", [True, False])
def test_without_its_source_the_figures_are_what_the_file_can_tell(
    tmp_path: Path, write: Write, checkpoint: bool
) -> None:
    """The source is gone, or the file of that name is another run's (it ended at another
    step): the continued file's own curve starts after loading began and after the peak, so
    no E50, and the UCS is the run's peak its checkpoint keeps, or none without one."""
    write(tmp_path / "head.h5", 1, 44)  # not the run tail.h5 continued (at step 45)
    write(tmp_path / "tail.h5", 46, N, str(tmp_path / "head.h5"), peak=checkpoint)
    line = lineage.lineage(tmp_path / "tail.h5")
    assert [p.name for p in line.files] == ["tail.h5"] and line.start == 45
    figures = lineage.strength(tmp_path / "tail.h5")
    assert figures["e50"] is None
    if checkpoint:
        assert figures["ucs"] == pytest.approx(S_P) and figures["peak_reached"] is True
        assert figures["strain_at_peak"] == pytest.approx(EPS_P)
    else:  # the file's own largest sigma is not the run's strength
        assert figures["ucs"] is None and figures["strain_at_peak"] is None
    shutil.move(tmp_path / "head.h5", tmp_path / "gone.h5")
    assert lineage.strength(tmp_path / "tail.h5") == figures


def test_the_plots_draw_the_whole_run(tmp_path: Path, write: Write) -> None:
    """cem plot --stress-strain and --ph of the continued file give the unsplit run's UCS,
    E50 and peak in their legends."""
    import matplotlib

    from cem_core import plot

    write(tmp_path / "whole.h5", 1, N)
    write(tmp_path / "head.h5", 1, 20)  # past half the peak: the E50 secant's point
    write(tmp_path / "tail.h5", 21, N, continued_from=str(tmp_path / "head.h5"))

    def legend(draw: Callable[[list[Path], Path], Path], name: str) -> list[str]:
        """The words and the numbers (x.xxe+0y) of the drawing's text."""
        out = tmp_path / f"{name}-{draw.__name__}.svg"
        with matplotlib.rc_context({"svg.fonttype": "none"}):  # text stays text in the SVG
            text = draw([tmp_path / f"{name}.h5"], out).read_text()
        words = [t for t in ("UCS", "E50", "peak") if t in text]
        return words + re.findall(r"[0-9.]+e\+0[0-9]", text)

    for draw in (plot.stress_strain_curves, plot.ph_curves):
        assert legend(draw, "tail") == legend(draw, "whole") != []
