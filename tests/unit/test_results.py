"""The results reader (:mod:`cem_core.io.results`): a real run read back against what the run
reported, the writer's rows read back exactly, and files it cannot read named in its errors.

The run is a small uniaxial specimen (24 discs: preparation, stages, walls, a P-H probe and
bond breaks) run to 0.4 s, as in tests/validation/test_units_runs.py.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import cem_core
from cem_core.errors import ResultFileError
from cem_core.examples import uniaxial
from cem_core.io import paths
from cem_core.io.h5md import H5MDWriter
from cem_core.io.results import Results
from cem_core.scene import build_scene


@pytest.fixture(scope="module")
def specimen(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, Any]:
    """(file, case, RunSummary) of the small uniaxial run."""
    path = tmp_path_factory.mktemp("results") / "uniaxial.h5"
    case = cem_core.load_case({**uniaxial(1, count=24), "duration": 0.4})
    return path, case, cem_core.run(case, path)


def test_the_run_reads_back_as_it_reported(specimen: tuple) -> None:
    path, case, summary = specimen
    with Results(path) as res:
        assert (res.status, res.message) == (summary.status, summary.message)
        assert res.warnings is None
        assert cem_core.load_case(res.case()).model_dump() == case.model_dump()
        prov = res.provenance()
        assert (prov["steps"], prov["dt"], prov["critical_dt"]) == (
            summary.steps,
            summary.dt,
            summary.critical_dt,
        )
        assert res.preparation() == summary.preparation
        energy = res.energy()
        assert energy["balance_error"].value[-1] == summary.energy_balance_error
        for term, booked in summary.energy_terms.items():
            assert energy[term].value[-1] == booked, term
        assert energy["kinetic"].unit == "erg/cm"
        assert set(res.contacts()) == set(paths.CONTACT_TALLIES)


def test_failed_counts_each_pair_once_from_its_first_tension_failure(specimen: tuple) -> None:
    """The tally ``failed`` at each sample is the number of element pairs in the break log
    with a tension failure at or before that sample's step: each pair once, however often
    its points fail again."""
    path, _, _ = specimen
    with Results(path) as res:
        failed, breaks = res.contacts()["failed"], res.breaks()
    assert breaks is not None
    tension = (breaks.mode == breaks.mode_names.index("tension")) & (breaks.j >= 0)
    first: dict[tuple[int, int], int] = {}
    for step, i, j in zip(breaks.step[tension], breaks.i[tension], breaks.j[tension], strict=True):
        first.setdefault((int(i), int(j)), int(step))
    assert tension.sum() > len(first) > 0  # the same pairs' points fail again and again
    onsets = np.sort(np.array(list(first.values())))
    np.testing.assert_array_equal(failed.value, np.searchsorted(onsets, failed.step, "right"))
    assert failed.value[-1] == breaks.broken_contacts()["tension"]


def test_without_the_break_log_the_summary_has_the_tension_tally(
    specimen: tuple, tmp_path: Path
) -> None:
    """output.events off: the same run (the log changes no step), its file without a break
    table, and the summary's broken contacts in tension those of the run with the log."""
    path, case, summary = specimen
    quiet = case.model_copy(update={"output": case.output.model_copy(update={"events": False})})
    again = cem_core.run(quiet, tmp_path / "quiet.h5")
    with Results(tmp_path / "quiet.h5") as res, Results(path) as logged:
        assert res.breaks() is None and logged.breaks() is not None
        np.testing.assert_array_equal(
            res.contacts()["failed"].value, logged.contacts()["failed"].value
        )
    assert summary.broken_contacts["tension"] > 0
    assert again.broken_contacts == {"tension": summary.broken_contacts["tension"]}


def test_frames_start_at_the_scene_and_end_at_the_last_step(specimen: tuple) -> None:
    path, case, summary = specimen
    scene = build_scene(case)
    with Results(path) as res:
        assert res.n_elements == summary.n_elements
        np.testing.assert_array_equal(res.radius(), scene.radius)
        first, last = res.frame(0), res.frame(-1)
        np.testing.assert_array_equal(first.position, scene.x)
        np.testing.assert_array_equal(first.velocity, scene.v)
        np.testing.assert_array_equal(first.orientation, scene.alpha)
        assert (last.index, last.step, last.time) == (res.n_frames - 1, summary.steps, summary.time)
        times = res.frame_times()
        assert len(times) == res.n_frames and times[-1] == summary.time
        every = res.positions(slice(None))
        assert every.shape == (res.n_frames, summary.n_elements, 2)
        np.testing.assert_array_equal(every[-1], last.position)
        np.testing.assert_array_equal(res.velocities([0, res.n_frames - 1])[1], last.velocity)
        with pytest.raises(IndexError, match=f"{res.n_frames} frames"):
            res.frame(res.n_frames)


def test_ph_curve_holds_the_reported_peak_and_the_walls_gap(specimen: tuple) -> None:
    path, case, summary = specimen
    with Results(path) as res:
        ph = res.ph()
        assert ph is not None and (ph.height_unit, ph.load_unit) == ("cm", "dyn/cm")
        k = int(np.argmax(ph.load))
        assert (ph.load[k], ph.height[k]) == (summary.peak_load, summary.peak_height)
        assert ph.travel is not None and ph.travel[k] == summary.peak_travel
        top, base = res.wall(case.ph.wall), res.wall(case.ph.base)
        assert top.position is not None and base.position is not None
        assert top.active is not None and top.force is not None
        at = np.isin(top.position.step, ph.step)
        gap = top.position.value[at, 1] - base.position.value[at, 1]  # the base's normal is +y
        np.testing.assert_array_equal(gap, ph.height)
        assert res.wall("no such wall").position is None


def test_breaks_are_the_runs_failed_points(specimen: tuple) -> None:
    path, _, summary = specimen
    with Results(path) as res:
        breaks = res.breaks()
    assert breaks is not None and len(breaks) > 0 and breaks.mode_names == ("tension", "slip")
    assert list(breaks.columns()) == list(breaks.COLUMNS)
    assert set(np.unique(breaks.mode)) <= {0, 1}
    assert breaks.step.max() <= summary.steps and breaks.time.max() <= summary.time
    pair = breaks.j >= 0
    assert np.all(breaks.i[pair] < breaks.j[pair]) and breaks.i.max() < summary.n_elements


# -- exactly what the writer was given ---------------------------------------------------------
def write(path: Path, *, old: bool = False) -> dict[str, Any]:
    """Two frames, P-H, a wall and two breaks of three elements; ``old`` leaves out what
    later versions added (travel, the wall's active flag)."""
    rng = np.random.default_rng(5)
    rows = {
        "frames": [
            (10 * t, 1e-3 * t, rng.normal(size=(3, 2)), rng.normal(size=(3, 2)), rng.normal(size=3))
            for t in range(2)
        ],
        "ph": [{"height": 2.0 - 0.1 * t, "load": 5.0 * t, "travel": 0.1 * t} for t in range(2)],
        "breaks": {
            "step": np.array([10, 10]),
            "time": np.array([1e-3, 1e-3]),
            "i": np.array([0, 1]),
            "j": np.array([2, -1]),
            "x": rng.normal(size=2),
            "y": rng.normal(size=2),
            "mode": np.array([0, 1]),
            "width": rng.uniform(size=2),
        },
    }
    with H5MDWriter(
        path,
        radius=np.array([0.1, 0.2, 0.3]),
        mass=np.ones(3),
        ids=np.arange(3),
        species=np.zeros(3),
        case_json='{"name": "three"}',
        schema_version="1",
        creator_version="0.1.0",
    ) as w:
        for (step, t, x, v, a), ph in zip(rows["frames"], rows["ph"], strict=True):
            w.append_frame(step, t, x, v, a, -a)
            if old:
                ph = {k: ph[k] for k in ("height", "load")}
            w.append_observables("ph", step, t, ph, {"height": "cm", "load": "dyn"})
            wall = {"position": x[0], "force": v[0]} | ({} if old else {"active": step % 20})
            w.append_observables("walls/top", step, t, wall, {"position": "cm"})
        w.append_breaks(rows["breaks"])
    return rows


def test_reads_exactly_what_was_written(tmp_path: Path) -> None:
    rows = write(tmp_path / "three.h5")
    with Results(tmp_path / "three.h5") as res:
        assert res.status == "complete" and res.case() == {"name": "three"}
        assert res.n_frames == 2 and res.energy() == {} and res.preparation() == {}
        for k, (step, t, x, v, a) in enumerate(rows["frames"]):
            frame = res.frame(k)
            assert (frame.step, frame.time) == (step, t)
            np.testing.assert_array_equal(frame.position, x)
            np.testing.assert_array_equal(frame.velocity, v)
            np.testing.assert_array_equal(frame.orientation, a)
            np.testing.assert_array_equal(frame.angular_velocity, -a)
        ph = res.ph()
        assert ph is not None and ph.travel is not None
        np.testing.assert_array_equal(ph.load, [r["load"] for r in rows["ph"]])
        np.testing.assert_array_equal(ph.travel, [r["travel"] for r in rows["ph"]])
        top = res.wall("top")
        assert top.position is not None and top.position.unit == "cm"
        np.testing.assert_array_equal(top.position.at(0.9e-3), rows["frames"][1][2][0])
        assert top.active is not None and list(top.active.value) == [0, 10]
        breaks = res.breaks()
        assert breaks is not None
        for name, column in breaks.columns().items():
            np.testing.assert_array_equal(column, rows["breaks"][name], err_msg=name)
        stored = res.element_arrays()
        assert stored["position"].path == "/particles/elements/position/value"
        assert stored["position"].shape == (2, 3, 2) and stored["radius"].shape == (3,)


def test_what_an_older_file_lacks_reads_as_none(tmp_path: Path) -> None:
    write(tmp_path / "old.h5", old=True)
    with Results(tmp_path / "old.h5") as res:
        ph = res.ph()
        assert ph is not None and ph.travel is None
        top = res.wall("top")
        assert top.active is None and top.position is not None


# -- files it cannot read ----------------------------------------------------------------------
def assert_names_the_file(exc: pytest.ExceptionInfo[ResultFileError], path: Path) -> None:
    assert str(path) in str(exc.value)
    err = exc.value  # and no traceback through h5py's internals after it
    assert err.__cause__ is None and (err.__context__ is None or err.__suppress_context__)


def test_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ResultFileError, match="No such file") as exc:
        Results(tmp_path / "missing.h5")
    assert_names_the_file(exc, tmp_path / "missing.h5")


def test_a_file_that_is_not_hdf5(tmp_path: Path) -> None:
    path = tmp_path / "notes.h5"
    path.write_text("not HDF5")
    with pytest.raises(ResultFileError, match="not an HDF5 file") as exc:
        Results(path)
    assert_names_the_file(exc, path)


def test_an_hdf5_file_that_is_not_a_result(tmp_path: Path) -> None:
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = 1
    with pytest.raises(ResultFileError, match="not a cem result file") as exc:
        Results(path)
    assert_names_the_file(exc, path)


def test_a_download_cut_short(specimen: tuple, tmp_path: Path) -> None:
    path = tmp_path / "cut.h5"
    data = specimen[0].read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ResultFileError) as exc:
        Results(path)
    assert_names_the_file(exc, path)


def test_damaged_data_names_the_file_and_the_dataset(specimen: tuple, tmp_path: Path) -> None:
    path = tmp_path / "damaged.h5"
    shutil.copy(specimen[0], path)
    with h5py.File(path, "r") as f:
        chunk = f["particles/elements/position/value"].id.get_chunk_info(0)
    with open(path, "r+b") as f:  # zeros where the first chunk's deflated bytes were
        f.seek(chunk.byte_offset)
        f.write(bytes(chunk.size))
    where = re.escape("/particles/elements/position/value")
    with Results(path) as res, pytest.raises(ResultFileError, match=where) as exc:
        res.frame(0)
    assert_names_the_file(exc, path)
