"""``wait``: polling with If-None-Match and backoff, the SSE stream when offered, the fallback
from SSE to polling, JobFailed / JobDismissed, Retry-After and the timeout."""

from __future__ import annotations

import httpx
import pytest

import cem_client
from cem_client import CemClient
from cem_client._base import SSEDecoder, status_from_event
from fake_ogc import BASE, problem


def job_gets(fake, job_id="job0000"):
    return [r for r in fake.requests if r.method == "GET" and r.url.path == f"/jobs/{job_id}"]


def test_polling_sends_if_none_match_and_accepts_304(fake, sleeps):
    job = fake.add_job()
    with CemClient(BASE, transport=fake.transport()) as cem:
        done = cem.wait(job.id, progress=False)
    assert done.status == "successful" and done.progress == 100
    gets = job_gets(fake)
    assert "if-none-match" not in gets[0].headers
    etags = [r.headers.get("if-none-match") for r in gets[1:]]
    assert all(etags)
    assert etags[1] == etags[2]  # the unchanged state answered 304: the ETag was kept
    # backoff: 0.5 s, then ×1.5 while nothing changes, back to 0.5 s after a change
    assert sleeps[:3] == [0.5, 0.5, 0.75]


def test_sse_stream_is_used_when_offered(fake, sleeps):
    fake.sse = True
    job = fake.add_job()
    with CemClient(BASE, transport=fake.transport()) as cem:
        done = cem.wait(job.id, progress=False)
    assert done.status == "successful"
    assert len(job_gets(fake)) == 1  # one GET, then everything came on the stream
    events = [r for r in fake.requests if r.url.path.endswith("/events")]
    assert events[0].headers["accept"] == "text/event-stream"
    assert sleeps == []


def test_sse_that_ends_early_falls_back_to_polling(fake, sleeps):
    fake.sse = True
    job = fake.add_job()
    early = "event: status\ndata: " + '{"jobID": "job0000", "status": "running", "progress": 5}\n\n'
    sse = {"content-type": "text/event-stream"}
    fake.faults.append(("/jobs/job0000/events", httpx.Response(200, text=early, headers=sse)))
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.wait(job.id, progress=False).status == "successful"
    assert len(job_gets(fake)) > 1


def test_sse_connection_drop_falls_back_to_polling(fake, sleeps):
    fake.sse = True
    job = fake.add_job()
    fake.faults.append(("/jobs/job0000/events", httpx.ReadError("reset")))
    with CemClient(BASE, transport=fake.transport()) as cem:
        assert cem.wait(job.id, progress=False).status == "successful"


def test_failed_job_raises_with_the_servers_problem(fake, sleeps):
    job = fake.add_job([("running", 10), ("failed", 10)])
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(cem_client.JobFailed) as info,
    ):
        cem.wait(job.id, progress=False)
    assert info.value.job.status == "failed"
    assert info.value.problem is not None and info.value.problem.detail == "bond broke"
    assert "bond broke" in str(info.value)
    results = [r for r in fake.requests if r.url.path.endswith("/results")]
    assert len(results) == 1  # the problem is fetched once, not retried


def test_dismissed_job_raises(fake, sleeps):
    job = fake.add_job([("running", 10), ("dismissed", 10)])
    with CemClient(BASE, transport=fake.transport()) as cem, pytest.raises(cem_client.JobDismissed):
        cem.wait(job.id, progress=False)


def test_retry_after_on_a_poll_is_honoured(fake, sleeps):
    job = fake.add_job([("running", 0), ("successful", 100)])
    answer = httpx.Response(200, json=job.info(), headers={"Retry-After": "4"})
    fake.faults.append(("/jobs/job0000$", answer))
    with CemClient(BASE, transport=fake.transport()) as cem:
        cem.wait(job.id, progress=False)
    assert sleeps[0] == 4.0


def test_rate_limited_poll_keeps_waiting(fake, sleeps):
    job = fake.add_job([("running", 0), ("successful", 100)])
    fake.faults.append(("/jobs/job0000$", problem(429, "slow down", headers={"Retry-After": "2"})))
    with CemClient(BASE, transport=fake.transport(), max_retries=0) as cem:
        assert cem.wait(job.id, progress=False).status == "successful"
    assert sleeps == [2.0, 0.5]


def test_timeout_raises_wait_timeout_with_the_last_status(fake):
    job = fake.add_job([("running", 40)])
    with (
        CemClient(BASE, transport=fake.transport()) as cem,
        pytest.raises(cem_client.WaitTimeout) as info,
    ):
        cem.wait(job.id, timeout=0.3, progress=False)
    assert info.value.job.progress == 40
    assert isinstance(info.value, TimeoutError)


def test_progress_bar_reaches_100(fake, sleeps, capsys):
    job = fake.add_job()
    with CemClient(BASE, transport=fake.transport()) as cem:
        cem.wait(job.id, progress=True)
    err = capsys.readouterr().err
    assert "100/100" in err and "successful" in err


def test_sse_decoder_follows_the_whatwg_rules():
    d = SSEDecoder()
    lines = [": comment", "event: status", 'data: {"a":', "data: 1}", "id: 7", "retry: 100", ""]
    out = [d.feed(line) for line in lines]
    assert out[:-1] == [None] * 6
    ev = out[-1]
    assert (ev.event, ev.data, ev.id, ev.retry) == ("status", '{"a":\n1}', "7", 100)
    assert d.feed("") is None  # a blank line with nothing buffered dispatches nothing
    assert d.feed("data:x") is None and d.feed("").data == "x"  # no space after the colon
    assert status_from_event(ev) is None  # not a statusInfo
