"""The process that draws a run's figures while the main process writes its other outputs.

Owns the entry point of that process (:func:`draw`): a module that imports nothing heavy at import
time, so that a ``spawn``-ed child (a fresh interpreter: safe while the native thread pool of the
MuJoCo C engine lives, unlike ``fork``) starts with NumPy and Matplotlib only, not Warp. The child
ignores SIGINT / SIGTERM (the parent decides what an interruption finishes), writes the figures
atomically (:func:`write_figures_atomic`) and reports a failed write by its exit code, never a traceback.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Exit code of the figures child for an ``OSError`` is this + its errno (the parent rebuilds it).
CHILD_OSERROR = 100


def write_figures_atomic(record: dict, out: Path, phases: dict) -> None:
    """The figures drawn into a hidden temp folder of ``out``, then each moved into ``out/figures``."""
    import shutil
    import tempfile

    from wamhand_warp.io.figures import write_figures

    tmp = Path(tempfile.mkdtemp(prefix=".figures-", suffix=".tmp", dir=out))
    try:
        write_figures(record, tmp, world=0, phases=phases)
        dest = out / "figures"
        dest.mkdir(exist_ok=True)
        for png in sorted((tmp / "figures").glob("*.png")):
            os.replace(png, dest / png.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def draw(record: dict, out: str, phases: dict) -> None:
    """Entry point of the figures process: world 0 of ``record`` under ``out/figures``."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        write_figures_atomic(record, Path(out), phases)
    except OSError as exc:  # no traceback from the child: the parent says it in one line
        os._exit(CHILD_OSERROR + (exc.errno or 0) if (exc.errno or 0) < 100 else 1)
    except BaseException:
        os._exit(1)


__all__ = ["CHILD_OSERROR", "draw", "write_figures_atomic"]
