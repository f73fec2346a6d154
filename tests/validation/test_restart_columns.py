"""A checkpoint names the columns of its laid-out arrays (issue 27): the contact tables' rows,
the constants' rows, the energy books and the step's tally; a continued run takes them by
name (cem_core.restart_columns): a file whose columns stand elsewhere (rewritten here
with h5py, as another version's layout would lay them out) continues to the same bits, one
that lacks a column this version needs or holds one it does not know is refused naming
``from`` and the column, and one written before the names were recorded is read as this
version's layout only when its widths are this version's.

The state is the 40-disc Type 3 specimen of tests/validation/test_restart.py stopped in its
compression: pair rows with C₀ in their spill rows, wall rows, a P-H peak.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from cem_core import restart, run
from cem_core.cli import EXIT_INVALID, app
from cem_core.contact.layout import FLAG_HAS_C0, H_FLAGS
from cem_core.errors import CaseError
from cem_core.io import paths
from cem_core.io.results import Results
from cem_core.restart_columns import SLOTS
from tests.validation.test_restart import DT, assert_same_state, checkpoint, specimen_case

cli = CliRunner()

HEAD_STEPS = 29_000  # in the compression, C₀ frozen in the bonded pairs' spill rows
MORE_STEPS = 400

Change = Callable[[str, np.ndarray, list[str] | None], tuple[np.ndarray, list[str] | None]]
"""(path under /checkpoint, its array, its column names) -> the array and names to store."""


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], Path]:
    """(the stopped run's file, the case that continues it, that continuation's file)."""
    where = tmp_path_factory.mktemp("columns")
    case = specimen_case()
    run({**case, "duration": HEAD_STEPS * DT}, where / "head.h5")
    more = {**case, "duration": (HEAD_STEPS + MORE_STEPS) * DT}
    run(more, where / "rest.h5", start_from=where / "head.h5")
    hist = checkpoint(where / "head.h5")[0]["pairs/hist"]
    assert (hist[:, H_FLAGS].astype(np.int64) & FLAG_HAS_C0).any()  # spill rows in use
    return where / "head.h5", more, where / "rest.h5"


def rewrite(src: Path, dst: Path, change: Change) -> Path:
    """A copy of ``src`` whose laid-out /checkpoint datasets ``change`` rewrote."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        group = f[paths.CHECKPOINT]
        for path in SLOTS:
            attrs = group[path].attrs
            stored = attrs.get(paths.COLUMN_NAMES)
            names = None if stored is None else [n.decode() for n in stored]
            data, names = change(path, group[path][()], names)
            del group[path]
            group.create_dataset(path, data=data)
            if names is not None:
                group[path].attrs[paths.COLUMN_NAMES] = np.array([n.encode() for n in names])
    return dst


def reversed_unpadded(path: str, data: np.ndarray, names: list[str] | None) -> tuple:
    """Another layout of the same columns: in the opposite order, rows without padding."""
    assert names is not None
    n = len(names)
    return data[..., :n][..., ::-1].copy(), names[::-1]


def without(*dropped: str) -> Change:
    """A layout that lacks the columns ``dropped`` (those of any array)."""

    def change(path: str, data: np.ndarray, names: list[str] | None) -> tuple:
        assert names is not None
        keep = [k for k, n in enumerate(names) if n not in dropped]
        return data[..., keep].copy(), [names[k] for k in keep]

    return change


def renamed(path_of: str, old: str, new: str) -> Change:
    """A layout whose column ``old`` of the array at ``path_of`` is named ``new``."""

    def change(path: str, data: np.ndarray, names: list[str] | None) -> tuple:
        assert names is not None
        return data, [new if (path == path_of and n == old) else n for n in names]

    return change


def unnamed(widen: str | None = None) -> Change:
    """A file written before the names were recorded; ``widen``: its rows at that path
    8 floats wider than this version's."""

    def change(path: str, data: np.ndarray, names: list[str] | None) -> tuple:
        if path == widen:
            data = np.concatenate([data, np.zeros((*data.shape[:-1], 8))], axis=-1)
        return data, None

    return change


def continues_to_the_same_bits(source: Path, case: dict[str, Any], rest: Path) -> None:
    out = source.with_name(source.stem + "-rest.h5")
    run(case, out, start_from=source)
    assert_same_state(rest, out)


def refused(source: Path, case: dict[str, Any], *words: str) -> None:
    """Continuing from ``source`` is a CaseError naming ``from``, one line with ``words``,
    before a file is opened; so is the CLI's, exit 2 without a traceback."""
    out = source.with_name("refused.h5")
    with pytest.raises(CaseError) as err:
        run(case, out, start_from=source)
    [error] = err.value.errors
    assert error["field"] == "from"
    assert "\n" not in error["message"]
    for word in words:
        assert word in error["message"], error["message"]
    assert not out.exists()
    case_file = source.with_name("case.json")
    case_file.write_text(json.dumps(case))
    shown = cli.invoke(app, ["run", str(case_file), "--from", str(source), "-o", str(out)])
    assert shown.exit_code == EXIT_INVALID, shown.output
    assert all(word in shown.output for word in words), shown.output
    assert "Traceback" not in shown.output
    assert not out.exists()


def test_a_checkpoint_names_its_columns_and_reads_back_as_it_is(runs: Any) -> None:
    head, _, _ = runs
    with Results(head) as res:
        assert res.checkpoint_columns() == {p: list(names) for p, names in SLOTS.items()}
        stored = res.checkpoint()
    assert {"energy", "tally"} <= set(SLOTS)  # the books are named too, not read by position
    assert stored is not None
    _, (arrays, attrs), _ = restart.load(head)
    assert attrs == stored[1]
    assert sorted(arrays) == sorted(stored[0])
    for name, value in arrays.items():
        assert value is stored[0][name] or np.array_equal(value, stored[0][name]), name
    # the padding to whole cache lines is no column: the rows are wider than their names
    assert len(SLOTS["pairs/spill"]) < arrays["pairs/spill"].shape[1]


def test_columns_in_another_order_continue_to_the_same_bits(runs: Any, tmp_path: Path) -> None:
    head, case, rest = runs
    moved = rewrite(head, tmp_path / "moved.h5", reversed_unpadded)
    (_, (mine, _), _), (_, (theirs, _), _) = restart.load(head), restart.load(moved)
    for path, names in SLOTS.items():
        n = len(names)
        assert np.array_equal(theirs[path][..., :n], mine[path][..., :n]), path
        assert theirs[path].shape == mine[path].shape, path
    continues_to_the_same_bits(moved, case, rest)


def test_a_spill_slot_no_row_holds_may_be_missing(runs: Any, tmp_path: Path) -> None:
    """As a file of a version with room for fewer intervals: its rows hold fewer, and the
    slots beyond their counts are never read."""
    head, case, rest = runs
    fewer = rewrite(head, tmp_path / "fewer.h5", without("III[13]", "C0[14]", "C0[15]"))
    continues_to_the_same_bits(fewer, case, rest)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (without("SW"), ("/checkpoint/pairs/hist", "'SW'", "needs")),
        (without("mu"), ("/checkpoint/pp", "'mu'", "needs")),
        (without("C0[0]"), ("/checkpoint/pairs/spill", "'C0[0]'", "its rows hold")),
        (without("NC0"), ("/checkpoint/pairs/spill", "'NC0'", "its rows hold")),
        (renamed("wall_rows/res", "FN", "FN_TOTAL"), ("/checkpoint/wall_rows/res", "'FN_TOTAL'")),
        (unnamed("pairs/hist"), ("/checkpoint/pairs/hist", "24 columns", "lays out 16")),
        (without("kinetic"), ("/checkpoint/energy", "'kinetic'", "needs")),
        (without("wall_work"), ("/checkpoint/tally", "'wall_work'", "needs")),
        (renamed("energy", "fold", "folds"), ("/checkpoint/energy", "'folds'", "lacks")),
        (unnamed("energy"), ("/checkpoint/energy", "20 columns", "lays out 12")),
    ],
    ids=[
        "lacks-hist",
        "lacks-param",
        "lacks-held-spill",
        "lacks-count",
        "unknown",
        "unnamed",
        "lacks-energy",
        "lacks-tally",
        "unknown-energy",
        "unnamed-energy",
    ],
)
def test_a_layout_this_version_cannot_take_is_refused_by_the_column(
    runs: Any, tmp_path: Path, change: Change, words: tuple[str, ...]
) -> None:
    head, case, _ = runs
    refused(rewrite(head, tmp_path / "other.h5", change), case, *words)


def test_a_checkpoint_written_before_the_names_reads_as_this_layout(
    runs: Any, tmp_path: Path
) -> None:
    head, case, rest = runs
    old = rewrite(head, tmp_path / "old.h5", unnamed())
    with Results(old) as res:
        assert res.checkpoint_columns() == {}
    continues_to_the_same_bits(old, case, rest)
