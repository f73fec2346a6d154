"""The synchronous client: :class:`CemClient`, with one resource class per noun
(:class:`Jobs`, :class:`Results`). Its twin is :mod:`cem_client._async`."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

from cem_client import _base, errors
from cem_client.models import Job, JobList, OutputRef, PHCurve, StudyResult

__all__ = ["CemClient", "Jobs", "Results", "Studies"]


class Jobs:
    """``/processes/cem-simulation/execution`` and ``/jobs``. Calling it lists jobs."""

    def __init__(self, client: CemClient) -> None:
        self._c = client

    def submit(self, case: Any, idempotency_key: str | None = None) -> Job:
        """Submit ``case`` (dict, Case or path). The key is reused across this call's retries."""
        body = _base.case_payload(case)
        key = idempotency_key or _base.new_idempotency_key()
        url = self._c._url(f"processes/{_base.PROCESS_ID}/execution")
        r = self._c._request("POST", url, json=body, headers={"Idempotency-Key": key})
        return Job.model_validate(r.json())

    def get(self, job_id: str) -> Job:
        return Job.model_validate(self._c._request("GET", self._c._job_url(job_id)).json())

    def __call__(
        self,
        status: str | Iterable[str] | None = None,
        limit: int | None = None,
        process_id: str | None = None,
    ) -> Iterator[Job]:
        """Every job (newest first, as the server orders them), page by page along the
        ``next`` links. ``limit`` is the page size asked of the server."""
        params: dict[str, Any] = {}
        if status is not None:
            params["status"] = [status] if isinstance(status, str) else list(status)
        if limit is not None:
            params["limit"] = limit
        if process_id is not None:
            params["processID"] = process_id
        url: str | None = self._c._url("jobs")
        while url is not None:
            r = self._c._request("GET", url, params=params or None)
            page = JobList.model_validate(r.json())
            yield from page.jobs
            url = _base.resolve(r.url, page.next) if page.next and page.jobs else None
            params = {}  # the next href carries its own query (httpx: {} would erase it)

    def cancel(self, job_id: str) -> Job:
        """Dismiss the job: cancel it if it runs, remove it if it is finished."""
        return Job.model_validate(self._c._request("DELETE", self._c._job_url(job_id)).json())

    def wait(self, job_id: str, timeout: float | None = None, progress: bool = True) -> Job:
        """Block until the job is terminal; return it if successful, else raise
        :class:`JobFailed` or :class:`JobDismissed` (or :class:`WaitTimeout`)."""
        st = _base.WaitState(job_id, timeout, progress)
        try:
            if self._poll_once(st):
                return self._outcome(st)
            if self._follow_events(st):
                return self._outcome(st)
            while True:
                st.check_deadline()
                if self._poll_once(st):
                    return self._outcome(st)
        finally:
            st.bar.close()

    def _poll_once(self, st: _base.WaitState) -> bool:
        """One GET with If-None-Match (after the poll delay, unless it is the first)."""
        headers = {"If-None-Match": st.etag} if st.etag else {}
        if st.polled:
            self._c._sleep(st.poll_delay(st.last_headers))
            st.check_deadline()
        st.polled = True
        try:
            r = self._c._request("GET", self._c._job_url(job_id=st.job_id), headers=headers)
        except errors.RateLimited as exc:
            st.last_headers = exc.headers
            return False
        st.last_headers = r.headers
        if r.status_code == 304 and st.job is not None:
            return False
        return st.update(Job.model_validate(r.json()), r.headers.get("etag"))

    def _follow_events(self, st: _base.WaitState) -> bool:
        """Follow the SSE stream; False if it is not offered or ends before a terminal state."""
        url = self._c._job_url(st.job_id, "/events")
        headers = {"Accept": "text/event-stream", "Cache-Control": "no-cache"}
        try:
            with self._c._http.stream(
                "GET", url, headers=headers, timeout=st.read_timeout(self._c.timeout)
            ) as r:
                if r.status_code != 200 or "text/event-stream" not in r.headers.get(
                    "content-type", ""
                ):
                    return False
                decoder = _base.SSEDecoder()
                for line in r.iter_lines():
                    ev = decoder.feed(line)
                    job = _base.status_from_event(ev) if ev is not None else None
                    if job is not None and st.update(job):
                        return True
                    st.check_deadline()
        except _base.RETRY_EXCEPTIONS:
            st.check_deadline()
        return False

    def _outcome(self, st: _base.WaitState) -> Job:
        problem = None
        if st.job is not None and st.job.status == "failed":
            try:
                self._c._request("GET", self._c._job_url(st.job_id, "/results"), retry=False)
            except errors.APIStatusError as exc:
                problem = exc.problem
        return st.outcome(problem)


class Results:
    """``/jobs/{id}/results``: the manifest and each output."""

    def __init__(self, client: CemClient) -> None:
        self._c = client

    def manifest(self, job_id: str) -> dict[str, OutputRef]:
        r = self._c._request("GET", self._c._job_url(job_id, "/results"))
        base = r.url
        return {
            name: OutputRef.model_validate({**ref, "href": _base.resolve(base, ref["href"])})
            for name, ref in r.json().items()
        }

    def _ref(self, job_id: str, output: str) -> OutputRef:
        manifest = self.manifest(job_id)
        if output not in manifest:
            raise KeyError(f"job {job_id} has no output {output!r}; it has {sorted(manifest)}")
        return manifest[output]

    def json(self, job_id: str, output: str) -> Any:
        ref = self._ref(job_id, output)
        return self._c._request("GET", ref.href, headers={"Accept": "application/json"}).json()

    def ph_curve(self, job_id: str) -> PHCurve:
        return PHCurve.from_json(self.json(job_id, "ph-curve"))

    def events(self, job_id: str) -> Any:
        return self.json(job_id, "events")

    def summary(self, job_id: str) -> dict[str, Any]:
        return self.json(job_id, "summary")

    def download(
        self,
        job_id: str,
        output: str = "trajectory",
        path: str | Path | None = None,
        resume: bool = True,
    ) -> Path:
        """Save one output to ``path`` (a file, a folder, or None for the current folder).
        A dropped connection, or a ``.part`` file left by an earlier call, resumes with
        Range + If-Range. The file is checked against the manifest's size and sha256. An
        XDMF sidecar then names the trajectory as ``<its stem>.h5``, the name
        :meth:`download_trajectory` gives the trajectory beside it."""
        saved = self._save(job_id, output, self._ref(job_id, output), path, resume)
        if output == _base.XDMF:
            _base.name_trajectory(saved, saved.stem + ".h5")
        return saved

    def download_trajectory(
        self, job_id: str, path: str | Path | None = None, resume: bool = True
    ) -> tuple[Path, Path | None]:
        """Save the trajectory to ``path`` (as :meth:`download`) and its XDMF sidecar beside
        it as ``<stem>.xmf``, which then names the trajectory as it was saved, so the pair
        opens in ParaView. The sidecar is None when the server has none."""
        manifest = self.manifest(job_id)
        if _base.TRAJECTORY not in manifest:
            raise KeyError(f"job {job_id} has no output 'trajectory'; it has {sorted(manifest)}")
        h5 = self._save(job_id, _base.TRAJECTORY, manifest[_base.TRAJECTORY], path, resume)
        if _base.XDMF not in manifest:
            return h5, None
        xmf = _base.sidecar_path(h5)
        self._save(job_id, _base.XDMF, manifest[_base.XDMF], xmf, resume)
        _base.name_trajectory(xmf, h5.name)
        return h5, xmf

    def _save(
        self, job_id: str, output: str, ref: OutputRef, path: str | Path | None, resume: bool
    ) -> Path:
        target = _base.default_output_path(job_id, output, ref, Path(path) if path else None)
        state = _base.DownloadState(target, ref, resume=resume)
        attempt, restarted = 0, False
        while True:
            try:
                if not state.complete:
                    self._fetch(ref.href, state)
                return state.finish()
            except errors.DownloadCorrupt:
                if restarted or not state.resumed_from:
                    raise
                restarted = True  # the bytes kept from before were bad: once more from zero
                state.resumed_from = 0
            except _base.RETRY_EXCEPTIONS as exc:
                if not self._c.retry.should_retry(attempt, None):
                    raise _base.connection_error(exc) from exc
                self._c._sleep(self._c.retry.delay(attempt))
                attempt += 1

    def _fetch(self, url: str, state: _base.DownloadState) -> None:
        headers = {"Accept": "*/*", "Accept-Encoding": "identity", **state.request_headers()}
        with self._c._stream("GET", url, headers=headers) as r:
            state.begin(r)
            with state.part.open("ab") as f:
                for chunk in r.iter_bytes():
                    state.write(chunk, f)


class Studies:
    """``cem-sweep`` and ``cem-converge``: a study job that owns member jobs."""

    def __init__(self, client: CemClient) -> None:
        self._c = client

    def submit(
        self, process_id: str, inputs: dict[str, Any], idempotency_key: str | None = None
    ) -> Job:
        """Submit the study ``process_id`` with ``inputs``; the server checks every member
        before it commits any (422 :class:`InvalidCase` naming the field)."""
        key = idempotency_key or _base.new_idempotency_key()
        url = self._c._url(f"processes/{process_id}/execution")
        r = self._c._request("POST", url, json={"inputs": inputs}, headers={"Idempotency-Key": key})
        return Job.model_validate(r.json())

    def members(self, job_id: str) -> list[Job]:
        """The study's member jobs, in member order."""
        r = self._c._request("GET", self._c._job_url(job_id, "/members"))
        return [Job.model_validate(m) for m in r.json()["members"]]

    def run(
        self, process_id: str, inputs: dict[str, Any], timeout: float | None, progress: bool
    ) -> StudyResult:
        """Submit, wait (the progress counts ended members), fetch the table or report."""
        job = self.submit(process_id, inputs)
        job = self._c.jobs.wait(job.job_id, timeout=timeout, progress=progress)
        result = self._c.results.json(job.job_id, _base.STUDY_RESULT[process_id])
        return StudyResult(job, result)


class CemClient(_base.BaseClient):
    """Client of a CEM job service.

    ``base_url`` defaults to ``$CEM_URL`` and ``token`` to ``$CEM_TOKEN``. ``transport`` is
    passed to ``httpx.Client`` (use ``httpx.MockTransport`` in tests). Use it as a context
    manager, or call :meth:`close`.
    """

    def __init__(
        self,
        base_url: str | None = None,
        token: str | None = None,
        timeout: float | httpx.Timeout | None = None,
        max_retries: int = 2,
        *,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        super().__init__(base_url, token, timeout, max_retries)
        self._http = httpx.Client(
            headers=self._headers(),
            timeout=self.timeout,
            transport=transport,
            follow_redirects=True,
            event_hooks={"request": [self.credentials.apply]},
        )
        self.jobs = Jobs(self)
        self.results = Results(self)
        self.studies = Studies(self)

    def __enter__(self) -> CemClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    @staticmethod
    def _sleep(seconds: float) -> None:
        time.sleep(seconds)

    def _send(
        self, method: str, url: str, *, stream: bool, retry: bool = True, **kw: Any
    ) -> httpx.Response:
        """One request with the bounded retries (none if not ``retry``); raises the typed
        error for status ≥ 400."""
        policy = self.retry if retry else dataclasses.replace(self.retry, max_retries=0)
        attempt = 0
        while True:
            try:
                request = self._http.build_request(method, url, **kw)
                r = self._http.send(request, stream=stream)
            except httpx.TooManyRedirects as exc:
                raise _base.connection_error(exc) from exc
            except _base.RETRY_EXCEPTIONS as exc:
                if not policy.should_retry(attempt, None):
                    raise _base.connection_error(exc) from exc
                self._sleep(policy.delay(attempt))
                attempt += 1
                continue
            if r.status_code < 400:
                return r
            if stream:
                r.read()  # an error body is small: read it to decide and to report
                r.close()
            if policy.should_retry(attempt, r.status_code, r.headers) and _base.transient(r):
                self._sleep(policy.delay(attempt, r.headers))
                attempt += 1
                continue
            _base.raise_for_problem(r)

    def _request(self, method: str, url: str, **kw: Any) -> httpx.Response:
        return self._send(method, url, stream=False, **kw)

    @contextmanager
    def _stream(self, method: str, url: str, **kw: Any) -> Iterator[httpx.Response]:
        r = self._send(method, url, stream=True, **kw)
        try:
            yield r
        finally:
            r.close()

    def health(self) -> dict[str, Any]:
        return self._request("GET", self._url("health")).json()

    # The flat surface: each method is the resource's.
    def submit(self, case: Any, idempotency_key: str | None = None) -> Job:
        return self.jobs.submit(case, idempotency_key)

    def get(self, job_id: str) -> Job:
        return self.jobs.get(job_id)

    def cancel(self, job_id: str) -> Job:
        return self.jobs.cancel(job_id)

    def wait(self, job_id: str, timeout: float | None = None, progress: bool = True) -> Job:
        return self.jobs.wait(job_id, timeout, progress)

    def download(
        self,
        job_id: str,
        output: str = "trajectory",
        path: str | Path | None = None,
        resume: bool = True,
    ) -> Path:
        return self.results.download(job_id, output, path, resume)

    def download_trajectory(
        self, job_id: str, path: str | Path | None = None, resume: bool = True
    ) -> tuple[Path, Path | None]:
        return self.results.download_trajectory(job_id, path, resume)

    def ph_curve(self, job_id: str) -> PHCurve:
        return self.results.ph_curve(job_id)

    def events(self, job_id: str) -> Any:
        return self.results.events(job_id)

    def summary(self, job_id: str) -> dict[str, Any]:
        return self.results.summary(job_id)

    def sweep(
        self,
        case: Any,
        grids: dict[str, list[Any]],
        *,
        overrides: list[str] | None = None,
        timeout: float | None = None,
        progress: bool = True,
    ) -> StudyResult:
        """``cem sweep`` on the server: the product of ``grids`` ({field: values}) over
        ``case``; returns the job and its table (as ``cem sweep``'s sweep.json)."""
        inputs = _base.sweep_inputs(case, grids, overrides)
        return self.studies.run(_base.SWEEP, inputs, timeout, progress)

    def converge(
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
        """``cem converge`` on the server; returns the job and its report (as
        ``cem converge --json``)."""
        inputs = _base.converge_inputs(case, quantities, tol, rungs, coarsest, overrides)
        return self.studies.run(_base.CONVERGE, inputs, timeout, progress)

    def members(self, job_id: str) -> list[Job]:
        return self.studies.members(job_id)
