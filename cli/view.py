"""``wamhand view``: open a run's rerun recording."""

from __future__ import annotations

from pathlib import Path

import typer
from wamhand_warp.cli.app import (
    _fail,
    _h,
    app,
)


@app.command()
def view(folder: Path = typer.Argument(..., help=_h("A run folder (holds recording.rrd) or an .rrd file."))) -> None:
    """Open a run's rerun recording (or say how to, when there is no display)."""
    path = folder / "recording.rrd" if folder.is_dir() else folder
    if not path.is_file():
        _fail(f"folder: no recording at {str(path)!r} (run without --no-rerun)")
    from wamhand_warp.io.recording import open_viewer

    typer.echo(open_viewer(path))


# -------------------------------------------------------------------------------------------- sweep
