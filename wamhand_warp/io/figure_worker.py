"""The process that draws a run's figures while the main process writes its other outputs.

Owns the entry point of that process (:func:`draw`): a module that imports nothing heavy at import
time, so that a ``spawn``-ed child (a fresh interpreter: safe while the native thread pool of the
MuJoCo C engine lives, unlike ``fork``) starts with NumPy and Matplotlib only, not Warp.
"""

from __future__ import annotations


def draw(record: dict, out: str, phases: dict) -> None:
    """Write the case-study figures of world 0 of ``record`` under ``out/figures``."""
    from pathlib import Path

    from wamhand_warp.io.figures import write_figures

    write_figures(record, Path(out), world=0, phases=phases)


__all__ = ["draw"]
