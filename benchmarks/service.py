"""Benchmark of the job service: ``python benchmarks/service.py [--write]``.

Measures, against a real ``cem serve`` subprocess on 127.0.0.1 (local executor, 2 workers):

0. from a fresh data directory and a fresh Numba cache (the background primer starts on the
   examples): the first rebound job's submit-to-successful time, against the compile time
   of its scene (the outermost compiles of its worker in the cache's ``compile.log``;
   target: at most 30 s more), then 20 rebound jobs submitted at once (target >= 1 job/s);
1. submit-to-running latency with a warm worker: POST, then poll the status every 2 ms until
   it reads ``running`` (target < 200 ms);
2. p50/p95 of ``GET /jobs/{id}`` while 2 jobs run (target p95 < 20 ms);
3. the service's overhead on a job of about 10 s (a 1000-disc bonded chain): the
   submit-to-successful time the client sees over the run's own wall time (the summary's
   ``wall_time_s``), minus 1 (target < 2 %); also against ``cem_core.run`` of the same case
   in a fresh process, start-up included.

``--write`` replaces the service section of ``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "service"))

from svc_harness import Server, chain_case  # noqa: E402

BEGIN, END = "<!-- service:begin -->", "<!-- service:end -->"


def _chain(duration: float) -> dict[str, Any]:
    """1000 bonded discs in a row: a compute-bound case whose run time scales with duration."""
    return chain_case(1000, duration)


def case_of_duration(seconds: float) -> dict[str, Any]:
    """The chain case stretched to about ``seconds`` of run time (calibrated directly)."""
    probe = _chain(0.02)
    run_s = _direct_run(probe)[1]
    return _chain(0.02 * max(0.05, seconds / max(run_s, 1e-3)))


def _direct_run(case: dict[str, Any]) -> tuple[float, float]:
    """``cem_core.run`` of ``case`` in a fresh interpreter with a worker's environment and
    priority (nice 10): (wall time of the whole process, of the run itself) in seconds."""
    code = (
        "import json,sys,tempfile,pathlib;from cem_core import run,load_case;"
        "c=load_case(json.loads(sys.stdin.read()));d=pathlib.Path(tempfile.mkdtemp());"
        "print(run(c,d/'t.h5').wall_time_s)"
    )
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    out = subprocess.run(
        ["nice", "-n", "10", sys.executable, "-c", code],
        input=json.dumps(case).encode(),
        check=True,
        capture_output=True,
        env=env,
    )
    return time.perf_counter() - t0, float(out.stdout.decode().split()[-1])


def submit(c: httpx.Client, case: dict[str, Any]) -> str:
    r = c.post("/processes/cem-simulation/execution", json={"inputs": {"case": case}})
    r.raise_for_status()
    return str(r.json()["jobID"])


def wait(
    c: httpx.Client, job_id: str, statuses: tuple[str, ...], poll: float, timeout: float = 600
) -> float:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if c.get(f"/jobs/{job_id}").json()["status"] in statuses:
            return time.perf_counter()
        time.sleep(poll)
    raise TimeoutError(job_id)


def _compile_seconds(cache: Path) -> float:
    """Seconds the worker that compiled the rebound's step spent in its outermost compiles."""
    rows = [
        re.match(r"start=\S+ pid=(\d+) depth=(\d+) seconds=(\S+) (.*)$", line)
        for log in cache.glob("cem-*/compile.log")
        for line in log.read_text().splitlines()
    ]
    entries = [(int(m[1]), int(m[2]), float(m[3]), m[4]) for m in rows if m]
    (pid,) = {e[0] for e in entries if e[3].startswith("advance__")}
    return sum(e[2] for e in entries if e[0] == pid and e[1] == 0)


def _tiny_rate(c: httpx.Client, case: dict[str, Any], n: int) -> float:
    """Jobs per second of ``n`` copies of ``case`` submitted at once (to the last success)."""
    t0 = time.perf_counter()
    jobs = [submit(c, case) for _ in range(n)]
    done = max(wait(c, job, ("successful",), 0.02) for job in jobs)
    return n / (done - t0)


def bench_fresh(n_tiny: int) -> dict[str, Any]:
    """Item 0 of the module's doc, on a server with the default warm-up settings; then the
    same small jobs on a server that spawns a fresh interpreter per job (the cache warm)."""
    from cem_core import example_case

    rebound = example_case("rebound")
    cache = Path(tempfile.mkdtemp(prefix="cem-bench-cache-"))
    env = {
        "CEM_WORKERS": "2",
        "CEM_POLL_S": "0.1",
        "CEM_NUMBA_THREADS": "1",
        "CEM_MAX_ACTIVE_JOBS_PER_OWNER": str(n_tiny),  # all of them queued at once
        "NUMBA_CACHE_DIR": str(cache),
        "CEM_NUMBA_CACHE_DIR": str(cache),
    }
    load = os.getloadavg()[0]
    server = Server(Path(tempfile.mkdtemp(prefix="cem-bench-fresh-")), env=env).start()
    try:
        with server.client() as c:
            t0 = time.perf_counter()
            wait(c, submit(c, rebound), ("successful",), 0.05, timeout=3600)
            first = time.perf_counter() - t0
            rate = _tiny_rate(c, rebound, n_tiny)
    finally:
        server.stop()
    compile_s = _compile_seconds(cache)
    spawn_env = {**env, "CEM_FORK_SERVER": "false", "CEM_PRIME": "false"}
    server = Server(Path(tempfile.mkdtemp(prefix="cem-bench-spawn-")), env=spawn_env).start()
    try:
        with server.client() as c:
            time.sleep(3.0)  # let the warm spares import
            spawn_rate = _tiny_rate(c, rebound, n_tiny)
    finally:
        server.stop()
    return {
        "first_job_s": first,
        "compile_s": compile_s,
        "first_over_compile_s": first - compile_s,
        "tiny_jobs": n_tiny,
        "tiny_jobs_per_s": rate,
        "tiny_jobs_per_s_spawned": spawn_rate,
        "load_before": load,
        "load_after": os.getloadavg()[0],
    }


def bench(short_s: float, long_s: float) -> dict[str, Any]:
    data = Path(tempfile.mkdtemp(prefix="cem-bench-"))
    server = Server(
        data, env={"CEM_WORKERS": "2", "CEM_POLL_S": "0.1", "CEM_NUMBA_THREADS": "1"}
    ).start()
    out: dict[str, Any] = {}
    try:
        with server.client() as c:
            warm = case_of_duration(short_s)
            wait(c, submit(c, warm), ("successful",), 0.1)  # fills the Numba cache
            lat = []
            for _ in range(5):
                time.sleep(3.0)  # let the warm spares finish importing
                t0 = time.perf_counter()
                job = submit(c, warm)
                lat.append(wait(c, job, ("running", "successful"), 0.002) - t0)
                wait(c, job, ("successful",), 0.1)
            out["submit_to_running_ms"] = {
                "median": 1e3 * statistics.median(lat),
                "max": 1e3 * max(lat),
                "n": len(lat),
            }
            long_case = case_of_duration(long_s)
            time.sleep(3.0)
            jobs = [submit(c, long_case), submit(c, long_case)]
            wait(c, jobs[1], ("running",), 0.01)
            times = []
            for k in range(400):
                t0 = time.perf_counter()
                c.get(f"/jobs/{jobs[k % 2]}").raise_for_status()
                times.append(1e3 * (time.perf_counter() - t0))
            q = statistics.quantiles(times, n=100)
            out["status_ms"] = {"p50": q[49], "p95": q[94], "n": len(times)}
            for j in jobs:
                wait(c, j, ("successful",), 0.1)
            direct = [_direct_run(long_case) for _ in range(2)]
            served, inner = [], []
            for _ in range(2):
                time.sleep(3.0)
                t0 = time.perf_counter()
                job = submit(c, long_case)
                served.append(wait(c, job, ("successful",), 0.05) - t0)
                summary = c.get(f"/jobs/{job}/results/summary").json()
                inner.append(float(summary["wall_time_s"]))
            svc, run_in_worker = statistics.median(served), statistics.median(inner)
            proc, run_direct = (statistics.median(d[k] for d in direct) for k in (0, 1))
            out["overhead"] = {
                "service_s": svc,
                "run_in_worker_s": run_in_worker,
                "direct_process_s": proc,
                "direct_run_s": run_direct,
                "fraction": svc / run_in_worker - 1,
                "vs_direct_process": svc / proc - 1,
            }
    finally:
        server.stop()
    out["machine"] = (
        f"{platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, load average "
        f"{os.getloadavg()[0]:.1f} at the end (a shared machine)"
    )
    return out


def write_results(res: dict[str, Any]) -> None:
    path = ROOT / "benchmarks" / "RESULTS.md"
    lat, st, ov = res["submit_to_running_ms"], res["status_ms"], res["overhead"]
    fr = res["fresh"]
    section = "\n".join(
        [
            BEGIN,
            "## Job service (`python benchmarks/service.py --write`)",
            "",
            f"Machine: {res['machine']}; local executor, 2 workers (each job's process forked "
            "from the fork server), real uvicorn.",
            "",
            "| measure | value | target |",
            "| --- | --- | --- |",
            f"| first rebound job on a fresh server (fresh data directory and Numba cache): "
            f"submit → successful {fr['first_job_s']:.1f} s, of which its scene's compile "
            f"{fr['compile_s']:.1f} s | {fr['first_over_compile_s']:+.1f} s over the compile "
            "| ≤ 30 s over |",
            f"| then {fr['tiny_jobs']} rebound jobs submitted at once (first submit → last "
            f"successful) | {fr['tiny_jobs_per_s']:.2f} jobs/s | ≥ 1 job/s |",
            f"| the same with `CEM_FORK_SERVER=false` (a fresh interpreter per job, warm "
            f"spares; fresh data directory, the cache now warm) | "
            f"{fr['tiny_jobs_per_s_spawned']:.2f} jobs/s | |",
            f"| submit → running, warm worker (median / max of {lat['n']}) | "
            f"{lat['median']:.0f} / {lat['max']:.0f} ms | < 200 ms |",
            f"| `GET /jobs/{{id}}` while 2 jobs run, p50 / p95 of {st['n']} | "
            f"{st['p50']:.1f} / {st['p95']:.1f} ms | p95 < 20 ms |",
            f"| overhead on a {ov['run_in_worker_s']:.1f} s job: submit → successful "
            f"{ov['service_s']:.2f} s vs the run's own wall time {ov['run_in_worker_s']:.2f} s | "
            f"{100 * ov['fraction']:.1f} % | < 2 % |",
            f"| same job against `cem_core.run` in a fresh process ({ov['direct_process_s']:.2f} s,"
            f" of which run {ov['direct_run_s']:.2f} s) | {100 * ov['vs_direct_process']:+.1f} % "
            "| |",
            "",
            f"The first three rows ran with load averages {fr['load_before']:.1f} (before) and "
            f"{fr['load_after']:.1f} (after) on this shared 2-core machine: other sessions' "
            "work took part of the cores, so they are upper bounds of the service's times. "
            "A fresh interpreter spends most of a small job's CPU on its imports; a forked "
            "process starts with them done. "
            "The overhead row is the service's own share: queueing, hand-off to the worker, "
            "loading the case's kernels from the cache, outputs, hashes, fsync and the client's "
            "view of the end (polling every 50 ms). The "
            "last row compares two moments of a shared machine: the run itself took "
            f"{ov['run_in_worker_s']:.2f} s in the worker and {ov['direct_run_s']:.2f} s directly, "
            "so most of that difference is the other load, not the service. Workers run at nice "
            "10, and so does the direct run here.",
            END,
        ]
    )
    text = path.read_text() if path.exists() else "# Benchmark results\n"
    if BEGIN in text and END in text:
        text = text[: text.index(BEGIN)] + section + text[text.index(END) + len(END) :]
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    path.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="update benchmarks/RESULTS.md")
    ap.add_argument("--short", type=float, default=2.0, help="seconds of the latency job")
    ap.add_argument("--long", type=float, default=10.0, help="seconds of the overhead job")
    ap.add_argument("--tiny", type=int, default=20, help="rebound jobs submitted at once")
    args = ap.parse_args()
    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba-cache"))
    fresh = bench_fresh(args.tiny)
    res = {"fresh": fresh, **bench(args.short, args.long)}
    print(json.dumps(res, indent=1))
    if args.write:
        write_results(res)


if __name__ == "__main__":
    main()
