"""Admission of a submitted case: validation, non-finite numbers, and the cost quota.

No HTTP here: :func:`admit` raises ``cem_core.errors.CaseError`` (with the fields) or
:class:`QuotaExceeded` (naming the limit), and the route maps both to 422.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any

from cem_service.settings import Settings

__all__ = ["QuotaExceeded", "admit", "precheck", "request_hash"]


class QuotaExceeded(Exception):
    def __init__(self, limit: str, allowed: int, requested: int, detail: str = "") -> None:
        self.limit, self.allowed, self.requested = limit, allowed, requested
        super().__init__(
            detail
            or f"estimated {limit.removeprefix('max_')} {requested} exceeds "
            f"the server's {limit} = {allowed}"
        )


def request_hash(body: Any) -> str:
    """sha256 of the canonical JSON of a request body (keys sorted, no spaces)."""
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _non_finite(obj: Any, path: str = "") -> list[dict[str, str]]:
    if isinstance(obj, float) and not math.isfinite(obj):
        return [{"field": path or "case", "message": f"must be a finite number, got {obj}"}]
    if isinstance(obj, dict):
        return [e for k, v in obj.items() for e in _non_finite(v, f"{path}.{k}" if path else k)]
    if isinstance(obj, list):
        return [e for i, v in enumerate(obj) for e in _non_finite(v, f"{path}[{i}]")]
    return []


def _num(x: Any) -> float:
    """A number of the raw case as a float: 0 for what is not a finite number (validation
    names those), inf for an integer beyond floats."""
    if not isinstance(x, int | float):
        return 0.0
    try:
        value = float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf
    return value if math.isfinite(value) or isinstance(x, int) else 0.0


def _generated(gen: dict[str, Any]) -> int:
    """An upper estimate of the elements a generator makes, without running it."""
    if gen.get("generator") == "slope":
        sizes = gen.get("sizes")
        if not isinstance(sizes, list):  # not a list: the schema rejects it, with its field
            sizes = []
        d = min((_num(s.get("diameter")) for s in sizes if isinstance(s, dict)), default=0.0)
        area = abs(_num(gen.get("x1")) - _num(gen.get("x0"))) * abs(_num(gen.get("height")))
        if d <= 0:
            return 0
        per_d = area / d
        return int(min(per_d / d if math.isfinite(per_d) else math.inf, 2.0**62))
    raw = gen.get("count") or gen.get("n") or 0
    return int(min(max(_num(raw), 0.0), 2.0**62))


def _precheck(case: dict[str, Any], settings: Settings) -> None:
    """Cheap bounds before the case is validated and priced (``load_case`` is O(elements))."""
    elements = case.get("elements")
    if isinstance(elements, dict) and "from" in elements:
        from cem_core.errors import CaseError

        raise CaseError(
            [
                {
                    "field": "elements.from",
                    "message": "a job cannot read files on the server: send the elements as a "
                    "list (cem_core.prepared.read_specimen(...).elements() gives it)",
                }
            ]
        )
    if isinstance(elements, list):
        n = len(elements)
    elif isinstance(elements, dict):
        n = _generated(elements)
    else:
        return
    if n > settings.max_elements:
        raise QuotaExceeded("max_elements", settings.max_elements, n)
    dt, duration = _num(case.get("dt")), _num(case.get("duration"))
    if dt > 0:
        steps = duration / dt  # elements x steps: the least the work can be
        if n * steps > settings.max_element_steps:
            raise QuotaExceeded(
                "max_element_steps", settings.max_element_steps, int(min(n * steps, 2**62))
            )


def precheck(case: dict[str, Any], settings: Settings) -> None:
    """What holds before a case is even validated: finite numbers, no file of the server
    (``elements.from``), and the element and element-step bounds that need no parsing."""
    from cem_core.errors import CaseError

    bad = _non_finite(case)
    if bad:
        raise CaseError(bad)
    _precheck(case, settings)


def admit(case: dict[str, Any], settings: Settings) -> dict[str, Any]:
    """Validate ``case`` and check its cost; returns the cost estimate."""
    from cem_core import estimate_cost, load_case
    from cem_core.errors import CaseError

    precheck(case, settings)
    parsed = load_case(case)
    try:
        cost = {k: int(v) for k, v in estimate_cost(parsed).items()}
    except CaseError:
        raise
    except (ValueError, ArithmeticError, IndexError, KeyError) as exc:
        # the case passed validation but its scene cannot be built (e.g. an unknown material
        # in contacts.pairs, or positions that overflow): still the user's input
        raise CaseError([{"field": "case", "message": f"cannot build the scene: {exc}"}]) from exc
    if cost["element_steps"] > settings.max_element_steps:
        raise QuotaExceeded("max_element_steps", settings.max_element_steps, cost["element_steps"])
    if cost["output_bytes"] > settings.max_output_bytes:
        raise QuotaExceeded("max_output_bytes", settings.max_output_bytes, cost["output_bytes"])
    return cost
