"""Options shared by every test directory.

``--full`` runs the tests marked ``slow`` (the full stability matrix of
``tests/validation/test_extremes_*.py``, the 1e6-step energy run); without it they are skipped,
so that the default run stays within CI's time budget.

Every Simulation of the suite steps with the build of all parts (``CEM_BUILD=all``, read by
:mod:`cem_core.jit`, inherited by the runs the tests start in subprocesses): one compile serves
the suite's many scenes, where each scene's own build would compile again.
``tests/unit/test_parts.py`` checks that those builds give the same bits and compile only
their parts.

The suite's threads wait for work asleep (``OMP_WAIT_POLICY=PASSIVE``, also inherited): with
the default spinning, a two-thread run on a machine whose cores are busy (the suite's other
pytest-xdist worker, README's command) waits for descheduled spinners at every parallel region
of every step. The policy changes no result.

:func:`ph_file` writes a result file of a given P-H curve for the tests of what is derived
from one (stress-strain: tests/unit/test_strength.py, the service's ph-curve output).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("CEM_BUILD", "all")  # before any test imports cem_core
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before OpenMP starts

import numpy as np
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


WritePH = Callable[..., None]


@pytest.fixture
def ph_file() -> WritePH:
    """``write(path, height, load, specimen=None, breaks=None, load_unit="dyn/cm",
    failed=None, case_json='{"name": "written"}', first=1, provenance=None,
    checkpoint=None)``: a result file of two elements whose P-H probe sampled ``height``
    [cm] and ``load`` [dyn/cm] at steps first + k, times 1e-3 (first + k) s; ``specimen``
    (width, height) [cm] is recorded as the specimen when loading started (step 0),
    ``breaks`` (the writer's columns) as the break log, ``failed`` as the contact tally of
    that name at the same samples, ``case_json`` as the case, ``provenance`` (attributes)
    and ``checkpoint`` (arrays) as those groups."""
    from cem_core.io.h5md import H5MDWriter

    def write(
        path: Path,
        height: np.ndarray,
        load: np.ndarray,
        specimen: tuple[float, float] | None = None,
        breaks: dict[str, np.ndarray] | None = None,
        load_unit: str = "dyn/cm",
        failed: list[int] | None = None,
        case_json: str = '{"name": "written"}',
        first: int = 1,
        provenance: dict[str, str | int | float] | None = None,
        checkpoint: dict[str, np.ndarray] | None = None,
    ) -> None:
        with H5MDWriter(
            path,
            radius=np.full(2, 0.1),
            mass=np.ones(2),
            ids=np.arange(2),
            species=np.zeros(2),
            case_json=case_json,
            schema_version="1",
            creator_version="0.1.0",
        ) as w:
            if specimen is not None:
                w.set_specimen(width=specimen[0], height=specimen[1], step=0, time=0.0)
            for k, (h, p) in enumerate(zip(height, load, strict=True), start=first):
                values = {"height": h, "load": p}
                if specimen is not None:
                    values["travel"] = specimen[1] - h
                w.append_observables("ph", k, 1e-3 * k, values, {"load": load_unit})
            if breaks is not None:
                w.append_breaks(breaks)
            for k, n in enumerate(failed or [], start=first):
                w.append_observables("contacts", k, 1e-3 * k, {"failed": n}, {})
            if provenance is not None:
                w.set_provenance(**provenance)
            if checkpoint is not None:
                w.write_state("checkpoint", checkpoint, {})

    return write
