"""A checker of the layout :mod:`cem_core.io.h5md` writes: the H5MD 1.1 groups and attributes,
the status, the case, the particles' time elements and the contact network. It returns the
problems found, as text; a file cem wrote has none."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from cem_core.io import paths
from cem_core.io.h5md import STATUSES
from cem_core.io.paths import NETWORK_COLUMNS

__all__ = ["check_h5md"]


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _check_meta(f: h5py.File) -> list[str]:
    p: list[str] = []
    if "h5md" not in f:
        return ["missing group /h5md"]
    h5md = f["h5md"]
    version = h5md.attrs.get("version")
    if (
        version is None
        or np.asarray(version).dtype.kind not in "iu"
        or not np.array_equal(version, [1, 1])
    ):
        p.append(f"/h5md version must be integer [1, 1], got {version!r}")
    for grp, attrs in (("author", ("name",)), ("creator", ("name", "version"))):
        if grp not in h5md:
            p.append(f"missing group /h5md/{grp}")
        p += [
            f"/h5md/{grp} lacks attribute {a!r}"
            for a in attrs
            if grp in h5md and a not in h5md[grp].attrs
        ]
    if "modules/units" in h5md and "system" not in h5md["modules/units"].attrs:
        p.append("/h5md/modules/units lacks attribute 'system'")
    if _text(f.attrs.get(paths.STATUS, "")) not in STATUSES:
        p.append(f"root attribute {paths.STATUS} must be one of {STATUSES}")
    if paths.MESSAGE not in f.attrs:
        p.append(f"root attribute {paths.MESSAGE!r} missing")
    if paths.CASE not in f or paths.SCHEMA_VERSION not in f[paths.CASE].attrs:
        p.append(f"/{paths.CASE} with attribute {paths.SCHEMA_VERSION} missing")
    return p


def _check_particles(f: h5py.File) -> list[str]:
    p: list[str] = []
    for name, grp in f.get(paths.PARTICLES, {}).items():
        if not isinstance(grp, h5py.Group):
            continue
        where = f"/{paths.PARTICLES}/{name}"
        box = grp.get("box")
        if not isinstance(box, h5py.Group) or not {"dimension", "boundary"} <= set(box.attrs):
            p.append(f"{where}/box with attributes dimension and boundary missing")
        else:
            dim, bnd = int(box.attrs["dimension"]), [_text(b) for b in box.attrs["boundary"]]
            if len(bnd) != dim or not set(bnd) <= {"none", "periodic"}:
                p.append(f"{where}/box boundary {bnd} does not fit dimension {dim}")
        n = None
        for elem in paths.FRAME[:2]:  # position and velocity, which H5MD requires
            ds = grp.get(f"{elem}/{paths.VALUE}") if isinstance(grp.get(elem), h5py.Group) else None
            if ds is None:
                p.append(f"{where}/{elem} is not a time element")
            elif paths.UNIT not in ds.attrs:
                p.append(f"{where}/{elem}/{paths.VALUE} lacks a unit attribute")
            elif ds.ndim >= 2:
                n = ds.shape[1]
        for key, ds in grp.items():
            if isinstance(ds, h5py.Dataset) and n is not None and ds.shape[:1] != (n,):
                p.append(f"{where}/{key} has shape {ds.shape}, expected first axis {n}")
    return p


def _check_time_element(where: str, grp: h5py.Group) -> list[str]:
    value, step, time = grp[paths.VALUE], grp.get(paths.STEP), grp.get(paths.TIME)
    if not isinstance(step, h5py.Dataset) or step.dtype.kind not in "iu":
        return [f"{where}: time element needs an integer step dataset"]
    if step.ndim == 0:  # fixed step and time storage
        return []
    p = []
    for label, ds in ((paths.STEP, step), (paths.TIME, time)):
        if ds is None:
            continue
        if ds.shape != value.shape[:1]:
            p.append(f"{where}: {label} length {ds.shape} != value first axis {value.shape[:1]}")
        elif ds.shape[0] > 1 and np.any(np.diff(ds[()]) < 0):
            p.append(f"{where}: {label} is not monotonically increasing")
    return p


def _check_network(f: h5py.File) -> list[str]:
    """The contact network's table columns share one length, and every sample's rows lie
    in it, one sample after the other."""
    group = f.get(paths.NETWORK)
    if not isinstance(group, h5py.Group):
        return []
    where = f"/{paths.NETWORK}"
    lengths = {
        k: group[k].shape[0] for k in NETWORK_COLUMNS if isinstance(group.get(k), h5py.Dataset)
    }
    if len(lengths) != len(NETWORK_COLUMNS) or len(set(lengths.values())) != 1:
        return [f"{where} needs the columns {list(NETWORK_COLUMNS)} of equal length: {lengths}"]
    element = group.get(paths.NETWORK_ROWS)
    if not isinstance(element, h5py.Group) or paths.VALUE not in element:
        return [f"{where}/{paths.NETWORK_ROWS} is not a time element"]
    problems = _check_time_element(f"{where}/{paths.NETWORK_ROWS}", element)
    span = element[paths.VALUE][()]
    ends = span[:, 0] + span[:, 1] if span.ndim == 2 and span.shape[1:] == (2,) else None
    table = next(iter(lengths.values()))
    if ends is None or np.any(span < 0) or np.any(ends > table) or np.any(span[1:, 0] < ends[:-1]):
        problems.append(
            f"{where}/{paths.NETWORK_ROWS} spans do not follow one another within "
            f"the table of {table} rows"
        )
    return problems


def check_h5md(path: str | Path) -> list[str]:
    """Check an H5MD file against H5MD 1.1 and the cem layout; return the problems found
    (an empty list means valid). Checks /h5md metadata, root status, particle boxes,
    units on position/velocity, every time element (step/time/value lengths, monotonic
    step and time), equal lengths of the columns of each /events group, and the contact
    network's table and spans (when recorded). Opens without HDF5 file locking, so it also
    reads a file that a running writer holds open (as of that writer's last flush)."""
    try:
        f = h5py.File(path, "r", locking=False)
    except OSError as exc:
        return [f"cannot open {path}: {exc}"]
    with f:
        problems = _check_meta(f) + _check_particles(f)
        for root in (paths.PARTICLES, paths.OBSERVABLES):

            def visit(name: str, obj: object, root: str = root) -> None:
                if isinstance(obj, h5py.Group) and isinstance(obj.get(paths.VALUE), h5py.Dataset):
                    problems.extend(_check_time_element(f"/{root}/{name}", obj))

            if isinstance(f.get(root), h5py.Group):
                f[root].visititems(visit)
        for name, grp in f.get(paths.EVENTS, {}).items():
            cols = {k: d.shape for k, d in grp.items()} if isinstance(grp, h5py.Group) else {}
            if any(len(s) != 1 for s in cols.values()) or len(set(cols.values())) > 1:
                problems.append(
                    f"/{paths.EVENTS}/{name} columns must be 1-D of equal length: {cols}"
                )
        problems += _check_network(f)
    return problems
