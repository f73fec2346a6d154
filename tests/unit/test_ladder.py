"""cem_core.ladder on synthetic sequences whose limit and order are known: f(h) = f* + C h^p
(+ a higher-order term), and ladders that oscillate, diverge, stagnate or lose rungs."""

from __future__ import annotations

import math

import pytest

from cem_core.ladder import SAFETY, analyse, needed_step, relative_scale

H0 = 1e-4


def ladder(n: int, ratio: float = 2.0) -> list[float]:
    return [H0 / ratio**k for k in range(n)]


@pytest.mark.parametrize("p", [0.6, 1.0, 2.0, 3.5])
@pytest.mark.parametrize("ratio", [2.0, 3.0])
def test_pure_power_gives_the_order_and_the_limit(p: float, ratio: float) -> None:
    h = ladder(4, ratio)
    f_star, c = 0.09486, -40.0 / H0**p * 1e-3
    a = analyse(h, [f_star + c * x**p for x in h])
    assert a.converged and a.reason == ""
    for order in a.orders:
        assert order == pytest.approx(p, rel=1e-9)
    assert a.estimate == pytest.approx(f_star, rel=1e-10)
    # the estimates of both triples agree: the band is the GCI of the finest rung
    assert a.band == pytest.approx(SAFETY * abs(c) * h[-1] ** p, rel=1e-6)
    assert a.used == [0, 1, 2, 3]
    for x, err in zip(h, a.errors, strict=True):
        assert err == pytest.approx(abs(c) * x**p, rel=1e-8)


def test_a_higher_order_term_widens_the_band_to_cover_the_limit() -> None:
    h = ladder(5)
    f = [2.0 + 3e3 * x + 4e7 * x * x for x in h]
    a = analyse(h, f)
    assert a.converged
    # pre-asymptotic at the top: the observed order falls towards 1 as h shrinks
    assert all(p > q > 1.0 for p, q in zip(a.orders, a.orders[1:], strict=False))
    assert a.order == a.orders[-1]
    assert a.band is not None and a.estimate is not None
    assert abs(a.estimate - 2.0) <= a.band  # the band holds the true limit
    assert a.band >= SAFETY * abs(a.estimate - f[-1])
    shorter = analyse(h[:4], f[:4])  # one rung fewer: a wider band, still holding it
    assert shorter.band is not None and shorter.estimate is not None
    assert a.band < shorter.band and abs(shorter.estimate - 2.0) <= shorter.band


def test_oscillating_ladder_gives_no_estimate() -> None:
    h = ladder(4)
    a = analyse(h, [1.0, 1.2, 0.9, 1.1])
    assert not a.converged and a.estimate is None and a.band is None
    assert a.reason.startswith("oscillating")
    assert "1.25e-05 s" in a.reason  # names the rungs (dt of the finest)
    assert a.errors == [None] * 4


def test_diverging_and_stagnant_ladders() -> None:
    h = ladder(3)
    grow = analyse(h, [1.0, 1.1, 1.4])
    assert not grow.converged and grow.reason.startswith("diverging")
    flat = analyse(h, [1.0, 1.1, 1.2])
    assert not flat.converged and flat.reason.startswith("stagnant")


def test_rungs_that_agree_converge_at_the_finest() -> None:
    h = ladder(3)
    same = analyse(h, [7.0, 7.0, 7.0])
    assert same.converged and same.estimate == 7.0 and same.band == 0.0
    assert same.orders == [None]
    done = analyse(h, [6.0, 7.0, 7.0])
    assert done.converged and done.estimate == 7.0 and done.order == math.inf
    assert done.band == 1.0  # the last difference seen: the agreement may be a shared sample


def test_a_failed_coarse_rung_cuts_the_ladder() -> None:
    h = ladder(5)
    f: list[float | None] = [None] + [3.0 + 1e3 * x for x in h[1:]]
    a = analyse(h, f, ["UnstableTimeStep: dt above the limit", "", "", "", ""])
    assert a.converged and a.used == [1, 2, 3, 4]
    assert a.estimate == pytest.approx(3.0, rel=1e-12)
    assert "rungs up to 0 failed" in a.reason
    assert a.errors[0] is None


def test_too_few_or_a_failed_finest_rung() -> None:
    h = ladder(4)
    a = analyse(h, [1.0, None, 1.1, 1.05], ["", "EnergyBlowUp: boom", "", ""])
    assert not a.converged
    assert "has 2" in a.reason and "EnergyBlowUp: boom" in a.reason
    b = analyse(h, [1.0, 1.1, 1.05, None], ["", "", "", "NonFiniteState"])
    assert not b.converged and "finest rung" in b.reason and "NonFiniteState" in b.reason


def test_the_ratio_must_be_constant() -> None:
    with pytest.raises(ValueError, match="constant ratio"):
        analyse([1.0, 0.5, 0.2], [1.0, 2.0, 3.0])


def test_needed_step_follows_the_order() -> None:
    # error 4e-2 at h = 1e-4 with order 2: 1e-2 at h / 2
    assert needed_step(1e-4, 4e-2, 2.0, 1e-2) == pytest.approx(5e-5)
    assert needed_step(1e-4, 4e-2, None, 1e-2) is None
    assert relative_scale(0.0, [0.0, -3.0, 2.0]) == 3.0
    assert relative_scale(-2.0, [1.0]) == 2.0


def test_jitter_within_agree_is_a_plateau() -> None:
    h = ladder(4)
    jitter = [2666.67 + d for d in (3e-4, -2e-4, 1e-4, -1e-4)]  # a sampled peak's phase
    assert not analyse(h, jitter).converged
    a = analyse(h, jitter, agree=1.0)
    assert a.converged and a.estimate == jitter[-1]
    assert a.band == pytest.approx(3e-4) and "oscillating at the level of" in a.reason
    wide = analyse(h, [1.0, 1.2, 0.9, 1.1], agree=0.1)  # beyond agree: still refused
    assert not wide.converged and wide.reason.startswith("oscillating")


def test_an_unsettled_coarse_triple_widens_the_band() -> None:
    # the damped rebound's V'/V from dt / 4 of the example (jitter about a slow approach to
    # about 0.0949): the finest triple alone would say 0.0925 +- 0.0005
    h = ladder(4)
    f = [0.086369, 0.085243, 0.090838, 0.092136]
    a = analyse(h, f)
    assert a.converged and a.estimate is not None and a.band is not None
    assert a.orders[0] is None and a.order == pytest.approx(2.11, abs=0.01)
    assert a.band == pytest.approx(SAFETY * max(abs(v - a.estimate) for v in f))
    assert abs(a.estimate - 0.0949) <= a.band and "band takes in every rung" in a.reason
