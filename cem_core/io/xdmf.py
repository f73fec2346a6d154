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

A file with a contact network (output.contact_network) gets a second temporal collection,
``contacts``: per sample a ``Polyline`` topology of C two-node lines whose ``XY`` geometry
is the HyperSlab of the sample's rows of ``/contact_network/ends`` (the lines' nodes 2k and
2k + 1, which XDMF numbers so without a connectivity array), and cell-centred attributes
from the other columns (paths.NETWORK_COLUMNS; ``force`` a Vector, z = 0 in VTK). A sample
without contacts is a grid of one node and no cells: VTK's reader refuses a grid of no
nodes. The reader then gives a multiblock of two blocks, elements and contacts.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from cem_core.io import paths
from cem_core.io.results import Results, StoredArray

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


def _slab(
    parent: ET.Element,
    h5_name: str,
    stored: StoredArray,
    start: tuple[int, ...],
    count: tuple[int, ...],
    dims: tuple[int, ...],
) -> None:
    """HyperSlab ``start`` + ``count`` (unit stride) of ``stored``, of dimensions ``dims``."""
    slab = ET.SubElement(
        parent,
        "DataItem",
        ItemType="HyperSlab",
        Type="HyperSlab",
        Dimensions=" ".join(map(str, dims)),
    )
    rank = len(stored.shape)
    sel = ET.SubElement(slab, "DataItem", Dimensions=f"3 {rank}", Format="XML", NumberType="Int")
    sel.text = " ".join(map(str, (*start, *[1] * rank, *count)))
    _heavy(slab, h5_name, stored.path, stored.shape, stored.dtype)


def _frame_slab(parent: ET.Element, h5_name: str, stored: StoredArray, t: int) -> None:
    """HyperSlab of frame ``t`` of a [T][N](...) dataset."""
    rest = stored.shape[1:]
    _slab(parent, h5_name, stored, (t, *[0] * len(rest)), (1, *rest), rest)


def _temporal(domain: ET.Element, name: str) -> ET.Element:
    return ET.SubElement(
        domain, "Grid", Name=name, GridType="Collection", CollectionType="Temporal"
    )


def _uniform(collection: ET.Element, name: str, time: float) -> ET.Element:
    grid = ET.SubElement(collection, "Grid", Name=name, GridType="Uniform")
    ET.SubElement(grid, "Time", Value=repr(float(time)))
    return grid


def _elements(domain: ET.Element, res: Results, name: str) -> None:
    """The elements' temporal collection: a Polyvertex grid per frame."""
    arrays = res.element_arrays()
    times = res.frame_times()
    pos = arrays["position"]
    T, N = pos.shape[0], pos.shape[1]
    fixed = {k: arrays[k] for k in paths.FIXED if k in arrays}
    frame = {k: arrays[k] for k in _FRAME if k in arrays}
    collection = _temporal(domain, "elements")
    for t in range(T):
        grid = _uniform(collection, f"frame_{t}", times[t])
        ET.SubElement(
            grid,
            "Topology",
            TopologyType="Polyvertex",
            NumberOfElements=str(N),
            NodesPerElement="1",
        )
        _frame_slab(ET.SubElement(grid, "Geometry", GeometryType="XY"), name, pos, t)
        for key, stored in fixed.items():
            attr = ET.SubElement(grid, "Attribute", Name=key, AttributeType="Scalar", Center="Node")
            _heavy(attr, name, stored.path, stored.shape, stored.dtype)
        for key, stored in frame.items():
            attr = ET.SubElement(
                grid, "Attribute", Name=key, AttributeType=_FRAME[key], Center="Node"
            )
            _frame_slab(attr, name, stored, t)


def _network(domain: ET.Element, res: Results, name: str) -> None:
    """The contacts' temporal collection: a Polyline grid per sample (none unrecorded)."""
    samples = res.network_samples()
    if samples is None:
        return
    arrays = res.network_arrays()
    ends = arrays.pop("ends")
    collection = _temporal(domain, "contacts")
    for k, (first, count) in enumerate(samples.value.tolist()):
        grid = _uniform(collection, f"contacts_{k}", samples.time[k])
        ET.SubElement(
            grid,
            "Topology",
            TopologyType="Polyline",
            NumberOfElements=str(count),
            NodesPerElement="2",
        )
        geometry = ET.SubElement(grid, "Geometry", GeometryType="XY")
        if not count:
            ET.SubElement(geometry, "DataItem", Dimensions="1 2", Format="XML").text = "0 0"
            continue
        _slab(geometry, name, ends, (first, 0, 0), (count, 2, 2), (2 * count, 2))
        for key, stored in arrays.items():
            rest = stored.shape[1:]  # (2,) for a vector
            kind = "Vector" if rest else "Scalar"
            attr = ET.SubElement(grid, "Attribute", Name=key, AttributeType=kind, Center="Cell")
            _slab(attr, name, stored, (first, *[0] * len(rest)), (count, *rest), (count, *rest))


def write_xdmf(h5_path: Path, xmf_path: Path | None = None, h5_name: str | None = None) -> Path:
    """Write the XDMF sidecar of the H5MD file ``h5_path`` and return its path.

    It goes to ``xmf_path`` (default: ``<stem>.xmf`` beside the file) and names the HDF5
    file ``h5_name`` (default: the file's own name): the name the file has beside the
    sidecar, for a pair that is saved under other names (the job service). T and N are the
    shape of the positions; the frame times [s] are those of the frames. A file with no
    frames gets an empty temporal collection.
    """
    h5_path = Path(h5_path)
    xmf_path = h5_path.with_suffix(".xmf") if xmf_path is None else Path(xmf_path)
    name = h5_path.name if h5_name is None else h5_name
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    with Results(h5_path) as res:
        _elements(domain, res, name)
        _network(domain, res, name)
    ET.indent(root)
    tmp = xmf_path.with_suffix(".xmf.tmp")
    tmp.write_text('<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    tmp.replace(xmf_path)
    return xmf_path
