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

__all__ = ["QuotaExceeded", "admit", "request_hash"]


class QuotaExceeded(Exception):
    def __init__(self, limit: str, allowed: int, requested: int) -> None:
        self.limit, self.allowed, self.requested = limit, allowed, requested
        super().__init__(f"estimated {limit.removeprefix('max_')} {requested} exceeds "
                         f"the server's {limit} = {allowed}")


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


def admit(case: dict[str, Any], settings: Settings) -> dict[str, Any]:
    """Validate ``case`` and check its cost; returns the cost estimate."""
    from cem_core import estimate_cost, load_case
    from cem_core.errors import CaseError

    bad = _non_finite(case)
    if bad:
        raise CaseError(bad)
    parsed = load_case(case)
    cost = {k: int(v) for k, v in estimate_cost(parsed).items()}
    element_steps = cost.get("elements", 0) * cost.get("steps", 0)
    if element_steps > settings.max_element_steps:
        raise QuotaExceeded("max_element_steps", settings.max_element_steps, element_steps)
    if cost.get("output_bytes", 0) > settings.max_output_bytes:
        raise QuotaExceeded("max_output_bytes", settings.max_output_bytes, cost["output_bytes"])
    return {**cost, "element_steps": element_steps}
