"""The uniaxial examples taken past the peak (issue 26): twice their peak travel, no guard.

Past the peak, discs roll on each other like gears. With the rotation anchor alone (C16), the
paper's law took such a pair's theta_j - theta_i past 2 rad and the run stopped on
rotation_too_large: 10 of the 12 runs of seeds 1, 2, 4, 7 x Types 1-3 (200 discs) and every
60-disc Type 1 of seeds 1-6 (seed 1 at step 22466). The anchor's roll bound lets them roll on
(C17), and pairs that then roll apart no longer blow up through their dashpots (the damping
refit, C18). Each case is run as the example runs, to its load drop, then again from the start
to twice the travel at that peak without the load-drop rule.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cem_core import run
from cem_core.examples import uniaxial


def reach_twice(kind: int, count: int, seed: int, root: Path) -> None:
    """The example's run, past its peak to the load drop, then a run to twice the travel
    at that peak: both complete, the second by its travel."""
    case = uniaxial(kind, count=count, seed=seed)
    first = run(case, root / f"s{seed}-type{kind}.h5")
    assert first.status == "complete", first.message
    assert first.peak_reached and first.message.endswith("load fell below 0.8 of its peak")
    travel = round(2.0 * first.peak_travel, 4)
    case["stages"][-1]["stop"] = {"wall_travel": ["top", travel]}
    second = run(case, root / f"s{seed}-type{kind}-twice.h5")
    assert second.status == "complete", second.message
    assert second.message.endswith(f"wall top travelled {travel} cm"), second.message


def test_a_small_specimen_reaches_twice_its_peak_travel(tmp_path: Path) -> None:
    reach_twice(1, 60, 1, tmp_path)


OVERLAP_ON_SEED_1 = pytest.mark.xfail(
    strict=True,
    reason="bonded at rest, seed 1's Type 1 stops on overlap_too_large at 1.99 x its peak "
    "travel (docs/MODEL.md, section 4)",
)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("kind", "seed"),
    [
        pytest.param(k, s, marks=OVERLAP_ON_SEED_1 if (k, s) == (1, 1) else ())
        for s in (1, 2, 4, 7)
        for k in (1, 2, 3)
    ],
)
def test_the_examples_reach_twice_their_peak_travel(kind: int, seed: int, tmp_path: Path) -> None:
    reach_twice(kind, 200, seed, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 6])
@pytest.mark.parametrize("kind", [1, 2, 3])
def test_seeds_that_stopped_on_the_guard_at_the_load_drop(
    kind: int, seed: int, tmp_path: Path
) -> None:
    """Seeds 3 (Type 2) and 6 (Types 1 and 2) stopped on rotation_too_large before their
    load drop with the anchor alone."""
    reach_twice(kind, 200, seed, tmp_path)
