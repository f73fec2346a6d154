"""A real run with output.contact_network: the network agrees with the contact tallies, the
walls' forces and the frames; the sidecar opens in VTK; docs/paraview_figure.py draws it
offscreen (docs/PARAVIEW.md)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType
from typing import Any

import h5py
import numpy as np
import pytest

from cem_core import load_case, run
from cem_core.examples import uniaxial
from cem_core.io import paths
from cem_core.io.h5md_check import check_h5md
from cem_core.io.results import Results
from tests.vtk_xdmf import assert_opens_beside

ROOT = Path(__file__).resolve().parents[2]
# 24 discs: prepared, self-standing, compressed from t = 0.23 s on (tests/client e2e)
CASE = {**uniaxial(1, count=24), "duration": 0.35}


@pytest.fixture(scope="module")
def networked(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("network") / "specimen.h5"
    run(load_case({**CASE, "output": {"every": 400, "contact_network": True}}), out)
    return out


def test_network_agrees_with_tallies_walls_and_frames(networked: Path) -> None:
    assert check_h5md(networked) == []
    with Results(networked) as res:
        samples = res.network_samples()
        assert samples is not None and len(samples) >= 2
        tallies = res.contacts()
        np.testing.assert_array_equal(samples.step, tallies["count"].step)
        # every sample has its frame; the run's first frame (step 0, before any contact
        # was computed) has no sample
        frames = {res.frame(f).step: f for f in range(res.n_frames)}
        assert sorted(frames)[1:] == samples.step.tolist()
        walls = res.case()["walls"]
        seen: set[str] = set()
        for k in range(len(samples)):
            net = res.contact_network(k)
            frame = res.frame(frames[net.step])
            assert (net.width > 0).sum() == tallies["count"].value[k]
            assert (net.bonded_width > 0).sum() == tallies["bonded"].value[k]
            pair = net.j >= 0
            np.testing.assert_array_equal(net.ends[:, 0], frame.position[net.i])
            np.testing.assert_array_equal(net.ends[pair, 1], frame.position[net.j[pair]])
            for w, wall in enumerate(walls):
                record = res.wall(wall["name"])
                assert record.force is not None and record.position is not None
                assert record.force.step[k] == net.step
                on = net.j == -1 - w
                scale = np.abs(net.force).max(initial=1.0)
                np.testing.assert_allclose(  # the wall's force is its contacts' reactions
                    -net.force[on].sum(axis=0), record.force.value[k], rtol=0, atol=1e-12 * scale
                )
                normal = np.asarray(wall["normal"], float) / np.hypot(*wall["normal"])
                feet = net.ends[on, 1] - record.position.value[k]
                np.testing.assert_allclose(feet @ normal, 0.0, atol=1e-12)  # on the wall
            seen.update(net.state_names[s] for s in net.state)
    assert {"compressive", "bonded"} <= seen  # the bonded specimen under its platen


def test_without_the_switch_nothing_is_recorded(tmp_path: Path) -> None:
    out = tmp_path / "plain.h5"
    run(load_case({**CASE, "duration": 0.01}), out)
    with h5py.File(out, "r") as f:
        assert paths.NETWORK not in f
    assert 'Name="contacts"' not in out.with_suffix(".xmf").read_text()


def test_sidecar_opens_in_vtk(networked: Path) -> None:
    assert_opens_beside(networked.with_suffix(".xmf"))


def _figure_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "paraview_figure", ROOT / "docs/paraview_figure.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pixels(png: Path) -> np.ndarray:
    """The picture as rows of (r, g, b) pixels, shape (height, width, 3)."""
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(png))
    reader.Update()
    image: Any = reader.GetOutput()
    width, height, _ = image.GetDimensions()
    rgb = vtk_to_numpy(image.GetPointData().GetScalars())[:, :3].astype(int)
    return rgb.reshape(height, width, 3)


def assert_drawn(png: Path) -> None:
    """Not blank: in the picture (left of the colour bar) discs in grey cover a good part,
    and coloured tubes show, some of them red (compression)."""
    rgb = _pixels(png)
    scene = rgb[:, : int(0.75 * rgb.shape[1])].reshape(-1, 3)
    white = np.all(scene > 245, axis=1)
    grey = (np.ptp(scene, axis=1) < 12) & ~white
    coloured = np.ptp(scene, axis=1) > 40
    red = (scene[:, 0] > 150) & (scene[:, 1] < 110) & (scene[:, 2] < 120)
    assert grey.mean() > 0.2 and coloured.mean() > 0.02 and red.mean() > 0.002
    assert len(np.unique(scene, axis=0)) > 100


def test_the_recipe_draws_discs_and_contacts_offscreen(networked: Path, tmp_path: Path) -> None:
    png = _figure_module().render(networked.with_suffix(".xmf"), tmp_path / "f.png", (350, 500))
    assert_drawn(png)


def test_the_committed_figure_is_drawn() -> None:
    assert_drawn(ROOT / "docs" / "figures" / "paraview_contacts.png")
