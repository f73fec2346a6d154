"""Convergence of a quantity along a ladder of step sizes: observed order, Richardson estimate
and its error band (what ``cem converge`` reports).

A ladder is a sequence of runs at step sizes h_0 > h_1 > ... in a constant ratio r
(h_{k+1} = h_k / r), giving values f_k of one quantity. If f(h) = f* + C h^p + o(h^p), three
successive rungs give the observed order and the extrapolation h -> 0::

    q  = (f_{k+1} - f_k) / (f_{k+2} - f_{k+1})       the ratio of successive differences
    p  = log(q) / log(r)                              observed order of convergence
    f* = f_{k+2} + (f_{k+2} - f_{k+1}) / (q - 1)      Richardson estimate

The band is Roache's grid convergence index of the finest rung, F_s |f* - f_finest| with
F_s = 1.25, widened to the change of the estimate between the last two triples when the
ladder has four or more rungs (a pre-asymptotic ladder moves its estimate). When the finest
two rungs agree to round-off but the pair before did not (a peak that both find at one
shared sample), the finest value stands and the band is that last difference. When a
coarser triple oscillates or diverges, the finest may not be asymptotic yet: the band then
takes in every used rung, F_s max |f_k - f*|. A ladder
converges only when the finest triple's differences keep their sign (q > 0) and shrink
(q > 1); otherwise the report says why (oscillating, diverging or stagnant) and gives no
estimate, unless the differences are within what the caller needs (``agree``, e.g. half the
tolerance: a peak sampled between steps jitters at a level far below it), when the finest
value stands with the spread as its band. A rung that failed (unstable, NumericalError) cuts
the ladder: only the successful rungs finer than the finest failure are used.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

SAFETY = 1.25
"""Roache's safety factor F_s of the grid convergence index for three or more rungs [-]."""

ROUND_OFF = 1e-12
"""Differences below this fraction of the values are round-off: the rungs agree [-]."""

STAGNANT = 1e-6
"""|q - 1| below this: successive differences equal, the values move without converging [-]."""


@dataclass(frozen=True)
class Analysis:
    """What a ladder says about one quantity.

    ``orders`` holds the observed order p of each triple of the used rungs, coarsest first
    (None where the triple does not converge or its rungs agree exactly); ``errors`` the
    estimated error |f_k - estimate| of every rung (None for a rung not used, or when the
    ladder did not converge).
    """

    converged: bool
    reason: str
    order: float | None
    orders: list[float | None]
    estimate: float | None
    band: float | None
    errors: list[float | None]
    used: list[int]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class _Triple:
    order: float | None
    estimate: float | None
    problem: str  # "" when the triple converges
    spread: float = 0.0  # the least band the triple allows


def _triple(f0: float, f1: float, f2: float, r: float) -> _Triple:
    d1, d2 = f1 - f0, f2 - f1
    noise = ROUND_OFF * max(abs(f0), abs(f1), abs(f2))
    if abs(d2) <= noise:
        if abs(d1) <= noise:
            return _Triple(None, f2, "")
        # the finest two rungs agree but the coarser pair does not: converged at the finest,
        # its band the last difference seen (the agreement may be a shared sample)
        return _Triple(math.inf, f2, "", abs(d1))
    q = d1 / d2
    if q < 0.0:
        return _Triple(None, None, "oscillating")
    if abs(q - 1.0) <= STAGNANT:
        return _Triple(None, None, "stagnant")
    if q < 1.0:
        return _Triple(None, None, "diverging")
    return _Triple(math.log(q) / math.log(r), f2 + d2 / (q - 1.0), "")


def _why(problem: str, k: int, values: Sequence[float], h: Sequence[float]) -> str:
    f0, f1, f2 = values[k : k + 3]
    d1, d2 = f1 - f0, f2 - f1
    span = f"between dt = {h[k]:.4g}, {h[k + 1]:.4g} and {h[k + 2]:.4g} s"
    if problem == "oscillating":
        return (
            f"oscillating: the differences change sign {span} ({d1:+.4g} then {d2:+.4g}); "
            "the rungs are not in the asymptotic range (add finer rungs) or the quantity "
            "jumps (an event that moves between steps)"
        )
    if problem == "stagnant":
        return f"stagnant: the differences do not shrink {span} ({d1:+.4g} then {d2:+.4g})"
    return (
        f"diverging: the differences grow {span} ({d1:+.4g} then {d2:+.4g}); halving dt "
        "does not bring the values together"
    )


def _ratio(h: Sequence[float]) -> float:
    """The ladder's constant ratio h_k / h_{k+1}; ValueError if it is not constant."""
    ratios = [a / b for a, b in itertools.pairwise(h)]
    if any(r <= 1.0 for r in ratios) or max(ratios) - min(ratios) > 1e-6 * ratios[0]:
        raise ValueError(f"the step sizes must shrink by a constant ratio; got {list(h)}")
    return ratios[0]


def _failed(used: list[int], reason: str, n: int) -> Analysis:
    return Analysis(False, reason, None, [], None, None, [None] * n, used)


def analyse(
    h: Sequence[float],
    values: Sequence[float | None],
    causes: Sequence[str] | None = None,
    agree: float = 0.0,
) -> Analysis:
    """The convergence of ``values`` (None: the rung failed, its cause in ``causes``) at step
    sizes ``h`` [s], coarsest first, shrinking by a constant ratio. A finest triple that
    oscillates, diverges or stagnates within ``agree`` (in the values' unit) is a plateau:
    converged, the finest value with the triple's spread as its band."""
    n = len(h)
    if len(values) != n:
        raise ValueError("one value per step size")
    causes = list(causes) if causes is not None else [""] * n
    last_failed = max((k for k, v in enumerate(values) if v is None), default=-1)
    used = list(range(last_failed + 1, n))
    if last_failed == n - 1:
        why = causes[-1] or "it failed"
        return _failed([], f"the finest rung (dt = {h[-1]:.4g} s) failed: {why}", n)
    if len(used) < 3:
        cut = (
            f"; rung {last_failed} (dt = {h[last_failed]:.4g} s) failed: "
            f"{causes[last_failed] or 'it failed'}"
            if last_failed >= 0
            else ""
        )
        return _failed(used, f"needs three successive rungs that ran; has {len(used)}{cut}", n)
    r = _ratio([h[k] for k in used])
    f = [float(values[k]) for k in used]  # type: ignore[arg-type]
    hh = [h[k] for k in used]
    triples = [_triple(*f[k : k + 3], r) for k in range(len(f) - 2)]
    last = triples[-1]
    note = "" if last_failed < 0 else f"rungs up to {last_failed} failed and are not used"
    spread = max(abs(f[-1] - f[-2]), abs(f[-2] - f[-3]))
    if last.problem and spread <= agree:
        # no order to observe, but the finest rungs agree within what the caller needs
        estimate, band = f[-1], spread
        plateau = (
            f"{_why(last.problem, len(f) - 3, f, hh).split(':')[0]} at the level of "
            f"{spread:.3g}: the finest three rungs agree within it, so the finest value "
            "stands, with their spread as its band"
        )
        note = f"{note}; {plateau}" if note else plateau
    elif last.problem:
        return _failed(used, _why(last.problem, len(f) - 3, f, hh), n)
    else:
        assert last.estimate is not None
        estimate = last.estimate
        band = max(SAFETY * abs(estimate - f[-1]), last.spread)
        if len(triples) > 1 and triples[-2].estimate is not None:
            band = max(band, abs(estimate - triples[-2].estimate))
        unsettled = [k for k, t in enumerate(triples[:-1]) if t.problem]
        if unsettled:
            # a coarser triple that does not converge: the finest one may be pre-asymptotic
            band = max(band, SAFETY * max(abs(v - estimate) for v in f))
            k = unsettled[-1]
            why = _why(triples[k].problem, k, f, hh).split(":")[0]
            wide = f"the triple from dt = {hh[k]:.4g} s is {why}: the band takes in every rung used"
            note = f"{note}; {wide}" if note else wide
    errors: list[float | None] = [None] * n
    for k, v in zip(used, f, strict=True):
        errors[k] = abs(v - estimate)
    return Analysis(
        True, note, last.order, [t.order for t in triples], estimate, band, errors, used
    )


def relative_scale(estimate: float, values: Sequence[float | None]) -> float:
    """What a relative tolerance is relative to: |estimate|, or the largest |value| when the
    estimate is zero (a quantity that converges to 0), or 1."""
    if estimate != 0.0:
        return abs(estimate)
    biggest = max((abs(v) for v in values if v is not None), default=0.0)
    return biggest or 1.0


def needed_step(h: float, error: float, order: float | None, target: float) -> float | None:
    """The step size [s] at which an error ``error`` at ``h``, shrinking like h^order,
    reaches ``target``; None when the order is unknown or not finite, or target <= 0."""
    if order is None or not math.isfinite(order) or order <= 0.0 or error <= 0.0:
        return None
    if target <= 0.0:  # the band alone is wider than the tolerance
        return None
    return h * (target / error) ** (1.0 / order)
