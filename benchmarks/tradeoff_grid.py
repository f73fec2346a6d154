"""The tradeoff study's grid (time steps, integrations, laws) and the rules that judge a
point, shared by ``benchmarks/tradeoff.py`` (which measures and chooses) and
``benchmarks/tradeoff_report.py`` (which formats)."""

from __future__ import annotations

import math

import tradeoff_cases as tc

PAPER_DT = tc.PAPER_DT
FACTORS = (8.0, 4.0, 2.0, 1.0, 0.5, 0.25, 0.125, 0.0625)
REBOUND_FACTORS = (32.0, 16.0, 12.0, *FACTORS)
INTEGRATIONS = (0, 4, 8, 16, 32, 64)
LAWS = ("paper", "energy-consistent")
TOL = 0.01  # the 1% rule of the issue
FAST_TOL = 0.05  # the "fast" preset: every reference error under 5%
ACCURATE_TOL = 0.001  # the "accurate" preset: every reference error under 0.1%
ZETA1 = "rebound zeta=1"
# The zeta = 1 restitution converges like dt^0.6-0.9 (docs/MODEL.md and is above 1% at
# every grid dt: it is reported, and the dt it would need is estimated, but it cannot set a
# default (its only other criterion, stability, would admit V'/V = 0.8 for a plateau of 0.09).
EXCLUDED_CASES = {ZETA1}


def ok(p: tc.Point, tol: float) -> bool:
    """The point ran stable and every reference error is below ``tol``."""
    return p.stable and all(math.isfinite(v) and v < tol for v in p.errors.values())


def by_case(pts: list[tc.Point]) -> dict[str, list[tc.Point]]:
    """The points grouped by case, in their order."""
    out: dict[str, list[tc.Point]] = {}
    for p in pts:
        out.setdefault(p.case, []).append(p)
    return out
