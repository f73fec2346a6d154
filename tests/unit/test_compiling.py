"""The notice a first run prints while it compiles (cem_core.compiling)."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from numba.core import event
from typer.testing import CliRunner

from cem_core.compiling import CompileNotice, compile_notice


def _event(qualname: str) -> SimpleNamespace:
    dispatcher = SimpleNamespace(py_func=SimpleNamespace(__qualname__=qualname))
    return SimpleNamespace(data={"dispatcher": dispatcher})


def test_the_notice_counts_top_level_kernels_and_their_time() -> None:
    lines: list[str] = []
    notice = CompileNotice(lines.append, bar=False)
    outer, inner = _event("advance__c0f0"), _event("row_law__c0f0")
    notice.on_start(outer)
    notice.on_start(inner)  # compiled inside the outer kernel: one kernel, not two
    notice.on_end(inner)
    notice.on_end(outer)
    notice.on_start(_event("wall_candidates"))
    notice.on_end(_event("wall_candidates"))
    notice.close()
    assert len(lines) == 2
    assert lines[0].startswith("compiling the kernels this scene uses")
    assert lines[1].startswith("compiled 2 kernels in ") and lines[1].endswith("(cached now)")


def test_a_warm_run_says_nothing() -> None:
    lines: list[str] = []
    with compile_notice(lines.append, bar=False):
        pass
    assert lines == []


def test_the_notice_hears_numba_compiling() -> None:
    import numba

    lines: list[str] = []
    with compile_notice(lines.append, bar=False):

        @numba.njit  # no cache: compiled here, in this test
        def twice(x: float) -> float:
            return 2.0 * x

        assert twice(1.5) == 3.0
    assert lines and lines[-1].startswith("compiled 1 kernel in ")
    assert not any(isinstance(x, CompileNotice) for x in event._registered.get("numba:compile", []))


def test_cem_run_says_how_much_of_its_wall_time_was_compiling(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A cold run's wall time is mostly compiling; the summary says how much, and a warm
    run's says nothing of it."""
    import numba

    import cem_core
    from cem_core import commands
    from cem_core.cli import app

    real_run = commands.run

    def cold_run(*args: Any, **kwargs: Any) -> Any:
        @numba.njit  # no cache: compiled here, as a first run compiles its scene's kernels
        def twice(x: float) -> float:
            return 2.0 * x

        assert twice(1.5) == 3.0
        return real_run(*args, **kwargs)

    commands.register(app)
    cli = CliRunner()
    cem_core.run(cem_core.example_case("rebound"), tmp_path / "first.h5")  # loads its kernels
    warm = cli.invoke(app, ["run", "rebound", "-o", str(tmp_path / "warm.h5"), "-q"])
    assert warm.exit_code == 0, warm.output
    assert next(line for line in warm.stdout.splitlines() if "wall time" in line).endswith(" s")
    monkeypatch.setattr(commands, "run", cold_run)
    cold = cli.invoke(app, ["run", "rebound", "-o", str(tmp_path / "cold.h5"), "-q"])
    assert cold.exit_code == 0, cold.output
    compiled = re.search(r"compiled 1 kernel in ([0-9.]+) s", cold.stderr)
    wall = next(line for line in cold.stdout.splitlines() if "wall time" in line)
    assert compiled is not None and wall.endswith(" s of it compiling kernels)"), wall
    # the compiling counted is part of the time printed: here all of it fell before the run
    times = re.fullmatch(r"  wall time   (\S+) s stepping, (\S+) s in all \((\S+) s of it .*", wall)
    assert times is not None, wall
    stepping, whole, compiling = map(float, times.groups())
    assert compiling <= whole and stepping <= whole, wall
