"""The Python API: the functions a script calls, and the ones the CLI is a shell over.

- :func:`make_config`: a task's validated config from overrides (dotted keys, as ``--set``);
- :func:`simulate`: run it in memory; a :class:`SimResult` with ``.timeseries`` (an xarray Dataset
  with the names, dims and units of ``timeseries.h5``), ``.summary`` (the ``summary.json`` dict) and
  ``.record`` (plain NumPy arrays);
- :func:`run`: run it into a folder, as ``wamhand run`` writes it (config, manifest, summary, time
  series, figures, recording), readable by ``wamhand show`` and :func:`wamhand_warp.open_run`;
- :func:`sweep`: run a sweep spec into a folder, as ``wamhand sweep``; the table comes back
  (:func:`wamhand_warp.load_sweep` reads it again).

Warp's module-load lines are off unless ``verbose=True``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


#: Lines Warp's native library writes at start-up that say nothing on a machine without a GPU.
_NOISE = ("Warp CUDA warning: Could not find or load the NVIDIA CUDA driver",)


def quiet_warp(verbose: bool = False) -> None:
    """Load Warp without its per-module lines, and (unless ``verbose``) without the CUDA-driver warning
    its native library prints on a CPU-only machine: Warp is initialized with stderr captured, and
    every other line it wrote is passed on."""
    import sys
    import tempfile
    import warnings

    import warp as wp

    wp.config.quiet = not verbose
    wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING  # no per-module load lines
    if verbose:
        wp.init()
        return
    warnings.filterwarnings("ignore", message=".*CUDA driver.*")
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode("utf-8", "replace")
    kept = [line for line in text.splitlines() if line.strip() and not line.startswith(_NOISE)]
    if kept:
        sys.stderr.write("\n".join(kept) + "\n")


def make_config(task: str = "case_study", overrides: Mapping[str, Any] | Sequence[str] | None = None, *,
                config_file: str | os.PathLike | None = None):  # fmt: skip
    """The validated config of ``task`` (``wamhand tasks`` lists them): its defaults, then
    ``config_file`` (a ``config.toml``, older schema versions migrated), then ``overrides``, a mapping
    ``{"scene.object_mass": 0.5, "controller.h_comp_mode": "full"}`` or ``["key=value", ...]`` strings
    as ``--set`` takes them. A bad key or value raises ``ValueError`` naming it (and what is allowed)."""
    from wamhand_warp import config as cfgmod
    from wamhand_warp.tasks.registry import use_task

    cls = use_task(task).config()
    cfg = cfgmod.load_toml(cls, config_file) if config_file is not None else cls()
    if overrides is None:
        return cfg
    if isinstance(overrides, Mapping):  # all at once, as --set: keys that must agree in any order
        return cfgmod.set_values(cfg, [(str(k), v) for k, v in overrides.items()])
    return cfgmod.apply_overrides(cfg, [str(o) for o in overrides])


@dataclass
class SimResult:
    """What :func:`simulate` returns: the run's ``summary`` (the ``summary.json`` dict: per world under
    ``worlds``), its ``record`` (name -> NumPy array, ``(time, world, ...)``), its ``phases`` (named times
    [s]) and :attr:`timeseries`."""

    summary: dict[str, Any]
    record: dict[str, Any] = field(repr=False)
    phases: dict[str, float]
    layout: dict = field(repr=False, default_factory=dict)
    _dataset: Any = field(default=None, repr=False)

    @property
    def timeseries(self):
        """The record as an :class:`xarray.Dataset`: the variables, dims (``time``, ``world``, ...),
        label coordinates and ``units`` attributes of ``timeseries.h5`` (made by the same writer)."""
        if self._dataset is None:
            import tempfile

            import xarray as xr

            from wamhand_warp.io.timeseries import write_record

            with tempfile.TemporaryDirectory(prefix="wamhand-sim-") as tmp:
                path = Path(tmp) / "timeseries.h5"
                write_record(path, self.record, layout=self.layout)
                self._dataset = xr.load_dataset(path, engine="h5netcdf", decode_timedelta=False)
        return self._dataset

    @property
    def worlds(self) -> list[dict[str, Any]]:
        """The per-world summaries."""
        return list(self.summary.get("worlds", []))


def _task_of(cfg):
    from wamhand_warp.tasks.registry import task_of_config, use_task

    return use_task(task_of_config(cfg).name)


def _with_world_count(cfg, world_params: Mapping[str, Any] | None):
    """``cfg`` with ``sim.world_count`` = the length of the per-world values (all the same length)."""
    import dataclasses

    import numpy as np

    if not world_params:
        return cfg
    counts = {name: int(np.shape(np.asarray(v))[0]) for name, v in world_params.items()}
    if len(set(counts.values())) != 1:
        raise ValueError(f"world_params: expected one length for every parameter (one value per world), got {counts}")
    n = next(iter(counts.values()))
    if cfg.sim.world_count not in (1, n):
        raise ValueError(f"world_params: {n} values per parameter, but sim.world_count = {cfg.sim.world_count}")
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, world_count=n))


def _world_name(task, name: str) -> str:
    """A per-world name from a config key the task varies per world (``scene.object_mass`` ->
    ``object_mass``); other names as given (the task's own: ``object_mass``, ``sensors.<field>``)."""
    if name.startswith(("scene.", "scenario.")):
        try:
            target = task.world_param(name)
        except ValueError as exc:
            raise ValueError(f"world_params: {exc}") from None
        if target is None:
            raise ValueError(f"world_params: {name} is applied through the task's profiles; give it in the config")
        return target
    return name


def simulate(cfg, world_params: Mapping[str, Any] | None = None, *, progress=None, verbose: bool = False) -> SimResult:
    """Run ``cfg`` (from :func:`make_config`) in memory, every world kept.

    ``world_params``: per-world values, ``{"object_mass": [...], "friction": [...]}`` (the task's
    per-world parameter names: for the case study the engine's ``object_mass``, ``friction``,
    ``link_friction``, ``table_friction``, ``table_height``, ``sensors.<field>``,
    ``controller.<block>.<param>``, ``person.stiffness`` / ``damping`` / ``excursion``, or the config
    key that sets one: ``scene.object_mass``, ``scenario.person.stiffness``), one value per world; the
    world count is their length. Returns a :class:`SimResult`."""
    task = _task_of(cfg)
    cfg = _with_world_count(cfg, world_params)
    params = {_world_name(task, k): v for k, v in (world_params or {}).items()}
    task.preflight(cfg)
    quiet_warp(verbose)
    built = task.build(cfg, world_params=params or None)
    try:
        out = built.run(progress=progress, keep="all")
    finally:
        engine = getattr(built, "engine", None)
        if engine is not None and hasattr(engine, "close"):
            engine.close()
    return SimResult(summary=out["summary"], record=out["record"], phases=out["phases"], layout=task.layout())


def stream_run(built, cfg, task, out: Path, *, also=None, run=None) -> dict:
    """Run a built batch with its time series streamed to ``out/timeseries.h5`` as they are made (the
    task's layout; a crash keeps what was flushed); returns the run's ``{"record", "summary", "phases"}``.
    ``also(block)``: every block goes there too (the output workers); ``run(sink=)``: how the batch is
    run (default ``built.run``; ``wamhand run`` adds its progress and stop flag)."""
    from wamhand_warp.config import config_hash
    from wamhand_warp.io.timeseries import TimeseriesWriter

    attrs = {"cfg_hash": config_hash(cfg), "record_rate_hz": cfg.record_rate_hz}
    with TimeseriesWriter(Path(out) / "timeseries.h5", layout=task.layout(), attrs=attrs) as ts:
        sink = ts.append_block
        if also is not None:
            def sink(block, to_disk=ts.append_block):
                to_disk(block)
                also(block)

        result = (built.run if run is None else run)(sink=sink)
        if "body_names" in result["record"]:
            ts.add_static("body_names", result["record"]["body_names"], dims=("body",))
    return result


def run(cfg, out: str | os.PathLike, *, rerun: bool = True, verbose: bool = False) -> Path:
    """Run ``cfg`` into the folder ``out`` (created; it must be empty or new) as ``wamhand run`` does:
    ``config.toml`` and a manifest saying ``running`` before the build, the time series streamed to
    ``timeseries.h5`` as they are made, then ``summary.json``, the figures, the recording
    (``rerun``) and the final manifest. Returns the folder."""
    from wamhand_warp.io import limits
    from wamhand_warp.io.run_folder import RunFolder
    from wamhand_warp.model.scene import scene_mjcf

    task = _task_of(cfg)
    limits.check_run(cfg, record=task.record_bytes)
    task.preflight(cfg)
    folder_path = limits.check_out_dir(out)
    quiet_warp(verbose)
    from wamhand_warp.engines import mujoco_log

    folder = RunFolder(folder_path)
    folder.start(cfg, extra={"kind": "run", "task": task.name, "solver": cfg.sim.resolved_solver(),
                             "world_count": cfg.sim.world_count})  # fmt: skip
    mujoco_log.keep_in(folder_path)  # MuJoCo's warnings into the run folder, as wamhand run keeps them
    try:
        try:
            built = task.build(cfg)
        except BaseException:
            folder.discard()
            raise
        result = stream_run(built, cfg, task, folder_path)
        scene_cfg = getattr(built, "scene_cfg", None)
        task.write_outputs(folder_path, cfg, result, rerun=rerun, mjcf_text=scene_mjcf(scene_cfg) if scene_cfg else None,
                           timeseries_written=True, manifest=False)  # fmt: skip
        s = result["summary"]
        folder.finish("interrupted" if s.get("interrupted") else "completed", wall_time_s=float(s["wall_time_s"]),
                      extra={"diverged_count": int((s.get("aggregate") or {}).get("diverged_count") or 0),
                             "mujoco_log_lines": len(mujoco_log.read(folder_path))})  # fmt: skip
    finally:
        mujoco_log.restore()
    return folder_path


def sweep_runner(desc, spec, base, chunk_size: int, out_dir):
    """``(module, run_chunk, extra_meta)`` of a sweep of ``spec`` on ``base`` in ``out_dir``: the task's
    sweep module, its chunk runner (MuJoCo's log of every process that runs a chunk into the sweep
    folder) and what ``sweep.json`` keeps besides the spec (the task's name included), as ``wamhand
    sweep`` and :func:`sweep` both run it."""
    import importlib

    from wamhand_warp.engines.mujoco_log import LOG_NAME

    mod = importlib.import_module(desc.sweep)
    run_chunk = desc.chunks(base, chunk_size, spec.names, mujoco_log=os.path.join(os.path.abspath(out_dir), LOG_NAME))
    extra = {**mod.sweep_extra_meta(base, chunk_size, base.run_duration, spec.names), "task": desc.name}
    return mod, run_chunk, extra


def sweep(spec, out: str | os.PathLike, *, task: str = "case_study", chunk_size: int = 64, jobs: int = 1,
          resume: bool = False, verbose: bool = False):  # fmt: skip
    """Run a sweep into the folder ``out`` as ``wamhand sweep`` does (``sweep.toml``, ``sweep.json``,
    ``chunks/``, ``results.parquet``, ``manifest.json``) and return its table (pandas if installed).

    ``spec``: a :class:`~wamhand_warp.sweep.spec.SweepSpec`, a mapping as in a spec file
    (``{"params": {"scene.friction": [0.6, 0.9]}, "overrides": [...]}``) or the path of a spec TOML.
    ``jobs`` > 1 runs the chunks on a local process pool."""
    import time

    from wamhand_warp import sweep as sw
    from wamhand_warp.io import limits
    from wamhand_warp.sweep.executors import make_executor
    from wamhand_warp.tasks.registry import use_task

    desc = use_task(task)
    if isinstance(spec, (str, os.PathLike)):
        spec = sw.SweepSpec.from_toml(limits.check_text_file(spec, "spec"))
    elif isinstance(spec, Mapping):
        spec = sw.SweepSpec.from_dict(spec)
    base = make_config(desc.name, list(spec.overrides))
    desc.preflight(base)
    out_dir = limits.check_out_dir(out, must_be_empty=not resume)
    quiet_warp(verbose)
    mod, run_chunk, extra = sweep_runner(desc, spec, base, chunk_size, out_dir)
    executor = make_executor(jobs, None)
    t0 = time.perf_counter()
    try:
        sw.run_sweep(spec, out_dir, run_chunk, chunk_size, resume=resume, executor=executor, extra_meta=extra)
    finally:
        from wamhand_warp.engines import mujoco_log

        mujoco_log.restore()  # a serial sweep's chunks routed this process's MuJoCo log into the folder
        if hasattr(executor, "shutdown"):
            executor.shutdown()
    mod.write_sweep_manifest(out_dir, spec, base, wall_time_s=time.perf_counter() - t0, executor=executor.name)
    return sw.load_sweep(out_dir)


__all__ = ["SimResult", "make_config", "run", "simulate", "sweep"]
