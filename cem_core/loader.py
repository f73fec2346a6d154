"""Loading a case from a dict, JSON text, a file, an example name or a Case, with overrides.

Every problem becomes a :class:`~cem_core.errors.CaseError` whose entries name the field as a
dotted path (``elements[3].r``) and say the limit, never a traceback.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from cem_core.case import Case
from cem_core.errors import CaseError
from cem_core.units import si_to_cgs

_TAGS = {"list", "generator", "deposition", "random", "slope", "chain"}


def field_path(loc: tuple[Any, ...]) -> str:
    """('elements', 'list', 3, 'r') -> 'elements[3].r' (union tags dropped)."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in _TAGS or "[" in str(part) or "(" in str(part):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "case"


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(doc: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Set ``key.sub[2].leaf=value`` pairs (value parsed as JSON, else a string)."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise CaseError([{"field": item, "message": "an override must read key=value"}])
        parts: list[str | int] = []
        for token in key.replace("]", "").split("."):
            name, *idx = token.split("[")
            if name:
                parts.append(name)
            parts.extend(int(i) for i in idx)
        node: Any = doc
        try:
            for depth, p in enumerate(parts[:-1]):
                if depth == 0 and p not in node and p in Case.model_fields:
                    node[p] = {}  # an absent optional part of the case: guards, stop, ...
                node = node[p]
            node[parts[-1]] = _parse_value(raw)
        except (KeyError, IndexError, TypeError):
            raise CaseError([{"field": key, "message": "no such field in the case"}]) from None
    return doc


def _as_dict(obj: Any) -> dict[str, Any]:
    if isinstance(obj, Case):
        # an SI Case's defaults are CGS quantities: only what it set is in SI
        return obj.model_dump(mode="json", exclude_unset=obj.units == "si")
    if isinstance(obj, dict):
        return json.loads(json.dumps(obj))  # a deep copy the overrides may change
    if isinstance(obj, Path) or (isinstance(obj, str) and not obj.lstrip().startswith("{")):
        path = Path(obj)
        if path.suffix == ".json" or path.exists():
            try:
                return json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise CaseError(
                    [{"field": "case", "message": f"cannot read {path}: {exc}"}]
                ) from None
        from cem_core.examples import example_case, list_examples

        if str(obj) in list_examples():
            return example_case(str(obj))
        raise CaseError(
            [
                {
                    "field": "case",
                    "message": f"{obj!s} is neither a file nor an example "
                    f"({', '.join(list_examples())})",
                }
            ]
        )
    if isinstance(obj, str):
        try:
            return json.loads(obj)
        except json.JSONDecodeError as exc:
            raise CaseError([{"field": "case", "message": f"invalid JSON: {exc}"}]) from None
    raise CaseError([{"field": "case", "message": f"cannot read a case from {type(obj).__name__}"}])


def _entry(e: Any) -> dict[str, str]:
    """A pydantic error as {"field", "message"}; a model's own check names the field it
    concerns as the start of its message (``stages[2].walls.top: ...``, :class:`Case`)."""
    field, msg = field_path(e["loc"]), e["msg"]
    path, sep, rest = msg.removeprefix("Value error, ").partition(": ")
    if msg.startswith("Value error, ") and sep and " " not in path:
        return {"field": path if field == "case" else f"{field}.{path}", "message": rest}
    return {"field": field, "message": msg}


def load_case(obj: Any, overrides: list[str] | None = None) -> Case:
    """A validated Case (CGS) from any accepted input; raises CaseError."""
    doc = _as_dict(obj)
    if not isinstance(doc, dict):
        raise CaseError([{"field": "case", "message": "a case is a JSON object"}])
    doc = apply_overrides(doc, overrides or [])
    try:
        case = Case.model_validate(doc)
        if case.units == "si":  # validated as written, so errors read the same in SI and CGS
            case = Case.model_validate(si_to_cgs(case))
    except ValidationError as exc:
        raise CaseError([_entry(e) for e in exc.errors()]) from None
    if case.dt != "auto" and not math.isfinite(case.dt):
        raise CaseError([{"field": "dt", "message": "must be finite"}])
    return case
