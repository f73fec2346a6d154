"""The supervisor while a worker warms (its kernels load or compile), with the scripted
executor of test_service_supervisor: the status says ``warming``, the wall-clock limit does
not count that time, and the warm-up has its own limit."""

from __future__ import annotations

import json
import time
from pathlib import Path

from cem_service.settings import Limits
from cem_service.supervisor import Supervisor
from test_service_supervisor import make, run_ticks, submit


def _warm(work_dir: Path, **state: object) -> None:
    (work_dir / "warming").write_text(json.dumps(state))


def _work_dir(sup: Supervisor, job_id: str) -> Path:
    (key,) = [k for k in sup.running if k[0] == job_id]
    return sup.running[key].handle.work_dir


def test_wall_clock_does_not_count_warming(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["hang"], limits=Limits(wall_s=0.2))
    job_id = submit(store)
    run_ticks(sup, 1)
    work = _work_dir(sup, job_id)
    _warm(work, phase="compiling", kernels=3)
    run_ticks(sup, 40, sleep=0.02)  # 0.8 s warming, four times the wall-clock limit
    job = store.get(job_id)
    assert job is not None and job.status == "running"
    assert job.message == "warming: compiling the kernels of this scene (3 kernels compiled)"
    assert sup.warming() == {"jobs": 1}

    _warm(work, phase="waiting", kernels=3, holder="123")
    run_ticks(sup, 2)
    job = store.get(job_id)
    assert job is not None and job.message.startswith("warming: waiting for another process")

    (work / "running").touch()  # the kernels are ready: the run's clock starts
    run_ticks(sup, 2)
    job = store.get(job_id)
    assert job is not None and (job.status, job.message) == ("running", "running (attempt 1)")
    assert sup.warming() is None
    run_ticks(sup, 40, sleep=0.02)
    job = store.get(job_id)
    assert job is not None and (job.status, job.failure) == ("failed", "wall_clock_limit")


def test_warmup_limit(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["hang"], limits=Limits(warmup_s=0.2))
    job_id = submit(store)
    run_ticks(sup, 1)
    _warm(_work_dir(sup, job_id), phase="waiting", kernels=0)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and store.get(job_id).status == "running":  # type: ignore[union-attr]
        run_ticks(sup, 1, sleep=0.02)
    job = store.get(job_id)
    assert job is not None and (job.status, job.failure) == ("failed", "warmup_time_limit")
    assert job.message.startswith("warmup_time_limit: the job's kernels were not ready")
