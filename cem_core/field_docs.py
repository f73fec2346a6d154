"""Each case field's unit and default, written into its description in the JSON Schema.

The unit comes from the field's :class:`~cem_core.units.Unit` marker and the default from the
field itself, so what a user reads (an editor's hover over a case file, ``cem schema``,
docs/CASE.md) says what the code does: ``"time step [s]; required"``,
``"friction coefficient [-]; default 0.0"``. :class:`cem_core.case_parts.fields.Strict`
hands :func:`describe_fields` to pydantic as every model's ``json_schema_extra``.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel
from pydantic_core import to_jsonable_python


def number_text(v: float) -> str:
    """A limit or default as a user writes it: 0 for 0.0, else the shortest repr."""
    return str(int(v)) if isinstance(v, float) and v.is_integer() else str(v)


def _units(node: Any) -> list[str]:
    """The units in a property's schema, in order (a tuple's items may each have one)."""
    if isinstance(node, list):
        return [u for item in node for u in _units(item)]
    if not isinstance(node, dict):
        return []
    here = [node["unit"]] if "unit" in node else []
    return here + [u for key, value in node.items() if key != "default" for u in _units(value)]


def unit_text(prop: dict[str, Any]) -> str:
    """``[cm]``, ``[-]`` for a dimensionless number, ``[cm/s, cm/s, rad/s]`` for a tuple of
    several units, or "" for a field without a float."""
    units = ["-" if u == "1" else u for u in _units(prop)]
    if not units:
        return ""
    return f"[{units[0]}]" if len(set(units)) == 1 else f"[{', '.join(units)}]"


def default_text(model: type[BaseModel], name: str) -> str:
    """``required``, or ``default`` and the default as JSON (``name`` a field's name, or
    its alias, under which the schema lists it)."""
    info = model.model_fields.get(name) or next(
        f for f in model.model_fields.values() if f.alias == name
    )
    if info.is_required():
        return "required"
    value = info.get_default(call_default_factory=True, validated_data={})
    if isinstance(value, BaseModel):
        return "default: each of its fields at its default"
    return "default " + json.dumps(to_jsonable_python(value), ensure_ascii=False)


def describe_fields(schema: dict[str, Any], model: type[BaseModel]) -> None:
    """Append the unit and the default to the description of each property of ``model``."""
    for name, prop in schema.get("properties", {}).items():
        text = " ".join(t for t in (prop.get("description", ""), unit_text(prop)) if t)
        prop["description"] = "; ".join(t for t in (text, default_text(model, name)) if t)
