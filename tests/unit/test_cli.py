"""The core ``cem`` commands: exit codes, messages that name the field, and what they print.

Most tests call the typer app in-process (CliRunner); the Ctrl-C test runs the console
script, because only a real process receives a real SIGINT. The cases are tiny (1-2 discs,
at most a few hundred steps) and written here, except ``rebound``, whose short runs are
part of the contract of issue 3.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import h5py
import pytest
import typer
from typer.testing import CliRunner

import cem_core
from cem_core import Case, commands
from cem_core.cli import EXIT_INVALID, EXIT_NUMERICAL, app
from cem_core.io.h5md_check import check_h5md
from cem_core.warmup import warmup_cases
from tests.vtk_xdmf import assert_opens_beside

commands.register(app)
runner = CliRunner()
PNG = b"\x89PNG\r\n\x1a\n"
CEM = Path(sys.executable).with_name("cem")

# Two bonded discs stacked on a base, the top wall pressing down at 1 cm/s: a P-H probe
# in 160 steps.
STACK: dict[str, Any] = {
    "name": "stack",
    "dt": 2.5e-5,
    "duration": 0.004,
    "elements": [{"x": 0.0, "y": 0.08, "r": 0.08}, {"x": 0.0, "y": 0.239, "r": 0.08}],
    "walls": [
        {"name": "base", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
        {"name": "top", "point": [0.0, 0.319], "normal": [0.0, -1.0], "velocity": [0.0, -1.0]},
    ],
    "contacts": {
        "element_element": {"kn": 1e7, "ks": 2.5e6, "mu": 0.0, "cohesion": 1e5},
        "element_wall": {"kn": 2e7, "ks": 5e6, "mu": 0.5, "cohesion": 0.0},
    },
    "ph": {"wall": "top", "base": "base"},
    "output": {"every": 8},
}
# A disc rolling on a sticky wall with a tiny rotation limit: the kernel's ROTATION_LIMIT bit.
ROLLING: dict[str, Any] = {
    "name": "rolling",
    "dt": 1e-6,
    "duration": 1e-3,
    "gravity": [0.0, -980.0],
    "elements": [{"x": 0.0, "y": 0.08 - 2.7732e-4, "r": 0.08, "vx": 1.0, "omega": -12.5}],
    "walls": [{"name": "tape", "point": [-10.0, 0.0], "normal": [0.0, 1.0]}],
    "contacts": {
        "element_element": {"kn": 1e7, "ks": 2.5e6},
        "element_wall": {
            "kn": 2e7,
            "ks": 5e6,
            "zeta_n": 0.0,
            "zeta_s": 0.0,
            "mu": 0.89,
            "cohesion": 1e5,
        },
    },
    "guards": {"theta_max": 0.001},
    "output": {"every": 100},
}


def cem(*args: str | Path) -> Any:
    return runner.invoke(app, [str(a) for a in args])


def write_case(path: Path, doc: dict[str, Any]) -> Path:
    path.write_text(json.dumps(doc))
    return path


def status_of(path: Path) -> str:
    with h5py.File(path, "r") as f:
        return str(f.attrs["status"])


@pytest.fixture(scope="module")
def stack_runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two P-H runs of the stack, the second with softer bonds."""
    tmp = tmp_path_factory.mktemp("stack")
    case = write_case(tmp / "stack.json", STACK)
    out = [tmp / "stiff.h5", tmp / "soft.h5"]
    assert cem("run", case, "-o", out[0], "-q").exit_code == 0
    soft = cem(
        "run",
        case,
        "-o",
        out[1],
        "-q",
        "--set",
        "contacts.element_element.kn=5e6",
        "--set",
        "name=stack-soft",
    )
    assert soft.exit_code == 0, soft.output
    return out


# -- examples ------------------------------------------------------------------------------
def test_example_list_names_every_example() -> None:
    result = cem("example", "--list")
    assert result.exit_code == 0
    assert result.stdout.split() == cem_core.list_examples()


@pytest.mark.parametrize("name", cem_core.list_examples())
def test_each_example_prints_a_valid_case(name: str) -> None:
    result = cem("example", name)
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc == cem_core.example_case(name)
    assert cem_core.load_case(doc).name == name


def test_an_example_prints_in_si_and_loads_to_the_same_case() -> None:
    result = cem("example", "bar-slow", "--si")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["units"] == "si" and doc["elements"]["radius"] == 0.0008  # m
    assert doc["loads"][0]["start"] == 0.01  # s
    cgs = cem_core.load_case(cem_core.example_case("bar-slow"))
    assert cem_core.load_case(doc).model_dump_json() == cgs.model_dump_json()


def test_unknown_example_is_invalid() -> None:
    result = cem("example", "no-such-example")
    assert result.exit_code == EXIT_INVALID
    assert "example: unknown example 'no-such-example'" in result.stderr
    assert "rebound" in result.stderr


# -- invalid input -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        (["elements[0].r=-0.08"], "elements[0].r"),
        (["elements[0].vy=NaN"], "elements[0].vy"),
        (["gravity=[0, Infinity]"], "gravity[1]"),
        (["colour=1"], "colour"),
        (["elements[0].colour=1"], "elements[0].colour"),
        (["no.such.path=1"], "no.such.path"),
        (["dt=0.01"], "dt"),
    ],
)
@pytest.mark.parametrize("command", ["run", "check-dt"])
def test_invalid_case_exits_2_and_names_the_field(
    tmp_path: Path, command: str, overrides: list[str], field: str
) -> None:
    out = tmp_path / "out.h5"
    args = ["-o", out] if command == "run" else []
    sets = [a for o in overrides for a in ("--set", o)]
    result = cem(command, "rebound", *args, *sets)
    assert result.exit_code == EXIT_INVALID, result.output
    assert f": {field}: " in result.stderr  # "invalid case: " or "unstable time step: "
    assert "Traceback" not in result.output
    assert not out.exists()


def test_every_problem_is_reported_at_once(tmp_path: Path) -> None:
    doc = {**STACK, "elements": [{"x": 0.0, "y": math.nan, "r": -1.0}], "extra": 1}
    case = tmp_path / "bad.json"
    case.write_text(json.dumps(doc))  # json writes NaN, and reads it back
    result = cem("run", case, "-o", tmp_path / "out.h5")
    assert result.exit_code == EXIT_INVALID
    for field in ("elements[0].y", "elements[0].r", "extra"):
        assert f"invalid case: {field}: " in result.stderr


def test_unreadable_case_file_is_invalid(tmp_path: Path) -> None:
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    result = cem("check-dt", bad)
    assert result.exit_code == EXIT_INVALID
    assert "invalid case: case: cannot read" in result.stderr


# -- run -----------------------------------------------------------------------------------
def test_run_rebound_completes_and_summarises(tmp_path: Path) -> None:
    out = tmp_path / "rebound.h5"
    result = cem("run", "rebound", "-o", out, "--set", "duration=0.002")
    assert result.exit_code == 0, result.output
    assert check_h5md(out) == []
    assert status_of(out) == "complete"
    assert_opens_beside(out.with_suffix(".xmf"))
    text = result.stdout
    assert "rebound: complete" in text and "steps       80" in text
    assert "critical_dt 8.804e-05 s" in text and "margin 3.52" in text
    assert "balance error" in text and "peak P" not in text  # no P-H probe in rebound


def test_run_threads_option_reaches_the_case(tmp_path: Path) -> None:
    out = tmp_path / "rebound.h5"
    result = cem("run", "rebound", "-o", out, "--set", "duration=0.0005", "--threads", "2", "-q")
    assert result.exit_code == 0, result.output
    with h5py.File(out, "r") as f:
        assert int(f["parameters/provenance"].attrs["threads"]) == 2
        assert json.loads(f["parameters/case"][()])["threads"] == 2


@pytest.mark.parametrize(
    ("source", "overrides", "cause"),
    [
        # dt 23x the true limit, let past the static check by a tiny declared impact speed:
        # the host's energy guard catches the blow-up.
        (
            "rebound",
            ['guards={"impact_speed": 1e-8, "check_every": 4}', "dt=0.002", "duration=0.1"],
            "energy_blow_up",
        ),
        # a rolling contact beyond guards.theta_max: the kernel's status bit.
        ("rolling", [], "rotation_too_large"),
    ],
)
def test_numerical_failure_exits_3_with_cause_and_remedy(
    tmp_path: Path, source: str, overrides: list[str], cause: str
) -> None:
    case = source if source == "rebound" else write_case(tmp_path / "c.json", ROLLING)
    out = tmp_path / "failed.h5"
    sets = [a for o in overrides for a in ("--set", o)]
    result = cem("run", case, "-o", out, *sets)
    assert result.exit_code == EXIT_NUMERICAL, result.output
    assert f"numerical failure: {cause} at step" in result.stderr
    assert "Remedy: " in result.stderr and "Traceback" not in result.output
    assert check_h5md(out) == []
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "failed" and cause in f.attrs["message"]
        assert f["particles/elements/position/value"].shape[0] >= 1  # kept what it wrote


def test_cancelled_run_keeps_a_readable_file(tmp_path: Path) -> None:
    out = tmp_path / "cancelled.h5"
    calls: list[int] = []

    def should_stop() -> bool:
        calls.append(1)
        return len(calls) >= 4

    case = cem_core.load_case("rebound", ["duration=0.004"])
    with pytest.raises(cem_core.RunCancelled):
        cem_core.run(case, out, should_stop=should_stop)
    assert check_h5md(out) == []
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "cancelled"
        steps = f["particles/elements/position/step"][()]
        assert 1 <= len(steps) < 41 and steps[-1] < 160
    info = cem("info", out)
    assert info.exit_code == 0 and "status      cancelled" in info.stdout


@pytest.mark.skipif(not CEM.exists(), reason="console script not installed (pip install -e .)")
def test_ctrl_c_cancels_the_cli_run(tmp_path: Path) -> None:
    out = tmp_path / "interrupted.h5"
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": os.environ.get(
            "NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[2] / ".numba-cache")
        ),
    }
    proc = subprocess.Popen(
        [
            str(CEM),
            "run",
            "rebound",
            "-o",
            str(out),
            "--set",
            "duration=1e3",
            "--set",
            "output.frames=false",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    try:
        deadline = time.monotonic() + 60.0
        while not out.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=180)  # a cold cache compiles first
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == commands.EXIT_INTERRUPTED, err.decode()
    assert b"cancelled at step" in err
    assert status_of(out) == "cancelled"
    assert check_h5md(out) == []


# -- info and check-dt ---------------------------------------------------------------------
def test_info_reports_status_size_peak_and_provenance(stack_runs: list[Path]) -> None:
    result = cem("info", stack_runs[0])
    assert result.exit_code == 0, result.output
    text = result.stdout
    for line in (
        "case        stack",
        "status      complete (finished)",
        "elements    2",
        "frames      21  (t = 0 .. 0.004 s)",
        "P-H peak    not reached (P has not fallen to 0.95 of it): P = ",  # pressed to the end
        "breaks      tension 0, slip 0  (0 contacts)",
        "  cem_version      0.1.0",
        "  critical_dt      ",
    ):
        assert line in text
    data = json.loads(cem("info", stack_runs[0], "--json").stdout)
    assert data["frames"] == 21 and data["time_span"] == pytest.approx([0.0, 0.004])
    assert data["ph_peak"]["load"] > 0.0 and data["provenance"]["steps"] == 160
    assert data["events"] == {"tension": 0, "slip": 0, "contacts": 0}


def test_info_counts_break_events_by_mode(tmp_path: Path) -> None:
    out = tmp_path / "rebound.h5"
    assert cem("run", "rebound", "-o", out, "--set", "duration=0.002", "-q").exit_code == 0
    with h5py.File(out, "r") as f:
        mode = f["events/breaks/mode"][()]
    ev = json.loads(cem("info", out, "--json").stdout)["events"]
    assert ev["tension"] == int((mode == 0).sum()) and ev["slip"] == int((mode == 1).sum())


def test_info_rejects_a_file_that_is_not_a_result(tmp_path: Path) -> None:
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    assert cem("info", other).exit_code == EXIT_INVALID
    assert cem("info", tmp_path / "missing.h5").exit_code == EXIT_INVALID


def test_check_dt_prints_the_limit_and_the_margin() -> None:
    result = cem("check-dt", "rebound")
    assert result.exit_code == 0, result.output
    crit = cem_core.critical_dt(cem_core.load_case("rebound"))
    lines = result.stdout.splitlines()
    assert lines[0].startswith(f"critical_dt  {crit:.6g} s")
    assert lines[1].startswith("dt           2.5e-05 s  (fixed)")
    assert lines[2].startswith(f"margin       {crit / 2.5e-5:.4g}")
    auto = cem("check-dt", "rebound", "--set", "dt=auto")
    margin = 1.0 / Case.model_fields["dt_safety"].default  # auto = dt_safety x critical_dt
    assert auto.exit_code == 0 and f"margin       {margin:.4g}  " in auto.stdout


def test_check_dt_above_the_limit_names_dt() -> None:
    result = cem("check-dt", "rebound", "--set", "dt=1e-3")
    assert result.exit_code == EXIT_INVALID
    assert "margin       0.08" in result.stdout
    assert "unstable time step: dt: 0.001 s is above the stable limit" in result.stderr
    allowed = cem("check-dt", "rebound", "--set", "dt=1e-3", "--set", "allow_unstable=true")
    assert allowed.exit_code == 0 and "allowed by allow_unstable" in allowed.stderr


# -- plot ----------------------------------------------------------------------------------
def assert_png(path: Path) -> None:
    assert path.stat().st_size > 1000
    assert path.read_bytes()[:8] == PNG


def test_plot_ph_overlays_several_files(stack_runs: list[Path], tmp_path: Path) -> None:
    png = tmp_path / "ph.png"
    result = cem("plot", *stack_runs, "--ph", "-o", png)
    assert result.exit_code == 0, result.output
    assert_png(png)


@pytest.mark.parametrize(
    "mode", [["--snapshot", "0.003"], ["--trajectories"], ["--trajectories", "--since", "0.002"]]
)
def test_plot_snapshot_and_trajectories(
    stack_runs: list[Path], tmp_path: Path, mode: list[str]
) -> None:
    png = tmp_path / "scene.png"
    result = cem("plot", stack_runs[0], *mode, "-o", png)
    assert result.exit_code == 0, result.output
    assert_png(png)


def test_plot_argument_errors(stack_runs: list[Path], tmp_path: Path) -> None:
    png = tmp_path / "x.png"
    assert cem("plot", stack_runs[0], "-o", png).exit_code == EXIT_INVALID
    assert cem("plot", stack_runs[0], "--ph", "--trajectories", "-o", png).exit_code == 2
    assert cem("plot", *stack_runs, "--trajectories", "-o", png).exit_code == EXIT_INVALID
    rebound = tmp_path / "rebound.h5"
    assert cem("run", "rebound", "-o", rebound, "--set", "duration=0.0005", "-q").exit_code == 0
    no_probe = cem("plot", rebound, "--ph", "-o", png)
    assert no_probe.exit_code == EXIT_INVALID and "has no P-H curve" in no_probe.stderr
    assert not png.exists()


# -- warmup and registration ---------------------------------------------------------------
def test_warmup_compiles_the_stages_of_named_cases(tmp_path: Path) -> None:
    names = {c["name"] for c in warmup_cases(2)}
    assert names == set(cem_core.list_examples())
    assert len(warmup_cases(2)) == 2 * len(names)  # each at 1 and at 2 threads
    bonded = tmp_path / "bonded.json"
    doc = cem_core.example_case("bar-slow")
    bonded.write_text(json.dumps(doc))
    result = cem("warmup", "rebound", str(bonded))
    assert result.exit_code == 0, result.output
    assert "rebound" in result.stderr and "bar-slow" in result.stderr
    assert "warmup: " in result.stdout and "step builds ready" in result.stdout
    assert cem("warmup", str(tmp_path / "missing.json")).exit_code == EXIT_INVALID


def test_elements_deep_inside_each_other_are_refused(tmp_path: Path) -> None:
    doc = cem_core.example_case("rebound")
    doc["elements"] = [
        {"x": 0.0, "y": 1.0, "r": 0.08},
        {"x": 0.05, "y": 1.0, "r": 0.08},  # an overlap of 0.11 cm > half the radius
    ]
    path = tmp_path / "deep.json"
    path.write_text(json.dumps(doc))
    for args in (("run", str(path), "-o", str(tmp_path / "deep.h5")), ("check-dt", str(path))):
        result = cem(*args)
        assert result.exit_code == EXIT_INVALID, result.output
        assert "elements[1]" in result.stderr and "deep inside element 0" in result.stderr
    assert not (tmp_path / "deep.h5").exists()


def test_register_is_idempotent() -> None:
    fresh = typer.Typer()
    commands.register(fresh)
    commands.register(fresh)
    names = [c.name for c in fresh.registered_commands]
    assert sorted(names) == ["check-dt", "example", "info", "plot", "run", "schema", "warmup"]


def test_allow_unstable_flag_runs_and_marks_the_file(tmp_path: Path) -> None:
    out = tmp_path / "u.h5"
    refused = cem("run", "rebound", "-o", out, "--set", "dt=2e-4", "--set", "duration=0.002")
    assert refused.exit_code == EXIT_INVALID and "dt" in refused.stderr
    ran = cem(
        "run",
        "rebound",
        "-o",
        out,
        "--set",
        "dt=2e-4",
        "--set",
        "duration=0.002",
        "--allow-unstable",
        "-q",
    )
    assert ran.exit_code == 0, ran.output
    with h5py.File(out, "r") as f:
        assert f["parameters/provenance"].attrs["allow_unstable"]
        assert "critical_dt" in f.attrs["warnings"]
