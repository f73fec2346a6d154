"""The results file of real runs: H5MD structure, time elements, XDMF sidecar, provenance.

Issue 3 makes these names a contract (the service, the client and users' scripts read
them), so they are checked on files written by :func:`cem_core.run` itself, for ``rebound``
(one disc and a wall) and ``bar-sudden`` (five bonded elements, constraints and a load),
both shortened by overrides.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import cem_core
from cem_core.io.h5md_check import check_h5md

RUNS = {"rebound": ["duration=0.002"], "bar-sudden": ["duration=0.012"]}
EL = "particles/elements"
ENERGY = ("kinetic", "rotational", "gravitational", "elastic", "dissipated", "balance_error")


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Any, Any]]:
    """name -> (file, case, RunSummary)."""
    tmp = tmp_path_factory.mktemp("results")
    out = {}
    for name, overrides in RUNS.items():
        case = cem_core.load_case(name, overrides)
        path = tmp / f"{name}.h5"
        out[name] = (path, case, cem_core.run(case, path))
    return out


@pytest.fixture(params=sorted(RUNS))
def result(request: pytest.FixtureRequest, results: dict) -> tuple[Path, Any, Any]:
    return results[request.param]


def time_elements(f: h5py.File) -> dict[str, h5py.Group]:
    found: dict[str, h5py.Group] = {}

    def visit(name: str, obj: object) -> None:
        if isinstance(obj, h5py.Group) and isinstance(obj.get("value"), h5py.Dataset):
            found[name] = obj

    for root in ("particles", "observables"):
        f[root].visititems(lambda n, o, root=root: visit(f"{root}/{n}", o))
    return found


def test_file_passes_the_h5md_check_and_has_the_layout(result: tuple) -> None:
    path, case, summary = result
    assert summary.status == "complete"
    assert check_h5md(path) == []
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "complete" and f.attrs["message"] == "finished"
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/creator"].attrs["name"] == b"cem"
        assert f["h5md/creator"].attrs["version"] == cem_core.__version__.encode()
        assert f["h5md/modules/units"].attrs["system"] == "cgs"
        el = f[EL]
        assert int(el["box"].attrs["dimension"]) == 2
        assert [b.decode() for b in el["box"].attrs["boundary"]] == ["none", "none"]
        n = summary.n_elements
        for name in ("radius", "mass", "id", "species"):
            assert el[name].shape == (n,)
        np.testing.assert_array_equal(el["id"][()], np.arange(n))
        frames = el["position/value"].shape[0]
        assert el["position/value"].shape == el["velocity/value"].shape == (frames, n, 2)
        assert el["orientation/value"].shape == el["angular_velocity/value"].shape == (frames, n)
        assert {f"observables/energy/{e}" for e in ENERGY} <= set(time_elements(f))
        assert {"count", "bonded", "broken_points"} <= set(f["observables/contacts"])
        for wall in case.walls:
            assert {"position", "force"} <= set(f[f"observables/walls/{wall.name}"])
        breaks = f["events/breaks"]
        lengths = {len(breaks[c]) for c in ("step", "time", "i", "j", "x", "y", "mode", "width")}
        assert len(lengths) == 1
        assert set(np.unique(breaks["mode"][()])) <= {0, 1}
        assert f["parameters/case"].attrs["schema_version"] == "1"
        stored = cem_core.load_case(json.loads(f["parameters/case"][()]))
        assert stored.model_dump() == case.model_dump()


def test_time_elements_have_equal_lengths_and_consistent_clocks(result: tuple) -> None:
    path, case, summary = result
    with h5py.File(path, "r") as f:
        elements = time_elements(f)
        assert len(elements) >= 4 + len(ENERGY)
        for name, grp in elements.items():
            step, t, value = grp["step"][()], grp["time"][()], grp["value"]
            assert len(step) == len(t) == value.shape[0] >= 2, name
            assert np.all(np.diff(step) > 0), name
            np.testing.assert_allclose(t, step * summary.dt, rtol=1e-9, atol=1e-15, err_msg=name)
        position = elements[f"{EL}/position"]
        assert position["step"][-1] == summary.steps
        assert position["step"][0] == 0
        assert np.all(position["step"][:-1] % case.output.every == 0)


def test_xdmf_sidecar_opens_in_vtk_with_every_frame(result: tuple) -> None:
    import vtk  # declared test dependency: a missing vtk must fail, not skip
    from vtk.util.numpy_support import vtk_to_numpy

    path, _, summary = result
    xmf = path.with_suffix(".xmf")
    assert xmf.exists()
    errors: list[str] = []
    reader = vtk.vtkXdmfReader()
    reader.AddObserver("ErrorEvent", lambda obj, event: errors.append(event))
    reader.SetFileName(str(xmf))
    reader.UpdateInformation()
    times = list(
        reader.GetOutputInformation(0).Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS()) or []
    )
    with h5py.File(path, "r") as f:
        expected = f[f"{EL}/position/time"][()]
        last = f[f"{EL}/position/value"][-1]
        radius = f[f"{EL}/radius"][()]
    assert times == pytest.approx(list(expected), abs=0)
    reader.UpdateTimeStep(times[-1])
    grid = reader.GetOutputDataObject(0)
    assert not errors
    assert grid.GetNumberOfPoints() == summary.n_elements
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData())[:, :2], last)
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPointData().GetArray("radius")), radius)
    assert grid.GetPointData().GetArray("velocity") is not None


def test_provenance_holds_versions_and_the_time_step(result: tuple) -> None:
    import numba

    path, case, summary = result
    with h5py.File(path, "r") as f:
        prov = dict(f["parameters/provenance"].attrs)
    assert prov["cem_version"] == cem_core.__version__
    assert prov["numba_version"] == numba.__version__
    assert prov["numpy_version"] == np.__version__
    assert prov["python_version"].count(".") == 2
    assert prov["dt"] == summary.dt == case.dt
    assert prov["critical_dt"] == pytest.approx(cem_core.critical_dt(case), rel=1e-12)
    assert prov["dt_margin"] == pytest.approx(prov["critical_dt"] / prov["dt"], rel=1e-12)
    assert prov["dt_margin"] > 1.0
    assert prov["steps"] == summary.steps == round(case.duration / case.dt)
    assert prov["seed"] == case.seed and prov["threads"] == case.threads
    assert prov["wall_time_s"] > 0.0
