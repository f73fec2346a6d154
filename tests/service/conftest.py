"""Fixtures of the service tests; the helpers live in :mod:`svc_harness`."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from svc_harness import Server


@pytest.fixture
def server_factory(tmp_path: Path) -> Iterator[Callable[..., Server]]:
    servers: list[Server] = []

    def make(
        env: dict[str, str] | None = None,
        args: list[str] | None = None,
        data_dir: Path | None = None,
        start: bool = True,
    ) -> Server:
        s = Server(data_dir or tmp_path / "data", env, args)
        servers.append(s)
        return s.start() if start else s

    yield make
    for s in servers:
        s.stop()
