"""The supervisor: one thread that moves jobs from the table to an executor and back.

Each tick, in this order:

1. *collect*: an ended attempt's files are deleted (all of them unless it succeeded) before
   anything is written, so a job that filled the disk frees it for the table; then its
   outcome is written with a fenced ``finish`` (or ``lost``), retried on the next tick if
   the write fails; a result that lost the fence is deleted, so only the winning attempt's
   files stay;
2. *reap*: running jobs whose lease expired (or whose lease owner on this host is a dead
   process, e.g. a server that was SIGKILLed) are requeued without using an attempt;
3. *watch*: for every attempt we run, renew its lease with the latest progress, or while
   its kernels load or compile with a ``warming`` message (a failed write is retried on the
   next tick); if the table says the job is no longer ours (dismissed, or handed to another
   attempt), or the wall-clock limit passed (its clock stops while the worker warms) or
   the warm-up limit, stop the worker: ``cancel`` file, then SIGTERM, then SIGKILL, each
   after ``stop_grace_s``;
4. *studies*: a study (cem-sweep, cem-converge) turns running when a member starts and
   counts its ended members as progress; once all have ended, a thread of its own writes
   its results (:mod:`cem_service.studies`), off the tick;
5. *claim*: while the executor has capacity, claim the next accepted job (fair share
   between owners, :meth:`JobStore.claim`).

It knows nothing of HTTP: the API only calls :meth:`wake` after a submit or a dismiss.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import sqlite3
import threading
import time
import uuid
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from cem_service.executors import Executor, Handle
from cem_service.recovery import orphans, sweep
from cem_service.settings import Settings
from cem_service.store import JobStore
from cem_service.studies import finish_study
from cem_service.workfiles import read_warming, warming_message

__all__ = ["Supervisor"]

log = logging.getLogger("cem_service.supervisor")
LIMIT_SIGNALS = {"SIGXCPU": "cpu_time_limit", "SIGXFSZ": "output_size_limit"}
SHOW_LOAD_S = 1.0  # a worker loading its kernels from the cache is "warming" after this long


@dataclass
class _Running:
    handle: Handle
    last_beat: float = field(default_factory=time.monotonic)
    progress: int = 0
    progress_mtime: float = 0.0
    stop_since: float | None = None  # monotonic time the stop sequence began
    # "dismissed" | "lost" | "wall_clock_limit" | "warmup_time_limit" | "shutdown"
    stop_reason: str | None = None
    stage: int = 0  # 0 none, 1 cancel file, 2 SIGTERM, 3 SIGKILL
    outcome: dict[str, Any] | None = None  # the attempt ended; kept until it is settled
    warming: dict[str, Any] | None = None  # the worker's warming state, while it warms
    warm_since: float | None = None  # monotonic time the current warm-up was first seen
    warm_s: float = 0.0  # earlier warm-ups: time the wall clock did not count
    message: str | None = None  # the status message we last wrote, if not the claim's

    def warming_shown(self, now: float) -> bool:
        """Whether to report the warm-up: a compile, a wait, or a load that takes a while
        (most jobs load their kernels in well under a second)."""
        if self.warming is None or self.warm_since is None:
            return False
        return self.warming.get("phase") != "loading" or now - self.warm_since >= SHOW_LOAD_S

    def run_time(self, now: float) -> float:
        """Seconds the attempt ran, not counting the time its kernels took to warm."""
        warming = 0.0 if self.warm_since is None else now - self.warm_since
        return now - self.handle.started - self.warm_s - warming


class Supervisor:
    def __init__(self, settings: Settings, store: JobStore, executor: Executor) -> None:
        self.settings = settings
        self.store = store
        self.executor = executor
        self.worker_id = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self.running: dict[tuple[str, int], _Running] = {}
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.ticks = 0
        self.last_tick = 0.0
        self.last_error: str | None = None
        self.jobs_warming = 0  # attempts whose kernels load or compile, as of the last tick
        self._write_errors: list[str] = []
        self._finishing: dict[str, Future[str | None]] = {}  # studies whose results are written
        self._finisher = ThreadPoolExecutor(max_workers=1, thread_name_prefix="cem-study")
        if hasattr(executor, "notify"):
            executor.notify = self.wake  # type: ignore[attr-defined]

    # ---- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        self.settings.work_dir.mkdir(parents=True, exist_ok=True)
        self.settings.results_dir.mkdir(parents=True, exist_ok=True)
        try:
            sweep(self.settings, self.store)
        except OSError:
            log.exception("start-up sweep failed")
        self._thread = threading.Thread(target=self._loop, name="cem-supervisor", daemon=True)
        self._thread.start()

    def wake(self) -> None:
        self._wake.set()

    def discard_results(self, job: Any) -> None:
        """Delete the result files of a dismissed job (open downloads keep their inode)."""
        if job.status == "dismissed":
            shutil.rmtree(self.settings.results_dir / job.id, ignore_errors=True)

    def warming(self) -> dict[str, Any] | None:
        """While kernels compile for this server: ``{"jobs": attempts warming, "primer":
        its progress}`` (the parts that apply); None when all is warm."""
        primer = getattr(self.executor, "warming", lambda: None)()
        out: dict[str, Any] = {}
        if self.jobs_warming:
            out["jobs"] = self.jobs_warming
        if primer is not None:
            out["primer"] = primer
        return out or None

    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self, timeout: float = 30.0) -> None:
        """Stop the loop; running attempts are stopped and their jobs released (not failed)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.tick()
            except Exception as exc:  # keep supervising; the table is the truth
                self.last_error = repr(exc)
                log.exception("supervisor tick failed")
            self._wake.wait(self.settings.poll_s)
            self._wake.clear()
        self._shutdown()

    def tick(self) -> None:
        self._write_errors = []
        self._collect()
        self._reap()
        self._watch()
        self.executor.maintain()
        self._studies()
        self._claim()
        now = time.monotonic()
        self.jobs_warming = sum(1 for r in self.running.values() if r.warming_shown(now))
        self.last_error = self._write_errors[0] if self._write_errors else None
        self.ticks += 1
        self.last_tick = time.time()

    def _write_failed(self, what: str, exc: sqlite3.Error) -> None:
        """A write that the next tick retries (a full disk, a table locked too long)."""
        text = f"{what}: {exc}"
        if text != self.last_error:
            log.warning("%s; retrying", text)
        self._write_errors.append(text)

    # ---- steps ---------------------------------------------------------------------------
    def _reap(self) -> None:
        mine = set(self.running)
        for job_id, attempt, owner, why in orphans(self.store, self.worker_id):
            if (job_id, attempt) in mine:
                continue
            # the server under the job is gone: the attempt is given back, not counted
            status = self.store.lost(
                job_id=job_id,
                attempt=attempt,
                worker=None,
                detail=why,
                max_attempts=self.settings.max_attempts,
                count_crash=False,
                outcome="interrupted",
            )
            log.warning("job %s attempt %s orphaned (%s): now %s", job_id, attempt, owner, status)
            self._discard_attempt(job_id, attempt)

    def _discard_attempt(self, job_id: str, attempt: int) -> None:
        """Delete the files of an attempt that lost its lease (its writes are fenced off)."""
        shutil.rmtree(self.settings.work_dir / f"{job_id}.{attempt}", ignore_errors=True)
        shutil.rmtree(self.settings.results_dir / job_id / str(attempt), ignore_errors=True)

    def _watch(self) -> None:
        if not self.running:
            return
        ids = sorted({job_id for job_id, _ in self.running})
        rows = (
            self.store.db.read()
            .execute(
                f"SELECT id, status, attempt, lease_owner FROM jobs WHERE id IN "
                f"({','.join('?' * len(ids))})",
                ids,
            )
            .fetchall()
        )
        table = {r["id"]: r for r in rows}
        now = time.monotonic()
        for (job_id, attempt), r in self.running.items():
            if r.outcome is not None:  # ended; only its settle is pending
                continue
            row = table.get(job_id)
            ours = (
                row is not None
                and row["status"] == "running"
                and row["attempt"] == attempt
                and row["lease_owner"] == self.worker_id
            )
            if not ours and r.stop_reason is None:
                dismissed = row is not None and row["status"] == "dismissed"
                self._begin_stop(r, "dismissed" if dismissed else "lost")
            elif ours and r.stop_reason is None:
                self._read_warming(r, now)
                limits = self.settings.limits
                if r.warm_since is not None and now - r.warm_since > limits.warmup_s > 0:
                    self._begin_stop(r, "warmup_time_limit")
                elif r.run_time(now) > limits.wall_s > 0:
                    self._begin_stop(r, "wall_clock_limit")
                self._beat(r, now)
            self._advance_stop(r, now)

    def _read_warming(self, r: _Running, now: float) -> None:
        """The worker's warming state; the wall clock pauses while there is one."""
        r.warming = read_warming(r.handle.work_dir)
        if r.warming is not None and r.warm_since is None:
            r.warm_since = now
        elif r.warming is None and r.warm_since is not None:
            r.warm_s += now - r.warm_since
            r.warm_since = None

    def _beat(self, r: _Running, now: float) -> None:
        changed = self._read_progress(r)
        message = None
        if r.warming_shown(now):
            message = warming_message(r.warming or {})
        elif r.message is not None:  # warm now: back to the claim's message
            message = f"running (attempt {r.handle.attempt})"
        if message == r.message:
            message = None
        if changed or message is not None or now - r.last_beat >= self.settings.lease_s / 3:
            try:
                ok = self.store.heartbeat(
                    job_id=r.handle.job_id,
                    attempt=r.handle.attempt,
                    worker=self.worker_id,
                    lease_s=self.settings.lease_s,
                    progress=r.progress,
                    message=message,
                )
            except sqlite3.OperationalError as exc:
                self._write_failed(f"heartbeat of job {r.handle.job_id}", exc)
                return
            r.last_beat = now
            if message is not None:
                r.message = message if r.warming_shown(now) else None
            if not ok:
                self._begin_stop(r, "lost")

    def _read_progress(self, r: _Running) -> bool:
        path = r.handle.work_dir / "progress"
        try:
            mtime = path.stat().st_mtime
            if mtime == r.progress_mtime:
                return False
            step, total = (int(x) for x in path.read_text().split())
        except (OSError, ValueError):
            return False
        r.progress_mtime = mtime
        pct = min(99, int(100 * step / total)) if total > 0 else 0
        changed = pct != r.progress
        r.progress = pct
        return changed

    def _begin_stop(self, r: _Running, reason: str) -> None:
        r.stop_reason, r.stop_since = reason, time.monotonic()
        log.info("stopping job %s attempt %s: %s", r.handle.job_id, r.handle.attempt, reason)

    def _advance_stop(self, r: _Running, now: float) -> None:
        if r.stop_since is None:
            return
        waited, grace = now - r.stop_since, self.settings.stop_grace_s
        if r.stage < 1:
            r.handle.request_stop()
            r.stage = 1
        if r.stage < 2 and waited >= grace:
            r.handle.terminate()
            r.stage = 2
        if r.stage < 3 and waited >= 2 * grace:
            r.handle.kill()
            r.stage = 3

    def _collect(self) -> None:
        for key, r in list(self.running.items()):
            if r.outcome is None:
                r.outcome = r.handle.poll()
                if r.outcome is None:
                    continue
                self._free(r, r.outcome)
            try:
                self._settle(r, r.outcome)
            except sqlite3.OperationalError as exc:  # e.g. the disk is still full
                self._write_failed(f"settling job {r.handle.job_id}", exc)
                continue
            except Exception:
                del self.running[key]
                raise
            del self.running[key]

    def _free(self, r: _Running, outcome: dict[str, Any]) -> None:
        """Delete an ended attempt's files, all but a result that may yet be committed."""
        if outcome.get("status") == "successful":
            shutil.rmtree(r.handle.work_dir, ignore_errors=True)
        else:
            self._discard_attempt(r.handle.job_id, r.handle.attempt)

    def _settle(self, r: _Running, outcome: dict[str, Any]) -> None:
        job_id, attempt = r.handle.job_id, r.handle.attempt
        status, message = outcome.get("status"), str(outcome.get("message", ""))
        fence = {"job_id": job_id, "attempt": attempt, "worker": self.worker_id}
        if outcome.get("ran_on"):
            self.store.note_ran_on(job_id=job_id, attempt=attempt, ran_on=str(outcome["ran_on"]))
        won = False
        if r.stop_reason in ("dismissed", "lost"):
            self.store.end_attempt(
                job_id=job_id,
                attempt=attempt,
                outcome="cancelled" if r.stop_reason == "dismissed" else "stale",
                detail=message,
            )
        elif status == "successful":
            won = self.store.finish(
                **fence,
                status="successful",
                message=message,
                manifest=outcome["manifest"],
                result_dir=outcome["result_dir"],
            )
        elif status == "failed":
            self.store.finish(
                **fence, status="failed", message=message, failure=outcome.get("failure")
            )
        elif r.stop_reason == "wall_clock_limit":
            self.store.finish(
                **fence,
                status="failed",
                failure="wall_clock_limit",
                message=f"wall_clock_limit: stopped after {self.settings.limits.wall_s:g} s",
            )
        elif r.stop_reason == "warmup_time_limit":
            self.store.finish(
                **fence,
                status="failed",
                failure="warmup_time_limit",
                message=f"warmup_time_limit: the job's kernels were not ready after "
                f"{self.settings.limits.warmup_s:g} s",
            )
        elif r.stop_reason == "shutdown" or status == "cancelled":
            self.store.lost(
                **fence,
                detail="server shut down",
                count_crash=False,
                max_attempts=self.settings.max_attempts,
            )
        elif outcome.get("signal") in LIMIT_SIGNALS:
            failure = LIMIT_SIGNALS[outcome["signal"]]
            self.store.finish(
                **fence, status="failed", failure=failure, message=f"{failure}: {message}"
            )
        else:
            self.store.lost(
                **fence,
                detail=message,
                max_attempts=self.settings.max_attempts,
                backoff_s=self.settings.retry_backoff_s,
            )
        if not won and outcome.get("result_dir"):
            shutil.rmtree(outcome["result_dir"], ignore_errors=True)

    def _studies(self) -> None:
        """Each active study's progress; a study whose members all ended is finished."""
        for job_id, future in list(self._finishing.items()):
            if future.done():
                del self._finishing[job_id]
                if future.exception() is not None:
                    log.error("finishing study %s failed: %r", job_id, future.exception())
        for s in self.store.studies():
            job_id, total, ended = s["id"], int(s["members"]), int(s["ended"] or 0)
            if job_id in self._finishing:
                continue
            try:
                if ended == total and not self._stop.is_set():
                    attempt = self.store.begin_study_finish(job_id=job_id, worker=self.worker_id)
                    if attempt is not None:
                        workers = getattr(self.executor, "workers", self.settings.workers)
                        self._finishing[job_id] = self._finisher.submit(
                            finish_study,
                            self.settings,
                            self.store,
                            job_id,
                            attempt,
                            self.worker_id,
                            workers,
                        )
                    continue
                progress = 100 * ended // total if total else 0
                started = s["first_start"] if s["started"] else None
                if progress != s["progress"] or (started and s["status"] == "accepted"):
                    self.store.study_progress(
                        job_id=job_id,
                        progress=progress,
                        started=started,
                        message=f"{ended} of {total} members ended",
                    )
            except sqlite3.OperationalError as exc:
                self._write_failed(f"study {job_id}", exc)

    def _claim(self) -> None:
        if self._stop.is_set():
            return
        while self.executor.capacity() > 0:
            claim = self.store.claim(worker=self.worker_id, lease_s=self.settings.lease_s)
            if claim is None:
                return
            work_dir = self.settings.work_dir / f"{claim.job_id}.{claim.attempt}"
            shutil.rmtree(work_dir, ignore_errors=True)
            try:
                work_dir.mkdir(parents=True)
            except OSError as exc:  # a full disk, not the job's fault: give it back
                self.store.lost(
                    job_id=claim.job_id,
                    attempt=claim.attempt,
                    worker=self.worker_id,
                    detail=f"no work directory: {exc}",
                    max_attempts=self.settings.max_attempts,
                    count_crash=False,
                )
                return
            spec = {
                "job_id": claim.job_id,
                "attempt": claim.attempt,
                "case": claim.case,
                "work_dir": str(work_dir.resolve()),
                "result_dir": str(
                    (self.settings.results_dir / claim.job_id / str(claim.attempt)).resolve()
                ),
                "limits": self.settings.limits.to_dict(),
                "live_interval_s": self.settings.live_interval_s,
            }
            try:
                handle = self.executor.start(spec)
            except Exception as exc:  # could not even start a worker: give the job back
                log.exception("cannot start job %s", claim.job_id)
                self.store.lost(
                    job_id=claim.job_id,
                    attempt=claim.attempt,
                    worker=self.worker_id,
                    detail=f"cannot start a worker: {exc}",
                    max_attempts=self.settings.max_attempts,
                    backoff_s=self.settings.retry_backoff_s,
                )
                shutil.rmtree(work_dir, ignore_errors=True)
                return
            self.running[(claim.job_id, claim.attempt)] = _Running(handle)

    def _shutdown(self) -> None:
        for r in self.running.values():
            if r.stop_reason is None:
                self._begin_stop(r, "shutdown")
        deadline = time.monotonic() + 3 * self.settings.stop_grace_s + 2
        while self.running and time.monotonic() < deadline:
            now = time.monotonic()
            for r in self.running.values():
                self._advance_stop(r, now)
            self._collect()
            time.sleep(0.05)
        # a study half written is written again by the next server, from the table
        self._finisher.shutdown(wait=True, cancel_futures=True)
        self.executor.shutdown()
