"""The breakaway task's run folder: config.toml, summary.json, timeseries.h5, the figure, manifest.json."""

from __future__ import annotations

import json
from pathlib import Path

from wamhand_warp.io.run_folder import json_safe
from wamhand_warp.tasks.breakaway.series import SERIES

FIGURES = "wamhand_warp.tasks.breakaway.figures"


def write_outputs(out: Path, cfg, result: dict, *, rerun: bool = True, mjcf_text: str | None = None,
                  timeseries_written: bool = False, manifest: bool = True, stop=None, pool=None,
                  spawn: bool | None = None) -> list[Path]:  # fmt: skip
    """The run folder's files (each atomically); the figure is drawn in this process (one small
    figure: no worker needed), the time series written unless ``timeseries_written``."""
    from wamhand_warp.config import config_hash, dumps_config_file, write_text_atomic
    from wamhand_warp.io.figure_worker import replace_into, write_figures_atomic
    from wamhand_warp.io.manifest import write_manifest
    from wamhand_warp.io.output_pool import world0
    from wamhand_warp.tasks.breakaway.figures import FIGURE_KEYS

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.toml", dumps_config_file(cfg))
    summary = json_safe(result["summary"])
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False))
    record = result["record"]
    if not timeseries_written:
        from wamhand_warp.io.timeseries import write_record

        attrs = {"cfg_hash": config_hash(cfg), "record_rate_hz": cfg.record_rate_hz}
        layout = {"time": (("time",), "s"), **{k: (s.dims, s.unit) for k, s in SERIES.items()}}
        replace_into(out / "timeseries.h5", lambda tmp: write_record(tmp, record, attrs=attrs, layout=layout))
    paths = write_figures_atomic(world0(record, FIGURE_KEYS), out, result["phases"], FIGURES)
    if manifest:
        write_manifest(out, cfg_hash=config_hash(cfg), seed=cfg.sim.seed, device=cfg.sim.device,
                       wall_time_s=summary["wall_time_s"], status="interrupted" if summary.get("interrupted") else "completed",
                       extra={"solver": summary["solver"], "world_count": summary["world_count"]})  # fmt: skip
    return paths
