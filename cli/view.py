"""``wamhand view``: open a run's rerun recording."""

from __future__ import annotations

from pathlib import Path

import typer
from wamhand_warp.cli.app import (
    _fail,
    _h,
    app,
)


#: The first bytes of every rerun .rrd file (the version digit follows).
RRD_MAGIC = b"RRF"


@app.command()
def view(folder: Path = typer.Argument(..., help=_h("A run folder (holds recording.rrd) or an .rrd file."))) -> None:
    """Open a run's rerun recording (or say how to, when there is no display)."""
    path = folder / "recording.rrd" if folder.is_dir() else folder
    if not path.is_file():
        _fail(f"folder: no recording at {str(path)!r} (run without --no-rerun)")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        _fail(f"folder: cannot read {str(path)!r} ({exc.strerror or exc})")
    if magic[:3] != RRD_MAGIC:  # "RRF0" / "RRF1" / "RRF2": a rerun recording of any version
        _fail(f"folder: {str(path)!r} is not a rerun recording (.rrd); expected a run folder or its recording.rrd")
    from wamhand_warp.io.readers import verify_rrd

    try:  # rerun's own checks before the viewer is told to open it (a truncated recording has no footer)
        verify_rrd(path, f"record it again: wamhand run --config {path.parent / 'config.toml'} --out NEW_FOLDER"
                         if (path.parent / "config.toml").is_file() else "record it again")  # fmt: skip
    except ValueError as exc:
        _fail(str(exc))
    from wamhand_warp.io.recording import open_viewer

    typer.echo(open_viewer(path))


# -------------------------------------------------------------------------------------------- sweep
