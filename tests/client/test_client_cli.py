"""The remote commands (``submit``, ``jobs``, ``status``, ``cancel``, ``fetch``) against the
fake server, with the exit codes of ``cem run``."""

from __future__ import annotations

import json
import sys

import pytest
import typer
from typer.testing import CliRunner

from cem_client import CemClient, cli
from fake_ogc import BASE, problem


@pytest.fixture
def run(fake, sleeps, monkeypatch):
    monkeypatch.setattr(
        cli,
        "make_client",
        lambda url, token=None: CemClient(url, token, transport=fake.transport()),
    )
    monkeypatch.setenv("CEM_URL", BASE)
    app = typer.Typer()

    @app.callback()
    def root() -> None:
        """cem"""

    cli.register(app)
    runner = CliRunner()
    return lambda *args: runner.invoke(app, list(args))


@pytest.fixture
def case_file(tmp_path):
    path = tmp_path / "case.json"
    path.write_text(json.dumps({"loading": {"rate": 1.0}, "name": "c"}))
    return path


def test_submit_prints_the_job_id_and_applies_set(run, fake, case_file):
    res = run("submit", str(case_file), "--set", "loading.rate=0.5", "--set", "name=x y")
    assert res.exit_code == 0, res.output
    assert res.stdout.strip() == "job0000"
    assert fake.jobs["job0000"].case == {"loading": {"rate": 0.5}, "name": "x y"}


def test_submit_wait_and_download(run, fake, case_file, tmp_path):
    out = tmp_path / "out.h5"
    res = run("submit", str(case_file), "--token", "tok", "-o", str(out))
    assert res.exit_code == 0, res.output
    assert out.read_bytes() == fake.trajectory
    assert b"out.h5:/particles" in out.with_suffix(".xmf").read_bytes()
    assert fake.requests[0].headers["authorization"] == "Bearer tok"


@pytest.mark.parametrize("bad", ["nope.x=1", "novalue", "loading.rate.x=1"])
def test_bad_set_exits_2(run, fake, case_file, bad):
    res = run("submit", str(case_file), "--set", bad)
    assert res.exit_code == 2
    assert "error:" in res.output and fake.jobs == {}


def test_missing_case_file_exits_2(run, tmp_path):
    assert run("submit", str(tmp_path / "missing.json")).exit_code == 2


def test_server_side_invalid_case_exits_2(run, fake, case_file):
    errors = [{"field": "loading.rate", "message": "must be > 0"}]
    fake.faults.append(("/processes", problem(422, "invalid case", errors=errors)))
    res = run("submit", str(case_file))
    assert res.exit_code == 2 and "loading.rate: must be > 0" in res.output


@pytest.mark.parametrize(
    ("failure", "code"),
    [("unstable_time_step", 3), ("non_finite_state", 3), ("invalid_case", 2), ("worker_lost", 1)],
)
def test_failed_job_exit_code_follows_the_failure_cause(run, fake, case_file, failure, code):
    fake.script = [("running", 5), ("failed", 5)]
    doc = problem(422 if code != 1 else 500, "Job failed", detail="x", failure=failure)
    fake.faults.append(("/jobs/job0000/results", doc))
    res = run("submit", str(case_file), "--wait")
    assert res.exit_code == code, res.output


def test_failure_cause_from_the_status_wins(run, fake, case_file):
    fake.script = [("running", 5), ("failed", 5)]
    fake.failure = "energy_blow_up"  # the statusInfo's own ``failure`` member
    assert run("submit", str(case_file), "--wait").exit_code == 3


def test_jobs_status_cancel_fetch(run, fake, tmp_path):
    for _ in range(3):
        fake.add_job([("successful", 100)])
    res = run("jobs", "--limit", "2")
    assert res.exit_code == 0 and res.stdout.count("job000") == 2
    res = run("jobs", "--json")
    assert [json.loads(line)["jobID"] for line in res.stdout.splitlines()] == [
        "job0000",
        "job0001",
        "job0002",
    ]
    res = run("status", "job0001", "--json")
    assert json.loads(res.stdout)["status"] == "successful"
    assert "successful" in run("status", "job0001").stdout
    res = run("fetch", "job0001", "--output", "ph-curve", "-o", str(tmp_path))
    assert res.exit_code == 0
    assert json.loads((tmp_path / "job0001-ph-curve.json").read_text())["peak"]["load"] == 5e6
    res = run("fetch", "job0001", "-o", str(tmp_path))
    h5, xmf = tmp_path / "job0001-trajectory.h5", tmp_path / "job0001-trajectory.xmf"
    assert res.exit_code == 0 and res.stdout.split() == [str(h5), str(xmf)]
    assert h5.read_bytes() == fake.trajectory
    assert b"job0001-trajectory.h5:/particles" in xmf.read_bytes()
    assert run("fetch", "job0001", "-o", str(tmp_path / "t.xmf")).exit_code == 2
    assert "dismissed" in run("cancel", "job0002").stdout


def test_an_output_the_job_lacks_is_one_plain_line(run, fake, tmp_path):
    fake.add_job([("successful", 100)])
    res = run("fetch", "job0000", "--output", "nothing", "-o", str(tmp_path))
    assert res.exit_code == 2
    have = sorted(fake.outputs("job0000"))
    assert res.stderr.splitlines() == [f"error: job job0000 has no output 'nothing'; it has {have}"]


def test_unknown_job_exits_1(run):
    res = run("status", "nope")
    assert res.exit_code == 1 and "no such job" in res.output


def test_examples_by_name_with_set(run, fake):
    pytest.importorskip("cem_core.examples")
    res = run("submit", "uniaxial-type2", "--set", "duration=0.01")
    assert res.exit_code == 0, res.output
    assert fake.jobs["job0000"].case["duration"] == 0.01
    assert run("submit", "no-such-example").exit_code == 2


CASE_TEXTS = {
    "case.json": '{"name": "c", "dt": 2.5e-5, "loading": {"rate": 1.0}}',
    "case.yaml": "name: c\ndt: 2.5e-5\nloading: {rate: 1.0}  # YAML, as cem run reads it\n",
    "case.toml": 'name = "c"\ndt = 2.5e-5\n[loading]\nrate = 1.0\n',
}


@pytest.mark.parametrize("name", sorted(CASE_TEXTS))
def test_submit_reads_the_formats_cem_run_reads(run, fake, tmp_path, name):
    path = tmp_path / name
    path.write_text(CASE_TEXTS[name])
    res = run("submit", str(path), "--set", "loading.rate=0.5")
    assert res.exit_code == 0, res.output
    assert fake.jobs["job0000"].case == {"name": "c", "dt": 2.5e-5, "loading": {"rate": 0.5}}


def test_submit_of_yaml_without_pyyaml_says_what_to_install(run, fake, tmp_path, monkeypatch):
    path = tmp_path / "case.yaml"
    path.write_text(CASE_TEXTS["case.yaml"])
    monkeypatch.setitem(sys.modules, "yaml", None)  # import yaml raises ImportError
    res = run("submit", str(path))
    assert res.exit_code == 2
    assert "needs PyYAML: pip install 'cem[yaml]'" in res.output and fake.jobs == {}
