"""The layers read top to bottom: the model (the case and its scene) never imports the engine,
and the engine never imports the hosts above it. Checked on the source's import statements, so
that a new import across a layer fails here rather than in a review."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[2] / "cem_core"

MODEL = [
    "case.py",
    "loader.py",
    "scene.py",
    "units.py",
    "generators.py",
    "arrays.py",
    "errors.py",
] + [p.relative_to(CORE).as_posix() for p in sorted(CORE.glob("case_parts/*.py"))]
ENGINE = [p.relative_to(CORE).as_posix() for p in sorted(CORE.glob("dynamics/*.py"))] + [
    p.relative_to(CORE).as_posix() for p in sorted(CORE.glob("contact/*.py"))
]
ENGINE_MODULES = ("cem_core.dynamics", "cem_core.jit", "cem_core.runner", "cem_core.stages")
HOSTS = (
    "cem_core.runner",
    "cem_core.stages",
    "cem_core.recorder",
    "cem_core.commands",
    "cem_core.cli",
    "cem_core.io",
    "cem_core.scene",
    "cem_core.case",
)


def _imports(path: Path) -> set[str]:
    """Every module that ``path`` imports (``from X import y`` gives X and X.y)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


@pytest.mark.parametrize("name", MODEL)
def test_the_model_does_not_import_the_engine(name: str) -> None:
    crossing = {m for m in _imports(CORE / name) if m.startswith(ENGINE_MODULES)}
    assert not crossing, f"cem_core/{name} imports {sorted(crossing)}"


@pytest.mark.parametrize("name", ENGINE)
def test_the_engine_does_not_import_its_hosts(name: str) -> None:
    crossing = {m for m in _imports(CORE / name) if m.startswith(HOSTS)}
    assert not crossing, f"cem_core/{name} imports {sorted(crossing)}"


def test_the_core_commands_do_not_import_the_command_line() -> None:
    """cem_core.cli loads the commands; the commands take the exit codes from the errors."""
    assert "cem_core.cli" not in _imports(CORE / "commands.py")
