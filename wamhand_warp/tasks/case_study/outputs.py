"""A run folder's files: config, summary, manifest, time series, figures, recording."""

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
                  timeseries_written: bool = False) -> list[Path]:  # fmt: skip
    """config.toml, manifest.json, summary.json, timeseries.h5 (unless ``timeseries_written``: streamed
    during the run), figures/*.png, recording.rrd."""
    from wamhand_warp.config import config_hash, dump_toml
    from wamhand_warp.io.manifest import write_manifest

    out.mkdir(parents=True, exist_ok=True)
    dump_toml(cfg, out / "config.toml")
    summary = _json_safe(result["summary"])
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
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
        from wamhand_warp.io.figures import write_figures

        write_figures(fig_record, out, world=0, phases=result["phases"])
    if not timeseries_written:
        from wamhand_warp.io.timeseries import write_record

        write_record(out / "timeseries.h5", record, attrs={"cfg_hash": config_hash(cfg), "record_rate_hz": cfg.record_rate_hz})
    paths = []
    if rerun and "body_q" in record:
        from wamhand_warp.io.recording import write_recording

        paths.append(write_recording(record, out / "recording.rrd", mjcf_text, world=0, phases=result["phases"]))
    if child is not None:
        child.join()
        if child.exitcode != 0:
            raise RuntimeError(f"figures: drawing failed (exit code {child.exitcode})")
    paths = sorted((out / "figures").glob("*.png")) + paths
    write_manifest(out, cfg_hash=config_hash(cfg), seed=cfg.sim.seed, device=cfg.sim.device, wall_time_s=summary["wall_time_s"],
                   extra={"solver": summary["solver"], "world_count": summary["world_count"]})  # fmt: skip
    return paths
