"""The task descriptor: what one task declares, in one place, and what the layers below derive from it.

A task is one folder under ``wamhand_warp/tasks/<name>/`` with a module ``task.py`` that defines
``TASK = Task(...)``, and one line in :data:`wamhand_warp.tasks.registry.TASKS`. Nothing outside the
folder names the task: ``io/``, ``sweep/`` and ``runtime/`` are given what they need (the series'
dims and units, the figures' module, the per-world rule, the sweep's parameters) by the caller that
holds the descriptor (the CLI, :mod:`wamhand_warp.api`).

How a task plugs in (the fields of :class:`Task`):

- ``config``: a zero-argument callable returning the task's root config dataclass (frozen kw_only
  dataclasses with ``Bounds`` and a docstring under every field, as every config here). Its tree must
  hold ``sim`` (:class:`~wamhand_warp.model.scene.SimCfg`), a ``duration`` or ``run_duration``, and
  ``record_rate_hz``; ``wamhand config show --task NAME`` lists it, ``--set`` / ``--config`` fill it.
- ``series``: name -> :class:`Series` (dims, unit, doc) of what it records; ``timeseries.h5`` and
  :func:`wamhand_warp.simulate`'s xarray Dataset carry exactly these names, dims and units
  (:func:`Task.layout` is the form :class:`~wamhand_warp.io.timeseries.TimeseriesWriter` takes).
- ``world_param``: config path -> the per-world parameter it sets on the built task (``None``: a
  path the task applies otherwise, e.g. through its push profile), raising ``ValueError`` for a path
  that changes the build. The sweep batches per-world paths and groups the others into one build
  per distinct value.
- ``outcome``: one line saying the outcome rule (the code is the task's; its summary carries
  ``held`` / ``verdict`` or the task's own outcome keys), and ``metrics``: the summary's per-world
  metrics, name -> :class:`Metric` (unit, doc).
- ``figures``: the dotted name of the task's figures module (``FIGURE_FILES``, ``FIGURE_KEYS``,
  ``draw_figure``, ``prebuild_figures``), imported by the output workers by name.
- ``build(cfg, world_params=None, noise_keys=None)``: the built batch of worlds, a :class:`TaskRun`.
  Its stages plug into :class:`~wamhand_warp.runtime.rollout.Rollout` through ``input_stages()``
  (per-step inputs written before the engine steps), ``after_control_hooks()`` (host work after the
  controller, at its rates), ``events()`` (timed actions) and ``recorder(every, scene, sink)``; its
  ``run(progress=, should_stop=, sink=, keep=)`` returns ``{"record", "summary", "phases"}``.
- ``chunks(base, chunk_size, names, mujoco_log=)``: the picklable chunk runner of a sweep
  (``run_chunk(variants) -> metrics rows``; it groups a chunk's variants by their build keys, one
  build each), ``sweep``: the module with the rest of the task's sweep (see the field), and
  ``write_outputs(out, cfg, result, ...)``: a run folder.
- ``preflight(cfg)``: checks before any build (device, set-up IK), ``sweep_params``: the short
  sweep names of the task (:class:`~wamhand_warp.sweep.spec.SweepParam`), kept as aliases.

Everything heavy is imported inside the callables, so listing the tasks (``wamhand tasks``) imports
no Warp.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol


@dataclass(frozen=True, kw_only=True)
class Series:
    """One recorded time series: its dimensions (``time`` first, then ``world`` where per world) and unit."""

    dims: tuple[str, ...]
    unit: str
    doc: str = ""


@dataclass(frozen=True, kw_only=True)
class Metric:
    """One per-world metric of a task's summary."""

    unit: str
    doc: str
    column: str = ""
    """Its header in the per-world table of ``wamhand run`` / ``wamhand show`` (lines split at ``\\n``);
    empty: not a column. A task none of whose metrics has one gets the case study's grasp table."""
    spec: str = ".3f"
    """Format of its values in that table (``format(value, spec)``; ``-`` for None)."""


class TaskRun(Protocol):
    """A built batch of worlds of one task (what :attr:`Task.build` returns); ``scene_cfg`` is the
    scene it built (its MJCF goes to the recording), ``body_names()`` the bodies of its scene record."""

    world_count: int
    scene_cfg: Any

    def body_names(self): ...

    def set_world_param(self, name: str, values) -> None: ...

    def run(self, progress=None, should_stop=None, sink=None, keep=None) -> dict: ...

    def phases(self) -> dict[str, float]: ...


@dataclass(frozen=True, kw_only=True)
class Task:
    """One task, declared once (see the module docstring for how each field is used)."""

    name: str
    """Registry name (``--task NAME``), a Python identifier."""
    doc: str
    """One line: what the task does (``wamhand tasks`` prints it)."""
    config: Callable[[], type]
    """The task's root config dataclass (a callable, so that listing the tasks stays cheap)."""
    series: Mapping[str, Series]
    """What the task records: name -> dims and unit."""
    metrics: Mapping[str, Metric]
    """The summary's per-world metrics."""
    outcome: str
    """The outcome rule, in one line."""
    figures: str
    """Dotted module name of the task's figures."""
    build: Callable[..., TaskRun]
    """``build(cfg, world_params=None, noise_keys=None)``: the built batch."""
    world_param: Callable[[str], str | None]
    """Config path -> per-world parameter name (None: applied by the task otherwise); ValueError: per build."""
    chunks: Callable[..., Any]
    """``chunks(base, chunk_size, names, mujoco_log=None)``: the sweep's picklable chunk runner."""
    write_outputs: Callable[..., Any]
    """``write_outputs(out, cfg, result, ...)``: a run folder's files."""
    preflight: Callable[[Any], None] = lambda cfg: None
    """Checks before any build (raise ``ValueError`` with one line)."""
    sweep_params: Callable[[], Mapping[str, Any]] = field(default=lambda: {})
    """Short sweep names of this task (name -> :class:`~wamhand_warp.sweep.spec.SweepParam`), aliases of keys."""
    sweep: str = ""
    """Dotted name of the task's sweep module: ``SWEEP_RECORD_RATE_HZ``, ``count_builds(base, chunks)``,
    ``note(base)`` (a line before a sweep starts, or None), ``success_title(base, param)``,
    ``sweep_extra_meta``, ``write_sweep_manifest`` and ``replay(out_dir, variant, dest, ...)``."""
    summary_lines: Callable[[dict], list[str]] | None = None
    """The terminal form of a run's summary (``wamhand run`` prints it); None: the per-world grasp table
    of ``held``, slip, twist and force errors (``wamhand show``'s)."""
    table_note: str = ""
    """The caption of the per-world table made from the metrics' ``column`` (what its columns mean)."""
    recording_keys: tuple[str, ...] = ()
    """The record's keys the Rerun recording reads (besides the figures'); empty: no recording."""
    record_bytes: tuple[int, int] = (0, 0)
    """Bytes per world and sample of its derived record, and of its scene record (the memory estimate,
    :func:`wamhand_warp.io.limits.run_bytes`)."""

    def layout(self) -> dict[str, tuple[tuple[str, ...], str]]:
        """``{name: (dims, unit)}``, the form :mod:`wamhand_warp.io.timeseries` takes (``time`` included)."""
        out = {"time": (("time",), "s")}
        out.update({k: (tuple(s.dims), s.unit) for k, s in self.series.items()})
        return out


__all__ = ["Metric", "Series", "Task", "TaskRun"]
