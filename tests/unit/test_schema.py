"""The case reference: every field described with its unit and default, the JSON Schema of
``cem schema`` (which an editor checks case files with), and docs/CASE.md rendered from it."""

from __future__ import annotations

import json
import re
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any, Union, get_args, get_origin

import jsonschema_rs
import pytest
import yaml
from pydantic import BaseModel
from pydantic_core import to_jsonable_python
from typer.testing import CliRunner

import cem_core.case
from cem_core import example_case, list_examples, load_case
from cem_core.cli import app
from cem_core.commands import register
from cem_core.reference import case_reference, case_schema
from cem_core.units import Unit, unit_of

ROOT = Path(__file__).resolve().parents[2]
register(app)
runner = CliRunner()

MODELS: list[type[BaseModel]] = [
    cem_core.case.Case,
    *(getattr(cem_core.case, name) for name in cem_core.case.Case.model_json_schema()["$defs"]),
]
FIELDS = [(model, name) for model in MODELS for name in model.model_fields]


def field_id(item: tuple[type[BaseModel], str]) -> str:
    return f"{item[0].__name__}.{item[1]}"


def properties() -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(model, field, property) of every field in the published schema."""
    schema = case_schema()
    yield from (("Case", k, v) for k, v in schema["properties"].items())
    for model, sub in schema["$defs"].items():
        yield from ((model, k, v) for k, v in sub["properties"].items())


def float_units(tp: Any, unit: Unit | None = None) -> Iterator[Unit | None]:
    """The unit in force at each float beneath a field's annotation (models not entered)."""
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:
        yield from float_units(args[0], unit_of(tp.__metadata__) or unit)
    elif tp is float:
        yield unit
    elif origin in (Union, types.UnionType, tuple, list, dict) or origin is not None:
        for a in args:
            yield from float_units(a, unit)


# -- descriptions -------------------------------------------------------------------------
@pytest.mark.parametrize(("model", "name"), FIELDS, ids=[field_id(f) for f in FIELDS])
def test_every_field_has_a_description_of_its_own(model: type[BaseModel], name: str) -> None:
    """Written in cem_core/case.py or case_parts/, not only the unit and default the schema adds."""
    assert (model.model_fields[name].description or "").strip(), f"{field_id((model, name))}"


@pytest.mark.parametrize("model", MODELS, ids=[m.__name__ for m in MODELS])
def test_every_object_has_a_description(model: type[BaseModel]) -> None:
    assert (model.__doc__ or "").strip()


@pytest.mark.parametrize(("model", "name"), FIELDS, ids=[field_id(f) for f in FIELDS])
def test_each_description_gives_the_unit_and_the_default(model: type[BaseModel], name: str) -> None:
    """The unit of every float under the field, from its marker, and the default as JSON."""
    info = model.model_fields[name]
    # a field is listed under its alias where it has one (elements' "from")
    text = model.model_json_schema()["properties"][info.alias or name]["description"]
    if info.is_required():
        assert text.endswith("; required")
    else:
        stated = re.search(r"(?:^|; )default(:?) (.*)$", text)
        assert stated, text
        if not stated.group(1):  # "default: ..." a nested object, each field at its default
            expected = info.get_default(call_default_factory=True, validated_data={})
            assert json.loads(stated.group(2)) == to_jsonable_python(expected), text
    for unit in float_units(info.annotation, unit_of(info.metadata)):
        assert unit is not None
        cgs = "-" if unit.cgs == "1" else unit.cgs
        assert re.search(rf"\[([^\]]*, )?{re.escape(cgs)}(, [^\]]*)?\]", text), text


@pytest.mark.parametrize(
    ("model", "name", "ending"),
    [
        ("Case", "dt", "[s]; required"),
        ("Load", "force", "per unit depth [dyn/cm]; default [0.0, 0.0]"),
        ("Stop", "kinetic_below", "[erg/cm]; default null"),
        ("ContactConstants", "mu", "[-]; default 0.0"),
        ("Constraint", "velocity", "[cm/s, cm/s, rad/s]; default null"),
        ("Slope", "angle_deg", "[deg]; default 60.0"),
        ("Case", "guards", "default: each of its fields at its default"),
        ("Case", "units", 'default "cgs"'),
    ],
)
def test_descriptions_read_as_a_user_needs_them(model: str, name: str, ending: str) -> None:
    described = {(m, f): p["description"] for m, f, p in properties()}
    assert described[(model, name)].endswith(ending)


# -- the JSON Schema ----------------------------------------------------------------------
def test_cem_schema_prints_the_json_schema() -> None:
    result = runner.invoke(app, ["schema"])
    assert result.exit_code == 0, result.output
    schema = json.loads(result.stdout)
    assert schema == case_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert {"dt", "duration", "elements", "contacts"} <= set(schema["required"])


@pytest.mark.parametrize("name", list_examples())
def test_every_example_passes_the_published_schema(name: str) -> None:
    validator = jsonschema_rs.validator_for(case_schema())
    doc = json.loads(json.dumps(example_case(name)))
    assert [e.message for e in validator.iter_errors(doc)] == []


@pytest.mark.parametrize(
    ("change", "word"),
    [
        ({"dt": "abc"}, "dt"),
        ({"colour": "red"}, "colour"),
        ({"contacts": None}, "contacts"),
        ({"elements": [{"x": 0.0, "y": 0.0, "r": -1.0}]}, "r"),
    ],
)
def test_the_published_schema_refuses_what_the_loader_refuses(
    change: dict[str, Any], word: str
) -> None:
    doc = {**json.loads(json.dumps(example_case("rebound"))), **change}
    with pytest.raises(ValueError, match=word):
        load_case(doc)
    assert not jsonschema_rs.validator_for(case_schema()).is_valid(doc)


# -- docs/CASE.md -------------------------------------------------------------------------
def test_case_md_is_the_schema_rendered() -> None:
    """Regenerate with ``cem schema --markdown > docs/CASE.md`` after changing the case."""
    assert (ROOT / "docs" / "CASE.md").read_text(encoding="utf-8") == case_reference(), (
        "docs/CASE.md is out of date: run cem schema --markdown > docs/CASE.md"
    )


def test_cem_schema_markdown_prints_the_reference() -> None:
    result = runner.invoke(app, ["schema", "--markdown"])
    assert result.exit_code == 0, result.output
    assert result.stdout == case_reference()


def test_the_reference_has_a_row_for_every_field() -> None:
    text = case_reference()
    sections = dict(
        (m.group(1), m.group(2))
        for m in re.finditer(r"^## (\w+)\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    )
    assert set(sections) == {m.__name__ for m in MODELS}
    for model, name in FIELDS:
        key = model.model_fields[name].alias or name
        row = rf"^\| `{key}` \| .+ \| .+ \|$"
        assert re.search(row, sections[model.__name__], re.M), field_id((model, name))


def test_readme_links_the_reference_and_its_case_is_the_rebound_example() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "(docs/CASE.md)" in readme
    block = re.search(r"```yaml\n(.*?)```", readme, re.S)
    assert block is not None
    assert load_case(yaml.safe_load(block.group(1))).model_dump() == (
        load_case("rebound").model_dump()
    )
