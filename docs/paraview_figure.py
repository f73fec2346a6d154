"""Draw docs/figures/paraview_contacts.png with VTK, offscreen: the recipe of docs/PARAVIEW.md.

    python docs/paraview_figure.py                  # run the case, write the figure
    python docs/paraview_figure.py --from run.xmf   # draw the last time of a sidecar instead
    python docs/paraview_figure.py --count 24 --duration 0.35 -o FILE

The case is the uniaxial specimen of Type 1 (cem example uniaxial-type1) with
output.contact_network on, stopped during the compression. The picture is what ParaView shows
with the recipe: VTK's XDMF reader (ParaView's), a Glyph of discs scaled by radius on the
elements, and a Tube filter on the contacts coloured by normal_force (blue tension, red
compression), with the same VTK filters.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
FIGURE = ROOT / "docs" / "figures" / "paraview_contacts.png"


def _blocks(reader: Any) -> dict[str, Any]:
    import vtk

    out = reader.GetOutputDataObject(0)
    name = vtk.vtkCompositeDataSet.NAME()
    return {
        out.GetMetaData(int(b)).Get(name): out.GetBlock(int(b))
        for b in range(out.GetNumberOfBlocks())
    }


def _discs(elements: Any) -> Any:
    """Glyph filter: a disc of radius 1 per element, scaled by the ``radius`` array."""
    import vtk

    disc = vtk.vtkRegularPolygonSource()
    disc.SetNumberOfSides(40)
    disc.SetRadius(1.0)
    glyph = vtk.vtkGlyph3D()
    glyph.SetInputData(elements)
    glyph.SetSourceConnection(disc.GetOutputPort())
    glyph.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "radius")
    glyph.SetScaleModeToScaleByScalar()
    glyph.SetScaleFactor(1.0)
    glyph.SetColorModeToColorByScale()
    glyph.OrientOff()
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputConnection(glyph.GetOutputPort())
    mapper.ScalarVisibilityOff()
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().SetColor(0.78, 0.78, 0.76)
    edges = vtk.vtkActor()  # the outline of each disc, as ParaView's "Surface With Edges"
    outline = vtk.vtkFeatureEdges()
    outline.SetInputConnection(glyph.GetOutputPort())
    outline.BoundaryEdgesOn()
    outline.FeatureEdgesOff()
    outline.ManifoldEdgesOff()
    outline.NonManifoldEdgesOff()
    edge_mapper = vtk.vtkPolyDataMapper()
    edge_mapper.SetInputConnection(outline.GetOutputPort())
    edge_mapper.ScalarVisibilityOff()
    edges.SetMapper(edge_mapper)
    edges.GetProperty().SetColor(0.45, 0.45, 0.45)
    return actor, edges


def _tubes(contacts: Any, radius: float) -> tuple[Any, Any]:
    """Tube filter on the contact lines, coloured by ``normal_force`` (cell data) with a
    diverging map symmetric about 0; returns the actor and its lookup table."""
    import vtk

    surface = vtk.vtkGeometryFilter()  # the lines as polydata, which the Tube filter takes
    surface.SetInputData(contacts)
    tube = vtk.vtkTubeFilter()
    tube.SetInputConnection(surface.GetOutputPort())
    tube.SetRadius(radius)
    tube.SetNumberOfSides(12)
    force = contacts.GetCellData().GetArray("normal_force")
    lo, hi = force.GetRange() if force is not None else (-1.0, 1.0)
    bound = max(abs(lo), abs(hi), 1e-30)
    lut = vtk.vtkColorTransferFunction()  # ParaView's "Cool to Warm"
    lut.SetColorSpaceToDiverging()
    lut.AddRGBPoint(-bound, 0.230, 0.299, 0.754)
    lut.AddRGBPoint(bound, 0.706, 0.016, 0.150)
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputConnection(tube.GetOutputPort())
    mapper.SetScalarModeToUseCellFieldData()
    mapper.SelectColorArray("normal_force")
    mapper.SetLookupTable(lut)
    mapper.SetScalarRange(-bound, bound)
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    return actor, lut


def render(xmf: Path, png: Path, size: tuple[int, int] = (560, 800)) -> Path:
    """Draw the last time of the sidecar ``xmf`` (elements and contact network) to ``png``."""
    import vtk

    reader = vtk.vtkXdmfReader()
    reader.SetFileName(str(xmf))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    reader.UpdateTimeStep(times[-1])
    grids = _blocks(reader)
    renderer = vtk.vtkRenderer()
    renderer.SetBackground(1.0, 1.0, 1.0)
    renderer.SetViewport(0.0, 0.0, 0.78, 1.0)
    legend = vtk.vtkRenderer()  # the colour bar beside the picture, not on it
    legend.SetBackground(1.0, 1.0, 1.0)
    legend.SetViewport(0.78, 0.0, 1.0, 1.0)
    for actor in _discs(grids["elements"]):
        renderer.AddActor(actor)
    radius = grids["elements"].GetPointData().GetArray("radius").GetRange()[0]
    tubes, lut = _tubes(grids["contacts"], 0.25 * radius)
    renderer.AddActor(tubes)
    bar = vtk.vtkScalarBarActor()
    bar.SetLookupTable(lut)
    bar.SetNumberOfLabels(5)
    bar.SetLabelFormat("%.2g")
    bar.SetTitle("normal force\n[dyn/cm]")
    bar.UnconstrainedFontSizeOn()
    bar.SetBarRatio(0.3)
    bar.SetPosition(0.05, 0.2)
    bar.SetWidth(0.9)
    bar.SetHeight(0.6)
    for prop, font in ((bar.GetTitleTextProperty(), 15), (bar.GetLabelTextProperty(), 13)):
        prop.SetColor(0.1, 0.1, 0.1)
        prop.SetFontSize(font)
        prop.ShadowOff()
        prop.ItalicOff()
        prop.BoldOff()
    legend.AddViewProp(bar)
    renderer.GetActiveCamera().ParallelProjectionOn()
    renderer.ResetCamera()
    renderer.GetActiveCamera().Zoom(0.98)
    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(*size)
    window.AddRenderer(renderer)
    window.AddRenderer(legend)
    window.Render()
    shot = vtk.vtkWindowToImageFilter()
    shot.SetInput(window)
    shot.ReadFrontBufferOff()
    shot.Update()
    png.parent.mkdir(parents=True, exist_ok=True)
    writer = vtk.vtkPNGWriter()
    writer.SetFileName(str(png))
    writer.SetInputConnection(shot.GetOutputPort())
    writer.Write()
    window.Finalize()
    return png


def run_case(out: Path, count: int, duration: float) -> Path:
    """Run the Type 1 specimen of ``count`` discs for ``duration`` [s] with the contact
    network recorded; returns the sidecar's path."""
    from cem_core import load_case, run
    from cem_core.examples import uniaxial

    case = {**uniaxial(1, count=count), "duration": duration}
    case["output"] = {"every": 400, "contact_network": True}
    run(load_case(case), out)
    return out.with_suffix(".xmf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", type=Path, help="an .xmf to draw instead")
    ap.add_argument("--count", type=int, default=200, help="discs of the specimen")
    ap.add_argument("--duration", type=float, default=1.12, help="[s] of the run")
    ap.add_argument("-o", "--out", type=Path, default=FIGURE)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        xmf = args.source or run_case(Path(tmp) / "specimen.h5", args.count, args.duration)
        print(render(xmf, args.out))


if __name__ == "__main__":
    main()
