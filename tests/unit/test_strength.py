"""Stress and strain of a specimen test (:mod:`cem_core.strength`), read through
``cem_core.results.open``: written P-H curves of known closed forms read back as sigma, eps,
UCS, E50 and the strain at the peak; the specimen's width and height from a scene; broken
contacts by mode; ``to_pandas`` with and without pandas; docs/RESULTS.md against paths.py.
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import cem_core.results
from cem_core import commands
from cem_core.arrays import Walls
from cem_core.io import paths
from cem_core.strength import specimen_figures

ROOT = Path(__file__).resolve().parents[2]
W, H0 = 2.5, 5.0  # cm: the synthetic specimen
WritePH = Callable[..., None]  # tests/conftest.py: ph_file


def write(
    ph_file: WritePH,
    path: Path,
    strain: np.ndarray,
    stress: np.ndarray,
    breaks: dict | None = None,
) -> None:
    """A result file whose P-H curve is the given stress-strain curve of the W x H0
    specimen (P = sigma W, H = H0 (1 - eps)), with its specimen recorded."""
    ph_file(path, H0 * (1.0 - strain), stress * W, specimen=(W, H0), breaks=breaks)


def test_a_linear_elastic_specimen_gives_its_modulus(tmp_path: Path, ph_file: WritePH) -> None:
    E, eps_peak = 3.0e6, 0.004  # dyn/cm^2, -
    up = np.linspace(0.0, eps_peak, 7)[1:]  # no sample falls on half the peak
    down = eps_peak + np.linspace(0.0, 0.002, 5)[1:]
    strain = np.r_[up, down]
    stress = np.r_[E * up, E * eps_peak * (1.0 - 60.0 * (down - eps_peak))]
    write(ph_file, tmp_path / "elastic.h5", strain, stress)
    with cem_core.results.open(tmp_path / "elastic.h5") as res:
        curve = res.stress_strain()
        ph = res.ph()
    assert curve is not None and ph is not None and ph.load_unit == "dyn/cm"
    np.testing.assert_allclose(curve.strain, strain, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(curve.stress, stress, rtol=1e-12)
    assert curve.ucs == pytest.approx(E * eps_peak, rel=1e-12)
    assert curve.strain_at_peak == pytest.approx(eps_peak, rel=1e-12)
    assert curve.e50 == pytest.approx(E, rel=1e-9)
    assert curve.peak_reached and (curve.width, curve.height) == (W, H0)


def test_e50_is_the_secant_at_half_the_peak_of_a_curved_branch(
    tmp_path: Path, ph_file: WritePH
) -> None:
    # sigma = s_p (2u - u^2), u = eps / eps_p: half the peak at u = 1 - sqrt(1/2)
    s_p, eps_p = 8.0e3, 0.01
    strain = np.linspace(0.0, eps_p, 2001)[1:]
    u = strain / eps_p
    write(ph_file, tmp_path / "curved.h5", strain, s_p * (2.0 * u - u * u))
    with cem_core.results.open(tmp_path / "curved.h5") as res:
        curve = res.stress_strain()
    assert curve is not None and curve.e50 is not None
    exact = 0.5 * s_p / ((1.0 - math.sqrt(0.5)) * eps_p)
    assert curve.e50 == pytest.approx(exact, rel=1e-5)
    assert curve.e50 < 2.0 * s_p / eps_p  # softer than the initial tangent
    assert curve.peak_reached is False  # the load is at its maximum at the last sample


def test_a_peak_that_p_fell_from_is_reached_though_p_rose_again(
    tmp_path: Path, ph_file: WritePH
) -> None:
    """P falls to 0.88 of its peak, then climbs back to 0.98 of it by the end (a run stopped
    by the travel on its second hump): the peak was passed, and cem info and the plot say so;
    a load that never fell to 0.95 of its largest is no peak."""
    strain = 1e-3 * np.arange(1, 9)
    ratio = np.array([0.3, 0.6, 1.0, 0.94, 0.88, 0.92, 0.96, 0.98])
    write(ph_file, tmp_path / "hump.h5", strain, 1e4 * ratio)
    write(ph_file, tmp_path / "rise.h5", strain[:4], 1e4 * np.array([0.3, 0.6, 1.0, 0.96]))
    with cem_core.results.open(tmp_path / "hump.h5") as res:
        assert res.stress_strain().peak_reached is True
    with cem_core.results.open(tmp_path / "rise.h5") as res:
        assert res.stress_strain().peak_reached is False
    hump, rise = (commands.read_info(tmp_path / n) for n in ("hump.h5", "rise.h5"))
    assert hump["ph_peak"]["reached"] and hump["strength"]["peak_reached"]
    assert not rise["ph_peak"]["reached"] and not rise["strength"]["peak_reached"]
    assert commands.info_lines(hump)[5].startswith("P-H peak    P = 25000 dyn/cm")
    assert commands.info_lines(rise)[5].startswith(
        "P-H peak    not reached (P has not fallen to 0.95 of it): P = 25000 dyn/cm"
    )


def test_no_specimen_no_curve(tmp_path: Path, ph_file: WritePH) -> None:
    path = tmp_path / "old.h5"
    ph_file(path, np.array([1.0]), np.array([2.0]), load_unit="dyn")
    with cem_core.results.open(path) as res:
        assert res.stress_strain() is None and res.specimen() == {}
        assert res.ph().load_unit == "dyn/cm"  # the old label, read as what it always meant
        assert res.strength() == {"broken_contacts": {"tension": 0, "slip": 0, "contacts": 0}}


def test_specimen_width_spans_the_elements_or_the_segment_platen() -> None:
    x = np.array([[1.0, 0.5], [2.0, 0.5], [1.5, 1.3]])
    r = np.array([0.5, 0.5, 0.4])
    line = Walls(
        ["base", "top"],
        a=np.array([[0.0, 0.0], [0.0, 1.7]]),
        normal=np.array([[0.0, 1.0], [0.0, -1.0]]),
        tangent=np.array([[1.0, 0.0], [-1.0, 0.0]]),
        length=np.array([np.inf, np.inf]),
        velocity=np.zeros((2, 2)),
        active=np.ones(2, np.int64),
    )
    assert specimen_figures(x, r, line, 1, 0) == {"width": 2.0, "height": 1.7}
    line.length[1], line.a[1], line.tangent[1] = 1.0, (1.25, 1.7), (1.0, 0.0)  # [1.25, 2.25]
    assert specimen_figures(x, r, line, 1, 0)["width"] == pytest.approx(1.0)
    line.a[1] = (2.0, 1.7)  # [2.0, 3.0]: only up to the elements' edge at 2.5
    assert specimen_figures(x, r, line, 1, 0)["width"] == pytest.approx(0.5)


def breaks_table() -> dict[str, np.ndarray]:
    """Pair (0, 1) fails in tension at two points and then slips; (1, 2) slips; element 2
    slips on wall 0 (j = -1), which is not a contact of the specimen."""
    i, j = np.array([0, 0, 0, 1, 2]), np.array([1, 1, 1, 2, -1])
    mode = np.array([0, 0, 1, 1, 1])
    n = len(i)
    return {
        "step": np.arange(n),
        "time": 1e-3 * np.arange(n),
        "i": i,
        "j": j,
        "x": np.zeros(n),
        "y": np.zeros(n),
        "mode": mode,
        "width": np.full(n, 0.01),
    }


def test_broken_contacts_by_mode(tmp_path: Path, ph_file: WritePH) -> None:
    write(ph_file, tmp_path / "b.h5", np.array([0.001]), np.array([1.0]), breaks_table())
    with cem_core.results.open(tmp_path / "b.h5") as res:
        breaks = res.breaks()
        figures = res.strength()
    assert breaks is not None
    assert breaks.broken_contacts() == {"tension": 1, "slip": 2, "contacts": 2}
    assert breaks.broken_contacts(until=1.5e-3) == {"tension": 1, "slip": 0, "contacts": 1}
    assert figures["broken_contacts"] == breaks.broken_contacts()
    assert figures["ucs"] == 1.0 and figures["specimen_width"] == W


def test_broken_in_tension_is_the_tally_where_the_file_holds_it(
    tmp_path: Path, ph_file: WritePH
) -> None:
    """A continued run's file: its tally counts the pairs that failed before the restart
    too (3), its log only its own ((0, 1) in tension)."""
    strain, stress = np.array([0.001, 0.002]), np.array([1.0, 0.5])
    ph_file(
        tmp_path / "c.h5", H0 * (1.0 - strain), stress * W, breaks=breaks_table(), failed=[2, 3]
    )
    with cem_core.results.open(tmp_path / "c.h5") as res:
        assert res.broken_contacts() == {"tension": 3, "slip": 2, "contacts": 2}
        assert res.strength()["broken_contacts"] == res.broken_contacts()


def test_without_the_break_log_the_tally_alone_gives_tension(
    tmp_path: Path, ph_file: WritePH
) -> None:
    """A file whose case turned output.events off: its empty table is no log, and the
    tally's last sample is all that is known of what broke."""
    path = tmp_path / "quiet.h5"
    case = json.dumps({"name": "quiet", "output": {"events": False}})
    ph_file(path, np.array([1.0, 0.9]), np.array([2.0, 3.0]), failed=[0, 4], case_json=case)
    with cem_core.results.open(path) as res:
        assert res.breaks() is None
        figures = res.strength()
    assert figures["broken_contacts"] == {"tension": 4}
    assert commands.strength_lines(figures) == [
        "broken      4 element pairs in tension (no break log)"
    ]


def test_to_pandas_tables(tmp_path: Path, ph_file: WritePH) -> None:
    pd = pytest.importorskip("pandas")
    strain, stress = np.array([0.001, 0.002]), np.array([1.0, 0.5])
    write(ph_file, tmp_path / "t.h5", strain, stress, breaks_table())
    with cem_core.results.open(tmp_path / "t.h5") as res:
        ph = res.ph().to_pandas()
        ss = res.stress_strain().to_pandas()
        br = res.breaks().to_pandas()
    assert list(ph.columns) == ["step", "time", "height", "load", "travel"]
    np.testing.assert_allclose(ph["load"], [W, 0.5 * W])
    assert list(ss.columns) == ["time", "strain", "stress"]
    np.testing.assert_allclose(ss["stress"], [1.0, 0.5])
    assert list(br.columns) == list(paths.BREAK_COLUMNS)
    assert isinstance(br["mode"].dtype, pd.CategoricalDtype)
    assert list(br["mode"]) == ["tension", "tension", "slip", "slip", "slip"]


def test_to_pandas_without_pandas_names_the_extra(
    tmp_path: Path, ph_file: WritePH, monkeypatch: pytest.MonkeyPatch
) -> None:
    write(ph_file, tmp_path / "t.h5", np.array([0.001]), np.array([1.0]))
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with cem_core.results.open(tmp_path / "t.h5") as res:
        ph = res.ph()
    with pytest.raises(ImportError, match=re.escape("pip install 'cem[pandas]'")):
        ph.to_pandas()


def documented_paths() -> set[str]:
    """The paths in the first column of docs/RESULTS.md's layout table."""
    text = (ROOT / "docs" / "RESULTS.md").read_text()
    return set(re.findall(r"^\| `(/[^`]*)` \|", text, flags=re.MULTILINE))


def declared_paths() -> set[str]:
    """Every path paths.py declares, with ``<name>`` for a wall's name."""
    group = {
        paths.PH: (paths.PH_HEIGHT, paths.PH_LOAD, paths.PH_TRAVEL),
        paths.CONTACTS: tuple(paths.CONTACT_TALLIES),
        paths.wall("<name>"): (paths.WALL_POSITION, paths.WALL_FORCE, paths.WALL_ACTIVE),
    }
    found = {f"/{paths.element(n)}" for n in (*paths.FIXED, *paths.FRAME)}
    found |= {f"/{paths.observable(g, n)}" for g, names in group.items() for n in names}
    found |= {f"/{paths.BREAKS}/{c}" for c in paths.BREAK_COLUMNS}
    found |= {f"/{paths.OBSERVABLES}/{paths.ENERGY}"}
    found |= {f"/{paths.NETWORK}/{c}" for c in (paths.NETWORK_ROWS, *paths.NETWORK_COLUMNS)}
    return found | {
        f"/{p}"
        for p in (paths.CASE, paths.PROVENANCE, paths.PREPARATION, paths.SPECIMEN, paths.CHECKPOINT)
    }


def test_the_documented_layout_is_paths_py() -> None:
    h5md_own = {"/", "/h5md", "/h5md/modules/units", f"/{paths.ELEMENTS}/box"}
    assert documented_paths() == declared_paths() | h5md_own
