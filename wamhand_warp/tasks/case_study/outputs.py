"""A run folder's files: config, summary, manifest, time series, figures, recording.

Every file is written atomically (a temp file beside it, then ``os.replace``), so a reader, or a run
killed while writing, never leaves a half file: a file is there whole or not at all. The figures and
the recording are made by spawned output workers (:mod:`wamhand_warp.io.output_pool`, started before
the simulation by ``wamhand run``) that ignore SIGINT / SIGTERM (the parent decides what a signal
means)."""

from __future__ import annotations

import json
from pathlib import Path


from wamhand_warp.io.output_pool import use_output_workers, world0
from wamhand_warp.io.run_folder import json_safe
from wamhand_warp.tasks.case_study.series import RECORDING_KEYS
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

#: The case study's figures module (drawn by the output workers by name).
FIGURES = "wamhand_warp.tasks.case_study.figures"


def write_outputs(out: Path, cfg: ExperimentCfg, result: dict, *, rerun: bool = True, mjcf_text: str | None = None,
                  timeseries_written: bool = False, manifest: bool = True, stop=None, pool=None,
                  spawn: bool | None = None) -> list[Path]:  # fmt: skip
    """config.toml, summary.json, timeseries.h5 (unless ``timeseries_written``: streamed during the
    run), figures/*.png, recording.rrd, and (``manifest``) manifest.json saying ``completed``.

    The figures and the recording are made by the spawned workers of ``pool`` (an
    :class:`~wamhand_warp.io.output_pool.OutputPool` started before the run, warmed up while it
    simulated; the caller closes it) or, without one, of a pool started and closed here, while this
    process writes the time series; by this process itself where ``spawn`` is False (default:
    :func:`use_output_workers`).
    ``stop()`` (optional): when it is True before the recording is started (a signal came while the
    other files were written), the recording is skipped; files already begun are always finished."""
    from wamhand_warp.config import config_hash, dumps_config_file, write_text_atomic
    from wamhand_warp.io.figure_worker import replace_into, write_figures_atomic, write_recording_atomic
    from wamhand_warp.io.manifest import write_manifest
    from wamhand_warp.tasks.case_study.figures import FIGURE_KEYS
    from wamhand_warp.tasks.case_study.series import SERIES

    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.toml", dumps_config_file(cfg))
    summary = json_safe(result["summary"])
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False))
    record, phases = result["record"], result["phases"]
    want_rrd = rerun and "body_q" in record
    # what the workers are sent: world 0 of the keys they read, at the full rate (the figures decimate
    # each curve to its min/max envelope, io.figures.envelope)
    fig_record = world0(record, FIGURE_KEYS)

    def timeseries() -> None:
        if not timeseries_written:
            from wamhand_warp.io.timeseries import write_record

            attrs = {"cfg_hash": config_hash(cfg), "record_rate_hz": cfg.record_rate_hz}
            layout = {"time": (("time",), "s"), **{k: (s.dims, s.unit) for k, s in SERIES.items()}}
            replace_into(out / "timeseries.h5", lambda tmp: write_record(tmp, record, attrs=attrs, layout=layout))

    own = None
    if pool is None and (use_output_workers() if spawn is None else spawn):
        from wamhand_warp.io.output_pool import OutputPool

        own = pool = OutputPool(figures=FIGURES, rerun=want_rrd, mjcf_text=mjcf_text, ahead=False).start()
    try:
        if pool is not None:
            job = {"record": world0(record, RECORDING_KEYS), "mjcf_text": mjcf_text} if want_rrd else None
            written = pool.write(out, phases, fig_record, recording=job, stop=stop, meanwhile=timeseries)
            rrd = [Path(p) for p in written if Path(p).name == "recording.rrd"]
        else:
            write_figures_atomic(fig_record, out, phases, FIGURES)
            timeseries()
            rrd = []
            if want_rrd and not (stop is not None and stop()):
                rrd.append(write_recording_atomic(record, out, mjcf_text, phases, FIGURES))
    finally:
        if own is not None:
            own.close()
    paths = sorted((out / "figures").glob("*.png")) + rrd
    if manifest:
        write_manifest(out, cfg_hash=config_hash(cfg), seed=cfg.sim.seed, device=cfg.sim.device,
                       wall_time_s=summary["wall_time_s"], status="interrupted" if summary.get("interrupted") else "completed",
                       extra={"solver": summary["solver"], "world_count": summary["world_count"]})  # fmt: skip
    return paths
