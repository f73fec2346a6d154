"""Results writer following H5MD 1.1 (h5md/h5md ``releases/h5md-1.1.0.mdwn``), CGS units.

Layout (the contract the job service, the client and users' scripts rely on)::

    /                       +status ("running"|"complete"|"failed"|"cancelled"), +message
    /h5md                   +version=[1,1]; author(+name); creator(+name="cem", +version)
         /modules/units     +version=[1,0], +system="cgs"
    /particles/elements     box(+dimension=2, +boundary=["none","none"])
        position, velocity  time elements, value [T][N][2]  (cm, cm s-1)
        orientation         time element, value [T][N]      (rad)
        angular_velocity    time element, value [T][N]      (rad s-1)
        radius, mass        [N] (cm, g);  id [N] int64;  species [N] int32
    /observables/<path>     time elements; one append_observables() call shares step/time
    /events/breaks          step, time, i, j, x, y, mode, width: equal-length 1-D datasets
    /contact_network        +state_names; rows: time element, value [T][2] (first row,
                            count) of each sample's contacts in the table i, j, ends,
                            normal_force, ... (paths.NETWORK_COLUMNS); only with
                            output.contact_network
    /parameters/case        case JSON (+schema_version); /parameters/provenance (+attrs)
    /parameters/preparation, /parameters/specimen   attributes, when the case has them

The names are declared in :mod:`cem_core.io.paths`, which the reader
(:mod:`cem_core.io.results`) shares.

Elements sampled together hard-link one ``step`` (int64) and one ``time`` (float64, s).
Appended rows are buffered in memory and reach the file in blocks of about one chunk, only
inside :meth:`H5MDWriter.flush` (which also runs when a buffer fills, when a row is appended
``flush_interval`` seconds after the last flush, and in ``close``): one resize per block,
and between flushes the file on disk stays as the last flush left it. Whatever was flushed
stays readable if the process dies. The file uses the default (earliest) HDF5 format, so
no superblock flag blocks opening it after a crash.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType

import h5py
import numpy as np

from cem_core.errors import RunCancelled
from cem_core.io import paths
from cem_core.io.paths import BREAK_COLUMNS, NETWORK_COLUMNS
from cem_core.io.xdmf import write_xdmf

__all__ = ["FINAL_STATUSES", "STATUSES", "H5MDWriter", "chunk_shape"]

STATUSES = ("running", "complete", "failed", "cancelled")
FINAL_STATUSES = STATUSES[1:]
_CHUNK_TARGET = 128 * 1024  # bytes per chunk aimed at (the contract wants 10 KiB - 1 MiB)
_UNIT = h5py.string_dtype("ascii")


def chunk_shape(row_shape: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    """Chunk for an appendable dataset of rows ``row_shape``: about 128 KiB, at most 1 MiB.

    Small rows are stacked along the time axis; a row larger than the target gets one
    chunk per sample, split along the element axis.
    """
    row = tuple(max(1, d) for d in row_shape)
    row_bytes = itemsize * math.prod(row)
    if row_bytes <= _CHUNK_TARGET:
        return (_CHUNK_TARGET // row_bytes, *row)
    inner = itemsize * math.prod(row[1:])
    return (1, max(1, min(row[0], _CHUNK_TARGET // inner)), *row[1:])


def _fixed(text: str) -> np.ndarray:
    """Scalar fixed-length string, as H5MD wants for author/creator attributes."""
    raw = text.encode("utf-8")
    return np.array(raw, dtype=f"S{max(1, len(raw))}")


def _appendable(
    group: h5py.Group, name: str, row_shape: tuple[int, ...], dtype: type, unit: str | None
) -> h5py.Dataset:
    dt = np.dtype(dtype)
    ds = group.create_dataset(
        name,
        shape=(0, *row_shape),
        maxshape=(None, *row_shape),
        dtype=dt,
        chunks=chunk_shape(row_shape, dt.itemsize),
        compression="gzip",
        compression_opts=4,
        shuffle=True,
    )
    if unit:
        ds.attrs.create(paths.UNIT, unit, dtype=_UNIT)
    return ds


class _Series:
    """Datasets growing together along axis 0, buffered and written one block at a time."""

    def __init__(self, datasets: dict[str, h5py.Dataset]) -> None:
        self.datasets = datasets
        self.pending: dict[str, list[np.ndarray]] = {k: [] for k in datasets}
        self.n_pending = 0
        self.limit = min(d.chunks[0] for d in datasets.values())
        self.rows = {k: (d.shape[1:], d.dtype) for k, d in datasets.items()}
        self.last: tuple[int, float] | None = None  # (step, time) of the latest sample

    def add(self, rows: dict[str, np.ndarray]) -> bool:
        """Queue rows (arrays with a leading sample axis); True when a block is due."""
        for key, arr in rows.items():
            self.pending[key].append(arr)
        self.n_pending += len(next(iter(rows.values())))
        return self.n_pending >= self.limit

    @property
    def total(self) -> int:
        """Rows written and queued."""
        return next(iter(self.datasets.values())).shape[0] + self.n_pending

    def write(self) -> None:
        if not self.n_pending:
            return
        for key, ds in self.datasets.items():
            block = np.concatenate(self.pending[key])
            start = ds.shape[0]
            ds.resize(start + len(block), axis=0)
            ds[start:] = block
            self.pending[key].clear()
        self.n_pending = 0


def _time_element_group(
    parent: h5py.Group,
    names: list[str],
    row_shapes: list[tuple[int, ...]],
    dtypes: list[type],
    units: list[str | None],
) -> _Series:
    """Create time elements ``names`` under ``parent`` sharing (hard-linking) step and time."""
    datasets: dict[str, h5py.Dataset] = {}
    for k, (name, shape, dtype, unit) in enumerate(
        zip(names, row_shapes, dtypes, units, strict=True)
    ):
        grp = parent.create_group(name)
        if k == 0:
            datasets["step"] = _appendable(grp, paths.STEP, (), np.int64, None)
            datasets["time"] = _appendable(grp, paths.TIME, (), np.float64, "s")
        else:
            grp[paths.STEP], grp[paths.TIME] = datasets["step"], datasets["time"]
        datasets[name] = _appendable(grp, paths.VALUE, shape, dtype, unit)
    return _Series(datasets)


def _network_series(f: h5py.File) -> tuple[_Series, _Series]:
    """The contact network's groups (paths.NETWORK): its rows time element and its table."""
    group = f.create_group(paths.NETWORK)
    group.attrs[paths.STATE_NAMES] = np.array([s.encode() for s in paths.NETWORK_STATES])
    rows = _time_element_group(group, [paths.NETWORK_ROWS], [(2,)], [np.int64], [None])
    table = _Series(
        {k: _appendable(group, k, shape, t, u) for k, (t, shape, u) in NETWORK_COLUMNS.items()}
    )
    return rows, table


def _network_rows(rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The columns of one sample of the contact network, checked and copied."""
    if set(rows) != set(NETWORK_COLUMNS):
        raise ValueError(f"contact network rows need exactly the keys {sorted(NETWORK_COLUMNS)}")
    out = {k: np.array(rows[k], dtype=t, copy=True) for k, (t, _, _) in NETWORK_COLUMNS.items()}
    count = len(out["i"])
    for k, (_, shape, _) in NETWORK_COLUMNS.items():
        if out[k].shape != (count, *shape):
            raise ValueError(
                f"contact network {k} has shape {out[k].shape}, expected {(count, *shape)}"
            )
    if not np.isin(out["state"], range(len(paths.NETWORK_STATES))).all():
        raise ValueError(f"contact state must be a code of {paths.NETWORK_STATES}")
    return out


class H5MDWriter:
    """Write one CEM run to an H5MD 1.1 file; see the module docstring for the layout.

    Fixed per-element data: ``radius`` [cm], ``mass`` [g], ``ids`` (int64) and ``species``
    (int32), each of length N >= 1. ``case_json`` is the case document stored verbatim.
    ``flush_interval`` [s] bounds how long appended rows may stay only in memory.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        radius: np.ndarray,
        mass: np.ndarray,
        ids: np.ndarray,
        species: np.ndarray,
        case_json: str,
        schema_version: str,
        creator_version: str,
        author: str = "cem",
        flush_interval: float = 30.0,
    ) -> None:
        values = (radius, mass, ids, species)  # in the order of paths.FIXED
        types = ((np.float64, "cm"), (np.float64, "g"), (np.int64, None), (np.int32, None))
        fixed = {n: (v, *t) for n, v, t in zip(paths.FIXED, values, types, strict=True)}
        arrays = {k: np.asarray(v, dtype=t) for k, (v, t, _) in fixed.items()}
        self.n = len(arrays["radius"])
        if self.n < 1 or any(a.shape != (self.n,) for a in arrays.values()):
            raise ValueError("radius, mass, ids and species must be 1-D of one length N >= 1")
        self.path = Path(path)
        self.flush_interval = float(flush_interval)
        self._closed = False
        self._f = h5py.File(self.path, "w")
        f = self._f
        f.attrs[paths.STATUS], f.attrs[paths.MESSAGE] = "running", ""
        h5md = f.create_group("h5md")
        h5md.attrs["version"] = np.array([1, 1], dtype=np.int32)
        h5md.create_group("author").attrs["name"] = _fixed(author)
        creator = h5md.create_group("creator")
        creator.attrs["name"], creator.attrs["version"] = _fixed("cem"), _fixed(creator_version)
        units = h5md.create_group("modules/units")
        units.attrs["version"] = np.array([1, 0], dtype=np.int32)
        units.attrs["system"] = "cgs"
        elements = f.create_group(paths.ELEMENTS)
        box = elements.create_group("box")
        box.attrs["dimension"] = np.int32(2)
        box.attrs["boundary"] = np.array([b"none", b"none"], dtype="S4")
        for name, (_, _, unit) in fixed.items():
            ds = elements.create_dataset(name, data=arrays[name])
            if unit:
                ds.attrs.create(paths.UNIT, unit, dtype=_UNIT)
        self._frames = _time_element_group(
            elements,
            list(paths.FRAME),
            [(self.n, 2), (self.n, 2), (self.n,), (self.n,)],
            [np.float64] * 4,
            ["cm", "cm s-1", "rad", "rad s-1"],
        )
        self._observables: dict[tuple[str, tuple[str, ...]], _Series] = {}
        self._observable_owner: dict[str, tuple[str, tuple[str, ...]]] = {}
        self._network: tuple[_Series, _Series] | None = None  # on the first sample
        breaks = f.create_group(paths.BREAKS)
        breaks.attrs[paths.MODE_NAMES] = np.array([m.encode() for m in paths.BREAK_MODES])
        self._breaks = _Series(
            {k: _appendable(breaks, k, (), t, u) for k, (t, u) in BREAK_COLUMNS.items()}
        )
        case = f.create_dataset(paths.CASE, data=case_json, dtype=h5py.string_dtype("utf-8"))
        case.attrs[paths.SCHEMA_VERSION] = schema_version
        f.create_group(paths.PROVENANCE)
        self._last_flush = _time.monotonic()
        self.flush()

    # -- appends -------------------------------------------------------------------------
    def append_frame(
        self,
        step: int,
        time: float,
        position: np.ndarray,
        velocity: np.ndarray,
        orientation: np.ndarray,
        angular_velocity: np.ndarray,
    ) -> None:
        """Queue one frame: position [cm] and velocity [cm/s] (N, 2), orientation [rad] and
        angular_velocity [rad/s] (N,), at integer ``step`` and ``time`` [s]."""
        rows = dict(
            zip(paths.FRAME, (position, velocity, orientation, angular_velocity), strict=True)
        )
        self._check_open()
        out = {}
        for name, arr in rows.items():
            a = np.array(arr, dtype=np.float64, copy=True)
            expected = self._frames.rows[name][0]
            if a.shape != expected:
                raise ValueError(f"{name} has shape {a.shape}, expected {expected}")
            out[name] = a[None]
        self._add(self._frames, step, time, out)

    def append_observables(
        self,
        group: str,
        step: int,
        time: float,
        values: dict[str, float | np.ndarray],
        units: dict[str, str],
    ) -> None:
        """Queue one sample of the observables ``values`` under ``/observables/<group>/``.

        Names may be nested (``"top/force"``). All names of one call share step and time;
        the set of names of a group must stay the same from call to call (a disjoint set
        becomes a second, independently sampled series). ``units`` maps a name to its unit
        string (e.g. ``"erg"``); names without a unit get none, extra keys are ignored. The
        dtype and shape of each value are fixed by the first call: integers are stored as
        int64, anything else as float64.
        """
        self._check_open()
        if not values:
            raise ValueError("append_observables needs at least one value")
        group = group.strip("/")
        names = tuple(sorted(values))
        key = (group, names)
        arrays = {n: np.asarray(values[n]) for n in names}
        series = self._observables.get(key)
        if series is None:
            taken = [n for n in names if f"{group}/{n}" in self._observable_owner]
            if taken:
                raise ValueError(
                    f"observables {taken} of group {group!r} are already sampled "
                    "together with a different set of names"
                )
            parent = self._f.require_group(
                f"{paths.OBSERVABLES}/{group}" if group else paths.OBSERVABLES
            )
            dtypes = [np.int64 if arrays[n].dtype.kind in "biu" else np.float64 for n in names]
            series = _time_element_group(
                parent,
                list(names),
                [arrays[n].shape for n in names],
                dtypes,
                [units.get(n) for n in names],
            )
            self._observables[key] = series
            self._observable_owner.update({f"{group}/{n}": key for n in names})
            self._f.flush()
        out = {}
        for n in names:
            shape, dtype = series.rows[n]
            if arrays[n].shape != shape:
                raise ValueError(
                    f"observable {group}/{n} has shape {arrays[n].shape}, expected {shape}"
                )
            if dtype.kind == "i" and arrays[n].dtype.kind not in "biu":
                raise ValueError(f"observable {group}/{n} was integer, got {arrays[n].dtype}")
            out[n] = np.array(arrays[n], dtype=dtype, copy=True)[None]
        self._add(series, step, time, out)

    def append_breaks(self, rows: dict[str, np.ndarray]) -> None:
        """Queue bond-failure events: equal-length 1-D arrays ``step``, ``time`` [s], ``i``,
        ``j`` (-1 - wall_index for walls), ``x``, ``y`` [cm], ``mode`` (0 tension, eq. 7;
        1 slip, eq. 6) and ``width`` [cm]. Zero rows are allowed."""
        self._check_open()
        if set(rows) != set(BREAK_COLUMNS):
            raise ValueError(f"break rows need exactly the keys {sorted(BREAK_COLUMNS)}")
        out = {
            k: np.array(rows[k], dtype=t, copy=True).reshape(-1)
            for k, (t, _) in BREAK_COLUMNS.items()
        }
        if len({len(a) for a in out.values()}) != 1:
            raise ValueError("break columns must have equal lengths")
        if not np.isin(out["mode"], (0, 1)).all():
            raise ValueError("break mode must be 0 (tension) or 1 (slip)")
        if len(out["step"]):
            self._queue(self._breaks, out)

    def append_contact_network(self, step: int, time: float, rows: dict[str, np.ndarray]) -> None:
        """Queue one sample of the contact network: the columns of paths.NETWORK_COLUMNS,
        each with one row per contact (zero rows are allowed), at ``step`` and ``time`` [s].
        The group is created by the first sample: a run that records none has none."""
        self._check_open()
        out = _network_rows(rows)
        if self._network is None:
            self._network = _network_series(self._f)
            self._f.flush()
        series, table = self._network
        first = table.total
        if len(out["i"]):
            self._queue(table, out)
        span = np.array([[first, len(out["i"])]], dtype=np.int64)
        self._add(series, step, time, {paths.NETWORK_ROWS: span})

    def _add(self, series: _Series, step: int, time: float, rows: dict[str, np.ndarray]) -> None:
        sample = (int(step), float(time))
        if series.last is not None and (sample[0] < series.last[0] or sample[1] < series.last[1]):
            raise ValueError(f"step/time {sample} is before the previous sample {series.last}")
        series.last = sample
        rows["step"] = np.array([sample[0]], dtype=np.int64)
        rows["time"] = np.array([sample[1]], dtype=np.float64)
        self._queue(series, rows)

    def _queue(self, series: _Series, rows: dict[str, np.ndarray]) -> None:
        due = series.add(rows)
        if due or _time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    # -- metadata and lifetime ---------------------------------------------------------
    def set_provenance(self, **attrs: str | int | float | bool) -> None:
        """Store scalar provenance (code version, host, seed, ...) as attributes of
        ``/parameters/provenance``; ``set_provenance(**flat_dict)`` works for any keys."""
        self._check_open()
        target = self._f[paths.PROVENANCE].attrs
        for key, val in attrs.items():
            if not isinstance(val, str | int | float | bool | np.number | np.bool_):
                raise TypeError(f"provenance {key!r} must be a str or a number, got {type(val)}")
            target[key] = val
        self._f.flush()

    def set_preparation(self, **figures: float) -> None:
        """The packing at the bonding instant (:func:`cem_core.preparation.figures`), as
        attributes of ``/parameters/preparation``."""
        self._attributes(paths.PREPARATION, {k: float(v) for k, v in figures.items()})

    def set_specimen(self, **figures: float) -> None:
        """The specimen when loading started (:meth:`cem_core.recorder.Recorder.loading`),
        as attributes of ``/parameters/specimen``."""
        self._attributes(paths.SPECIMEN, figures)

    def _attributes(self, where: str, values: dict[str, float]) -> None:
        """Set ``values`` as attributes of the group ``where`` (created if absent)."""
        self._check_open()
        group = self._f.require_group(where)
        for key, val in values.items():
            group.attrs[key] = val
        self._f.flush()

    def set_warnings(self, text: str) -> None:
        """Root attribute ``warnings``: what a reader must know about the results' trust."""
        self._check_open()
        self._f.attrs[paths.WARNINGS] = text
        self._f.flush()

    def write_state(
        self,
        group: str,
        arrays: dict[str, np.ndarray],
        attrs: dict[str, str | int | float],
        column_names: Mapping[str, Sequence[str]] | None = None,
    ) -> None:
        """Replace ``group`` by ``arrays`` (datasets by path under it, written uncompressed
        and exactly) and scalar ``attrs``: a state written once, not a time series.
        ``column_names`` (by dataset path) names the data columns of a dataset's last axis,
        in its attribute ``column_names``."""
        self._check_open()
        if group in self._f:
            del self._f[group]
        grp = self._f.create_group(group)
        for name, arr in arrays.items():
            grp.create_dataset(name, data=np.asarray(arr))
        for name, names in (column_names or {}).items():
            grp[name].attrs[paths.COLUMN_NAMES] = np.array([n.encode() for n in names])
        for key, val in attrs.items():
            grp.attrs[key] = val
        self._f.flush()

    def flush(self) -> None:
        """Write all buffered rows and flush HDF5 to disk; the file is then consistent."""
        self._check_open()
        for series in (
            self._frames,
            self._breaks,
            *self._observables.values(),
            *(self._network or ()),
        ):
            series.write()
        self._f.flush()
        self._last_flush = _time.monotonic()

    def close(self, status: str, message: str = "") -> None:
        """Write what is buffered, set the final ``status`` and ``message``, close the file
        and write the XDMF sidecar ``<stem>.xmf``. A second call does nothing."""
        if self._closed:
            return
        if status not in FINAL_STATUSES:
            raise ValueError(f"status must be one of {FINAL_STATUSES}, got {status!r}")
        try:
            self.flush()
            self._f.attrs[paths.STATUS], self._f.attrs[paths.MESSAGE] = status, message
        finally:
            self._closed = True
            self._f.close()
        write_xdmf(self.path)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"H5MD file {self.path} is already closed")

    def __enter__(self) -> H5MDWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close("complete")
            return
        status = "cancelled" if isinstance(exc, RunCancelled | KeyboardInterrupt) else "failed"
        try:
            self.close(status, f"{type(exc).__name__}: {exc}")
        except Exception as close_exc:  # keep the original error; note why closing failed
            exc.add_note(f"closing {self.path} also failed: {close_exc!r}")
