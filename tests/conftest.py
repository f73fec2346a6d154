"""Options shared by every test directory.

``--full`` runs the tests marked ``slow`` (the full stability matrix of
``tests/validation/test_extremes.py``, the 1e6-step energy run); without it they are skipped,
so that the default run stays within CI's time budget.

Every Simulation of the suite steps with the build of all parts (``CEM_BUILD=all``, read by
:mod:`cem_core.jit`, inherited by the runs the tests start in subprocesses): one compile serves
the suite's many scenes, where each scene's own build would compile again.
``tests/unit/test_parts.py`` checks that those builds give the same bits and compile only
their parts.
"""

from __future__ import annotations

import os

os.environ.setdefault("CEM_BUILD", "all")  # before any test imports cem_core

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--full",
        action="store_true",
        default=False,
        help="also run the tests marked slow (the full stability matrix)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--full"):
        return
    skip = pytest.mark.skip(reason="slow: run with --full")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
