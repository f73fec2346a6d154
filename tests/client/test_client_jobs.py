"""Submitting (dict, Case-like object, JSON and TOML file), listing along ``next`` links,
cancelling, and the typed 404s."""

from __future__ import annotations

import json

import pytest

import cem_client
from cem_client import CemClient, Job
from fake_ogc import BASE

CASE = {"name": "t", "loading": {"rate": 0.5}}


class FakeCase:
    """Duck-types ``cem_core.Case``: the client only needs ``model_dump``."""

    def model_dump(self, mode: str = "python") -> dict:
        assert mode == "json"
        return CASE


@pytest.mark.parametrize("kind", ["dict", "case", "json", "toml", "yaml"])
def test_submit_accepts_dict_case_and_paths(fake, tmp_path, kind):
    (tmp_path / "c.json").write_text(json.dumps(CASE))
    (tmp_path / "c.toml").write_text('name = "t"\n[loading]\nrate = 0.5\n')
    (tmp_path / "c.yaml").write_text("name: t\nloading:\n  rate: 5e-1\n")
    case = {
        "dict": CASE,
        "case": FakeCase(),
        "json": str(tmp_path / "c.json"),
        "toml": tmp_path / "c.toml",
        "yaml": tmp_path / "c.yaml",
    }[kind]
    with CemClient(BASE, transport=fake.transport()) as cem:
        job = cem.submit(case)
    assert isinstance(job, Job) and job.process_id == "cem-simulation"
    assert json.loads(fake.requests[0].content) == {"inputs": {"case": CASE}}
    assert fake.requests[0].headers["content-type"] == "application/json"


def test_submit_names_the_file_it_cannot_read(fake, tmp_path):
    bad = tmp_path / "c.yaml"
    bad.write_text("name: [t\n")
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(ValueError, match=r"c\.yaml"),
    ):
        cem.submit(bad)
    assert fake.requests == []


def test_submit_rejects_other_types(fake):
    with CemClient(BASE, transport=fake.transport()) as cem, pytest.raises(TypeError):
        cem.submit(42)


def test_jobs_follows_next_links_page_by_page(fake):
    for _ in range(5):
        fake.add_job([("successful", 100)])
    with CemClient(BASE, transport=fake.transport()) as cem:
        ids = [job.job_id for job in cem.jobs(limit=2)]
    assert ids == [f"job{i:04d}" for i in range(5)]
    pages = [r for r in fake.requests if r.url.path == "/jobs"]
    assert [r.url.params.get("offset") for r in pages] == [None, "2", "4"]
    assert all(r.url.params["limit"] == "2" for r in pages)


def test_jobs_filters_by_status_on_every_page(fake):
    for i in range(6):
        fake.add_job([("running" if i % 2 else "successful", 0)])
    with CemClient(BASE, transport=fake.transport()) as cem:
        running = list(cem.jobs(status="running", limit=2))
        both = list(cem.jobs(status=["running", "successful"]))
    assert [j.job_id for j in running] == ["job0001", "job0003", "job0005"]
    assert len(both) == 6
    pages = [r for r in fake.requests if r.url.path == "/jobs"]
    assert all("running" in r.url.params.get_list("status") for r in pages)


def test_jobs_is_lazy(fake):
    for _ in range(5):
        fake.add_job()
    with CemClient(BASE, transport=fake.transport()) as cem:
        it = cem.jobs(limit=2)
        next(it)
    assert len(fake.requests) == 1


def test_cancel_answers_dismissed(fake):
    job = fake.add_job([("running", 30)])
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.cancel(job.id).status == "dismissed"
        assert cem.get(job.id).status == "dismissed"
    assert fake.requests[0].method == "DELETE"


def test_unknown_job_raises_no_such_job(fake):
    with CemClient(BASE, transport=fake.transport()) as cem:
        with pytest.raises(cem_client.NoSuchJob) as info:
            cem.get("nope")
        assert isinstance(info.value, cem_client.NotFound)
        with pytest.raises(cem_client.NoSuchJob):
            cem.cancel("nope")


def test_hrefs_resolve_against_the_url_they_came_from():
    from cem_client._base import resolve

    page = "http://h/api/jobs?limit=2"
    assert resolve(page, "/api/jobs?offset=2") == "http://h/api/jobs?offset=2"
    assert resolve(page, "jobs?offset=2") == "http://h/api/jobs?offset=2"
    assert resolve(page, "http://other/jobs") == "http://other/jobs"
    with CemClient("http://h/api") as cem:
        assert cem._job_url("x", "/results") == "http://h/api/jobs/x/results"
