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
from cem_core.io.h5md import check_h5md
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
        assert samples is not None and len(samples) == res.n_frames >= 2
        tallies = res.contacts()
        np.testing.assert_array_equal(samples.step, tallies["count"].step)
        walls = res.case()["walls"]
        seen: set[str] = set()
        for k in range(len(samples)):
            net = res.contact_network(k)
            frame = res.frame(k)
            assert net.step == frame.step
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
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(png))
    reader.Update()
    image: Any = reader.GetOutput()
    return vtk_to_numpy(image.GetPointData().GetScalars())[:, :3].astype(int)


def assert_drawn(png: Path) -> None:
    """Not blank: discs (grey) cover a good part of the picture, and contacts in compression
    (red) and the colour bar's range (blue) show."""
    rgb = _pixels(png)
    white = np.all(rgb > 245, axis=1)
    grey = (np.ptp(rgb, axis=1) < 12) & ~white
    red = (rgb[:, 0] > 150) & (rgb[:, 1] < 90) & (rgb[:, 2] < 110)
    blue = (rgb[:, 2] > 150) & (rgb[:, 0] < 110)
    assert grey.mean() > 0.05 and red.mean() > 0.001 and blue.mean() > 0.0005
    assert len(np.unique(rgb, axis=0)) > 100


def test_the_recipe_draws_discs_and_contacts_offscreen(networked: Path, tmp_path: Path) -> None:
    png = _figure_module().render(networked.with_suffix(".xmf"), tmp_path / "f.png", (350, 500))
    assert_drawn(png)


def test_the_committed_figure_is_drawn() -> None:
    assert_drawn(ROOT / "docs" / "figures" / "paraview_contacts.png")
