"""The quota's estimate (``cem_core.estimate_cost``, used by admission): it prices
integration points, walls, samples and checks, bounds the bytes a run writes, and admission
survives numbers beyond floats even without the HTTP body guard."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from cem_core import estimate_cost, example_case, load_case, run
from cem_core.errors import CaseError
from cem_service.admission import QuotaExceeded, admit
from cem_service.settings import Settings


def priced(case: dict[str, Any]) -> dict[str, int]:
    return estimate_cost(load_case(case))


def far_walls(case: dict[str, Any], count: int) -> dict[str, Any]:
    out = copy.deepcopy(case)
    base = out["walls"][0]
    out["walls"] += [{**base, "name": f"far{k}", "point": [0.0, -10.0 - k]} for k in range(count)]
    return out


def test_each_knob_raises_the_price() -> None:
    base = example_case("rebound")
    base.update(duration=0.5, output={"every": 1000})
    work = priced(base)["element_steps"]
    assert work >= priced(base)["elements"] * priced(base)["steps"]
    points = [
        priced({**base, "integration": "sampled", "integration_points": n})["element_steps"]
        for n in (16, 1_000, 100_000)
    ]
    assert work < points[0] < points[1] < points[2]
    assert points[2] > 100 * work  # 100,000 points is not priced like exact
    assert priced(far_walls(base, 100))["element_steps"] > 2 * work
    assert priced({**base, "output": {"every": 1}})["element_steps"] > 100 * work
    checks = {**base, "guards": {"check_every": 1}, "output": {"every": 1}}
    assert (
        priced(checks)["element_steps"] > priced({**base, "output": {"every": 1}})["element_steps"]
    )


@pytest.mark.parametrize(
    "case",
    [
        {**example_case("rebound"), "output": {"every": 1}, "duration": 0.025},
        far_walls({**example_case("rebound"), "output": {"every": 5}, "duration": 0.025}, 20),
        {**example_case("bar-slow"), "output": {"every": 10}},
        {**example_case("bar-slow"), "output": {"every": 10, "contact_network": True}},
    ],
    ids=["rebound-every-1", "rebound-21-walls", "bar-slow", "bar-slow-network"],
)
def test_the_estimate_bounds_the_bytes_written(case: dict[str, Any], tmp_path: Path) -> None:
    """The XDMF sidecar (one grid per frame) and every series count: the estimate is at
    least what a run writes (the HDF5 part compressed, so the bound is loose there)."""
    estimate = priced(case)["output_bytes"]
    run(load_case(case), tmp_path / "trajectory.h5")
    written = sum(p.stat().st_size for p in tmp_path.iterdir())
    assert estimate >= written, (estimate, written)
    xmf = (tmp_path / "trajectory.xmf").stat().st_size
    assert estimate >= xmf > 0


def test_admission_survives_numbers_beyond_floats() -> None:
    """Without the body guard (a caller of admit, not of HTTP): an integer beyond floats is
    a quota refusal or a named field error, never an OverflowError."""
    settings = Settings()
    for field, value in (("dt", 10**400), ("duration", 10**400), ("dt", -(10**400))):
        case = {**example_case("rebound"), field: value}
        with pytest.raises((QuotaExceeded, CaseError)) as info:
            admit(json.loads(json.dumps(case)), settings)
        assert field in str(info.value) or "element_steps" in str(info.value)
    gen = example_case("rebound")
    gen["elements"] = {
        "generator": "deposition",
        "count": -(10**400),
        "box": [0.0, 0.0, 1.0, 1.0],
        "sizes": [{"diameter": 0.1, "fraction": 1}],
    }
    with pytest.raises(CaseError) as err:
        admit(gen, settings)
    assert "elements.count" in str(err.value)


def test_the_output_quota_counts_the_sidecar() -> None:
    case = {**example_case("rebound"), "output": {"every": 1}, "duration": 2.5}  # 1e5 frames
    cost = priced(case)
    assert cost["output_bytes"] > cost["samples"] * 3000  # the XDMF grid of each frame
    with pytest.raises(QuotaExceeded) as info:
        admit(
            case,
            Settings(
                max_output_bytes=cost["output_bytes"] - 1,
                max_element_steps=10 * cost["element_steps"],
            ),
        )
    assert info.value.limit == "max_output_bytes"


def test_a_case_that_reads_a_server_file_is_refused(tmp_path: Path) -> None:
    """elements: {"from": FILE} names a file on the server: refused, naming the field,
    before the file is opened (there is none here)."""
    case = {**example_case("rebound"), "elements": {"from": str(tmp_path / "specimen.h5")}}
    with pytest.raises(CaseError) as err:
        admit(case, Settings())
    assert err.value.errors[0]["field"] == "elements.from"
