"""Loading a case from a dict, JSON text, a file, an example name or a Case, with overrides.

A case file is JSON, YAML or TOML, read by its suffix (:func:`read_document`, which ``cem
run`` and ``cem submit`` share). Every problem becomes a :class:`~cem_core.errors.CaseError`
whose entries name the field as a dotted path (``elements[3].r``) and say the limit or, for
a value of the wrong type, what was expected in words, never a traceback.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from cem_core.case import Case
from cem_core.documents import CASE_FORMATS, DocumentError, read_file
from cem_core.errors import CaseError
from cem_core.field_docs import number_text
from cem_core.units import si_to_cgs

# the tags pydantic puts into an error's location inside a union: the case's own (Elements)
# and those of its constrained types (dt: constrained-float | literal['auto'])
_TAGS = {"list", "generator", "file", "deposition", "random", "slope", "chain", "constrained-float"}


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


def read_case_file(path: Path) -> Any:
    """The document in a case file, read by its suffix (:data:`CASE_FORMATS`); not
    validated. Raises CaseError (field ``case``) naming the file and what is wrong."""
    try:
        return read_file(path)
    except DocumentError as exc:
        raise CaseError([{"field": "case", "message": str(exc)}]) from None


def read_document(ref: str | Path) -> dict[str, Any]:
    """The case document that ``ref`` names, not validated: a case file (JSON, YAML or
    TOML), JSON text (starting with ``{``) or an example name. What ``cem run`` and
    ``cem submit`` read; raises CaseError."""
    if isinstance(ref, str) and ref.lstrip().startswith("{"):
        try:
            doc = json.loads(ref)
        except json.JSONDecodeError as exc:
            raise CaseError([{"field": "case", "message": f"invalid JSON: {exc}"}]) from None
    else:
        path = Path(ref)
        if path.suffix.lower() in CASE_FORMATS or path.exists():
            doc = read_case_file(path)
        else:
            from cem_core.examples import example_case, list_examples

            if str(ref) not in list_examples():
                raise CaseError(
                    [
                        {
                            "field": "case",
                            "message": f"{ref!s} is neither a case file "
                            f"({', '.join(CASE_FORMATS)}) nor an example "
                            f"({', '.join(list_examples())})",
                        }
                    ]
                )
            doc = example_case(str(ref))
    if not isinstance(doc, dict):
        raise CaseError(
            [{"field": "case", "message": "a case is a mapping of fields (a JSON object)"}]
        )
    return doc


def _as_dict(obj: Any) -> dict[str, Any]:
    if isinstance(obj, Case):
        # an SI Case's defaults are CGS quantities: only what it set is in SI
        return obj.model_dump(mode="json", exclude_unset=obj.units == "si")
    if isinstance(obj, dict):
        return json.loads(json.dumps(obj))  # a deep copy the overrides may change
    if isinstance(obj, str | Path):
        return read_document(obj)
    raise CaseError([{"field": "case", "message": f"cannot read a case from {type(obj).__name__}"}])


_EXPECTED = {
    "float_parsing": "a number",
    "float_type": "a number",
    "finite_number": "a finite number",
    "int_parsing": "a whole number",
    "int_type": "a whole number",
    "int_from_float": "a whole number",
    "bool_parsing": "true or false",
    "bool_type": "true or false",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "an object of named fields",
    "model_type": "an object of named fields",
    "literal_error": "{expected}",
    "greater_than": "a number greater than {gt}",
    "greater_than_equal": "a number of at least {ge}",
    "less_than": "a number less than {lt}",
    "less_than_equal": "a number of at most {le}",
}
"""What a field expects, in words, by the type of pydantic's error: a type error says what
was expected and what came instead, whether from a file or from ``--set``."""


def _shown(v: Any) -> str:
    if isinstance(v, dict):
        return "an object"
    if isinstance(v, list | tuple):
        return "a list"
    text = json.dumps(v, default=str)
    return text if len(text) <= 40 else text[:37] + "..."


def _expected(e: Any) -> str:
    if e["type"] == "list_type" and e["loc"][-1:] == ("list",):
        # Elements sends anything but an object to its list member
        return "a list of elements, or an object naming a generator"
    ctx = {k: number_text(v) for k, v in (e.get("ctx") or {}).items()}
    return _EXPECTED[e["type"]].format(**ctx)


def _entry(e: Any) -> dict[str, str]:
    """A pydantic error as {"field", "message"}; a model's own check names the field it
    concerns as the start of its message (``stages[2].walls.top: ...``, :class:`Case`)."""
    field, msg = field_path(e["loc"]), e["msg"]
    if e["type"] == "value_error":
        msg = msg.removeprefix("Value error, ")
        path, sep, rest = msg.partition(": ")
        if sep and " " not in path:
            return {"field": path if field == "case" else f"{field}.{path}", "message": rest}
    return {"field": field, "message": msg}


def _entries(errors: list[Any]) -> list[dict[str, str]]:
    """Every error, once per field: the members of a union that all refused the value
    (``dt``: a number or "auto") become one "expected ..." in plain words."""
    by_field: dict[str, list[Any]] = {}
    for e in errors:
        by_field.setdefault(field_path(e["loc"]), []).append(e)
    out: list[dict[str, str]] = []
    for field, group in by_field.items():
        if all(e["type"] in _EXPECTED for e in group):
            words = ", or ".join(dict.fromkeys(_expected(e) for e in group))
            message = f"expected {words}; got {_shown(group[0]['input'])}"
            out.append({"field": field, "message": message})
        else:
            out.extend(_entry(e) for e in group)
    return out


def load_case(obj: Any, overrides: list[str] | None = None) -> Case:
    """A validated Case (CGS) from any accepted input; raises CaseError."""
    doc = _as_dict(obj)
    doc = apply_overrides(doc, overrides or [])
    try:
        case = Case.model_validate(doc)
        if case.units == "si":  # validated as written, so errors read the same in SI and CGS
            case = Case.model_validate(si_to_cgs(case))
    except ValidationError as exc:
        raise CaseError(_entries(exc.errors())) from None
    if case.dt != "auto" and not math.isfinite(case.dt):
        raise CaseError([{"field": "dt", "message": "must be finite"}])
    return case
