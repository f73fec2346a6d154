"""``cem converge`` and ``cem sweep``: bad input refused before anything runs (one line naming
the field, exit 2, nothing written), the quantities by name, and small real sweeps: a
failed member reported with its cause while the others complete, members in worker
processes, the table (CSV and JSON) and the overlay of P-H curves."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from cem_core import commands, load_case, study_commands
from cem_core.cli import EXIT_INVALID, app
from cem_core.errors import CaseError
from cem_core.quantities import check_quantity, parse_quantity
from cem_core.sweep import member_label, parse_grid, plan
from tests.unit.test_cli import STACK  # two bonded discs pressed by a wall: a P-H probe

commands.register(app)
study_commands.register(app)
runner = CliRunner()
PNG = b"\x89PNG\r\n\x1a\n"


def cem(*args: str | Path) -> Any:
    return runner.invoke(app, [str(a) for a in args])


def _refused(result: Any, field: str) -> str:
    assert result.exit_code == EXIT_INVALID, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"{field}:"), lines[0]
    assert "Traceback" not in result.output
    return lines[0]


@pytest.mark.parametrize(
    ("grid", "field", "words"),
    [
        ("contacts.element_wall.cohesionn=1,2", "contacts.element_wall.cohesionn", "xtra"),
        ("contacts.element_wall.cohesion=1e4,lots", "contacts.element_wall.cohesion", "number"),
        ("contacts.element_wall.cohesion=", "contacts.element_wall.cohesion", "empty"),
        ("nosuch.deep.field=1,2", "nosuch.deep.field", "no such field"),
        ("region_policy=history,thawed", "region_policy", "frozen-initial"),
        ("integration_points=8,2.5", "integration_points", "whole number"),
    ],
)
def test_sweep_refuses_a_bad_grid_before_running(
    tmp_path: Path, grid: str, field: str, words: str
) -> None:
    out = tmp_path / "sweep"
    line = _refused(cem("sweep", "rebound", "--set-grid", grid, "-o", out), field)
    assert words in line
    assert not out.exists()


def test_sweep_refuses_a_grid_over_the_limit(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    grids = [f"--set-grid=contacts.element_wall.{k}=1,2,3,4,5" for k in ("kn", "ks", "mu")]
    line = _refused(cem("sweep", "rebound", *grids, "-o", out), "--set-grid")
    assert "125 members (5 x 5 x 5)" in line and "limit of 64" in line
    line = _refused(
        cem("sweep", "rebound", grids[0], "--max-members", "4", "-o", out), "--set-grid"
    )
    assert "5 members" in line and "limit of 4" in line
    assert not out.exists()


def test_sweep_refuses_a_field_given_twice_and_a_full_directory(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    g = "--set-grid=dt=1e-5,2e-5"
    _refused(cem("sweep", "rebound", g, g, "-o", out), "dt")
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    _refused(cem("sweep", "rebound", g, "-o", out), "--out")
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_grid_values_split_outside_brackets() -> None:
    g = parse_grid('gravity=[0, -980],[0.0, 0.0], "a,b" ')
    assert g.field == "gravity" and g.values == ["[0, -980]", "[0.0, 0.0]", '"a,b"']
    p = plan("rebound", ["gravity=[0, -980],[0, 0]", "contacts.element_wall.zeta_n=0,1"])
    assert len(p.members) == 4
    assert member_label(p, 1) == "gravity=[0, -980], zeta_n=1"
    assert p.members[1] == ["gravity=[0, -980]", "contacts.element_wall.zeta_n=1"]
    with pytest.raises(CaseError, match="field=v1"):
        parse_grid("novalue")


@pytest.mark.parametrize(
    ("args", "field", "words"),
    [
        (["--quantity", "nope"], "quantity", "not a quantity"),
        (["--quantity", "peak_load"], "quantity", "no ph probe"),
        (["--quantity", "element[3].x"], "quantity", "has 1 elements"),
        (["--quantity", "wall.floor.force_y"], "quantity", "no wall 'floor'"),
        (["--quantity", "energy.heat"], "quantity", "energy term is one of"),
        (["--quantity", "restitution", "--tol", "0%"], "--tol", "percentage"),
        (["--quantity", "restitution", "--tol", "lots"], "--tol", "got 'lots'"),
        (["--quantity", "restitution", "--rungs", "2"], "--rungs", "3 to 10"),
        (["--quantity", "restitution", "--coarsest", "0"], "--coarsest", "dt > 0"),
        (["--quantity", "restitution", "--set", "dt=-1"], "dt", "greater than"),
    ],
)
def test_converge_refuses_bad_input_before_running(
    tmp_path: Path, args: list[str], field: str, words: str
) -> None:
    out = tmp_path / "converge"
    line = _refused(cem("converge", "rebound", *args, "-o", out), field)
    assert words in line
    assert not (out / "rungs").exists()


def test_quantity_names() -> None:
    case = load_case("rebound")
    assert parse_quantity("wall.top.force_y.max").stat == "max"
    assert parse_quantity("energy.kinetic").stat == "final"
    assert parse_quantity("restitution[2]").key == "2"
    check_quantity("element[0].vy", case)
    check_quantity("energy.dissipated.max", case)
    with pytest.raises(CaseError, match=r"output\.frames is off"):
        check_quantity("restitution", load_case("rebound", ["output.frames=false"]))
    with pytest.raises(CaseError, match="starts at rest"):
        check_quantity("restitution", load_case("rebound", ["elements[0].vy=0"]))
    with pytest.raises(CaseError, match="ends in one of"):
        parse_quantity("energy.kinetic.mean")


def test_sweep_runs_members_in_workers_and_reports_a_failure(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    result = cem(
        "sweep",
        json.dumps(STACK),
        "--set-grid",
        "contacts.element_element.cohesion=0,1e5",
        "--set-grid",
        "dt=2.5e-5,1e-3",  # 1e-3 s is above critical_dt: refused when the member starts
        "--jobs",
        "2",
        "-o",
        out,
    )
    assert result.exit_code == 0, result.output
    table = json.loads((out / "sweep.json").read_text())
    rows = table["members"]
    assert [(r["contacts.element_element.cohesion"], r["dt"]) for r in rows] == [
        (0, 2.5e-5),
        (0, 1e-3),
        (1e5, 2.5e-5),
        (1e5, 1e-3),
    ]
    good = [r for r in rows if r["dt"] == 2.5e-5]
    bad = [r for r in rows if r not in good]
    assert [r["status"] for r in good] == ["complete", "complete"]
    for r in bad:
        assert r["status"] == "invalid" and "above the stable limit" in r["cause"]
        assert r["run_dt"] is None and r["peak_load"] is None and r["file"] is None
    for r in good:
        assert (out / r["file"]).exists() and r["peak_load"] > 0.0
        assert r["element_steps"] == 2 * r["steps"] and r["cpu_s"] > 0.0
    with (out / "sweep.csv").open() as fh:
        csv_rows = list(csv.DictReader(fh))
    assert [r["status"] for r in csv_rows] == [r["status"] for r in rows]
    # the tension breaks are a count, as cem info gives them ("21403", not "21403.0")
    assert [r["breaks"].isdigit() for r in csv_rows] == [r["status"] == "complete" for r in rows]
    assert (out / "overlay.png").read_bytes().startswith(PNG)
    assert table["overlay"] == "overlay.png"
    assert "2 complete" in result.stdout and "invalid" in result.stdout
    # the stack is pressed to its end: its largest P is no peak, and the table says so
    assert "peak P [dyn/cm]" in result.stdout
    assert result.stdout.count("complete (peak not reached: P has not fallen to 0.95 of it)") == 2
    assert [r["peak_reached"] for r in good] == [False, False]


def test_converge_prints_the_table_and_writes_the_report(tmp_path: Path) -> None:
    out = tmp_path / "conv"
    args = ["converge", "rebound", "-Q", "restitution", "-Q", "element[0].y", "--rungs", "3"]
    result = cem(*args, "--jobs", "2", "--json", "--plot", "-o", out)
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report == json.loads((out / "converge.json").read_text())
    (lad,) = report["ladders"]  # exact integration: one ladder
    assert lad["knob"] == "dt" and lad["integration"] == "exact"
    assert [r["dt"] for r in lad["rows"]] == pytest.approx([2.5e-5, 1.25e-5, 6.25e-6])
    for r in lad["rows"]:
        assert r["status"] == "complete" and Path(r["file"]).exists()
        assert set(r["values"]) == {"restitution", "element[0].y"}
    for name in ("restitution", "element[0].y"):
        v = report["quantities"][name]
        if v["converged"]:
            assert v["estimate"] is not None and v["band"] >= 0.0
        else:
            assert v["estimate"] is None and v["reason"]
    assert (out / "rebound-converge.png").read_bytes().startswith(PNG)
    text = cem(*args, "-q")
    assert text.exit_code == 0, text.output
    assert "converge rebound: restitution, element[0].y" in text.stdout
    assert "restitution (reference: the exact ladder)" in text.stdout


def test_converge_of_a_sampled_case_runs_the_exact_ladder_too(tmp_path: Path) -> None:
    report = json.loads(
        cem(
            "converge", "rebound", "-Q", "restitution", "--rungs", "3", "--json",
            "--set", "integration=sampled", "--set", "integration_points=4", "-o", tmp_path,
        ).stdout
    )  # fmt: skip
    assert [lad["integration"] for lad in report["ladders"]] == ["sampled:4", "exact"]
    v = report["quantities"]["restitution"]
    assert v["reference"] == "exact"
    if v["converged"]:  # the sampled rungs' errors are measured against the exact estimate
        sampled = report["ladders"][0]
        for r, err in zip(sampled["rows"], sampled["errors"]["restitution"], strict=True):
            assert err == pytest.approx(abs(r["values"]["restitution"] - v["estimate"]))
