"""The ``cem`` command's manners: ``--version``, ``python -m cem``, help that keeps its
brackets, and shell completion. The plugins' help and completion need the real console
script (they are attached by ``cem_core.cli.main``), so those tests run it."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

from typer.testing import CliRunner

from cem_core.cli import app
from cem_core.commands import register

register(app)
runner = CliRunner()
CEM = Path(sys.executable).with_name("cem")


def console(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(CEM), *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **(env or {})},
    )


def test_version_is_the_distributions() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout == f"cem {version('cem')}\n"


def test_python_m_cem_is_the_cem_command(tmp_path: Path) -> None:
    """From another directory, so the module is the installed one, not the source tree's."""
    run = [sys.executable, "-m", "cem"]
    done = subprocess.run(
        [*run, "--version"], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"cem {version('cem')}\n"
    examples = subprocess.run(
        [*run, "example", "--list"], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert "rebound" in examples.stdout.split()


def test_help_keeps_units_and_defaults_in_brackets() -> None:
    """Rich markup used to read "[s]" as a style tag and drop it."""
    plot = runner.invoke(app, ["plot", "--help"])
    assert plot.exit_code == 0
    text = " ".join(plot.stdout.split())
    assert "discs at the frame nearest T [s], coloured by speed" in text
    assert "--trajectories: start at this time [s] [default: 0.0]" in text


def test_plugin_help_keeps_its_brackets_too() -> None:
    submit = console("submit", "--help")
    assert submit.returncode == 0, submit.stderr
    assert "Give up waiting after [s]." in submit.stdout
    serve = console("serve", "--help")
    assert serve.returncode == 0, serve.stderr
    assert "non-loopback needs a token [default: 127.0.0.1]" in " ".join(serve.stdout.split())


def test_bash_completion_completes_commands_and_options() -> None:
    def complete(words: str) -> list[str]:
        line = words.split(" ")
        done = console(
            env={
                "_CEM_COMPLETE": "complete_bash",
                "COMP_WORDS": words,
                "COMP_CWORD": str(len(line) - 1),
            }
        )
        assert done.returncode == 0, done.stderr
        return done.stdout.split()

    assert complete("cem sch") == ["schema"]
    assert "submit" in complete("cem s")  # a plugin's command
    assert complete("cem plot --snap") == ["--snapshot"]


def test_completion_script_and_installer_are_offered() -> None:
    shown = console("--show-completion", "bash")
    assert shown.returncode == 0, shown.stderr
    assert "_CEM_COMPLETE=complete_bash" in shown.stdout
    assert "--install-completion" in runner.invoke(app, ["--help"]).stdout


def test_the_parsers_refusals_are_one_line(tmp_path: Path) -> None:
    """A file that does not exist, an option out of range or unknown, an unknown command:
    exit 2 and one line naming the argument, as the commands' own checks, not a usage
    block; ``cem`` alone still prints its help."""
    missing = str(tmp_path / "missing.h5")
    for args, names in [
        (["run", "rebound", "--from", missing, "-o", str(tmp_path / "x.h5")], "'--from'"),
        (["info", missing], "'OUT.h5'"),
        (["run", "rebound", "--threads", "0", "-o", str(tmp_path / "x.h5")], "'--threads'"),
        (["plot", "--bogus"], "--bogus"),
        (["bogus"], "'bogus'"),
    ]:
        done = console(*args)
        assert done.returncode == 2, (args, done.stderr)
        assert done.stderr.startswith("invalid arguments: ") and names in done.stderr, args
        assert done.stderr.count("\n") == 1 and done.stdout == "", (args, done.stderr)
    assert not (tmp_path / "x.h5").exists()
    bare = console()
    assert bare.returncode == 2 and "Commands:" in bare.stderr + bare.stdout
