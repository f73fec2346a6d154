"""XDMF sidecar so that ParaView (``vtkXdmfReader``) opens an H5MD trajectory directly.

The ``.xmf`` holds no data: a temporal collection of Uniform grids, one per frame, each a
``Polyvertex`` topology of N nodes whose ``XY`` geometry is a HyperSlab into
``<file>.h5:/particles/elements/position/value`` (relative file name, so the pair can be
moved together). Node-centred attributes: ``radius`` [cm], ``mass`` [g], ``id``,
``species`` (fixed datasets), ``velocity`` [cm/s], ``orientation`` [rad] and
``angular_velocity`` [rad/s] (HyperSlabs of the frame).

``velocity`` is written as a ``Vector`` attribute of 2 components per node (the data as
stored). VTK's XDMF reader turns a 2-component vector into a 3-component VTK vector with
z = 0, which ParaView's glyph and stream filters accept; the unit tests check this. We do
not use an XDMF ``Function`` (JOIN with a zero column): the XDMF 2 expression parser
evaluates ``JOIN($0, $1, 0 * $0 + c)`` incorrectly, which makes functions a fragile choice.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from cem_core.io import paths
from cem_core.io.results import Results

__all__ = ["write_xdmf"]

# the frame values drawn as attributes (position is the geometry), by XDMF attribute type
_FRAME = {"velocity": "Vector", "orientation": "Scalar", "angular_velocity": "Scalar"}


def _number_type(dtype: np.dtype) -> dict[str, str]:
    kind = {"f": "Float", "i": "Int", "u": "UInt"}[dtype.kind]
    return {"NumberType": kind, "Precision": str(dtype.itemsize)}


def _heavy(
    parent: ET.Element, h5_name: str, path: str, shape: tuple[int, ...], dtype: np.dtype
) -> ET.Element:
    item = ET.SubElement(
        parent,
        "DataItem",
        Dimensions=" ".join(map(str, shape)),
        Format="HDF",
        **_number_type(dtype),
    )
    item.text = f"{h5_name}:{path}"
    return item


def _frame_slab(
    parent: ET.Element, h5_name: str, path: str, shape: tuple[int, ...], dtype: np.dtype, t: int
) -> None:
    """HyperSlab of frame ``t`` of a [T][N](...) dataset ``path``."""
    rank = len(shape)
    slab = ET.SubElement(
        parent,
        "DataItem",
        ItemType="HyperSlab",
        Type="HyperSlab",
        Dimensions=" ".join(map(str, shape[1:])),
    )
    sel = ET.SubElement(slab, "DataItem", Dimensions=f"3 {rank}", Format="XML", NumberType="Int")
    start, stride, count = [t] + [0] * (rank - 1), [1] * rank, [1, *shape[1:]]
    sel.text = " ".join(map(str, start + stride + count))
    _heavy(slab, h5_name, path, shape, dtype)


def write_xdmf(h5_path: Path) -> Path:
    """Write ``<stem>.xmf`` next to the H5MD file ``h5_path`` and return its path.

    T and N are the shape of the positions; the frame times [s] are those of the frames. A
    file with no frames gets an empty temporal collection.
    """
    h5_path = Path(h5_path)
    xmf_path = h5_path.with_suffix(".xmf")
    name = h5_path.name
    with Results(h5_path) as res:
        arrays = res.element_arrays()
        times = res.frame_times()
    pos = arrays["position"]
    T, N = pos.shape[0], pos.shape[1]
    fixed = {k: arrays[k] for k in paths.FIXED if k in arrays}
    frame = {k: arrays[k] for k in _FRAME if k in arrays}
    root = ET.Element("Xdmf", Version="3.0")
    collection = ET.SubElement(
        ET.SubElement(root, "Domain"),
        "Grid",
        Name="elements",
        GridType="Collection",
        CollectionType="Temporal",
    )
    for t in range(T):
        grid = ET.SubElement(collection, "Grid", Name=f"frame_{t}", GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(times[t])))
        ET.SubElement(
            grid,
            "Topology",
            TopologyType="Polyvertex",
            NumberOfElements=str(N),
            NodesPerElement="1",
        )
        geometry = ET.SubElement(grid, "Geometry", GeometryType="XY")
        _frame_slab(geometry, name, pos.path, pos.shape, pos.dtype, t)
        for key, stored in fixed.items():
            attr = ET.SubElement(grid, "Attribute", Name=key, AttributeType="Scalar", Center="Node")
            _heavy(attr, name, stored.path, stored.shape, stored.dtype)
        for key, stored in frame.items():
            attr = ET.SubElement(
                grid, "Attribute", Name=key, AttributeType=_FRAME[key], Center="Node"
            )
            _frame_slab(attr, name, stored.path, stored.shape, stored.dtype, t)
    ET.indent(root)
    tmp = xmf_path.with_suffix(".xmf.tmp")
    tmp.write_text('<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    tmp.replace(xmf_path)
    return xmf_path
