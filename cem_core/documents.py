"""Reading a case document from a file: JSON, YAML or TOML, chosen by the file's suffix.

Plain Python (PyYAML only for YAML files), so that the client reads case files the way
``cem run`` does without importing the engine.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

__all__ = ["CASE_FORMATS", "DocumentError", "read_file"]

CASE_FORMATS = {".json": "JSON", ".yaml": "YAML", ".yml": "YAML", ".toml": "TOML"}
"""The case file formats, by suffix; a file of any other suffix is read as JSON."""

# YAML 1.1 (PyYAML) reads a float without a dot, 1e-4, as a string; YAML 1.2 and JSON read
# a number, and case files are full of such exponents.
_YAML_FLOAT = re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$")


class DocumentError(ValueError):
    """A case file that cannot be read; the message names the file and what is wrong."""


def _yaml(text: str, path: Path) -> Any:
    try:
        import yaml
    except ImportError:
        raise DocumentError(
            f"{path} is YAML, which needs PyYAML: pip install 'cem[yaml]' "
            "(or give the case as .json or .toml)"
        ) from None

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML_FLOAT, list("-+0123456789."))
    try:
        return yaml.load(text, Loader=Loader)  # a SafeLoader: plain data only
    except yaml.YAMLError as exc:
        raise DocumentError(f"cannot read {path}: invalid YAML: {_yaml_problem(exc)}") from None


def _yaml_problem(exc: Any) -> str:
    """PyYAML's error in one line (its own text spans several, with a caret drawing)."""
    mark = getattr(exc, "problem_mark", None)
    if mark is None or not getattr(exc, "problem", None):
        return " ".join(str(exc).split())
    context = f"{exc.context}: " if getattr(exc, "context", None) else ""
    return f"{context}{exc.problem} (line {mark.line + 1}, column {mark.column + 1})"


def read_file(path: Path) -> Any:
    """The document in a case file, read by its suffix (:data:`CASE_FORMATS`); not
    validated. Raises :class:`DocumentError`."""
    kind = CASE_FORMATS.get(path.suffix.lower(), "JSON")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DocumentError(f"cannot read {path}: {exc}") from None
    if kind == "YAML":
        return _yaml(text, path)
    try:
        return tomllib.loads(text) if kind == "TOML" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise DocumentError(f"cannot read {path}: invalid {kind}: {exc}") from None
