"""A real ``cem serve`` for the client tests: the service tests' harness
(``tests/service/svc_harness.py``), loaded by its path, and a server with a token for
"alice" (``server.token``), as a deployed one must have."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
CEM = Path(sys.executable).with_name("cem")


def harness() -> Any:
    """The module ``svc_harness`` (Server, wait_for, ...)."""
    if "svc_harness" in sys.modules:
        return sys.modules["svc_harness"]
    spec = importlib.util.spec_from_file_location(
        "svc_harness", HERE.parent / "service" / "svc_harness.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["svc_harness"] = module
    spec.loader.exec_module(module)
    return module


def token_server(data: Path, workers: int = 2) -> Iterator[Any]:
    """A started server on ``data`` with ``workers`` and alice's token; stopped after."""
    made = subprocess.run(
        [str(CEM), "token", "create", "--owner", "alice", "--data-dir", str(data)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    s = harness().Server(data, env={"CEM_WORKERS": str(workers)})
    s.token = made.stdout.strip()
    s.start()
    yield s
    s.stop()
