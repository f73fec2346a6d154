"""The asynchronous client: :class:`AsyncCemClient`, the twin of :mod:`cem_client._sync`
with the same methods as coroutines (``jobs(...)`` is an async iterator)."""

from __future__ import annotations

import dataclasses
from collections.abc import AsyncIterator, Iterable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import anyio
import httpx

from cem_client import _base, errors
from cem_client.models import Job, JobList, OutputRef, PHCurve, StudyResult

__all__ = ["AsyncCemClient", "AsyncJobs", "AsyncResults", "AsyncStudies"]


class AsyncJobs:
    """``/processes/cem-simulation/execution`` and ``/jobs``. Calling it lists jobs."""

    def __init__(self, client: AsyncCemClient) -> None:
        self._c = client

    async def submit(self, case: Any, idempotency_key: str | None = None) -> Job:
        """Submit ``case`` (dict, Case or path). The key is reused across this call's retries."""
        body = _base.case_payload(case)
        key = idempotency_key or _base.new_idempotency_key()
        url = self._c._url(f"processes/{_base.PROCESS_ID}/execution")
        r = await self._c._request("POST", url, json=body, headers={"Idempotency-Key": key})
        return Job.model_validate(r.json())

    async def get(self, job_id: str) -> Job:
        r = await self._c._request("GET", self._c._job_url(job_id))
        return Job.model_validate(r.json())

    async def __call__(
        self,
        status: str | Iterable[str] | None = None,
        limit: int | None = None,
        process_id: str | None = None,
    ) -> AsyncIterator[Job]:
        """Every job, page by page along the ``next`` links (``limit`` is the page size)."""
        params: dict[str, Any] = {}
        if status is not None:
            params["status"] = [status] if isinstance(status, str) else list(status)
        if limit is not None:
            params["limit"] = limit
        if process_id is not None:
            params["processID"] = process_id
        url: str | None = self._c._url("jobs")
        while url is not None:
            r = await self._c._request("GET", url, params=params or None)
            page = JobList.model_validate(r.json())
            for job in page.jobs:
                yield job
            url = _base.resolve(r.url, page.next) if page.next and page.jobs else None
            params = {}

    async def cancel(self, job_id: str) -> Job:
        r = await self._c._request("DELETE", self._c._job_url(job_id))
        return Job.model_validate(r.json())

    async def wait(self, job_id: str, timeout: float | None = None, progress: bool = True) -> Job:
        """Await a terminal state; return the job if successful, else raise
        :class:`JobFailed` or :class:`JobDismissed` (or :class:`WaitTimeout`)."""
        st = _base.WaitState(job_id, timeout, progress)
        try:
            if await self._poll_once(st):
                return await self._outcome(st)
            if await self._follow_events(st):
                return await self._outcome(st)
            while True:
                st.check_deadline()
                if await self._poll_once(st):
                    return await self._outcome(st)
        finally:
            st.bar.close()

    async def _poll_once(self, st: _base.WaitState) -> bool:
        headers = {"If-None-Match": st.etag} if st.etag else {}
        if st.polled:
            await self._c._sleep(st.poll_delay(st.last_headers))
            st.check_deadline()
        st.polled = True
        try:
            r = await self._c._request("GET", self._c._job_url(st.job_id), headers=headers)
        except errors.RateLimited as exc:
            st.last_headers = exc.headers
            return False
        st.last_headers = r.headers
        if r.status_code == 304 and st.job is not None:
            return False
        return st.update(Job.model_validate(r.json()), r.headers.get("etag"))

    async def _follow_events(self, st: _base.WaitState) -> bool:
        url = self._c._job_url(st.job_id, "/events")
        headers = {"Accept": "text/event-stream", "Cache-Control": "no-cache"}
        try:
            async with self._c._http.stream(
                "GET", url, headers=headers, timeout=st.read_timeout(self._c.timeout)
            ) as r:
                if r.status_code != 200 or "text/event-stream" not in r.headers.get(
                    "content-type", ""
                ):
                    return False
                decoder = _base.SSEDecoder()
                async for line in r.aiter_lines():
                    ev = decoder.feed(line)
                    job = _base.status_from_event(ev) if ev is not None else None
                    if job is not None and st.update(job):
                        return True
                    st.check_deadline()
        except _base.RETRY_EXCEPTIONS:
            st.check_deadline()
        return False

    async def _outcome(self, st: _base.WaitState) -> Job:
        problem = None
        if st.job is not None and st.job.status == "failed":
            try:
                await self._c._request("GET", self._c._job_url(st.job_id, "/results"), retry=False)
            except errors.APIStatusError as exc:
                problem = exc.problem
        return st.outcome(problem)


class AsyncResults:
    """``/jobs/{id}/results``: the manifest and each output."""

    def __init__(self, client: AsyncCemClient) -> None:
        self._c = client

    async def manifest(self, job_id: str) -> dict[str, OutputRef]:
        r = await self._c._request("GET", self._c._job_url(job_id, "/results"))
        return {
            name: OutputRef.model_validate({**ref, "href": _base.resolve(r.url, ref["href"])})
            for name, ref in r.json().items()
        }

    async def _ref(self, job_id: str, output: str) -> OutputRef:
        manifest = await self.manifest(job_id)
        if output not in manifest:
            raise KeyError(f"job {job_id} has no output {output!r}; it has {sorted(manifest)}")
        return manifest[output]

    async def json(self, job_id: str, output: str) -> Any:
        ref = await self._ref(job_id, output)
        r = await self._c._request("GET", ref.href, headers={"Accept": "application/json"})
        return r.json()

    async def ph_curve(self, job_id: str) -> PHCurve:
        return PHCurve.from_json(await self.json(job_id, "ph-curve"))

    async def events(self, job_id: str) -> Any:
        return await self.json(job_id, "events")

    async def summary(self, job_id: str) -> dict[str, Any]:
        return await self.json(job_id, "summary")

    async def download(
        self,
        job_id: str,
        output: str = "trajectory",
        path: str | Path | None = None,
        resume: bool = True,
    ) -> Path:
        """As :meth:`cem_client.Results.download`."""
        saved = await self._save(job_id, output, await self._ref(job_id, output), path, resume)
        if output == _base.XDMF:
            _base.name_trajectory(saved, saved.stem + ".h5")
        return saved

    async def download_trajectory(
        self, job_id: str, path: str | Path | None = None, resume: bool = True
    ) -> tuple[Path, Path | None]:
        """As :meth:`cem_client.Results.download_trajectory`."""
        manifest = await self.manifest(job_id)
        if _base.TRAJECTORY not in manifest:
            raise KeyError(f"job {job_id} has no output 'trajectory'; it has {sorted(manifest)}")
        h5 = await self._save(job_id, _base.TRAJECTORY, manifest[_base.TRAJECTORY], path, resume)
        if _base.XDMF not in manifest:
            return h5, None
        xmf = _base.sidecar_path(h5)
        await self._save(job_id, _base.XDMF, manifest[_base.XDMF], xmf, resume)
        _base.name_trajectory(xmf, h5.name)
        return h5, xmf

    async def _save(
        self, job_id: str, output: str, ref: OutputRef, path: str | Path | None, resume: bool
    ) -> Path:
        target = _base.default_output_path(job_id, output, ref, Path(path) if path else None)
        state = _base.DownloadState(target, ref, resume=resume)
        attempt, restarted = 0, False
        while True:
            try:
                if not state.complete:
                    await self._fetch(ref.href, state)
                return state.finish()
            except errors.DownloadCorrupt:
                if restarted or not state.resumed_from:
                    raise
                restarted = True
                state.resumed_from = 0
            except _base.RETRY_EXCEPTIONS as exc:
                if not self._c.retry.should_retry(attempt, None):
                    raise _base.connection_error(exc) from exc
                await self._c._sleep(self._c.retry.delay(attempt))
                attempt += 1

    async def _fetch(self, url: str, state: _base.DownloadState) -> None:
        headers = {"Accept": "*/*", "Accept-Encoding": "identity", **state.request_headers()}
        async with self._c._stream("GET", url, headers=headers) as r:
            state.begin(r)
            with state.part.open("ab") as f:
                async for chunk in r.aiter_bytes():
                    state.write(chunk, f)


class AsyncStudies:
    """``cem-sweep`` and ``cem-converge``: a study job that owns member jobs."""

    def __init__(self, client: AsyncCemClient) -> None:
        self._c = client

    async def submit(
        self, process_id: str, inputs: dict[str, Any], idempotency_key: str | None = None
    ) -> Job:
        key = idempotency_key or _base.new_idempotency_key()
        url = self._c._url(f"processes/{process_id}/execution")
        r = await self._c._request(
            "POST", url, json={"inputs": inputs}, headers={"Idempotency-Key": key}
        )
        return Job.model_validate(r.json())

    async def members(self, job_id: str) -> list[Job]:
        r = await self._c._request("GET", self._c._job_url(job_id, "/members"))
        return [Job.model_validate(m) for m in r.json()["members"]]

    async def run(
        self, process_id: str, inputs: dict[str, Any], timeout: float | None, progress: bool
    ) -> StudyResult:
        job = await self.submit(process_id, inputs)
        job = await self._c.jobs.wait(job.job_id, timeout=timeout, progress=progress)
        result = await self._c.results.json(job.job_id, _base.STUDY_RESULT[process_id])
        return StudyResult(job, result)


class AsyncCemClient(_base.BaseClient):
    """The async twin of :class:`cem_client.CemClient`; ``transport`` goes to
    ``httpx.AsyncClient``. Use ``async with``, or await :meth:`aclose`."""

    def __init__(
        self,
        base_url: str | None = None,
        token: str | None = None,
        timeout: float | httpx.Timeout | None = None,
        max_retries: int = 2,
        *,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        super().__init__(base_url, token, timeout, max_retries)
        self._http = httpx.AsyncClient(
            headers=self._headers(),
            timeout=self.timeout,
            transport=transport,
            follow_redirects=True,
            event_hooks={"request": [self.credentials.apply_async]},
        )
        self.jobs = AsyncJobs(self)
        self.results = AsyncResults(self)
        self.studies = AsyncStudies(self)

    async def __aenter__(self) -> AsyncCemClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self._http.aclose()

    @staticmethod
    async def _sleep(seconds: float) -> None:
        await anyio.sleep(seconds)

    async def _send(
        self, method: str, url: str, *, stream: bool, retry: bool = True, **kw: Any
    ) -> httpx.Response:
        """One request with the bounded retries (none if not ``retry``); raises the typed
        error for status ≥ 400."""
        policy = self.retry if retry else dataclasses.replace(self.retry, max_retries=0)
        attempt = 0
        while True:
            try:
                request = self._http.build_request(method, url, **kw)
                r = await self._http.send(request, stream=stream)
            except httpx.TooManyRedirects as exc:
                raise _base.connection_error(exc) from exc
            except _base.RETRY_EXCEPTIONS as exc:
                if not policy.should_retry(attempt, None):
                    raise _base.connection_error(exc) from exc
                await self._sleep(policy.delay(attempt))
                attempt += 1
                continue
            if r.status_code < 400:
                return r
            if stream:
                await r.aread()  # an error body is small: read it to decide and to report
                await r.aclose()
            if policy.should_retry(attempt, r.status_code, r.headers) and _base.transient(r):
                await self._sleep(policy.delay(attempt, r.headers))
                attempt += 1
                continue
            _base.raise_for_problem(r)

    async def _request(self, method: str, url: str, **kw: Any) -> httpx.Response:
        return await self._send(method, url, stream=False, **kw)

    @asynccontextmanager
    async def _stream(self, method: str, url: str, **kw: Any) -> AsyncIterator[httpx.Response]:
        r = await self._send(method, url, stream=True, **kw)
        try:
            yield r
        finally:
            await r.aclose()

    async def health(self) -> dict[str, Any]:
        return (await self._request("GET", self._url("health"))).json()

    async def submit(self, case: Any, idempotency_key: str | None = None) -> Job:
        return await self.jobs.submit(case, idempotency_key)

    async def get(self, job_id: str) -> Job:
        return await self.jobs.get(job_id)

    async def cancel(self, job_id: str) -> Job:
        return await self.jobs.cancel(job_id)

    async def wait(self, job_id: str, timeout: float | None = None, progress: bool = True) -> Job:
        return await self.jobs.wait(job_id, timeout, progress)

    async def download(
        self,
        job_id: str,
        output: str = "trajectory",
        path: str | Path | None = None,
        resume: bool = True,
    ) -> Path:
        return await self.results.download(job_id, output, path, resume)

    async def download_trajectory(
        self, job_id: str, path: str | Path | None = None, resume: bool = True
    ) -> tuple[Path, Path | None]:
        return await self.results.download_trajectory(job_id, path, resume)

    async def ph_curve(self, job_id: str) -> PHCurve:
        return await self.results.ph_curve(job_id)

    async def events(self, job_id: str) -> Any:
        return await self.results.events(job_id)

    async def summary(self, job_id: str) -> dict[str, Any]:
        return await self.results.summary(job_id)

    async def sweep(
        self,
        case: Any,
        grids: dict[str, list[Any]],
        *,
        overrides: list[str] | None = None,
        timeout: float | None = None,
        progress: bool = True,
    ) -> StudyResult:
        inputs = _base.sweep_inputs(case, grids, overrides)
        return await self.studies.run(_base.SWEEP, inputs, timeout, progress)

    async def converge(
        self,
        case: Any,
        quantities: list[str],
        *,
        tol: str | float = "1%",
        rungs: int = 4,
        coarsest: float | None = None,
        overrides: list[str] | None = None,
        timeout: float | None = None,
        progress: bool = True,
    ) -> StudyResult:
        inputs = _base.converge_inputs(case, quantities, tol, rungs, coarsest, overrides)
        return await self.studies.run(_base.CONVERGE, inputs, timeout, progress)

    async def members(self, job_id: str) -> list[Job]:
        return await self.studies.members(job_id)
