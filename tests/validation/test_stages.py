"""Stages: each starts from the case's settings, so what a stage changes ends with it; stop
rules and preparations that cannot work are refused before the run, naming the field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from cem_core import load_case, run
from cem_core.errors import CaseError
from cem_core.examples import TABLE1
from cem_core.recorder import Sample

WALL = {"kn": 2.0e7, "ks": 0.5e7, "zeta_n": 1.0, "zeta_s": 1.0, "mu": 0.0, "cohesion": 0.0}


def spinning_disc(stages: list[dict[str, Any]]) -> dict[str, Any]:
    """One free disc (r = 0.1 cm) under a constant torque of 10 dyn cm, no contacts."""
    return {
        "dt": 1e-5,
        "duration": 0.003,
        "elements": [{"x": 0.0, "y": 0.0, "r": 0.1}],
        "contacts": {"element_element": TABLE1},
        "loads": [{"element": 0, "torque": 10.0}],
        "stages": stages,
        "output": {"every": 10},
    }


def omega(path: Path) -> np.ndarray:
    with h5py.File(path, "r") as f:
        return f["particles/elements/angular_velocity/value"][:, 0]


def test_a_rotation_lock_ends_with_its_stage(tmp_path: Path) -> None:
    locked = run(
        spinning_disc(
            [{"name": "locked", "duration": 0.001, "lock_rotation": True}, {"name": "free"}]
        ),
        tmp_path / "lock.h5",
    )
    free = run(spinning_disc([]), tmp_path / "free.h5")
    w_lock, w_free = omega(Path(locked.out_path)), omega(Path(free.out_path))
    inertia = 0.5 * (2.5 * np.pi * 0.1**2) * 0.1**2
    # locked for the first third: nothing; then the torque spins it up for 0.002 s
    assert np.all(w_lock[:10] == 0.0)
    assert w_lock[-1] == pytest.approx(10.0 / inertia * 0.002, rel=1e-2)
    assert w_free[-1] == pytest.approx(10.0 / inertia * 0.003, rel=1e-2)


def test_a_watch_sees_each_sample_with_its_stage_and_the_live_state(tmp_path: Path) -> None:
    seen: list[tuple[str, int, int, float]] = []

    def watch(sample: Sample) -> None:
        sim = sample.simulation
        seen.append((sample.stage, sample.step, sim.step, float(sim.omega[0])))

    stages = [{"name": "locked", "duration": 0.001, "lock_rotation": True}, {"name": "free"}]
    run(spinning_disc(stages), tmp_path / "watched.h5", watch=watch)
    names = [name for name, *_ in seen]
    assert names == sorted(names, key=["locked", "free"].index)  # in stage order
    assert {"locked", "free"} == set(names)
    assert all(step == sim_step for _, step, sim_step, _ in seen)
    # the state is the live one: no spin while locked, then the torque's
    assert all(w == 0.0 for name, *_, w in seen if name == "locked")
    assert seen[-1][3] > 0.0


def falling_disc(stages: list[dict[str, Any]], walls: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "dt": 1e-5,
        "duration": 0.004,
        "gravity": [0.0, -980.0],
        "elements": [{"x": 0.0, "y": 1.0, "r": 0.1}],
        "walls": walls,
        "contacts": {"element_element": TABLE1, "element_wall": WALL},
        "stages": stages,
        "output": {"every": 10},
    }


def test_gravity_and_wall_changes_end_with_their_stage(tmp_path: Path) -> None:
    walls = [{"name": "pusher", "point": [5.0, 0.0], "normal": [-1.0, 0.0]}]
    stages = [
        {
            "name": "weightless",
            "duration": 0.002,
            "gravity": [0.0, 0.0],
            "walls": {"pusher": {"velocity": [-3.0, 0.0]}},
        },
        {"name": "after"},
    ]
    summary = run(falling_disc(stages, walls), tmp_path / "g.h5")
    # switching gravity on is work done on the disc: the balance books it and closes
    assert summary.energy_balance == "closed", summary.energy_balance_error
    assert summary.energy_balance_relative < 1e-3
    with h5py.File(summary.out_path, "r") as f:
        t = f["particles/elements/velocity/time"][()]
        vy = f["particles/elements/velocity/value"][:, 0, 1]
        wall_t = f["observables/walls/pusher/position/time"][()]
        wall_x = f["observables/walls/pusher/position/value"][:, 0]
    early, late = t <= 0.002, t > 0.0021
    assert np.all(vy[early] == 0.0)  # no gravity in the first stage
    # the case's gravity is back: v = -g (t - 0.002)
    assert vy[late][-1] == pytest.approx(-980.0 * (t[late][-1] - 0.002), rel=1e-2)
    # the wall moved at 3 cm/s in the first stage only, then stood where it was
    assert wall_x[-1] == pytest.approx(5.0 - 3.0 * 0.002, rel=1e-9)
    assert np.all(wall_x[wall_t > 0.0021] == wall_x[-1])


def test_the_written_case_keeps_its_lock_out_of_later_stages(tmp_path: Path) -> None:
    # the scene's own constraint array must not keep the lock (it did: the stage wrote it)
    case = load_case(
        spinning_disc([{"name": "locked", "duration": 0.001, "lock_rotation": True}, {"name": "b"}])
    )
    run(case, tmp_path / "a.h5")
    again = run(case, tmp_path / "b.h5")
    assert omega(Path(again.out_path))[-1] > 0.0


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"stages": [{"name": "s", "walls": {"nowhere": {"active": False}}}]}, "stages[0].walls"),
        ({"stages": [{"name": "s", "gravity_x": 1.0}]}, "stages[0].gravity_x"),
        (
            {"stages": [{"name": "s", "stop": {"wall_travel": ["pusher", 0.1]}}]},
            "stages[0].stop.wall_travel",
        ),
        ({"stop": {"load_drop": 0.5}}, "stop.load_drop"),
        ({"stop": {"area_fraction": 0.8}}, "stop.area_fraction"),
        ({"stages": [{"name": "s", "bond": True, "freeze_bonds": True}]}, "stages[0].bond"),
        ({"preparation": {"box": ["a", "b", "c", "d"]}}, "preparation.box"),
    ],
)
def test_bad_stages_are_refused_naming_the_field(change: dict[str, Any], field: str) -> None:
    walls = [{"name": "pusher", "point": [5.0, 0.0], "normal": [-1.0, 0.0]}]
    doc = {**falling_disc([], walls), **change}
    with pytest.raises(CaseError) as err:
        load_case(doc)
    assert any(e["field"].startswith(field) for e in err.value.errors), err.value.errors


def boxed(count: int, box: float, target: float) -> dict[str, Any]:
    walls = [
        {"name": "base", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
        {"name": "left", "point": [0.0, 0.0], "normal": [1.0, 0.0]},
        {"name": "right", "point": [box, 0.0], "normal": [-1.0, 0.0]},
        {"name": "top", "point": [0.0, box], "normal": [0.0, -1.0]},
    ]
    return {
        "dt": 2.5e-5,
        "duration": 1.0,
        "elements": {
            "generator": "random",
            "box": [0.0, 0.0, box, box],
            "count": count,
            "sizes": [{"diameter": 0.3, "fraction": 1.0}],
        },
        "walls": walls,
        "contacts": {"element_element": TABLE1, "element_wall": WALL},
        "preparation": {"area_fraction": target},
    }


def test_a_preparation_already_past_its_target_is_refused(tmp_path: Path) -> None:
    doc = boxed(25, 1.5, 0.6)
    grid = [0.15 + 0.3 * k for k in range(5)]
    doc["elements"] = [{"x": x, "y": y, "r": 0.15} for x in grid for y in grid]  # fill 0.785
    with pytest.raises(CaseError) as err:
        run(doc, tmp_path / "p.h5")
    assert err.value.errors[0]["field"] == "preparation.area_fraction"
    assert not (tmp_path / "p.h5").exists()


def test_a_box_that_is_not_axis_aligned_is_refused(tmp_path: Path) -> None:
    doc = boxed(10, 3.0, 0.8)
    doc["walls"][3]["normal"] = [0.1, -1.0]
    with pytest.raises(CaseError) as err:
        run(doc, tmp_path / "p.h5")
    assert err.value.errors[0]["field"] == "preparation.box"


def test_too_many_random_discs_for_the_box_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CaseError) as err:
        run(boxed(200, 1.5, 0.8), tmp_path / "p.h5")
    assert err.value.errors[0]["field"] == "elements.count"


def test_a_small_preparation_reaches_its_targets(tmp_path: Path) -> None:
    summary = run(boxed(40, 3.0, 0.84), tmp_path / "p.h5")
    assert summary.stages == ["compact", "rest", "main"]
    fig = summary.preparation
    assert fig is not None
    assert fig["area_fraction"] >= 0.84
    assert fig["kinetic_ratio"] < 1e-4
    with h5py.File(summary.out_path, "r") as f:
        assert f["parameters/preparation"].attrs["coordination"] == fig["coordination"]


def _bonded_bouncer(hold: float, zeta: float) -> dict[str, Any]:
    """A disc bonded to a floor, released 0.002 cm deep: with zeta = 0 it oscillates about
    its static overlap for ever and its kinetic energy passes zero at every turning point."""
    wall = {"kn": 2e7, "ks": 0.5e7, "cohesion": 1e5, "zeta_n": zeta, "zeta_s": zeta}
    return {
        "dt": 2.5e-5,
        "duration": 0.1,
        "gravity": [0.0, -980.0],
        "elements": [{"x": 0.0, "y": 0.078, "r": 0.08}],
        "walls": [{"name": "base", "point": [-1.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {"element_element": TABLE1, "element_wall": wall},
        "stages": [{"name": "rest", "stop": {"kinetic_ratio": 1e-4, "kinetic_ratio_for": hold}}],
        "output": {"every": 4},
    }


def _ratio(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with h5py.File(path, "r") as f:
        e = f["observables/energy"]
        kinetic = e["kinetic/value"][()] + e["rotational/value"][()]
        return e["kinetic/time"][()], kinetic / e["elastic/value"][()]


def test_rest_must_hold_for_its_time_not_at_a_turning_point(tmp_path: Path) -> None:
    # the instantaneous rule takes a turning point of the undamped oscillation for rest
    at_once = run(_bonded_bouncer(0.0, 0.0), tmp_path / "once.h5")
    t, ratio = _ratio(tmp_path / "once.h5")
    assert at_once.message.startswith("stage rest: kinetic energy below"), at_once.message
    assert t[-1] < 0.05 and ratio.max() > 1.0
    # held for 5 ms (several periods), the undamped disc never rests: the stage runs out
    held = run(_bonded_bouncer(0.005, 0.0), tmp_path / "held.h5")
    assert held.message == "finished", held.message
    # damped, it comes to rest: below the ratio at every check of the last 5 ms
    damped = run(_bonded_bouncer(0.005, 0.3), tmp_path / "damped.h5")
    assert damped.message.endswith("elastic energy for 0.005 s"), damped.message
    t, ratio = _ratio(tmp_path / "damped.h5")
    assert t[-1] < 0.1
    window = t >= t[-1] - 0.005 - 1e-9  # the checks of the last 5 ms (every 4 steps)
    assert window.sum() >= 50 and ratio[window].max() < 1e-4
    assert ratio[~window][-1] >= 1e-4  # the check before them was not at rest
