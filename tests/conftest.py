"""Options shared by every test directory.

``--full`` runs the tests marked ``slow`` (the full stability matrix of
``tests/validation/test_extremes.py``, the 1e6-step energy run); without it they are skipped,
so that the default run stays within CI's time budget.
"""

from __future__ import annotations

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
