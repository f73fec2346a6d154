"""``cem plot``'s pictures and its bad input, the force chains' closed form, ``cem info``'s
and ``cem run``'s strength lines, and the progress bar of a run that a stop rule ended.

Each picture is opened (Pillow) and checked for its size and that it is not blank. The runs
are a small uniaxial specimen (24 discs to 0.4 s: a preparation, P-H, breaks, as in
tests/unit/test_results.py) and a short rebound (one element).
"""

from __future__ import annotations

import io
import json
import math
import re
import subprocess
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest
from matplotlib import animation
from PIL import Image
from typer.testing import CliRunner

import cem_core
import cem_core.results
from cem_core import commands
from cem_core.arrays import Walls
from cem_core.chains import normal_forces
from cem_core.cli import EXIT_INVALID, app
from cem_core.examples import uniaxial
from tests.params import param_table

commands.register(app)
runner = CliRunner()


def cem(*args: str | Path) -> Any:
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def specimen(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    path = tmp_path_factory.mktemp("plots") / "uniaxial.h5"
    case = uniaxial(1, count=24)
    case |= {"duration": 0.4, "output": {**case["output"], "contact_network": True}}
    summary = cem_core.run(case, path)
    return path, summary


@pytest.fixture(scope="module")
def rebound(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("plots") / "rebound.h5"
    cem_core.run(cem_core.example_case("rebound"), path)
    return path


@pytest.fixture(scope="module")
def movie_rebound(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rebound with a frame every 16 steps (11 frames, not 41): a movie's frames are
    drawn one by one, and what the movie tests check holds for any number of them."""
    case = cem_core.example_case("rebound")
    case["output"]["every"] = 16
    path = tmp_path_factory.mktemp("movie") / "rebound.h5"
    cem_core.run(case, path)
    return path


def assert_picture(path: Path) -> None:
    """An image of at least 400 x 300 pixels that is not blank: many colours, and no one
    colour covering nearly all of it."""
    with Image.open(path) as image:
        assert image.size[0] >= 400 and image.size[1] >= 300, image.size
        pixels = np.asarray(image.convert("RGB")).reshape(-1, 3)
    colours, counts = np.unique(pixels, axis=0, return_counts=True)
    assert len(colours) > 20 and counts.max() < 0.97 * len(pixels)


@pytest.mark.parametrize(
    "mode",
    [
        ["--stress-strain"],
        ["--cracks"],
        ["--cracks", "--at", "0.35"],
        ["--forces"],
        ["--series", "energy"],
        ["--series", "wall-force"],
        ["--series", "velocity"],
    ],
)
def test_specimen_pictures(specimen: tuple, tmp_path: Path, mode: list[str]) -> None:
    png = tmp_path / "picture.png"
    result = cem("plot", specimen[0], *mode, "-o", png)
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == f"wrote {png}"
    assert_picture(png)


def test_cracks_are_drawn_in_their_colours(specimen: tuple, tmp_path: Path) -> None:
    with cem_core.results.open(specimen[0]) as res:
        broken = res.breaks().broken_contacts()
    assert broken["tension"] > 0  # the run cracked, so red must show
    png = tmp_path / "cracks.png"
    assert cem("plot", specimen[0], "--cracks", "-o", png).exit_code == 0
    with Image.open(png) as image:
        rgb = np.asarray(image.convert("RGB")).astype(int)
    red = np.all(np.abs(rgb - (214, 39, 40)) < 30, axis=-1)  # tab:red
    assert red.sum() > 20


@pytest.mark.parametrize("mode", [["--series", "velocity"], ["--forces", "--at", "0.002"]])
def test_one_element(rebound: Path, tmp_path: Path, mode: list[str]) -> None:
    png = tmp_path / "v.png"  # the rebound has no contact network: its forces are computed
    assert cem("plot", rebound, *mode, "-o", png).exit_code == 0
    assert_picture(png)


def test_force_chains_of_a_recorded_network_are_the_runs(specimen: tuple) -> None:
    from cem_core import plot

    with cem_core.results.open(specimen[0]) as res:
        frame, network = res.frame(-1), res.contact_network(-1)
        assert network.step == frame.step
        segments, fn = plot._recorded_forces(res, frame.step)
        assert plot._recorded_forces(res, -1) is None
    np.testing.assert_array_equal(fn, network.normal_force)
    np.testing.assert_array_equal(segments, network.ends)


def test_movie_gif_with_pillow(movie_rebound: Path, tmp_path: Path) -> None:
    gif = tmp_path / "rebound.gif"
    result = cem("plot", movie_rebound, "--movie", gif)
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == f"wrote {gif} (encoder: pillow)"
    with cem_core.results.open(movie_rebound) as res:
        frames = min(res.n_frames, 200)
    with Image.open(gif) as image:
        assert image.n_frames == frames
        image.seek(frames - 1)  # the last frame is a picture too
        assert image.size[0] >= 200 and image.size[1] >= 150
        last = np.asarray(image.convert("RGB")).reshape(-1, 3)
    assert len(np.unique(last, axis=0)) > 5


@pytest.mark.skipif(
    not animation.writers.is_available("ffmpeg"),
    reason="no ffmpeg on this machine (apt-get install ffmpeg); .ci/run installs it where it can",
)
def test_movie_mp4_with_ffmpeg(movie_rebound: Path, tmp_path: Path) -> None:
    mp4 = tmp_path / "rebound.mp4"
    result = cem("plot", movie_rebound, "--movie", mp4)
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == f"wrote {mp4} (encoder: ffmpeg)"
    probe = subprocess.run(
        [
            "ffprobe",
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-count_frames",
            "-show_entries",
            "stream=width,height,nb_read_frames",
            "-of",
            "json",
            str(mp4),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    stream = json.loads(probe.stdout)["streams"][0]
    with cem_core.results.open(movie_rebound) as res:
        frames = min(res.n_frames, 200)
    assert int(stream["nb_read_frames"]) == frames
    assert stream["width"] >= 200 and stream["height"] >= 150
    # the last frame, decoded, is a picture too
    png = tmp_path / "last.png"
    subprocess.run(
        ["ffmpeg", "-v", "error", "-sseof", "-0.5", "-i", str(mp4), "-frames:v", "1", str(png)],
        check=True,
    )
    with Image.open(png) as image:
        last = np.asarray(image.convert("RGB")).reshape(-1, 3)
    assert len(np.unique(last, axis=0)) > 5


def test_mp4_without_ffmpeg_says_so(
    rebound: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(animation.writers, "is_available", lambda name: name != "ffmpeg")
    mp4 = tmp_path / "rebound.mp4"
    result = cem("plot", rebound, "--movie", mp4)
    assert result.exit_code == EXIT_INVALID
    assert "needs the ffmpeg encoder" in result.stderr and not mp4.exists()


# -- bad input -------------------------------------------------------------------------------
def one_line_error(result: Any, *words: str) -> None:
    assert result.exit_code == EXIT_INVALID, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_bad_plot_input(specimen: tuple, tmp_path: Path) -> None:
    path = specimen[0]
    with cem_core.results.open(path) as res:
        end = float(res.frame_times()[-1])
    one_line_error(cem("plot", path, "--ph", "-o", tmp_path / "x.xyz"), "'.xyz'", ".png")
    one_line_error(cem("plot", path, "--snapshot", "99", "-o", tmp_path / "s.png"), "outside")
    one_line_error(cem("plot", path, "--cracks", "--at", "-1", "-o", tmp_path / "c.png"), "t = -1")
    one_line_error(cem("plot", path, "--series", "speed", "-o", tmp_path / "e.png"), "velocity")
    one_line_error(cem("plot", path, "--ph", "-o", tmp_path / "no" / "x.png"), "does not exist")
    one_line_error(cem("plot", path, "--movie", tmp_path / "m.avi"), "'.avi'", ".gif")
    one_line_error(cem("plot", path, "--cracks"), "-o/--out")
    assert not any(tmp_path.iterdir())  # nothing written, no folder made
    exists = tmp_path / "exists.png"
    exists.write_bytes(b"mine")
    one_line_error(cem("plot", path, "--ph", "-o", exists), "exists", "--force")
    assert exists.read_bytes() == b"mine"
    assert cem("plot", path, "--ph", "-o", exists, "--force").exit_code == 0
    assert_picture(exists)
    snap = tmp_path / "end.png"
    assert cem("plot", path, "--snapshot", f"{end}", "-o", snap).exit_code == 0


def test_the_ph_legend_gives_the_recorded_travel_at_the_peak(tmp_path: Path) -> None:
    """The legend's travel is the wall's recorded travel, which counts from where loading
    started, not the drop in H since the first sample (one sample's travel less)."""
    path = tmp_path / "failed.h5"
    summary = cem_core.run(uniaxial(1, count=24), path)
    assert summary.peak_reached
    out = tmp_path / "ph.svg"
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text stays text in the SVG
        assert cem("plot", path, "--ph", "-o", out).exit_code == 0
    legend = re.search(r"at ([0-9.]+) cm travel", out.read_text())
    assert legend is not None
    assert legend[1] == f"{summary.peak_travel:.3g}"
    info = cem("info", path)
    assert f"P-H peak    P = {summary.peak_load:.5g} dyn/cm at H" in info.stdout


def test_info_says_a_peak_that_p_has_not_fallen_from_was_not_reached(specimen: tuple) -> None:
    path, summary = specimen
    assert not summary.peak_reached  # stopped at 0.4 s, while P still rose
    info = cem("info", path)
    assert "P-H peak    not reached (P has not fallen to 0.95 of it): P = " in info.stdout
    assert json.loads(cem("info", path, "--json").stdout)["ph_peak"]["reached"] is False


# -- force chains --------------------------------------------------------------------------
def test_normal_force_of_an_overlap_is_the_closed_form() -> None:
    """F_n = kn * integral of (delta - x^2 / (2 r*)) over its positive part
    = (4/3) kn delta sqrt(2 r* delta), for a pair and (r* = r) for an element on a wall."""
    r, delta, kn, kw = 0.1, 1e-3, 1e7, 2e7
    x = np.array([[0.0, r - delta], [0.0, 3.0 * r - 2.0 * delta]])
    walls = Walls(
        ["base"],
        a=np.zeros((1, 2)),
        normal=np.array([[0.0, 1.0]]),
        tangent=np.array([[1.0, 0.0]]),
        length=np.array([np.inf]),
        velocity=np.zeros((1, 2)),
        active=np.ones(1, np.int64),
    )
    pp = param_table(kn=kn, ks=0.0, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=0.0)
    pw = param_table(kn=kw, ks=0.0, zeta_n=0.0, zeta_s=0.0, mu=0.0, cohesion=0.0)
    segments, fn = normal_forces(x, np.full(2, r), np.zeros(2, np.int64), pp, walls, pw)
    pair = 4.0 / 3.0 * kn * delta * math.sqrt(2.0 * (r / 2.0) * delta)
    wall = 4.0 / 3.0 * kw * delta * math.sqrt(2.0 * r * delta)
    np.testing.assert_allclose(fn, [pair, wall], rtol=1e-9)
    np.testing.assert_allclose(segments[1], [x[0], [0.0, 0.0]], atol=1e-15)


# -- what cem run and cem info print -----------------------------------------------------------
def test_summary_and_info_give_the_files_strength(specimen: tuple) -> None:
    path, summary = specimen
    with cem_core.results.open(path) as res:
        curve, ph, spec = res.stress_strain(), res.ph(), res.specimen()
        first = res.frame(int(np.searchsorted(res.frame_times(), spec["time"], "right")) - 1)
        r = res.radius()
    assert curve is not None and summary.ucs == curve.ucs and summary.e50 == curve.e50
    assert summary.strain_at_peak == curve.strain_at_peak
    assert summary.specimen_width == spec["width"] and summary.broken_contacts["tension"] > 0
    # H0 is the gap when loading started: every sample's H plus the travel by then
    np.testing.assert_allclose(ph.height + ph.travel, spec["height"], rtol=1e-12)
    # the width is the specimen's extent then (the last frame before it: at rest, near)
    extent = np.max(first.position[:, 0] + r) - np.min(first.position[:, 0] - r)
    assert spec["width"] == pytest.approx(extent, rel=1e-3)
    lines = commands.summary_lines("u", summary)
    what = "UCS" if summary.peak_reached else "peak not reached: sigma"
    assert f"  strength    {what} {summary.ucs:.5g} dyn/cm^2" in lines[-3]
    assert lines[-2].startswith("  broken      ") and "tension" in lines[-2]
    info = cem("info", path)
    assert info.exit_code == 0 and "dyn/cm at H" in info.stdout
    assert f"{what} {summary.ucs:.5g} dyn/cm^2" in info.stdout
    with cem_core.results.open(path) as res:
        failed = int(res.contacts()["failed"].value[-1])
        logged = res.breaks().broken_contacts()["tension"]
    # the summary gives the tally's last value, as cem info does, and the log agrees with it
    assert summary.broken_contacts["tension"] == failed == logged
    assert re.search(
        rf"^contacts    count \d+, .*failed {failed}  \(at the last sample\)$", info.stdout, re.M
    )


# -- the progress bar ------------------------------------------------------------------------
class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_stopped_by_a_rule_ends_saying_so(monkeypatch: pytest.MonkeyPatch) -> None:
    screen = _Terminal()
    monkeypatch.setattr(commands.sys, "stderr", screen)
    bar = commands._Progress(quiet=False)
    bar(410, 1000)
    bar.finish("load fell below 0.8 of its peak")
    shown = screen.getvalue().split("\r")[-1]
    assert "410/410" in shown and "100%" in shown
    assert "stopped by load fell below 0.8 of its peak" in shown
    full = commands._Progress(quiet=False)
    full(1000, 1000)
    full.finish("finished")
    assert "stopped" not in screen.getvalue().split("\r")[-1]
