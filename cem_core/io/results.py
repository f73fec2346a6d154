"""Reading a result file: the one reader of the layout that :mod:`cem_core.io.h5md` writes.

Plots, ``cem info``, the job service's outputs, benchmarks and scripts read results through
:class:`Results`, which takes every path from :mod:`cem_core.io.paths`, so no caller spells
an HDF5 path. What a run may leave out (a case without a P-H probe, frames switched off,
files from before an output existed) reads as ``None`` or as empty, never as an error; a
file that is missing, damaged or not a cem result raises
:class:`~cem_core.errors.ResultFileError`, whose message names the file.

Files are opened without HDF5 file locking, so a file that a running writer holds open can
be read as of that writer's last flush. Every record has ``to_pandas()`` where pandas is
installed (the ``pandas`` extra); the public entry is :func:`cem_core.results.open`, and the
layout is docs/RESULTS.md.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, ClassVar

import h5py
import numpy as np

from cem_core.errors import ResultFileError
from cem_core.io import paths
from cem_core.strength import StressStrain, stress_strain

__all__ = [
    "Breaks",
    "ContactNetwork",
    "Frame",
    "Group",
    "PHCurve",
    "Results",
    "Series",
    "StoredArray",
    "StressStrain",
    "WallRecord",
    "broken_counts",
    "pandas",
    "strength_figures",
]

LEGACY_FORCE_UNIT = "dyn"
"""What files before the per-unit-depth labels called a force; read as FORCE_UNIT."""
FORCE_UNIT = "dyn/cm"

FrameIndex = slice | Sequence[int] | np.ndarray
"""Frames to read: a slice, or increasing frame indices."""

_POSITION = paths.element("position")  # the frames' step and time are the positions'


def _member(element: str, name: str) -> str:
    """``value``, ``step`` or ``time`` of a time element."""
    return f"{element}/{name}"


def pandas() -> Any:
    """The pandas module, or ImportError naming the extra that installs it."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError(
            "to_pandas() needs pandas: pip install 'cem[pandas]' (or pip install pandas)"
        ) from None
    return pd


def _columns(name: str, value: np.ndarray) -> dict[str, np.ndarray]:
    """A value array as table columns: ``name`` for a scalar per row, ``name_x``/``name_y``
    for a 2-vector, ``name_0``... otherwise."""
    if value.ndim == 1:
        return {name: value}
    flat = value.reshape(len(value), -1)
    suffixes = ("x", "y") if flat.shape[1] == 2 else [str(k) for k in range(flat.shape[1])]
    return {f"{name}_{s}": flat[:, k] for k, s in enumerate(suffixes)}


def _native(value: Any) -> Any:
    """An attribute value as plain Python (str, int, float, bool, list)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [_native(v) for v in value.tolist()]
    return value.item() if isinstance(value, np.generic) else value


@dataclass(frozen=True, eq=False)
class Series:
    """One recorded quantity: ``value[k]`` was sampled at ``step[k]`` and ``time[k]`` [s]."""

    step: np.ndarray
    time: np.ndarray
    value: np.ndarray
    unit: str | None

    def __len__(self) -> int:
        return len(self.time)

    def at(self, t: float) -> np.ndarray:
        """The sample nearest time ``t`` [s] (the series must not be empty)."""
        return self.value[int(np.argmin(np.abs(self.time - t)))]

    def to_pandas(self, name: str = "value") -> Any:
        """A DataFrame: step, time [s] and the value (``name``; ``name_x``, ``name_y`` for a
        vector)."""
        return pandas().DataFrame(
            {"step": self.step, "time": self.time, **_columns(name, self.value)}
        )


class Group(dict[str, Series]):
    """Observables sampled together (energy, contacts), by name."""

    def to_pandas(self) -> Any:
        """One DataFrame: step, time [s] and a column for each member (empty without any)."""
        if not self:
            return pandas().DataFrame({"step": [], "time": []})
        first = next(iter(self.values()))
        columns = {"step": first.step, "time": first.time}
        for name, series in self.items():
            columns.update(_columns(name, series.value))
        return pandas().DataFrame(columns)


@dataclass(frozen=True, eq=False)
class PHCurve:
    """The P-H probe: the loading wall's gap to the base (``height``) and its normal load,
    from the start of loading. ``travel`` [cm] is how far the wall has moved by then; files
    written before it was recorded have None."""

    step: np.ndarray
    time: np.ndarray
    height: np.ndarray
    load: np.ndarray
    travel: np.ndarray | None
    height_unit: str
    load_unit: str

    def to_pandas(self) -> Any:
        """A DataFrame: step, time [s], height [cm], load [dyn/cm] and travel [cm]."""
        columns = {"step": self.step, "time": self.time, "height": self.height}
        columns |= {"load": self.load, "travel": self.travel}
        return pandas().DataFrame(columns)


@dataclass(frozen=True, eq=False)
class WallRecord:
    """What was recorded of one wall; a quantity the file lacks is None (``active`` was
    recorded only from a later version on)."""

    position: Series | None
    force: Series | None
    active: Series | None

    def to_pandas(self) -> Any:
        """A DataFrame: step, time [s], position_x/y [cm], force_x/y [dyn/cm], active."""
        recorded = [(n, s) for n, s in vars(self).items() if s is not None]
        if not recorded:
            return pandas().DataFrame({"step": [], "time": []})
        columns = {"step": recorded[0][1].step, "time": recorded[0][1].time}
        for name, series in recorded:
            columns.update(_columns(name, series.value))
        return pandas().DataFrame(columns)


@dataclass(frozen=True, eq=False)
class Frame:
    """The elements at one frame, in the case's numbering. Orientation and angular velocity
    are None in files that lack them."""

    index: int
    step: int
    time: float
    position: np.ndarray
    velocity: np.ndarray
    orientation: np.ndarray | None
    angular_velocity: np.ndarray | None

    def to_pandas(self) -> Any:
        """One row per element: position_x/y [cm], velocity_x/y [cm/s], orientation [rad],
        angular_velocity [rad/s] (those the file holds)."""
        columns: dict[str, np.ndarray] = {}
        for name in paths.FRAME:
            value = getattr(self, name)
            if value is not None:
                columns.update(_columns(name, value))
        return pandas().DataFrame(columns)


@dataclass(frozen=True, eq=False)
class Breaks:
    """The bond-failure events, one row per failed point: where (``x``, ``y`` [cm]), between
    elements ``i`` and ``j`` (``j = -1 - w`` for wall ``w``), in which mode (an index into
    ``mode_names``) and over what ``width`` [cm]."""

    COLUMNS: ClassVar[tuple[str, ...]] = tuple(paths.BREAK_COLUMNS)

    step: np.ndarray
    time: np.ndarray
    i: np.ndarray
    j: np.ndarray
    x: np.ndarray
    y: np.ndarray
    mode: np.ndarray
    width: np.ndarray
    mode_names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.step)

    def columns(self) -> dict[str, np.ndarray]:
        """The table's columns in the file's order (COLUMNS)."""
        return {c: getattr(self, c) for c in self.COLUMNS}

    def pairs(self, mode: str | None = None, until: float = math.inf) -> np.ndarray:
        """(K, 2) distinct element pairs (i, j), i < j, with a point that failed (in
        ``mode``, if given) up to time ``until`` [s]; element-wall contacts are left out."""
        keep = (self.j >= 0) & (self.time <= until)
        if mode is not None:
            keep &= self.mode == self.mode_names.index(mode)
        pairs = np.stack([self.i[keep], self.j[keep]], axis=1)
        return np.unique(pairs, axis=0) if len(pairs) else np.zeros((0, 2), np.int64)

    def broken_contacts(self, until: float = math.inf) -> dict[str, int]:
        """The element pairs with a failed point, by mode, and in all (``contacts``; a pair
        that failed in both modes counts in each)."""
        counts = {m: len(self.pairs(m, until)) for m in self.mode_names}
        return counts | {"contacts": len(self.pairs(until=until))}

    def to_pandas(self) -> Any:
        """The table as a DataFrame (COLUMNS), ``mode`` as its name (a categorical)."""
        columns = self.columns()
        columns["mode"] = pandas().Categorical.from_codes(
            self.mode.astype(np.int64), categories=list(self.mode_names)
        )
        return pandas().DataFrame(columns)


@dataclass(frozen=True, eq=False)
class ContactNetwork:
    """The contacts in touch at one sample of output.contact_network, a row each, with the
    columns of :data:`cem_core.io.paths.NETWORK_COLUMNS` (their units and meaning are
    there); ``state`` is an index into ``state_names``."""

    COLUMNS: ClassVar[tuple[str, ...]] = tuple(paths.NETWORK_COLUMNS)

    index: int
    step: int
    time: float
    i: np.ndarray
    j: np.ndarray
    ends: np.ndarray
    normal_force: np.ndarray
    shear_force: np.ndarray
    moment: np.ndarray
    force: np.ndarray
    width: np.ndarray
    bonded_width: np.ndarray
    state: np.ndarray
    state_names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.i)


@dataclass(frozen=True)
class StoredArray:
    """Where a per-element array lives in the file, for writers that refer to the data
    instead of copying it (the XDMF sidecar): absolute HDF5 path, shape and dtype."""

    path: str
    shape: tuple[int, ...]
    dtype: np.dtype


def broken_counts(breaks: Breaks | None, failed: Series | None) -> dict[str, int]:
    """The element pairs failed, by mode and in all (:meth:`Breaks.broken_contacts`), with
    ``tension`` the last sample of the tally ``failed`` where there is one (recorded without
    the break log, and carried across a restart); ``{"tension": n}`` from the tally alone,
    {} from neither."""
    counts = {} if breaks is None else breaks.broken_contacts()
    if failed is not None and len(failed.value):
        counts["tension"] = int(failed.value[-1])
    return counts


def strength_figures(curve: StressStrain | None, broken: dict[str, int]) -> dict[str, Any]:
    """The specimen test's figures, under RunSummary's names: specimen_width and
    specimen_height [cm], ucs [dyn/cm^2], strain_at_peak [-], e50 [dyn/cm^2] and
    peak_reached of ``curve`` (absent without one), and ``broken`` as broken_contacts."""
    figures: dict[str, Any] = {"broken_contacts": broken}
    if curve is not None:
        figures |= {"specimen_width": curve.width, "specimen_height": curve.height}
        figures |= {"ucs": curve.ucs, "strain_at_peak": curve.strain_at_peak}
        figures |= {"e50": curve.e50, "peak_reached": curve.peak_reached}
    return figures


class Results:
    """An open result file; use it as a context manager, or call :meth:`close`.

    Raises ResultFileError when ``path`` does not exist, is not HDF5 (or is damaged), or has
    no elements group, which every file cem writes has from its first flush.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._f = h5py.File(self.path, "r", locking=False)
        except OSError as exc:
            if exc.errno:  # the system refused the file: missing, a directory, no permission
                why = os.strerror(exc.errno)
            else:  # HDF5 did: not its format, or cut short
                why = f"not an HDF5 file, or a damaged one ({exc})"
            raise ResultFileError(f"{self.path}: {why}") from None
        if not isinstance(self._f.get(paths.ELEMENTS), h5py.Group):
            self._f.close()
            raise ResultFileError(f"{self.path}: not a cem result file (no /{paths.ELEMENTS})")

    # -- lifetime --------------------------------------------------------------------------
    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> Results:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- access, with h5py's errors turned into ours -------------------------------------
    @contextmanager
    def _reading(self, what: str) -> Iterator[None]:
        try:
            yield
        except (OSError, KeyError) as exc:  # what h5py raises for damaged or missing data
            raise ResultFileError(f"{self.path}: cannot read {what} ({exc})") from None

    def _has(self, where: str) -> bool:
        with self._reading(f"/{where}"):
            return where in self._f

    def _read(self, where: str, selection: Any = ()) -> np.ndarray:
        with self._reading(f"/{where}"):
            return self._f[where][selection]

    def _attrs(self, where: str) -> dict[str, Any]:
        """The attributes of ``where`` as plain Python, in the file's order ({} if absent)."""
        if not self._has(where):
            return {}
        with self._reading(f"the attributes of /{where}"):
            return {k: _native(v) for k, v in self._f[where].attrs.items()}

    def _root(self, name: str) -> Any:
        """Root attribute ``name`` as plain Python (None if absent)."""
        with self._reading(f"the root attribute {name!r}"):
            value = self._f.attrs.get(name)
        return None if value is None else _native(value)

    def _series(self, element: str) -> Series | None:
        """The time element ``element`` (a group path), or None when the file lacks it."""
        value = _member(element, paths.VALUE)
        if not self._has(value):
            return None
        with self._reading(f"the unit of /{value}"):
            unit = self._f[value].attrs.get(paths.UNIT)
        return Series(
            step=self._read(_member(element, paths.STEP)),
            time=self._read(_member(element, paths.TIME)),
            value=self._read(value),
            unit=None if unit is None else _native(unit),
        )

    def _observables(self, group: str) -> Group:
        """Every time element of an observable group, by name (empty if not recorded)."""
        where = f"{paths.OBSERVABLES}/{group}"
        if not self._has(where):
            return Group()
        with self._reading(f"/{where}"):
            names = list(self._f[where])
        found = {n: self._series(paths.observable(group, n)) for n in names}
        return Group({n: s for n, s in found.items() if s is not None})

    # -- the run -------------------------------------------------------------------------
    @property
    def status(self) -> str:
        """The run's state: running, complete, failed or cancelled ("" if it has none)."""
        return str(self._root(paths.STATUS) or "")

    @property
    def message(self) -> str:
        """Why the run ended as it did (the stop reason, or the error)."""
        return str(self._root(paths.MESSAGE) or "")

    @property
    def warnings(self) -> str | None:
        """What a reader must know about the results' trust, if anything (allow_unstable)."""
        text = self._root(paths.WARNINGS)
        return None if text is None else str(text)

    def case(self) -> dict[str, Any]:
        """The case document the run was given ({} if the file holds none that parses)."""
        if not self._has(paths.CASE):
            return {}
        try:
            doc = json.loads(self._read(paths.CASE))
        except ValueError:
            return {}
        return doc if isinstance(doc, dict) else {}

    def provenance(self) -> dict[str, Any]:
        """Versions, seed, threads, dt and its margin, steps, wall time..., as plain Python."""
        return self._attrs(paths.PROVENANCE)

    def preparation(self) -> dict[str, float]:
        """The packing at the bonding instant ({} for a case without a preparation)."""
        return self._attrs(paths.PREPARATION)

    def specimen(self) -> dict[str, float]:
        """The specimen when loading started: width and height H0 [cm], step and time [s]
        ({} for a case without a P-H probe, or a file from before it was recorded)."""
        return self._attrs(paths.SPECIMEN)

    # -- elements and frames -------------------------------------------------------------
    @property
    def n_elements(self) -> int:
        with self._reading(f"/{paths.element('radius')}"):
            return int(self._f[paths.element("radius")].shape[0])

    def radius(self) -> np.ndarray:
        """Element radii [cm], in the case's numbering."""
        return self._read(paths.element("radius"))

    def species(self) -> np.ndarray:
        """Each element's material, an index into the scene's materials, in case numbering."""
        return self._read(paths.element("species"))

    def frame_times(self) -> np.ndarray:
        """The time [s] of every frame (empty when the run wrote none)."""
        where = _member(_POSITION, paths.TIME)
        return self._read(where) if self._has(where) else np.zeros(0)

    @property
    def n_frames(self) -> int:
        where = _member(_POSITION, paths.TIME)
        if not self._has(where):
            return 0
        with self._reading(f"/{where}"):
            return int(self._f[where].shape[0])

    def frame(self, k: int) -> Frame:
        """Frame ``k`` (negative counts from the end); IndexError if there is no such frame."""
        n = self.n_frames
        try:
            index = range(n)[k]
        except IndexError:
            raise IndexError(f"{self.path} has {n} frames, not frame {k}") from None

        def value(name: str) -> np.ndarray:
            return self._read(_member(paths.element(name), paths.VALUE), index)

        def optional(name: str) -> np.ndarray | None:
            return value(name) if self._has(_member(paths.element(name), paths.VALUE)) else None

        return Frame(
            index=index,
            step=int(self._read(_member(_POSITION, paths.STEP), index)),
            time=float(self._read(_member(_POSITION, paths.TIME), index)),
            position=value("position"),
            velocity=value("velocity"),
            orientation=optional("orientation"),
            angular_velocity=optional("angular_velocity"),
        )

    def positions(self, frames: FrameIndex = slice(None)) -> np.ndarray:
        """Element centres [cm] at ``frames``: [T'][N][2]."""
        return self._read(_member(_POSITION, paths.VALUE), frames)

    def velocities(self, frames: FrameIndex = slice(None)) -> np.ndarray:
        """Element velocities [cm/s] at ``frames``: [T'][N][2]."""
        return self._read(_member(paths.element("velocity"), paths.VALUE), frames)

    def element_arrays(self) -> dict[str, StoredArray]:
        """The fixed per-element datasets and the frame values the file holds, by name
        (paths.FIXED and paths.FRAME, in that order)."""
        wanted = [(name, paths.element(name)) for name in paths.FIXED]
        wanted += [(name, _member(paths.element(name), paths.VALUE)) for name in paths.FRAME]
        return self._stored(wanted)

    def _stored(self, wanted: list[tuple[str, str]]) -> dict[str, StoredArray]:
        """Where each (name, path) of ``wanted`` that the file holds lives, by name."""
        arrays = {}
        for name, where in wanted:
            if self._has(where):
                with self._reading(f"/{where}"):
                    ds = self._f[where]
                    arrays[name] = StoredArray(f"/{where}", ds.shape, ds.dtype)
        return arrays

    # -- the contact network -------------------------------------------------------------
    def network_samples(self) -> Series | None:
        """The contact network's samples: ``value[k]`` is (first row, count) of sample k's
        contacts in the table (None when output.contact_network was off)."""
        return self._series(f"{paths.NETWORK}/{paths.NETWORK_ROWS}")

    def contact_network(self, k: int) -> ContactNetwork:
        """Sample ``k`` of the contact network (negative counts from the end); IndexError if
        the file has no such sample (none at all without output.contact_network)."""
        samples = self.network_samples()
        n = 0 if samples is None else len(samples)
        try:
            index = range(n)[k]
        except IndexError:
            raise IndexError(f"{self.path} has {n} contact network samples, not {k}") from None
        assert samples is not None
        first, count = (int(v) for v in samples.value[index])
        rows = slice(first, first + count)
        names = self._attrs(paths.NETWORK).get(paths.STATE_NAMES, list(paths.NETWORK_STATES))
        return ContactNetwork(
            index=index,
            step=int(samples.step[index]),
            time=float(samples.time[index]),
            **{c: self._read(f"{paths.NETWORK}/{c}", rows) for c in ContactNetwork.COLUMNS},
            state_names=tuple(names),
        )

    def network_arrays(self) -> dict[str, StoredArray]:
        """The contact network's table columns, by name ({} when not recorded)."""
        return self._stored([(c, f"{paths.NETWORK}/{c}") for c in paths.NETWORK_COLUMNS])

    # -- observables and events ----------------------------------------------------------
    def ph(self) -> PHCurve | None:
        """The P-H curve, or None when the case had no P-H probe."""
        height = self._series(paths.observable(paths.PH, paths.PH_HEIGHT))
        load = self._series(paths.observable(paths.PH, paths.PH_LOAD))
        if height is None or load is None:
            return None
        travel = self._series(paths.observable(paths.PH, paths.PH_TRAVEL))
        return PHCurve(
            step=load.step,
            time=load.time,
            height=height.value,
            load=load.value,
            travel=None if travel is None else travel.value,
            height_unit=height.unit or "cm",
            load_unit=FORCE_UNIT if load.unit in (None, LEGACY_FORCE_UNIT) else load.unit,
        )

    def stress_strain(self) -> StressStrain | None:
        """sigma = P / w against eps = (H0 - H) / H0 (:mod:`cem_core.strength`), or None
        without a P-H curve or a recorded specimen of positive width and height."""
        ph, specimen = self.ph(), self.specimen()
        width, height = specimen.get("width", 0.0), specimen.get("height", 0.0)
        if ph is None or width <= 0.0 or height <= 0.0:
            return None
        return stress_strain(ph.time, ph.height, ph.load, width, height)

    def strength(self) -> dict[str, Any]:
        """This file's specimen-test figures (:func:`strength_figures`); a continued run's
        whole are :func:`cem_core.lineage.strength`'s."""
        return strength_figures(self.stress_strain(), self.broken_contacts())

    def broken_contacts(self) -> dict[str, int]:
        """This file's failed element pairs (:func:`broken_counts`; the tally ``failed``
        is recorded with output.contacts)."""
        failed = self._series(paths.observable(paths.CONTACTS, "failed"))
        return broken_counts(self.breaks(), failed)

    def energy(self) -> Group:
        """Every energy term the run recorded [erg/cm] (empty if output.energy was off)."""
        return self._observables(paths.ENERGY)

    def contacts(self) -> Group:
        """The contact tallies (:data:`cem_core.io.paths.CONTACT_TALLIES`; empty if not
        recorded)."""
        return self._observables(paths.CONTACTS)

    def walls(self) -> dict[str, WallRecord]:
        """Every wall the file recorded, by name, in the file's order."""
        where = f"{paths.OBSERVABLES}/{paths.wall('')}".rstrip("/")
        if not self._has(where):
            return {}
        with self._reading(f"/{where}"):
            names = list(self._f[where])
        return {name: self.wall(name) for name in names}

    def wall(self, name: str) -> WallRecord:
        """What was recorded of wall ``name`` (every field None for a wall it does not know)."""
        group = paths.wall(name)
        return WallRecord(
            position=self._series(paths.observable(group, paths.WALL_POSITION)),
            force=self._series(paths.observable(group, paths.WALL_FORCE)),
            active=self._series(paths.observable(group, paths.WALL_ACTIVE)),
        )

    def breaks(self) -> Breaks | None:
        """The bond-failure table, or None for a file without one or whose case turned the
        log off (output.events false: the writer's table then stays empty whatever broke);
        an empty table is a run in which nothing broke."""
        output = self.case().get("output")
        logged = not (isinstance(output, dict) and output.get("events") is False)
        if not (logged and self._has(paths.BREAKS)):
            return None
        names = self._attrs(paths.BREAKS).get(paths.MODE_NAMES, list(paths.BREAK_MODES))
        columns = {c: self._read(f"{paths.BREAKS}/{c}") for c in Breaks.COLUMNS}
        return Breaks(**columns, mode_names=tuple(names))

    # -- restart state -------------------------------------------------------------------
    def checkpoint(self) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
        """The state the run stopped in (cem_core.restart): its arrays by path under
        /checkpoint and its attributes, or None for a file that cannot be continued."""
        if not self._has(paths.CHECKPOINT):
            return None
        arrays: dict[str, np.ndarray] = {}

        def take(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                arrays[name] = obj[()]

        with self._reading(f"/{paths.CHECKPOINT}"):
            self._f[paths.CHECKPOINT].visititems(take)
        return arrays, self._attrs(paths.CHECKPOINT)

    def checkpoint_columns(self) -> dict[str, list[str]]:
        """The names of the data columns of each /checkpoint dataset that records them (its
        attribute ``column_names``: the contact tables' rows, ``pp``, ``pw``), by its path
        under /checkpoint; {} for a file without a checkpoint or written before they were
        recorded (cem_core.restart_columns)."""
        if not self._has(paths.CHECKPOINT):
            return {}
        names: dict[str, list[str]] = {}

        def take(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset) and paths.COLUMN_NAMES in obj.attrs:
                value = _native(obj.attrs[paths.COLUMN_NAMES])
                names[name] = value if isinstance(value, list) else [value]

        with self._reading(f"the column names under /{paths.CHECKPOINT}"):
            self._f[paths.CHECKPOINT].visititems(take)
        return names
