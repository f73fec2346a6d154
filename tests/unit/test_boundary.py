"""cem_core.boundary on made-up speed fields: Otsu's split, the line scan, the dip and its band."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cem_core.boundary import measure, otsu


def test_line_fit_recovers_a_known_line() -> None:
    """Fast discs beyond a line at 40 degrees with an empty band around it: the line found
    misplaces none and, of all that misplace none, lies in the widest gap, the true one."""
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 10.0, size=(400, 2))
    n = np.array([math.cos(math.radians(40.0)), math.sin(math.radians(40.0))])
    x = x[np.abs(x @ n - 6.0) > 0.3]
    fast = x @ n > 6.0
    b = measure(x, x + np.where(fast, 1.0, 1e-3)[:, None], np.full(len(x), 0.1), 0.0, 1.0, 1.0)
    assert b.separated == 1.0
    assert math.degrees(math.atan2(b.normal[1], b.normal[0])) == pytest.approx(40.0, abs=1.5)
    assert b.offset == pytest.approx(6.0, abs=0.1)


def test_otsu_splits_two_modes_midway() -> None:
    assert otsu(np.r_[np.full(30, -3.0), np.full(20, -1.0)]) == pytest.approx(-2.0)


@pytest.mark.parametrize("dip", [30.0, 55.0])
def test_measure_finds_the_dip_of_a_sliding_wedge(dip: float) -> None:
    """Discs above a line falling to the right at ``dip`` move 1 cm in 0.5 s, the others
    1e-3 cm, each with its own scatter: the dip, the side, the speeds and the band."""
    rng = np.random.default_rng(1)
    x0 = rng.uniform(0.0, 12.0, size=(300, 2))
    n = np.array([math.sin(math.radians(dip)), math.cos(math.radians(dip))])  # up-right
    x0 = x0[np.abs(x0 @ n - 5.0) > 0.2]
    fast = x0 @ n > 5.0
    step = np.where(fast, 1.0, 1e-3) * rng.uniform(0.5, 1.5, len(x0))
    x1 = x0 + step[:, None] * np.array([0.6, -0.8])
    b = measure(x0, x1, np.full(len(x0), 0.4), 0.2, 0.7, 2.0)
    assert np.array_equal(b.fast, fast)
    assert b.separated == 1.0
    assert b.dip_deg == pytest.approx(dip, abs=2.0)
    assert b.dip_range[0] <= b.dip_deg <= b.dip_range[1]
    assert b.normal[0] > 0.0 and b.normal[1] > 0.0
    assert b.speed[fast].min() > 0.5 and b.speed[~fast].max() < 0.01  # 1 cm / 0.5 s, 1e-3 / 0.5
    assert b.x_at(0.0) == pytest.approx(5.0 / n[0], abs=0.3)


def test_window_must_have_length() -> None:
    x = np.zeros((3, 2))
    with pytest.raises(ValueError, match="t1 > t0"):
        measure(x, x, np.ones(3), 1.0, 1.0, 2.0)
