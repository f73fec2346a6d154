"""schemathesis against the live OpenAPI document: no 5xx and no response-schema violation.

Run on a server with no job slots (``CEM_WORKERS=0``), so fuzzed cases never use the CPU.
Checks left out, and why:

- ``positive_data_acceptance``: a schema-valid case can still be refused with 422 (an unknown
  material, a quota) and a schema-valid but forged ``page`` cursor with 400;
- ``use_after_free``: OGC dismiss keeps a dismissed accepted/running job visible (status
  ``dismissed``); only a second DELETE removes it;
- ``/jobs/{jobID}/events`` is an open-ended stream that a request/response fuzzer cannot read
  to its end; ``test_service_e2e`` checks it.

One schemathesis worker: with several threads CPython 3.11 can raise "AST constructor
recursion depth mismatch" inside the generator (a CPython bug, not ours).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from svc_harness import Server


def test_schemathesis_finds_no_server_error(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    st = shutil.which("schemathesis") or str(Path(sys.executable).with_name("schemathesis"))
    if not Path(st).exists():
        pytest.skip("schemathesis is not installed (pip install -e .[test])")
    server = server_factory(env={"CEM_WORKERS": "0", "CEM_MAX_ACTIVE_JOBS_PER_OWNER": "2"})
    cmd = [
        st,
        "run",
        f"{server.url}/openapi.json",
        "--checks",
        "all",
        "--exclude-checks",
        "positive_data_acceptance,use_after_free",
        "--exclude-path",
        "/jobs/{jobID}/events",
        "--max-examples",
        "8",
        "--workers",
        "1",
        "--max-time",
        "45",
        "--request-timeout",
        "10",
        "--seed",
        "20261212",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=150, cwd=tmp_path)
    report = out.stdout[-6000:] + out.stderr[-2000:]
    assert out.returncode == 0, report + "\n--- server log ---\n" + server.tail(40)
