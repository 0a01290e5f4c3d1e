"""A run folder's files: config, summary, manifest, time series, figures, recording.

Every file is written atomically (a temp file beside it, then ``os.replace``; the figures are drawn
into a hidden temp folder and moved into ``figures/`` one by one), so a reader, or a run killed while
writing, never leaves a half file: a file is there whole or not at all. The figures are drawn by a
spawned child (:mod:`wamhand_warp.io.figure_worker`) that ignores SIGINT / SIGTERM (the parent
decides what a signal means)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

FIGURE_POINTS = 4000


def _thin(record: dict, max_points: int) -> dict:
    """The record with every time series (first axis = time) taken every k-th sample, k the smallest
    stride that leaves <= ``max_points`` samples."""
    t = np.asarray(record.get("time", np.zeros(0)))
    n = t.shape[0]
    k = max(1, -(-n // max_points))
    if k == 1:
        return record
    return {key: (v[::k] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n else v) for key, v in record.items()}


def _recording_via_temp(dest: Path, write) -> None:
    """Rerun streams its file from a writer thread that reports a full disk only as log lines and a
    RuntimeError: write it in the system's temp folder, then copy it to ``dest`` (a plain copy, whose
    ``OSError`` names the fault)."""
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wamhand-rrd-") as tmp:
        path = Path(tmp) / dest.name
        write(path)
        try:
            shutil.copyfile(path, dest)
        except OSError as exc:  # name the run folder's file, not the temp one
            raise OSError(exc.errno, exc.strerror, str(dest.with_name(dest.name.replace(".tmp", "")[1:]))) from None


def _replace_into(path: Path, write) -> Path:
    """``write(tmp)`` a hidden temp file beside ``path`` (same suffix), then ``os.replace`` it there."""
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _json_safe(x):
    """A copy with non-finite floats (a diverged world's NaN slip) as None: summary.json is strict JSON."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_outputs(out: Path, cfg: ExperimentCfg, result: dict, *, rerun: bool = True, mjcf_text: str | None = None,
                  timeseries_written: bool = False, manifest: bool = True, stop=None) -> list[Path]:  # fmt: skip
    """config.toml, summary.json, timeseries.h5 (unless ``timeseries_written``: streamed during the
    run), figures/*.png, recording.rrd, and (``manifest``) manifest.json saying ``completed``.

    ``stop()`` (optional): when it is True before the recording is started (a signal came while the
    other files were written), the recording is skipped; files already begun are always finished."""
    from wamhand_warp.config import config_hash, dumps_toml
    from wamhand_warp.io.figure_worker import CHILD_OSERROR, write_figures_atomic
    from wamhand_warp.io.manifest import write_manifest
    from wamhand_warp.config import write_text_atomic

    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.toml", dumps_toml(cfg))
    summary = _json_safe(result["summary"])
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False))
    record = result["record"]
    # The figures (matplotlib, the slowest output) are drawn in a spawned process (a fresh interpreter:
    # fork is unsafe while the native engine's thread pool lives) from a copy of the record thinned to
    # <= FIGURE_POINTS samples (more than a figure's pixels), while this process writes the time series
    # and the recording. WAMHAND_FIGURES_INLINE=1 draws them in this process.
    fig_record = _thin(record, FIGURE_POINTS)
    child = None
    import multiprocessing

    # a daemonic process (a pool worker) may not start one: it draws them itself
    if os.environ.get("WAMHAND_FIGURES_INLINE", "0") != "1" and not multiprocessing.current_process().daemon:
        from wamhand_warp.io.figure_worker import draw

        child = multiprocessing.get_context("spawn").Process(
            target=draw, args=(fig_record, str(out), result["phases"]), daemon=True, name="wamhand-figures")
        child.start()
    else:
        write_figures_atomic(fig_record, out, result["phases"])
    try:
        if not timeseries_written:
            from wamhand_warp.io.timeseries import write_record

            attrs = {"cfg_hash": config_hash(cfg), "record_rate_hz": cfg.record_rate_hz}
            _replace_into(out / "timeseries.h5", lambda tmp: write_record(tmp, record, attrs=attrs))
        paths = []
        if rerun and "body_q" in record and not (stop is not None and stop()):
            from wamhand_warp.io.recording import write_recording

            paths.append(_replace_into(out / "recording.rrd", lambda tmp: _recording_via_temp(
                tmp, lambda path: write_recording(record, path, mjcf_text, world=0, phases=result["phases"]))))  # fmt: skip
    finally:
        if child is not None:
            child.join()
    if child is not None and child.exitcode != 0:
        code = child.exitcode
        if code is not None and code > CHILD_OSERROR:
            en = code - CHILD_OSERROR
            raise OSError(en, os.strerror(en), str(out / "figures"))
        raise RuntimeError(f"figures: drawing failed (exit code {code})")
    paths = sorted((out / "figures").glob("*.png")) + paths
    if manifest:
        write_manifest(out, cfg_hash=config_hash(cfg), seed=cfg.sim.seed, device=cfg.sim.device,
                       wall_time_s=summary["wall_time_s"], status="interrupted" if summary.get("interrupted") else "completed",
                       extra={"solver": summary["solver"], "world_count": summary["world_count"]})  # fmt: skip
    return paths
