"""Fixtures of the client tests; the fake server lives in :mod:`fake_ogc`."""

from __future__ import annotations

import pytest

from fake_ogc import FakeOGC


@pytest.fixture
def fake() -> FakeOGC:
    return FakeOGC()


@pytest.fixture
def sleeps(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """Record the client's sleeps instead of sleeping (sync and async)."""
    from cem_client import AsyncCemClient, CemClient

    recorded: list[float] = []

    async def asleep(seconds: float) -> None:
        recorded.append(seconds)

    monkeypatch.setattr(CemClient, "_sleep", staticmethod(recorded.append))
    monkeypatch.setattr(AsyncCemClient, "_sleep", staticmethod(asleep))
    return recorded
