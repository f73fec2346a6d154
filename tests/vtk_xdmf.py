"""Reading an XDMF sidecar with VTK's XDMF reader, the one ParaView uses (a declared test
dependency: a missing vtk must fail, not skip)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np


def read_xdmf(path: Path) -> tuple[Any, list[float]]:
    """The reader of ``path``, informed, and its time steps; no error may be reported."""
    import vtk

    errors: list[str] = []
    reader = vtk.vtkXdmfReader()
    reader.AddObserver("ErrorEvent", lambda obj, event: errors.append(event))
    reader.SetFileName(str(path))
    reader.UpdateInformation()
    key = vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS()
    times = list(reader.GetOutputInformation(0).Get(key) or [])
    assert not errors, f"{path}: {errors}"
    return reader, times


def blocks(reader: Any) -> dict[str, Any]:
    """The reader's output by the name of each XDMF grid (one grid: "elements")."""
    import vtk

    out = reader.GetOutputDataObject(0)
    if not out.IsA("vtkMultiBlockDataSet"):
        return {"elements": out}
    name = vtk.vtkCompositeDataSet.NAME()
    return {
        out.GetMetaData(int(b)).Get(name): out.GetBlock(int(b))
        for b in range(out.GetNumberOfBlocks())
    }


def assert_opens_beside(xmf: Path) -> None:
    """``xmf`` opens in VTK with the HDF5 file it names beside it, and at its last time
    gives the file's elements: every position and radius (and, with a contact network, as
    many line cells as the file's last sample)."""
    from vtk.util.numpy_support import vtk_to_numpy

    h5 = xmf.parent / xmf.read_text().split('Format="HDF"', 1)[1].split(">", 1)[1].split(":")[0]
    reader, times = read_xdmf(xmf)
    with h5py.File(h5, "r") as f:
        assert times == list(f["particles/elements/position/time"][()])
        last = f["particles/elements/position/value"][-1]
        radius = f["particles/elements/radius"][()]
        spans = f["contact_network/rows/value"][()] if "contact_network" in f else None
    reader.UpdateTimeStep(times[-1])
    grids = blocks(reader)
    elements = grids["elements"]
    np.testing.assert_array_equal(vtk_to_numpy(elements.GetPoints().GetData())[:, :2], last)
    np.testing.assert_array_equal(vtk_to_numpy(elements.GetPointData().GetArray("radius")), radius)
    if spans is not None:
        assert grids["contacts"].GetNumberOfCells() == spans[-1, 1]
