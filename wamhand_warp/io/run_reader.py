"""A run folder read back from Python: :func:`open_run` (summary, config, manifest, time series).

Owns reading a ``wamhand run`` (or ``sweep replay``) folder; the sweep table is
:func:`wamhand_warp.load_sweep`. Imports nothing heavy: h5py and xarray load on use. It names no task:
the caller passes the function that reads ``config.toml`` into the task's config class.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable


@dataclass(frozen=True)
class Run:
    """One run folder. ``summary`` and ``manifest`` are the parsed JSON files; ``config`` is the
    resolved config of the run's task (``load_config(config.toml)``);
    ``timeseries`` opens ``timeseries.h5`` as an :class:`xarray.Dataset` (named dimensions, a
    ``time`` coordinate, label coordinates, ``units``); :meth:`arrays` gives it as plain NumPy arrays
    without xarray."""

    path: Path
    summary: dict[str, Any] = field(repr=False)
    manifest: dict[str, Any] = field(repr=False)
    load_config: Callable[[Path], Any] | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        """One line: the folder, the verdict, the run's size and the manifest's status (the summary
        itself is ``.summary``)."""
        s = self.summary
        status = self.manifest.get("status", "no manifest")
        return (f"<Run {self.path}: {s.get('verdict', '?')}; {s.get('world_count', '?')} world(s), "
                f"{s.get('duration_s', float('nan')):g} s simulated, {s.get('solver', '?')}; {status}>")

    @property
    def config(self):
        if self.load_config is None:
            raise ValueError(f"open_run({str(self.path)!r}): no config reader given (wamhand_warp.open_run passes one)")
        return self.load_config(self.path / "config.toml")

    @property
    def timeseries_path(self) -> Path:
        return self.path / "timeseries.h5"

    @property
    def timeseries(self):
        try:
            from wamhand_warp.io.timeseries import open_dataset

            return open_dataset(self.timeseries_path)
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(f"open_run(...).timeseries needs xarray and h5netcdf (pip install xarray h5netcdf): {exc}; "
                              "Run.arrays() reads the same data without them") from exc  # fmt: skip

    def arrays(self) -> dict:
        """The time series as ``{name: ndarray}`` (h5py only)."""
        from wamhand_warp.io.timeseries import read

        return read(self.timeseries_path)


def open_run(path: str | os.PathLike, load_config: Callable[[Path], Any] | None = None) -> Run:
    """The summary, config and time series of a run folder (``runs/<timestamp>``, ``--out DIR``);
    ``load_config(path of config.toml)`` gives :attr:`Run.config`.

    Raises ``ValueError`` naming the folder when it is not a run folder (a sweep folder: use
    :func:`wamhand_warp.load_sweep`)."""
    folder = Path(path)
    if not folder.is_dir():
        raise ValueError(f"open_run: {str(folder)!r} is not a folder")
    if (folder / "sweep.json").is_file():
        raise ValueError(f"open_run: {str(folder)!r} is a sweep folder; use wamhand_warp.load_sweep({str(folder)!r})")
    missing = [n for n in ("summary.json", "config.toml") if not (folder / n).is_file()]
    if missing:
        raise ValueError(f"open_run: {str(folder)!r} is not a run folder (no {', '.join(missing)})")
    from wamhand_warp.io.readers import read_json_object

    fix = f"run it again: wamhand run --config {folder / 'config.toml'} --out NEW_FOLDER"
    summary = read_json_object(folder / "summary.json", fix, {"worlds": list})
    mpath = folder / "manifest.json"
    manifest = read_json_object(mpath, fix, {"status": str}) if mpath.is_file() else {}
    return Run(path=folder, summary=summary, manifest=manifest, load_config=load_config)


__all__ = ["Run", "open_run"]
