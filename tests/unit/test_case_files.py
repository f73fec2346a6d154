"""Case files in JSON, YAML and TOML read by the one loader, and ``--set`` errors that say
what the field expects in words (exit 2, no pydantic internals, no traceback)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from cem_core import load_case
from cem_core.cli import EXIT_INVALID, app
from cem_core.commands import register
from cem_core.errors import CaseError
from cem_core.loader import read_document

register(app)
runner = CliRunner()

# One disc above a wall, as JSON would hold it; TOML below writes the same case by hand.
DOC: dict[str, Any] = {
    "name": "drop",
    "dt": 2.5e-5,
    "duration": 1e-3,
    "gravity": [0.0, -980.0],
    "elements": [{"x": 0.0, "y": 0.1, "r": 0.08}],
    "walls": [{"name": "floor", "point": [0.0, 0.0], "normal": [0.0, 1.0]}],
    "contacts": {
        "element_element": {"kn": 1e7, "ks": 2.5e6},
        "element_wall": {"kn": 2e7, "ks": 5e6, "mu": 0.5},
    },
    "stages": [{"name": "fall", "walls": {"floor": {"velocity": [0.0, 0.5]}}}],
}
TOML = """\
name = "drop"
dt = 2.5e-5
duration = 1e-3
gravity = [0.0, -980.0]
elements = [{ x = 0.0, y = 0.1, r = 0.08 }]
walls = [{ name = "floor", point = [0.0, 0.0], normal = [0.0, 1.0] }]

[contacts.element_element]
kn = 1e7
ks = 2.5e6

[contacts.element_wall]
kn = 2e7
ks = 5e6
mu = 0.5

[[stages]]
name = "fall"
walls = { floor = { velocity = [0.0, 0.5] } }
"""
# YAML as a person writes it: comments, flow lists, and exponents without a dot (1e-3),
# which YAML 1.1 would read as strings.
YAML = """\
name: drop
dt: 2.5e-5
duration: 1e-3        # [s]
gravity: [0.0, -980.0]
elements:
  - {x: 0.0, y: 0.1, r: 0.08}
walls:
  - {name: floor, point: [0.0, 0.0], normal: [0.0, 1.0]}
contacts:
  element_element: {kn: 1e7, ks: 2.5e6}
  element_wall: {kn: 2e7, ks: 5e6, mu: 0.5}
stages:
  - name: fall
    walls: {floor: {velocity: [0.0, 0.5]}}
"""


def cem(*args: str | Path) -> Any:
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    out = {
        "json": tmp_path / "drop.json",
        "yaml": tmp_path / "drop.yaml",
        "yml": tmp_path / "drop.yml",
        "toml": tmp_path / "drop.toml",
    }
    out["json"].write_text(json.dumps(DOC))
    out["yaml"].write_text(YAML)
    out["yml"].write_text(yaml.safe_dump(DOC))
    out["toml"].write_text(TOML)
    return out


def test_every_format_reads_the_same_document(files: dict[str, Path]) -> None:
    for path in files.values():
        assert read_document(path) == DOC, path.name


def test_every_format_loads_the_same_case(files: dict[str, Path]) -> None:
    cases = {kind: load_case(path, ["threads=1"]).model_dump() for kind, path in files.items()}
    assert all(case == cases["json"] for case in cases.values())


def test_check_dt_reads_yaml_and_toml_as_it_reads_json(files: dict[str, Path]) -> None:
    outputs = {}
    for kind in ("json", "yaml", "toml"):
        result = cem("check-dt", files[kind], "--set", "dt=auto")
        assert result.exit_code == 0, result.output
        outputs[kind] = result.stdout
    assert outputs["yaml"] == outputs["json"] == outputs["toml"]
    assert "critical_dt" in outputs["json"]


def test_yaml_without_pyyaml_says_what_to_install(
    files: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "yaml", None)  # import yaml now raises ImportError
    result = cem("check-dt", files["yaml"])
    assert result.exit_code == EXIT_INVALID
    assert "needs PyYAML: pip install 'cem[yaml]'" in result.stderr
    assert "Traceback" not in result.output and "Expecting value" not in result.output
    assert cem("check-dt", files["toml"]).exit_code == 0  # the other formats need nothing


@pytest.mark.parametrize(
    ("suffix", "text", "words"),
    [
        (".yaml", "dt: [1,\n", "cannot read {path}: invalid YAML: "),
        (".toml", "dt = \n", "cannot read {path}: invalid TOML: "),
        (".json", "{dt: 1}", "cannot read {path}: invalid JSON: "),
        (".yaml", "- dt: 1\n", "a case is a mapping of fields"),
    ],
)
def test_a_broken_case_file_is_one_clear_error(
    tmp_path: Path, suffix: str, text: str, words: str
) -> None:
    path = tmp_path / f"broken{suffix}"
    path.write_text(text)
    result = cem("check-dt", path)
    assert result.exit_code == EXIT_INVALID
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"invalid case: case: {words.format(path=path)}")
    assert "Traceback" not in result.output


def test_a_missing_name_lists_the_formats_and_the_examples() -> None:
    with pytest.raises(CaseError, match=r"neither a case file \(.json, .yaml, .yml, .toml\)"):
        read_document("no-such-case")


@pytest.mark.parametrize(
    ("override", "line"),
    [
        ("dt=abc", "dt: expected a number, or 'auto'; got \"abc\""),
        ("dt=-1", "dt: expected a number greater than 0, or 'auto'; got -1"),
        ("threads=two", 'threads: expected a whole number; got "two"'),
        ("threads=0", "threads: expected a number of at least 1; got 0"),
        ("units=metric", "units: expected 'cgs' or 'si'; got \"metric\""),
        ("allow_unstable=maybe", 'allow_unstable: expected true or false; got "maybe"'),
        ("elements[0].r=big", 'elements[0].r: expected a number; got "big"'),
        ("gravity=down", 'gravity: expected a list; got "down"'),
        ("elements=3", "elements: expected a list of elements, or an object naming a generator"),
    ],
)
def test_set_errors_say_the_expected_type_in_words(override: str, line: str) -> None:
    result = cem("check-dt", "rebound", "--set", override)
    assert result.exit_code == EXIT_INVALID
    assert f"invalid case: {line}" in result.stderr
    field = line.split(":")[0]
    assert result.stderr.count(f"invalid case: {field}: ") == 1  # one line per field, not per type
    assert "constrained-float" not in result.stderr and "literal[" not in result.stderr


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        (['stages[0].stop={"load_drop": 0.8}'], "stages[0].stop.load_drop"),
        (["ph=null"], "stages[1].stop.load_drop"),
        (['stages[1].stop.wall_travel=["base", 1.0]'], "stages[1].stop.wall_travel"),
    ],
)
def test_a_stop_rule_that_can_never_fire_is_refused(overrides: list[str], field: str) -> None:
    """uniaxial-type1's self-standing stage runs before the platen touches the specimen, so
    P is not sampled in it and its load_drop could not end it; without a probe no load_drop
    fires; the base never moves."""
    sets = [a for o in overrides for a in ("--set", o)]
    result = cem("check-dt", "uniaxial-type1", *sets)
    assert result.exit_code == EXIT_INVALID, result.output
    assert result.stderr.startswith(f"invalid case: {field}: ")
    assert result.stderr.rstrip().endswith("can never fire") and result.stderr.count("\n") == 1
    load_case("uniaxial-type1", ['stages[1].stop={"load_drop": 0.8}'])  # in the loading stage
