"""SI -> CGS conversion of a case document (forces and masses per unit depth).

The case is converted as a plain dict before validation, by field name, so a user writing
SI gets exactly the same run as one writing CGS. Factors: length m -> cm 1e2, density
kg/m^3 -> g/cm^3 1e-3, kn/ks N/m^3 -> dyn/cm^3 1e-1, cohesion Pa -> dyn/cm^2 1e1, force
N/m (per metre of depth) -> dyn/cm 1e3, torque N m/m -> dyn cm/cm 1e5, energy J/m -> erg/cm 1e5.
"""

from __future__ import annotations

from typing import Any

LENGTH = 1e2
_SCALE: dict[str, float] = {
    "x": LENGTH,
    "y": LENGTH,
    "r": LENGTH,
    "vx": LENGTH,
    "vy": LENGTH,
    "diameter": LENGTH,
    "box": LENGTH,
    "x0": LENGTH,
    "x1": LENGTH,
    "y0": LENGTH,
    "height": LENGTH,
    "radius": LENGTH,
    "start": LENGTH,
    "overlap": LENGTH,
    "point": LENGTH,
    "end": LENGTH,
    "velocity": LENGTH,
    "gravity": LENGTH,
    "impact_speed": LENGTH,
    "density": 1e-3,
    "kn": 1e-1,
    "ks": 1e-1,
    "cohesion": 1e1,
    "force": 1e3,
    "torque": 1e5,
    "kinetic_below": 1e5,
}
_NO_SCALE = {"normal"}


def _scale(value: Any, factor: float) -> Any:
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, int | float):
        return value * factor
    if isinstance(value, list | tuple):
        return [_scale(v, factor) for v in value]
    return value


def _walk(obj: Any, parent: str = "") -> Any:
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if k in _SCALE and not isinstance(v, dict):
                out[k] = _scale(v, _SCALE[k])
            elif k == "wall_travel" and isinstance(v, list | tuple) and len(v) == 2:
                out[k] = [v[0], _scale(v[1], LENGTH)]
            elif k == "constraints" and isinstance(v, list):
                out[k] = [_constraint(c) for c in v]
            else:
                out[k] = _walk(v, k)
        return out
    if isinstance(obj, list):
        return [_walk(v, parent) for v in obj]
    return obj


def _constraint(c: Any) -> Any:
    if (
        isinstance(c, dict)
        and isinstance(c.get("velocity"), list | tuple)
        and len(c["velocity"]) == 3
    ):
        vx, vy, w = c["velocity"]
        return {**c, "velocity": [_scale(vx, LENGTH), _scale(vy, LENGTH), w]}
    return c


def si_to_cgs(doc: dict[str, Any]) -> dict[str, Any]:
    """A copy of the case dict ``doc`` (units "si") with every value in CGS."""
    out = _walk({k: v for k, v in doc.items()})
    out["units"] = "cgs"
    return out
