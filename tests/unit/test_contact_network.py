"""The contact network in the H5MD file (writer, checker, reader) and in the XDMF sidecar,
read back with VTK's XDMF reader (the one ParaView uses)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from cem_core.io import paths
from cem_core.io.h5md_check import check_h5md
from cem_core.io.results import Results
from cem_core.io.xdmf import write_xdmf
from tests.unit.test_h5md import N, frames, new_writer
from tests.vtk_xdmf import blocks, read_xdmf


def network(rng: np.random.Generator, count: int) -> dict[str, np.ndarray]:
    """``count`` contacts between the N elements and wall 0 (j = -1)."""
    return {
        "i": rng.integers(0, N, count),
        "j": rng.choice([-1, *range(N)], count),
        "ends": rng.normal(size=(count, 2, 2)),
        "normal_force": rng.normal(size=count),
        "shear_force": rng.normal(size=count),
        "moment": rng.normal(size=count),
        "force": rng.normal(size=(count, 2)),
        "width": rng.uniform(0.01, 0.1, count),
        "bonded_width": rng.uniform(0, 0.01, count),
        "state": rng.integers(0, len(paths.NETWORK_STATES), count),
    }


COUNTS = (3, 0, 5, 4)  # contacts per sample: one sample has none


def write_networked(path: Path, seed: int = 3) -> tuple[list[dict], list[dict]]:
    rng = np.random.default_rng(seed)
    frame_rows = frames(rng, len(COUNTS))
    samples = [network(rng, c) for c in COUNTS]
    with new_writer(path, rng, flush_interval=1e9) as w:
        for fr, net in zip(frame_rows, samples, strict=True):
            w.append_frame(**fr)
            w.append_contact_network(fr["step"], fr["time"], net)
    return frame_rows, samples


def test_network_round_trips_and_checks(tmp_path: Path) -> None:
    path = tmp_path / "net.h5"
    frame_rows, samples = write_networked(path)
    assert check_h5md(path) == []
    with Results(path) as res:
        spans = res.network_samples()
        assert spans is not None
        assert spans.value[:, 1].tolist() == list(COUNTS)
        assert spans.value[:, 0].tolist() == np.cumsum((0, *COUNTS[:-1])).tolist()
        for k, (fr, net) in enumerate(zip(frame_rows, samples, strict=True)):
            got = res.contact_network(k)
            assert (got.step, got.time, len(got)) == (fr["step"], fr["time"], COUNTS[k])
            assert got.state_names == paths.NETWORK_STATES
            for c in got.COLUMNS:
                np.testing.assert_array_equal(getattr(got, c), net[c])
        with pytest.raises(IndexError, match="4 contact network samples"):
            res.contact_network(4)
    with h5py.File(path, "r") as f:
        assert f[f"{paths.NETWORK}/normal_force"].attrs[paths.UNIT] == "dyn/cm"
        assert f[f"{paths.NETWORK}/ends"].attrs[paths.UNIT] == "cm"


def test_no_network_leaves_no_trace(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    with new_writer(tmp_path / "plain.h5", rng) as w:
        for fr in frames(rng, 2):
            w.append_frame(**fr)
    with h5py.File(tmp_path / "plain.h5", "r") as f:
        assert paths.NETWORK not in f
    with Results(tmp_path / "plain.h5") as res:
        assert res.network_samples() is None and res.network_arrays() == {}
        with pytest.raises(IndexError):
            res.contact_network(0)
    assert 'Name="contacts"' not in (tmp_path / "plain.xmf").read_text()


def test_bad_network_rows_are_refused(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    w = new_writer(tmp_path / "bad.h5", rng)
    net = network(rng, 2)
    with pytest.raises(ValueError, match="ends has shape"):
        w.append_contact_network(0, 0.0, {**net, "ends": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="exactly the keys"):
        w.append_contact_network(0, 0.0, {k: v for k, v in net.items() if k != "moment"})
    with pytest.raises(ValueError, match="contact state"):
        w.append_contact_network(0, 0.0, {**net, "state": np.array([0, 9])})
    w.close("complete")


def test_checker_finds_spans_outside_the_table(tmp_path: Path) -> None:
    path = tmp_path / "net.h5"
    write_networked(path)
    with h5py.File(path, "r+") as f:
        f[f"{paths.NETWORK}/{paths.NETWORK_ROWS}/{paths.VALUE}"][-1] = (10, 5)
    assert any("spans" in p for p in check_h5md(path))


def test_xdmf_contacts_grid_reads_in_vtk(tmp_path: Path) -> None:
    from vtk.util.numpy_support import vtk_to_numpy

    path = tmp_path / "net.h5"
    frame_rows, samples = write_networked(path)
    reader, times = read_xdmf(tmp_path / "net.xmf")
    assert times == pytest.approx([fr["time"] for fr in frame_rows], abs=0)
    for k, net in enumerate(samples):
        reader.UpdateTimeStep(times[k])
        grids = blocks(reader)
        assert set(grids) == {"elements", "contacts"}
        assert grids["elements"].GetNumberOfPoints() == N
        lines = grids["contacts"]
        assert lines.GetNumberOfCells() == COUNTS[k]
        if not COUNTS[k]:
            continue
        points = vtk_to_numpy(lines.GetPoints().GetData())
        np.testing.assert_array_equal(points[:, :2], net["ends"].reshape(-1, 2))
        for c in range(COUNTS[k]):
            cell = lines.GetCell(c)
            assert cell.GetNumberOfPoints() == 2
            assert [cell.GetPointId(q) for q in (0, 1)] == [2 * c, 2 * c + 1]
        cd = lines.GetCellData()
        for name in set(paths.NETWORK_COLUMNS) - {"ends", "force"}:
            np.testing.assert_array_equal(vtk_to_numpy(cd.GetArray(name)), net[name])
        force = vtk_to_numpy(cd.GetArray("force"))  # a vector: z = 0
        np.testing.assert_array_equal(force, np.column_stack((net["force"], np.zeros(COUNTS[k]))))


def test_xdmf_names_the_hdf5_file_it_is_given(tmp_path: Path) -> None:
    path = tmp_path / "trajectory.h5"
    write_networked(path)
    xmf = write_xdmf(path, tmp_path / "job7-trajectory.xmf", h5_name="job7-trajectory.h5")
    text = xmf.read_text()
    assert "job7-trajectory.h5:/contact_network/ends" in text
    assert "trajectory.h5:" not in text.replace("job7-trajectory.h5:", "")
    path.rename(tmp_path / "job7-trajectory.h5")
    reader, times = read_xdmf(xmf)
    reader.UpdateTimeStep(times[0])
    assert blocks(reader)["contacts"].GetNumberOfCells() == COUNTS[0]
