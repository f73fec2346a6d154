"""Restart (issue 29): a run's file holds the state it stopped in, and ``--from`` continues it
to the same bits as the run that never stopped; ``elements: {"from": FILE}`` starts new cases
from a prepared specimen.

The run is a small Type 3 specimen (40 discs): its preparation (compaction, rest, the
bonding instant with its record restarts), the self-standing stage and the compression with
C₀ frozen, so that a split falls in each kind of stage, with regions, C₀ spill rows, wall
contacts, a P-H peak and stop rules in the state that must carry over.

A run steps to the same bits on any number of threads
(tests/validation/test_invariants.py), so the one unsplit serial run is the reference of the
serial and the threaded continuations alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from cem_core import commands, run
from cem_core.cli import EXIT_INVALID, app
from cem_core.errors import CaseError, RunCancelled
from cem_core.examples import example_case
from cem_core.io.results import Results
from cem_core.runner import prepare

commands.register(app)
cli = CliRunner()

DT = 2.5e-5


def specimen_case(threads: int = 1) -> dict[str, Any]:
    case = example_case("uniaxial-type3")
    case["elements"]["count"] = 40
    case["duration"] = 0.9
    case["threads"] = threads
    return case


def series(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every sampled quantity of a file, by name: (step, value)."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    with Results(path) as res:
        out["position"] = (res._read("particles/elements/position/step"), res.positions())
        out["velocity"] = (out["position"][0], res.velocities())
        for name, s in res.energy().items():
            out[f"energy/{name}"] = (s.step, s.value)
        for name, s in res.contacts().items():
            out[f"contacts/{name}"] = (s.step, s.value)
        for wall in res.case()["walls"]:
            rec = res.wall(wall["name"])
            out[f"{wall['name']}/position"] = (rec.position.step, rec.position.value)
            out[f"{wall['name']}/force"] = (rec.force.step, rec.force.value)
        ph = res.ph()
        if ph is not None:
            out["ph/load"] = (ph.step, ph.load)
            out["ph/height"] = (ph.step, ph.height)
        breaks = res.breaks()
        assert breaks is not None
        for name, column in breaks.columns().items():
            out[f"breaks/{name}"] = (breaks.step, column)
    return out


def checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with Results(path) as res:
        state = res.checkpoint()
    assert state is not None, f"{path} has no checkpoint"
    return state


def assert_same_state(a: Path, b: Path) -> None:
    """The two files' end states are the same bits: elements, tables, books and clocks."""
    (xa, ta), (xb, tb) = checkpoint(a), checkpoint(b)
    assert sorted(xa) == sorted(xb)
    for name in xa:
        assert xa[name].dtype == xb[name].dtype, name
        assert np.array_equal(xa[name], xb[name]), name
        assert xa[name].dtype.kind != "f" or np.isfinite(xa[name]).all(), name
    assert ta == tb


def assert_pieces(whole: Path, parts: list[Path], splits: list[int]) -> None:
    """``parts[0]`` holds ``whole``'s samples up to ``splits[0]``, ``parts[k]`` those after
    ``splits[k - 1]`` up to ``splits[k]``, the last part those to the end. A continued part
    opens with the frame of its state, which is ``whole``'s frame there if it has one."""
    full = series(whole)
    bounds = [-1, *splits, None]
    for k, path in enumerate(parts):
        piece = series(path)
        lo, hi = bounds[k], bounds[k + 1]
        assert set(piece) <= set(full), set(piece) - set(full)
        for name, (step, value) in full.items():
            inside = (step > lo) if hi is None else (step > lo) & (step <= hi)
            if name not in piece:  # not sampled yet: the P-H probe before the loading starts
                assert hi is not None and not inside.any(), (k, name)
                continue
            p_step, p_value = piece[name]
            if k and name in ("position", "velocity"):
                assert p_step[0] == lo, (k, name)
                if lo in step:
                    assert np.array_equal(p_value[0], value[step == lo][0]), (k, name)
                p_step, p_value = p_step[1:], p_value[1:]
            assert np.array_equal(p_step, step[inside]), (k, name)
            assert np.array_equal(p_value, value[inside]), (k, name)


def assert_same_end(whole: Path, summary: Any, rest: Path, ended: Any, at_step: int) -> None:
    """``rest``, continued at ``at_step``, ended as ``whole`` did: the same state, summary,
    books and provenance."""
    assert_same_state(whole, rest)
    for field in ("status", "message", "steps", "time", "peak_load", "peak_height", "stages"):
        assert getattr(ended, field) == getattr(summary, field), field
    assert ended.energy_balance_error == summary.energy_balance_error
    assert ended.energy_terms == summary.energy_terms
    assert ended.preparation == summary.preparation
    with Results(rest) as res, Results(whole) as full:
        assert res.provenance()["continued_at_step"] == at_step
        assert res.provenance()["rebuilds"] == full.provenance()["rebuilds"]
        assert res.specimen() == full.specimen()  # carried over, or recorded as it was


SPLITS = (0.05, 0.3, 0.55, 0.8)
"""Where the runs are split, as fractions of the unsplit run's frames: in the compaction, the
rest, the self-standing stage and the compression."""


@pytest.fixture(scope="module")
def unsplit(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The serial run that never stops, and the steps of its splits (each at a frame)."""
    path = tmp_path_factory.mktemp("unsplit") / "whole.h5"
    summary = run(specimen_case(), path)
    with Results(path) as res:
        frames = res._read("particles/elements/position/step")
    return path, summary, [int(frames[int(at * len(frames))]) for at in SPLITS]


@pytest.mark.parametrize("k", range(len(SPLITS)), ids=[str(at) for at in SPLITS])
def test_a_run_split_at_a_frame_continues_to_the_same_bits(
    unsplit: Any, k: int, tmp_path: Path
) -> None:
    whole, summary, splits = unsplit
    step = splits[k]
    case = specimen_case()
    head = run({**case, "duration": step * DT}, tmp_path / "head.h5")
    assert head.steps == step
    rest = run(case, tmp_path / "rest.h5", start_from=tmp_path / "head.h5")
    assert_pieces(whole, [tmp_path / "head.h5", tmp_path / "rest.h5"], [step])
    assert_same_end(whole, summary, tmp_path / "rest.h5", rest, step)


def test_a_cancelled_run_continues_from_between_its_frames(unsplit: Any, tmp_path: Path) -> None:
    """Cancelled in the preparation, whose chunks end every 10 steps (not at frames), and
    continued with two threads, split in turn at the later frames of the serial test above,
    each part continued from the part before: every part holds the unsplit run's samples
    between its splits, and the last ends in its bits. (One run's steps check what threads
    change in a continuation, at a split in each later stage.)"""
    whole, summary, splits = unsplit
    case = specimen_case()
    every = case["output"]["every"]
    now = {"step": 0}

    def progress(step: int, total: int) -> None:
        now["step"] = step

    def stop() -> bool:  # once in the compaction, between two frames
        return now["step"] > 3000 and now["step"] % every != 0

    parts = [tmp_path / "cancelled.h5"]
    with pytest.raises(RunCancelled):
        run(case, parts[0], progress=progress, should_stop=stop)
    with Results(parts[0]) as res:
        assert res.status == "cancelled"
        at = int(res.checkpoint()[1]["step"])
    assert at % every != 0
    later = [step for step in splits if step > at]
    assert len(later) == len(splits) - 1  # the compaction's split comes before the cancel
    threaded = {**case, "threads": 2}
    for k, step in enumerate([*later, None]):
        parts.append(tmp_path / f"part{k + 1}.h5")
        part_case = threaded if step is None else {**threaded, "duration": step * DT}
        ended = run(part_case, parts[-1], start_from=parts[-2])
        if step is not None:
            assert ended.steps == step
    assert_pieces(whole, parts, [at, *later])
    assert_same_end(whole, summary, parts[-1], ended, later[-1])


def test_a_continued_run_may_change_only_what_stops_it(tmp_path: Path) -> None:
    case = specimen_case()
    head = tmp_path / "head.h5"
    run({**case, "duration": 0.2}, head)
    bad = {**case, "contacts": {**case["contacts"]}}
    bad["contacts"]["element_element"] = {**case["contacts"]["element_element"], "cohesion": 2e5}
    with pytest.raises(CaseError) as err:
        run(bad, tmp_path / "rest.h5", start_from=head)
    assert [e["field"] for e in err.value.errors] == ["contacts.element_element.cohesion"]
    assert not (tmp_path / "rest.h5").exists()  # refused before a file is opened
    with pytest.raises(CaseError) as err:
        run({**case, "duration": 0.2}, tmp_path / "rest.h5", start_from=head)
    assert [e["field"] for e in err.value.errors] == ["duration"]
    with pytest.raises(CaseError) as err:
        run(case, head, start_from=head)
    assert [e["field"] for e in err.value.errors] == ["out"]
    # the CLI: exit 2, the field named, no traceback
    out = cli.invoke(
        app,
        ["run", str(_write(tmp_path, bad)), "--from", str(head), "-o", str(tmp_path / "r.h5")],
    )
    assert out.exit_code == EXIT_INVALID, out.output
    assert "contacts.element_element.cohesion" in out.output
    assert "Traceback" not in out.output
    # what may change: the duration, the stop rules and the guards
    relaxed = {**case, "stop": None, "guards": {"check_every": 500}, "name": "longer"}
    done = cli.invoke(
        app,
        ["run", str(_write(tmp_path, relaxed)), "--from", str(head), "-o", str(tmp_path / "r.h5")],
    )
    assert done.exit_code == 0, done.output
    with Results(tmp_path / "r.h5") as res:
        assert res.status == "complete"
        assert res.frame_times()[0] == pytest.approx(0.2)


def test_a_file_without_state_cannot_be_continued(tmp_path: Path) -> None:
    case = specimen_case()
    with pytest.raises(CaseError) as err:
        run(case, tmp_path / "rest.h5", start_from=tmp_path / "missing.h5")
    assert err.value.errors[0]["field"] == "from"


def _write(tmp_path: Path, case: dict[str, Any]) -> Path:
    import json

    path = tmp_path / f"case{len(list(tmp_path.glob('case*.json')))}.json"
    path.write_text(json.dumps(case))
    return path


def test_the_three_types_start_from_one_prepared_specimen(tmp_path: Path) -> None:
    """A specimen prepared once (to its bonding instant) starts each Type: every Type's run
    opens with the specimen's elements, bit for bit, and forms its bonds there."""
    prep = specimen_case()
    prep["stages"] = prep["stages"][:1]  # compact, rest, and the bonding instant
    prep["stages"][0]["duration"] = 1e-3
    prep["duration"] = 2.0  # the run ends with its last stage
    specimen = tmp_path / "specimen.h5"
    made = run(prep, specimen)
    assert made.stages == ["compact", "rest", "self-standing"], made.message
    assert made.preparation is not None  # the bonding instant was reached
    with Results(specimen) as res:
        last = res.frame(-1)
    for kind in (1, 2, 3):
        case = example_case(f"uniaxial-type{kind}")
        case.pop("preparation")
        case["elements"] = {"from": str(specimen)}
        case["walls"] = [w for w in case["walls"] if w["name"] in ("base", "top")]
        case["walls"][1]["point"] = [0.0, float(last.position[:, 1].max() + 1.0)]
        for stage in case["stages"]:
            stage["walls"] = {k: v for k, v in stage["walls"].items() if k == "top"}
        case["duration"] = 0.02
        out = tmp_path / f"type{kind}.h5"
        summary = run(case, out)
        assert summary.status == "complete", summary.message
        with Results(out) as res:
            first = res.frame(0)
            bonded = res.contacts()["bonded"].value
        assert np.array_equal(first.position, last.position)
        assert np.array_equal(first.velocity, last.velocity)
        assert bonded[0] > 0


def test_the_three_types_prepare_the_same_specimen(tmp_path: Path) -> None:
    """The uniaxial examples' preparation is the same bits in all three Types (cohesion is
    off in it and C₀ is frozen after it); a Type started from its file is still another run
    (docs/RESULTS.md, "a prepared specimen")."""
    states = []
    for kind in (1, 2, 3):
        case = example_case(f"uniaxial-type{kind}")
        case["elements"]["count"] = 40
        paused = prepare(case, "self-standing", tmp_path / f"type{kind}.h5")
        states.append((paused.sim.step, paused.sim.x.copy(), paused.sim.v.copy()))
    for step, x, v in states[1:]:
        assert step == states[0][0]
        assert np.array_equal(x, states[0][1])
        assert np.array_equal(v, states[0][2])


def test_a_specimen_frame_that_does_not_exist_names_the_field(tmp_path: Path) -> None:
    source = tmp_path / "src.h5"
    run({**specimen_case(), "duration": 0.01}, source)
    case = specimen_case()
    case.pop("preparation")
    for elements, field in (
        ({"from": str(source), "frame": 99}, "elements.frame"),
        ({"from": str(source), "time": 5.0}, "elements.time"),
        ({"from": str(tmp_path / "none.h5")}, "elements.from"),
    ):
        with pytest.raises(CaseError) as err:
            run({**case, "elements": elements}, tmp_path / "out.h5")
        assert err.value.errors[0]["field"] == field


def test_a_run_its_stop_rule_ended_continues_to_the_same_end_and_message(tmp_path: Path) -> None:
    """Continued with the same rule, the run ends at once, for the reason it gave: the
    checkpoint's reasons are those of the stages before the running one, whose own stop
    rule fires again (and was booked twice)."""
    case = {**specimen_case(), "duration": 2.0}
    ended = run(case, tmp_path / "ended.h5")
    assert ended.message.endswith("load fell below 0.8 of its peak"), ended.message
    again = run(case, tmp_path / "again.h5", start_from=tmp_path / "ended.h5")
    assert (again.steps, again.message) == (ended.steps, ended.message)
