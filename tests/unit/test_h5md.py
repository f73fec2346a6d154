"""H5MD 1.1 results writer, its structure checker, and the XDMF sidecar (read with VTK)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from cem_core.errors import RunCancelled
from cem_core.io.h5md import H5MDWriter, chunk_shape
from cem_core.io.h5md_check import check_h5md
from cem_core.io.paths import BREAK_COLUMNS
from cem_core.io.xdmf import write_xdmf
from tests.vtk_xdmf import read_xdmf

REPO = Path(__file__).resolve().parents[2]
N, T = 5, 7
EL = "particles/elements"
ENERGY_UNITS = {
    "kinetic": "erg",
    "rotational": "erg",
    "gravitational": "erg",
    "elastic": "erg",
    "dissipated": "erg",
    "balance_error": "erg",
}


def fixed(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "radius": rng.uniform(0.5, 1.5, N),
        "mass": rng.uniform(1, 5, N),
        "ids": np.arange(100, 100 + N),
        "species": rng.integers(0, 3, N),
    }


def new_writer(path: Path, rng: np.random.Generator, **kw: object) -> H5MDWriter:
    return H5MDWriter(
        path,
        **fixed(rng),
        case_json='{"name": "test"}',
        schema_version="1.0",
        creator_version="0.1.0",
        author="Tester",
        **kw,
    )


def frames(rng: np.random.Generator, n: int = T) -> list[dict]:
    return [
        {
            "step": 10 * t,
            "time": 1e-3 * t,
            "position": rng.normal(size=(N, 2)),
            "velocity": rng.normal(size=(N, 2)),
            "orientation": rng.normal(size=N),
            "angular_velocity": rng.normal(size=N),
        }
        for t in range(n)
    ]


def breaks(rng: np.random.Generator, n: int = 3) -> dict[str, np.ndarray]:
    return {
        "step": np.arange(n) * 10,
        "time": np.arange(n) * 1e-3,
        "i": rng.integers(0, N, n),
        "j": np.array([1, -1, -2][:n]),
        "x": rng.normal(size=n),
        "y": rng.normal(size=n),
        "mode": np.array([0, 1, 0][:n]),
        "width": rng.uniform(0, 0.1, n),
    }


def write_run(path: Path, seed: int = 0, status: str = "complete") -> dict:
    """Write T frames, observables and 3 breaks; return what was written."""
    rng = np.random.default_rng(seed)
    w = new_writer(path, rng)
    data = {
        "frames": frames(rng),
        "energy": [],
        "walls": [],
        "breaks": breaks(rng),
        "fixed": fixed(np.random.default_rng(seed)),
    }
    for fr in data["frames"]:
        w.append_frame(**fr)
        energy = {k: float(rng.normal()) for k in ENERGY_UNITS}
        walls = {"top/position": rng.normal(size=2), "top/force": rng.normal(size=2)}
        w.append_observables("energy", fr["step"], fr["time"], energy, ENERGY_UNITS)
        w.append_observables(
            "walls", fr["step"], fr["time"], walls, {"top/position": "cm", "top/force": "dyn"}
        )
        w.append_observables(
            "contacts", fr["step"], fr["time"], {"count": 4, "bonded": 3, "broken_points": 2}, {}
        )
        w.append_observables(
            "ph",
            fr["step"],
            fr["time"],
            {"height": 1.0, "load": 2.0},
            {"height": "cm", "load": "dyn"},
        )
        data["energy"].append(energy)
        data["walls"].append(walls)
    w.append_breaks(data["breaks"])
    w.append_breaks({k: np.zeros(0, dtype=t) for k, (t, _) in BREAK_COLUMNS.items()})
    w.set_provenance(host="node1", seed=seed, threads=4, dt=1e-6, jit=True)
    w.close(status, "done")
    return data


def test_checker_accepts_written_file_and_layout_attributes(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    write_run(path)
    assert check_h5md(path) == []
    with h5py.File(path, "r") as f:
        h5md = f["h5md"]
        assert h5md.attrs["version"].dtype == np.int32
        assert h5md.attrs["version"].tolist() == [1, 1]
        assert h5md["author"].attrs["name"] == b"Tester"
        assert h5md["creator"].attrs["name"] == b"cem"
        assert h5md["creator"].attrs["version"] == b"0.1.0"
        assert h5md["modules/units"].attrs["system"] == "cgs"
        box = f[f"{EL}/box"]
        assert box.attrs["dimension"] == 2
        assert box.attrs["boundary"].tolist() == [b"none", b"none"]
        units = {
            "position": "cm",
            "velocity": "cm s-1",
            "orientation": "rad",
            "angular_velocity": "rad s-1",
        }
        for name, unit in units.items():
            assert f[f"{EL}/{name}/value"].attrs["unit"] == unit
            assert f[f"{EL}/{name}/time"].attrs["unit"] == "s"
        assert f[f"{EL}/radius"].attrs["unit"] == "cm"
        assert f[f"{EL}/mass"].attrs["unit"] == "g"
        assert f[f"{EL}/id"].dtype == np.int64 and f[f"{EL}/species"].dtype == np.int32
        assert f["observables/energy/kinetic/value"].attrs["unit"] == "erg"
        assert f["observables/walls/top/force/value"].attrs["unit"] == "dyn"
        assert "unit" not in f["observables/contacts/count/value"].attrs
        assert f["observables/contacts/count/value"].dtype == np.int64
        assert f["events/breaks"].attrs["mode_names"].tolist() == [b"tension", b"slip"]
        assert f["events/breaks/mode"].dtype == np.int8
        assert f["parameters/case"][()].decode() == '{"name": "test"}'
        assert f["parameters/case"].attrs["schema_version"] == "1.0"
        prov = f["parameters/provenance"].attrs
        assert (prov["host"], prov["seed"], prov["dt"], bool(prov["jit"])) == (
            "node1",
            0,
            1e-6,
            True,
        )
        assert (f.attrs["status"], f.attrs["message"]) == ("complete", "done")


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        (lambda f: f["h5md"].attrs.__setitem__("version", [1, 0]), "version"),
        (lambda f: f["h5md"].attrs.__delitem__("version"), "version"),
        (lambda f: f["h5md/creator"].attrs.__delitem__("version"), "creator"),
        (lambda f: f.__delitem__("h5md/author"), "author"),
        (lambda f: f[f"{EL}/box"].attrs.__setitem__("boundary", [b"none"]), "box"),
        (lambda f: f[f"{EL}/box"].attrs.__delitem__("dimension"), "box"),
        (lambda f: f[f"{EL}/position/value"].attrs.__delitem__("unit"), "unit"),
        (lambda f: f[f"{EL}/velocity/value"].attrs.__delitem__("unit"), "unit"),
        (lambda f: f[f"{EL}/position/step"].__setitem__(3, -5), "monotonic"),
        (lambda f: f[f"{EL}/velocity/value"].resize(T - 1, axis=0), "length"),
        (lambda f: f["observables/energy/kinetic/time"].resize(T + 2, axis=0), "length"),
        (lambda f: f["events/breaks/x"].resize(1, axis=0), "equal length"),
        (lambda f: f.attrs.__setitem__("status", "weird"), "status"),
        (
            lambda f: f.__delitem__(f"{EL}/radius") or f[EL].create_dataset("radius", data=[1.0]),
            "radius",
        ),
    ],
)
def test_checker_reports_damage(
    tmp_path: Path, damage: Callable[[h5py.File], object], expected: str
) -> None:
    path = tmp_path / "run.h5"
    write_run(path)
    with h5py.File(path, "r+") as f:
        damage(f)
    problems = check_h5md(path)
    assert problems, "damaged file passed the checker"
    assert any(expected in p for p in problems), problems


def test_checker_reports_missing_h5md_and_unreadable(tmp_path: Path) -> None:
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = 1
    assert "missing group /h5md" in check_h5md(plain)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    assert check_h5md(junk)[0].startswith("cannot open")


def test_round_trip_exact_and_hard_links(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    data = write_run(path, seed=3)
    fr = data["frames"]
    with h5py.File(path, "r") as f:
        el = f[EL]
        for name in ("position", "velocity", "orientation", "angular_velocity"):
            np.testing.assert_array_equal(el[f"{name}/value"][()], [x[name] for x in fr])
            assert el[f"{name}/step"].dtype == np.int64
        np.testing.assert_array_equal(el["position/step"][()], [x["step"] for x in fr])
        np.testing.assert_array_equal(el["position/time"][()], [x["time"] for x in fr])
        for key, name in (
            ("radius", "radius"),
            ("mass", "mass"),
            ("ids", "id"),
            ("species", "species"),
        ):
            np.testing.assert_array_equal(el[name][()], data["fixed"][key])
        for name in ENERGY_UNITS:
            np.testing.assert_array_equal(
                f[f"observables/energy/{name}/value"][()], [e[name] for e in data["energy"]]
            )
        np.testing.assert_array_equal(
            f["observables/walls/top/force/value"][()], [w["top/force"] for w in data["walls"]]
        )
        assert f["observables/contacts/broken_points/value"][()].tolist() == [2] * T
        for key, col in data["breaks"].items():
            np.testing.assert_array_equal(f[f"events/breaks/{key}"][()], col)
        # hard links: one object, four links, for the frame elements' step and time
        for axis in ("step", "time"):
            infos = [
                h5py.h5o.get_info(el[f"{n}/{axis}"].id)
                for n in ("position", "velocity", "orientation", "angular_velocity")
            ]
            assert len({i.addr for i in infos}) == 1 and infos[0].rc == 4
            assert el[f"position/{axis}"] == el[f"velocity/{axis}"]
        energy = [h5py.h5o.get_info(f[f"observables/energy/{n}/step"].id) for n in ENERGY_UNITS]
        assert len({i.addr for i in energy}) == 1 and energy[0].rc == len(ENERGY_UNITS)
        assert f["observables/walls/top/position/time"] == f["observables/walls/top/force/time"]
        assert f["observables/energy/kinetic/step"] != f["observables/ph/height/step"]


def test_many_frames_cross_chunk_boundaries(tmp_path: Path) -> None:
    path = tmp_path / "long.h5"
    rng = np.random.default_rng(5)
    n_frames = 4000  # more than one chunk of position rows (1638 for N = 5)
    pos = rng.normal(size=(n_frames, N, 2))
    with new_writer(path, rng) as w:
        for t in range(n_frames):
            w.append_frame(t, t * 1e-4, pos[t], pos[t], pos[t, :, 0], pos[t, :, 1])
            w.append_observables("ph", t, t * 1e-4, {"height": pos[t, 0, 0]}, {"height": "cm"})
            if t == 2500:
                with h5py.File(path, "r") as f:  # a full chunk was written without flush()
                    assert f[f"{EL}/position/value"].shape[0] >= 1638
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(f[f"{EL}/position/value"][()], pos)
        np.testing.assert_array_equal(f["observables/ph/height/value"][()], pos[:, 0, 0])
        assert f[f"{EL}/position/step"][-1] == n_frames - 1
    assert check_h5md(path) == []


CRASH = """
import os, sys
import numpy as np
from cem_core.io.h5md import H5MDWriter
rng = np.random.default_rng(0)
w = H5MDWriter(sys.argv[1], radius=np.ones(5), mass=np.ones(5), ids=np.arange(5),
               species=np.zeros(5, int), case_json="{}", schema_version="1",
               creator_version="0.1.0", flush_interval=3600)
for t in range(9):
    if t == 7:
        w.flush()
    w.append_frame(t, 0.1 * t, rng.normal(size=(5, 2)), rng.normal(size=(5, 2)),
                   rng.normal(size=5), rng.normal(size=5))
    w.append_observables("energy", t, 0.1 * t, {"kinetic": 1.0 * t}, {"kinetic": "erg"})
os._exit(3)  # die without closing: no atexit, no finalizers
"""


def run_python(code: str, *args: str) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_flushed_frames_survive_a_crash(tmp_path: Path) -> None:
    path = tmp_path / "crash.h5"
    proc = run_python(CRASH, str(path))
    assert proc.returncode == 3, proc.stderr
    assert check_h5md(path) == []
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "running"
        assert f[f"{EL}/position/value"].shape == (7, 5, 2)
        assert f[f"{EL}/position/step"][()].tolist() == list(range(7))
        assert f["observables/energy/kinetic/value"][()].tolist() == [float(t) for t in range(7)]


def test_status_running_cancelled_failed(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    w = new_writer(tmp_path / "open.h5", rng)
    w.append_frame(**frames(rng, 1)[0])
    w.flush()
    with h5py.File(tmp_path / "open.h5", "r") as f:
        assert f.attrs["status"] == "running"
        assert f[f"{EL}/position/value"].shape == (1, N, 2)
    # another process (e.g. the job service) can check the file while the writer holds it
    proc = run_python(
        "import sys; from cem_core.io.h5md_check import check_h5md; print(check_h5md(sys.argv[1]))",
        str(tmp_path / "open.h5"),
    )
    assert proc.stdout.strip() == "[]", proc.stdout + proc.stderr
    w.close("cancelled", "user asked")
    w.close("complete")  # idempotent: the first final status stays
    assert w.closed
    with h5py.File(tmp_path / "open.h5", "r") as f:
        assert (f.attrs["status"], f.attrs["message"]) == ("cancelled", "user asked")
    assert check_h5md(tmp_path / "open.h5") == []
    assert (tmp_path / "open.xmf").exists()

    with pytest.raises(ZeroDivisionError), new_writer(tmp_path / "fail.h5", rng) as w:
        w.append_frame(**frames(rng, 1)[0])
        _ = 1 / 0
    with h5py.File(tmp_path / "fail.h5", "r") as f:
        assert f.attrs["status"] == "failed"
        assert "ZeroDivisionError" in f.attrs["message"]
        assert f[f"{EL}/position/value"].shape == (1, N, 2)  # buffered frame was written
    assert check_h5md(tmp_path / "fail.h5") == []

    with pytest.raises(RunCancelled), new_writer(tmp_path / "stop.h5", rng):
        raise RunCancelled("should_stop")
    with h5py.File(tmp_path / "stop.h5", "r") as f:
        assert f.attrs["status"] == "cancelled"

    with new_writer(tmp_path / "ok.h5", rng):
        pass
    with h5py.File(tmp_path / "ok.h5", "r") as f:
        assert f.attrs["status"] == "complete"


def test_invalid_input_is_rejected(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    w = new_writer(tmp_path / "bad.h5", rng)
    fr = frames(rng, 2)
    with pytest.raises(ValueError, match="position"):
        w.append_frame(**{**fr[0], "position": np.zeros((N + 1, 2))})
    w.append_frame(**fr[1])
    with pytest.raises(ValueError, match="step"):
        w.append_frame(**fr[0])
    w.append_observables("energy", 0, 0.0, {"kinetic": 1.0, "elastic": 2.0}, ENERGY_UNITS)
    with pytest.raises(ValueError, match="different set"):
        w.append_observables("energy", 1, 0.1, {"kinetic": 1.0}, ENERGY_UNITS)
    with pytest.raises(ValueError, match="shape"):
        w.append_observables("energy", 1, 0.1, {"kinetic": [1.0, 2.0], "elastic": 2.0}, {})
    with pytest.raises(ValueError, match="keys"):
        w.append_breaks({"step": [1]})
    with pytest.raises(ValueError, match="equal"):
        w.append_breaks({**breaks(rng), "x": np.zeros(2)})
    with pytest.raises(ValueError, match="mode"):
        w.append_breaks({**breaks(rng), "mode": np.array([0, 2, 1])})
    with pytest.raises(TypeError):
        w.set_provenance(bad=[1, 2])
    with pytest.raises(ValueError, match="status"):
        w.close("running")
    w.close("complete")
    with pytest.raises(ValueError, match="closed"):
        w.append_frame(**fr[1])
    with pytest.raises(ValueError):
        H5MDWriter(
            tmp_path / "n.h5",
            radius=np.ones(3),
            mass=np.ones(2),
            ids=np.arange(3),
            species=np.zeros(3),
            case_json="{}",
            schema_version="1",
            creator_version="0",
        )


def test_compression_and_chunks(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    write_run(path)
    appendable: list[str] = []

    def visit(name: str, obj: object) -> None:
        if isinstance(obj, h5py.Dataset) and obj.maxshape and obj.maxshape[0] is None:
            appendable.append(name)
            assert obj.compression == "gzip" and obj.compression_opts == 4, name
            assert obj.shuffle, name
            assert obj.chunks is not None, name
            nbytes = obj.dtype.itemsize * int(np.prod(obj.chunks))
            assert 10 * 1024 <= nbytes <= 1024 * 1024, (name, obj.chunks)
            assert obj.maxshape[1:] == obj.shape[1:], name

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    assert {
        f"{EL}/position/value",
        "events/breaks/mode",
        "observables/walls/top/force/value",
    } <= set(appendable)
    assert any(name.endswith("/step") for name in appendable)  # hard links: visited once
    # large frames are split along the element axis, never above 1 MiB
    for n in (1, 1000, 10**5, 10**7):
        chunks = chunk_shape((n, 2), 8)
        assert 8 * np.prod(chunks) <= 1024 * 1024 and chunks[2] == 2 and chunks[1] <= n
        assert 8 * np.prod(chunks) >= min(10 * 1024, 8 * n * 2)


def test_xdmf_sidecar_reads_in_vtk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from vtk.util.numpy_support import vtk_to_numpy

    path = tmp_path / "run.h5"
    data = write_run(path, seed=7)
    xmf = tmp_path / "run.xmf"
    assert xmf.exists() and write_xdmf(path) == xmf
    assert "run.h5:/particles/elements/position/value" in xmf.read_text()
    assert str(tmp_path) not in xmf.read_text()  # relative file name
    monkeypatch.chdir(tmp_path.parent)  # relative names resolve against the .xmf, not cwd
    reader, times = read_xdmf(xmf)
    assert times == pytest.approx([fr["time"] for fr in data["frames"]], abs=0)
    for t in (0, T - 1):
        reader.UpdateTimeStep(times[t])
        grid = reader.GetOutputDataObject(0)
        assert grid.GetNumberOfPoints() == N
        points = vtk_to_numpy(grid.GetPoints().GetData())
        np.testing.assert_array_equal(points[:, :2], data["frames"][t]["position"])
        np.testing.assert_array_equal(points[:, 2], 0.0)
        pd = grid.GetPointData()
        names = {pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())}
        assert {"radius", "velocity", "orientation", "angular_velocity"} <= names
        np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("radius")), data["fixed"]["radius"])
        vel = vtk_to_numpy(pd.GetArray("velocity"))
        assert vel.shape == (N, 3)
        np.testing.assert_array_equal(vel[:, :2], data["frames"][t]["velocity"])
        np.testing.assert_array_equal(vel[:, 2], 0.0)
        for name in ("orientation", "angular_velocity"):
            np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray(name)), data["frames"][t][name])


def test_xdmf_without_frames(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    new_writer(tmp_path / "empty.h5", rng).close("failed", "died before the first frame")
    text = (tmp_path / "empty.xmf").read_text()
    assert 'CollectionType="Temporal"' in text and "frame_0" not in text
    assert check_h5md(tmp_path / "empty.h5") == []
