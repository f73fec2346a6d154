"""The packed rows' columns (:mod:`cem_core.contact.layout`): declared once by the law's
terms, laid out without overlap in whole cache lines, and the parameter row packed from a
case's contact constants by name."""

from __future__ import annotations

import numpy as np
import pytest

from cem_core.case import ContactConstants, MaterialPair
from cem_core.contact import layout
from cem_core.dynamics import lanes
from cem_core.scene import params_row


def _slots(columns: tuple[layout.Column, ...]) -> list[int]:
    at = layout.offsets(columns)
    return [k for c in columns for k in range(at[c.name], at[c.name] + c.width)]


@pytest.mark.parametrize(
    ("columns", "width"),
    [
        (layout.HISTORY, layout.N_HIST),
        (layout.SPILL, layout.N_SPILL),
        (layout.RESULTS, layout.N_RES),
        (layout.PARAMS, layout.N_PARAMS),
        (layout.FORCES, layout.N_FC),
        (lanes.FIELDS, lanes.N_FIELDS),
    ],
)
def test_each_row_is_its_columns_side_by_side(columns: tuple, width: int) -> None:
    slots = _slots(columns)
    assert slots == list(range(len(slots)))  # no gap, no overlap, in declared order
    assert len(slots) <= width


def test_streamed_rows_fill_whole_cache_lines() -> None:
    for width in (layout.N_HIST, layout.N_SPILL, layout.N_RES):
        assert width % layout.CACHE_LINE == 0
    # the sizes the step's streaming was laid out for: all of one-interval contact in 2 lines
    assert (layout.N_HIST, layout.N_RES, layout.N_SPILL) == (16, 24, 32)


@pytest.mark.parametrize(
    ("prefix", "columns"),
    [
        ("P_", layout.PARAMS),
        ("H_", layout.HISTORY),
        ("S_", layout.SPILL),
        ("R_", layout.RESULTS),
        ("C_", layout.FORCES),
    ],
)
def test_each_index_names_one_declared_column(prefix: str, columns: tuple) -> None:
    """The module's P_*, H_*, S_*, R_*, C_* indices are the declared columns' first slots,
    one each: no column without its index, no two indices on one column."""
    names = [n for n in vars(layout) if n.startswith(prefix) and n.isupper()]
    indices = sorted(getattr(layout, n) for n in names)
    starts = sorted(layout.offsets(columns).values())
    assert indices == starts


def test_a_column_is_declared_once() -> None:
    with pytest.raises(ValueError, match="'kn' is declared twice"):
        layout.offsets((*layout.PARAMS, layout.Column("kn", "again")))


def test_every_contact_constant_has_its_parameter_column() -> None:
    assert [c.name for c in layout.PARAMS] == list(ContactConstants.model_fields)
    assert set(MaterialPair.model_fields) - set(ContactConstants.model_fields) == {"materials"}


def test_the_parameter_row_is_packed_by_name() -> None:
    c = ContactConstants(kn=3e7, ks=1e7, zeta_n=0.25, zeta_s=0.5, mu=0.3, cohesion=2e5)
    row = params_row(c)
    named = {
        layout.P_KN: 3e7,
        layout.P_KS: 1e7,
        layout.P_ZETA_N: 0.25,
        layout.P_ZETA_S: 0.5,
        layout.P_MU: 0.3,
        layout.P_C: 2e5,
    }
    assert row.shape == (layout.N_PARAMS,)
    assert {k: row[k] for k in named} == named
    assert params_row(c, cohesion=False)[layout.P_C] == 0.0
    np.testing.assert_array_equal(
        np.delete(params_row(c, False), layout.P_C), np.delete(row, layout.P_C)
    )
    with pytest.raises(KeyError, match="cohesion"):
        layout.pack_params({"kn": 1.0, "ks": 1.0, "zeta_n": 0.0, "zeta_s": 0.0, "mu": 0.0})
