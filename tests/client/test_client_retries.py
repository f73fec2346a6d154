"""Bounded retries: which answers are retried, the backoff, Retry-After, giving up, and one
Idempotency-Key across the retries of one call."""

from __future__ import annotations

import email.utils
import time

import httpx
import pytest

import cem_client
from cem_client import CemClient, RetryPolicy
from cem_client._base import parse_retry_after
from fake_ogc import BASE, FakeOGC, problem


def posts(fake: FakeOGC) -> list[httpx.Request]:
    return [r for r in fake.requests if r.method == "POST"]


@pytest.mark.parametrize("status", [408, 409, 429, 500, 502, 503, 504])
def test_retried_statuses_are_retried_once_then_succeed(fake, sleeps, status):
    fake.faults.append(("/processes", problem(status, "try again")))
    with CemClient(BASE, transport=fake.transport()) as cem:
        job = cem.submit({"n": 1})
    assert job.status == "accepted"
    assert len(posts(fake)) == 2
    assert len(sleeps) == 1 and 0.375 <= sleeps[0] <= 0.5


@pytest.mark.parametrize(
    ("status", "exc"),
    [
        (400, cem_client.BadRequest),
        (401, cem_client.Unauthorized),
        (403, cem_client.Forbidden),
        (404, cem_client.NotFound),
        (413, cem_client.PayloadTooLarge),
        (422, cem_client.InvalidCase),
    ],
)
def test_other_errors_are_not_retried_and_raise_their_class(fake, sleeps, status, exc):
    fake.faults.append(("/processes", problem(status, "no")))
    with CemClient(BASE, transport=fake.transport()) as cem, pytest.raises(exc) as info:
        cem.submit({"n": 1})
    assert len(posts(fake)) == 1 and sleeps == []
    assert info.value.status == status and info.value.problem.title == "no"


def test_invalid_case_lists_the_fields(fake, sleeps):
    errors = [{"field": "loading.rate", "message": "must be > 0"}]
    fake.faults.append(("/processes", problem(422, "invalid case", errors=errors)))
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(cem_client.InvalidCase) as info,
    ):
        cem.submit({"n": 1})
    assert info.value.errors == errors
    assert "loading.rate: must be > 0" in str(info.value)


def test_invalid_case_names_each_field_once(fake, sleeps):
    """The service's detail repeats its errors without their ``inputs.case.`` prefix: the
    message gives the errors, by their full field, once."""
    errors = [{"field": "inputs.case.dt", "message": "expected a number greater than 0"}]
    detail = "dt: expected a number greater than 0"
    fake.faults.append(("/processes", problem(422, "Invalid case", errors=errors, detail=detail)))
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(cem_client.InvalidCase) as info,
    ):
        cem.submit({"n": 1})
    assert str(info.value) == "422 Invalid case: inputs.case.dt: expected a number greater than 0"


def test_backoff_doubles_from_half_a_second_to_eight_with_jitter(fake, sleeps):
    for _ in range(7):
        fake.faults.append(("/jobs", problem(503, "busy")))
    cem = CemClient(BASE, transport=fake.transport(), max_retries=6)
    with cem, pytest.raises(cem_client.ServerError):
        cem.get("job0000")
    assert len(fake.requests) == 7
    for got, nominal in zip(sleeps, [0.5, 1, 2, 4, 8, 8], strict=True):
        assert 0.75 * nominal <= got <= nominal


def test_retry_after_seconds_and_http_date_are_honoured(fake, sleeps):
    fake.faults.append(("/jobs", httpx.Response(429, headers={"Retry-After": "3"})))
    when = email.utils.formatdate(time.time() + 20, usegmt=True)
    fake.faults.append(("/jobs", httpx.Response(503, headers={"Retry-After": when})))
    fake.add_job()
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.get("job0000").job_id == "job0000"
    assert sleeps[0] == 3.0
    assert 17.0 <= sleeps[1] <= 20.0


def test_a_retry_after_beyond_a_minute_is_not_waited_out_in_the_call(fake, sleeps):
    fake.faults.append(("/jobs", problem(429, "later", headers={"Retry-After": "3600"})))
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(cem_client.RateLimited) as info,
    ):
        cem.get("job0000")
    assert info.value.retry_after == 3600.0
    assert len(fake.requests) == 1 and sleeps == []


def test_retry_after_parsing():
    assert parse_retry_after({"retry-after-ms": "250"}) == 0.25
    assert parse_retry_after({"Retry-After": "soon"}) is None
    assert parse_retry_after({"Retry-After": "-3"}) == 0.0
    assert RetryPolicy().delay(0, {"Retry-After": "soon"}) <= 0.5


def test_gives_up_after_max_retries_with_the_last_error(fake, sleeps):
    for _ in range(3):
        fake.faults.append(("/jobs", problem(500, "boom")))
    cem = CemClient(BASE, transport=fake.transport(), max_retries=2)
    with cem, pytest.raises(cem_client.ServerError, match="500 boom"):
        cem.get("job0000")
    assert len(fake.requests) == 3 and len(sleeps) == 2


def test_connection_errors_are_retried_then_raised(fake, sleeps):
    fake.add_job()
    fake.faults.append(("/jobs", httpx.ConnectError("refused")))
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.get("job0000").status == "accepted"
        for _ in range(3):
            fake.faults.append(("/jobs", httpx.ReadTimeout("slow")))
        with pytest.raises(cem_client.APITimeoutError):
            cem.get("job0000")
        for _ in range(3):
            fake.faults.append(("/jobs", httpx.ConnectError("refused")))
        with pytest.raises(cem_client.APIConnectionError):
            cem.get("job0000")
    assert len(fake.requests) == 2 + 3 + 3


def test_max_retries_zero_means_one_try(fake, sleeps):
    fake.faults.append(("/jobs", problem(503, "busy")))
    cem = CemClient(BASE, transport=fake.transport(), max_retries=0)
    with cem, pytest.raises(cem_client.ServerError):
        cem.get("job0000")
    assert len(fake.requests) == 1 and sleeps == []


def test_one_idempotency_key_across_the_retries_of_one_call(fake, sleeps):
    fake.faults.append(("/processes", problem(503, "busy")))
    fake.faults.append(("/processes", httpx.ConnectError("reset")))
    with CemClient(BASE, transport=fake.transport()) as cem:
        first = cem.submit({"n": 1})
        second = cem.submit({"n": 1})
        chosen = cem.submit({"n": 1}, idempotency_key="my-key")
        again = cem.submit({"n": 1}, idempotency_key="my-key")
    keys = [r.headers["idempotency-key"] for r in posts(fake)]
    assert len(keys) == 6  # the first call took three tries, the other calls one each
    assert keys[0] == keys[1] == keys[2]  # one key across the retries of the first call
    assert keys[3] != keys[0]  # a new call, a new key
    assert keys[4] == keys[5] == "my-key"
    assert first.job_id != second.job_id
    assert chosen.job_id == again.job_id  # the server replayed the same job
    assert len(fake.jobs) == 3


def test_bearer_token_and_env_defaults(fake, monkeypatch):
    monkeypatch.setenv("CEM_URL", BASE + "/")
    monkeypatch.setenv("CEM_TOKEN", "tok")
    with CemClient(transport=fake.transport()) as cem:
        cem.submit({"n": 1})
    assert fake.requests[0].headers["authorization"] == "Bearer tok"
    assert str(fake.requests[0].url) == BASE + "/processes/cem-simulation/execution"
    monkeypatch.delenv("CEM_URL")
    with pytest.raises(ValueError, match="CEM_URL"):
        CemClient()


def test_results_of_a_failed_job_are_not_retried(fake, sleeps):
    """A 500 whose problem says the job failed is final: retrying cannot change it."""
    job = fake.add_job([("failed", 10)])
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(cem_client.ServerError) as info,
    ):
        cem.ph_curve(job.id)
    assert info.value.problem.type.endswith("job-failed")
    assert len(fake.requests) == 1 and sleeps == []
