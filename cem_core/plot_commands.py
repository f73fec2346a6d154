"""``cem plot``: result files drawn with matplotlib (:mod:`cem_core.plot`, imported only when
the command runs). Bad arguments are one line and exit 2, as in :mod:`cem_core.commands`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cem_core.console import err
from cem_core.errors import EXIT_INVALID, ResultFileError

__all__ = ["register"]


def _bad_plot(field: str, message: str) -> typer.Exit:
    """Print a one-line error about the plot's arguments; return the exit to raise."""
    err(f"invalid arguments: {field}: {message}")
    return typer.Exit(EXIT_INVALID)


def _check_output(out: Path, suffixes: list[str], option: str, force: bool) -> None:
    """The output's format, its folder and whether it may be written (exit 2 if not)."""
    if out.suffix.lower() not in suffixes:
        raise _bad_plot(
            option,
            f"unknown format {out.suffix or '(no suffix)'!r} of {out} (known: "
            f"{', '.join(suffixes)})",
        )
    if not out.parent.is_dir():
        raise _bad_plot(option, f"folder {out.parent} does not exist")
    if out.exists() and not force:
        raise _bad_plot(option, f"{out} exists (--force overwrites it)")


def plot_command(
    files: Annotated[
        list[Path],
        typer.Argument(
            exists=True,
            dir_okay=False,
            metavar="OUT.h5...",
            help="result files (several for --ph and --stress-strain)",
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option("-o", "--out", dir_okay=False, help="image to write (.png, .pdf, .svg...)"),
    ] = None,
    ph: Annotated[bool, typer.Option("--ph", help="P-H curves, one per file")] = False,
    stress_strain: Annotated[
        bool,
        typer.Option(
            "--stress-strain",
            help="sigma = P / w against eps = dH / H0, one per file, with UCS and E50 "
            "(docs/RESULTS.md)",
        ),
    ] = False,
    snapshot: Annotated[
        float | None,
        typer.Option(
            "--snapshot", metavar="T", help="discs at the frame nearest T [s], coloured by speed"
        ),
    ] = None,
    trajectories: Annotated[
        bool,
        typer.Option(
            "--trajectories", help="element-centre paths coloured by displacement (Fig. 10)"
        ),
    ] = False,
    cracks: Annotated[
        bool,
        typer.Option(
            "--cracks", help="broken contacts by mode (tension, slip) and the bonds intact"
        ),
    ] = False,
    forces: Annotated[
        bool, typer.Option("--forces", help="force chains: line width by normal force")
    ] = False,
    series: Annotated[
        str | None,
        typer.Option(
            "--series", metavar="WHAT", help="energy, wall-force or velocity against time"
        ),
    ] = None,
    movie: Annotated[
        Path | None,
        typer.Option(
            "--movie",
            dir_okay=False,
            metavar="OUT.gif|OUT.mp4",
            help="the frames as a movie (.gif with Pillow, .mp4 with ffmpeg if installed)",
        ),
    ] = None,
    at: Annotated[
        float | None,
        typer.Option(
            "--at", metavar="T", help="--cracks, --forces: the frame nearest T [s] (default: last)"
        ),
    ] = None,
    since: Annotated[float, typer.Option(help="--trajectories: start at this time [s]")] = 0.0,
    force: Annotated[
        bool, typer.Option("--force", "-f", help="overwrite an output that exists")
    ] = False,
) -> None:
    """Plot result files with matplotlib: P-H or stress-strain curves, a snapshot,
    trajectories, cracks, force chains, quantities against time, or a movie."""
    modes = {
        "--ph": ph,
        "--stress-strain": stress_strain,
        "--snapshot": snapshot is not None,
        "--trajectories": trajectories,
        "--cracks": cracks,
        "--forces": forces,
        "--series": series is not None,
        "--movie": movie is not None,
    }
    chosen = [name for name, on in modes.items() if on]
    if len(chosen) != 1:
        raise _bad_plot("plot", f"give exactly one of {', '.join(modes)} (got {len(chosen)})")
    mode = chosen[0]
    if mode not in ("--ph", "--stress-strain") and len(files) != 1:
        raise _bad_plot("files", f"{mode} takes one file, not {len(files)}")
    if at is not None and mode not in ("--cracks", "--forces"):
        raise _bad_plot("--at", "applies to --cracks and --forces (--snapshot takes its T)")
    from cem_core import plot

    if series is not None and series not in plot.SERIES:
        raise _bad_plot("--series", f"unknown {series!r}; expected {', '.join(plot.SERIES)}")
    if movie is not None:
        if out is not None:
            raise _bad_plot("--out", "--movie names its own output")
        _check_output(movie, list(plot.MOVIE_SUFFIXES), "--movie", force)
    elif out is None:
        raise _bad_plot("--out", f"{mode} needs -o/--out, the image to write")
    else:
        _check_output(out, plot.image_suffixes(), "--out", force)
    try:
        if movie is not None:
            encoder = plot.movie(files[0], movie)
            typer.echo(f"wrote {movie} (encoder: {encoder})")
            return
        assert out is not None
        if ph:
            plot.ph_curves(files, out)
        elif stress_strain:
            plot.stress_strain_curves(files, out)
        elif snapshot is not None:
            plot.snapshot(files[0], snapshot, out)
        elif trajectories:
            plot.trajectories(files[0], out, since=since)
        elif cracks:
            plot.cracks(files[0], at, out)
        elif forces:
            plot.forces(files[0], at, out)
        else:
            assert series is not None
            plot.series(files[0], series, out)
    except (plot.PlotInputError, ResultFileError) as exc:
        err(f"cannot plot: {exc}")
        raise typer.Exit(EXIT_INVALID) from None
    typer.echo(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add ``cem plot`` to ``app`` (a second call does nothing)."""
    if not any(c.name == "plot" for c in app.registered_commands):
        app.command("plot")(plot_command)
