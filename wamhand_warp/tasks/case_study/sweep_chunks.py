"""The case study as sweep chunks: the picklable chunk runner, the sweep's base config, and replay.

:mod:`wamhand_warp.sweep` knows nothing of the physics (its tests use a fake ``run_chunk``); this module
joins it to the case study's batches (:func:`wamhand_warp.tasks.case_study.variants.batch_of_variants`).

- :class:`CaseStudyChunks`: ``run_chunk`` for :func:`~wamhand_warp.sweep.runner.run_sweep`, picklable (it
  carries only the base config), so it runs in this process, a process pool or a Ray task alike.
  Every chunk of a sweep uses the same solver (resolved once for the sweep's chunk size, stored in
  ``sweep.json`` and in a ``solver`` column), also the last, shorter chunk.
- :func:`replay`: rerun one row with its recording and figures, and compare its metrics to the row.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wamhand_warp import config as cfgmod
from wamhand_warp import sweep as sw
from wamhand_warp.sweep.runner import write_sweep_manifest  # noqa: F401 (the task's sweep module names it: descriptor.Task)
from wamhand_warp.sweep.replay import compare_row, locate

if TYPE_CHECKING:
    from wamhand_warp.tasks.case_study.cfg import Keep

#: Time-series rate of sweep chunks [Hz] (the metrics are computed from the recorded samples).
SWEEP_RECORD_RATE_HZ = 100.0


def base_config(spec: sw.SweepSpec):
    """The ExperimentCfg every variant of ``spec`` starts from (its overrides applied to the defaults)."""
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    return cfgmod.apply_overrides(ExperimentCfg(), list(spec.overrides))


def varies_mass(base, names=()) -> bool:
    """Whether the variants set the object mass per world (swept, or drawn by ``scenario.randomize.enabled``)."""
    return "object_mass" in names or bool(base.scenario.randomize.enabled)


def sweep_solver(base, chunk_size: int, names=()) -> str:
    """The concrete solver of every chunk of a sweep (``auto`` resolved once, so that a last, shorter
    chunk runs on the same engine as the others)."""
    sim = dataclasses.replace(base.sim, world_count=chunk_size)
    return sim.resolved_solver()


def chunk_base(base, chunk_size: int, names=()):
    """The base config a chunk runs with: the sweep's solver, the sweep's record rate, no scene record."""
    solver = sweep_solver(base, chunk_size, names)
    return dataclasses.replace(base, sim=dataclasses.replace(base.sim, solver=solver), record_scene=False,
                               record_rate_hz=min(base.record_rate_hz, SWEEP_RECORD_RATE_HZ))  # fmt: skip


def check_base(base) -> None:
    """Refuse (``ValueError``, one line) a base config a sweep cannot run per variant, and a key the sweep
    sets itself (``sim.world_count``: a chunk's batch is ``--chunk-size`` worlds)."""
    if base.sim.world_count != 1:
        raise ValueError(f"sim.world_count: a sweep runs one world per variant, --chunk-size of them per batch, and sets "
                         f"sim.world_count itself; got {base.sim.world_count} (use --chunk-size {base.sim.world_count})")  # fmt: skip
    sc = base.scenario
    if sc.randomize.enabled and tuple(sc.randomize.object_yaw_offset_range) != (0.0, 0.0):
        raise ValueError("scenario.randomize.object_yaw_offset_range: a sweep randomizes per variant seed, and the start yaw "
                         "cannot vary per world of a batch (its set-up IK does); set it to [0, 0] or randomize=false")  # fmt: skip


def sweep_changes(base) -> list[str]:
    """One line per base value that the sweep's chunks replace (said as a warning): the record rate
    above :data:`SWEEP_RECORD_RATE_HZ` when it was set (not the default)."""
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    out = []
    if base.record_rate_hz > SWEEP_RECORD_RATE_HZ and base.record_rate_hz != ExperimentCfg().record_rate_hz:
        out.append(f"record_rate_hz = {base.record_rate_hz:g}: a sweep's chunks record at {SWEEP_RECORD_RATE_HZ:g} Hz "
                   f"(their metrics need no more); `wamhand sweep replay DIR ID` reruns a row at the full rate")  # fmt: skip
    return out


def variant_cfgs(run_base, chunk: list[dict[str, Any]]) -> list:
    """Each variant's config: its parameters applied to ``run_base``, then, with ``scenario.randomize.enabled``,
    its own draws (object mass and friction scales, push amplitude, yaw and seed) from its ``seed``:
    replicates of a point differ, and a variant's draws do not depend on its place in a chunk. Last,
    its ``person`` nuisance seed (where drawn) sets the person's push seed (matched across points)."""
    from wamhand_warp.tasks.case_study import scenario as scmod
    from wamhand_warp.tasks.case_study.variants import with_nuisance

    out = []
    for v in chunk:
        cfg = sw.apply_variant(run_base, v["params"])[0]
        if run_base.scenario.randomize.enabled:
            sc = dataclasses.replace(cfg.scenario, randomize=dataclasses.replace(cfg.scenario.randomize, nominal_first=False))
            r = {k: val[0] for k, val in scmod.world_randomization(sc, 1, int(v["seed"])).items()}
            cfg = dataclasses.replace(
                cfg,
                scene=dataclasses.replace(cfg.scene, object_mass=float(cfg.scene.object_mass * r["object_mass_scale"]),
                                          friction=float(cfg.scene.friction * r["friction_scale"])),
                scenario=dataclasses.replace(
                    cfg.scenario, randomize=dataclasses.replace(cfg.scenario.randomize, enabled=False),
                    push=dataclasses.replace(cfg.scenario.push, seed=int(r["push_seed"]),
                                             amplitude_scale=float(r["push_amplitude_scale"]), yaw=float(r["push_yaw"]))),
            )  # fmt: skip
        out.append(with_nuisance(cfg, v))
    return out


def batch_base(run_base):
    """The batch's own config: per-variant randomization is in the variant configs, not per world index."""
    if not run_base.scenario.randomize.enabled:
        return run_base
    sc = run_base.scenario
    return dataclasses.replace(run_base, scenario=dataclasses.replace(sc, randomize=dataclasses.replace(sc.randomize, enabled=False)))


def build_key(run_base, cfg) -> tuple:
    """What of ``cfg`` changes the build against ``run_base`` (the paths that cannot vary per world, with
    their values): variants with the same key run in one batch."""
    from wamhand_warp.tasks.case_study.variants import _diff_paths, per_world_target

    diff = _diff_paths(cfgmod.to_dict(run_base), cfgmod.to_dict(cfg))
    return tuple(sorted((p, repr(cfgmod.get_path(cfg, p))) for p in diff
                        if not p.startswith("sim.") and not per_world_target(p)[0]))  # fmt: skip


def build_groups(run_base, cfgs) -> list[list[int]]:
    """The variants of a chunk grouped by :func:`build_key`, in first-seen order (one build each)."""
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(cfgs):
        groups.setdefault(build_key(run_base, c), []).append(i)
    return list(groups.values())


def count_builds(run_base, chunks) -> int:
    """How many builds the chunks make (one per distinct build key per chunk), without building: one key
    per distinct combination of per-build values where ``chunks`` is a sweep's lazy
    :class:`~wamhand_warp.sweep.runner.Chunks` (:func:`wamhand_warp.sweep.builds.count_per_chunk`)."""
    from wamhand_warp.sweep.builds import count_per_chunk

    return count_per_chunk(chunks, lambda v: build_key(run_base, variant_cfgs(run_base, [v])[0]))


def run_chunk_case(run_base, chunk: list[dict[str, Any]], keep: Keep = "none", group_of: int | None = None):
    """``(case, cfgs, result)`` of one chunk: one world per variant, noise keyed by :func:`noise_key`.

    Variants that differ in a key of the build run as one batch per distinct build key (its values
    applied to the base); ``result`` then joins their summaries' worlds in the chunk's order, and
    ``case`` is the last batch's. ``group_of`` (an index of ``chunk``): only the batch of that variant
    (``cfgs`` and ``result`` then cover it alone: a replay)."""
    from wamhand_warp.tasks.case_study.variants import batch_of_variants, noise_key

    cfgs = variant_cfgs(run_base, chunk)
    groups = build_groups(run_base, cfgs)
    if group_of is not None:
        groups = [g for g in groups if group_of in g]
    results, case = [], None
    for idx in groups:
        base = run_base
        for path, _ in build_key(run_base, cfgs[idx[0]]):
            base = cfgmod.replace_path(base, path, cfgmod.get_path(cfgs[idx[0]], path))
        case = batch_of_variants(batch_base(base), [cfgs[i] for i in idx], keys=[noise_key(chunk[i]) for i in idx])
        results.append((idx, case.run(keep=keep)))
    if len(results) == 1 and group_of is None:
        return case, cfgs, results[0][1]
    if group_of is not None:
        idx, result = results[0]
        return case, [cfgs[i] for i in idx], result
    worlds: list = [None] * len(cfgs)
    for idx, result in results:
        for i, w in zip(idx, result["summary"]["worlds"], strict=True):
            worlds[i] = w
    summary = dict(results[-1][1]["summary"], worlds=worlds,
                   interrupted=any(r["summary"].get("interrupted") for _, r in results))  # fmt: skip
    return case, cfgs, {"record": {}, "summary": summary, "phases": results[-1][1]["phases"]}


class CaseStudyChunks:
    """``run_chunk`` of a case-study sweep: ``CaseStudyChunks(base, chunk_size)(variants) -> metrics``.

    ``mujoco_log``: the file MuJoCo's log goes to in the process that runs a chunk (the sweep folder's
    ``mujoco_log.txt``; see :mod:`wamhand_warp.engines.mujoco_log`), None: MuJoCo's defaults."""

    def __init__(self, base, chunk_size: int, names=(), *, mujoco_log: str | None = None):
        check_base(base)
        self.base = chunk_base(base, chunk_size, names)
        self.solver = self.base.sim.solver
        self.mujoco_log = mujoco_log

    def __call__(self, chunk: list[dict[str, Any]]) -> list[dict[str, Any]]:
        from wamhand_warp.tasks.registry import use_task

        use_task("case_study")  # the sweep's names resolve through the case study's keys (also in a pool worker)
        _quiet_warp()
        if self.mujoco_log is not None:
            from wamhand_warp.engines import mujoco_log

            mujoco_log.route(self.mujoco_log)
        _, cfgs, result = run_chunk_case(self.base, chunk)
        if result["summary"].get("interrupted"):  # never hand a truncated chunk back as finished
            from wamhand_warp.runtime.rollout import RolloutInterrupted

            raise RolloutInterrupted(int(result["summary"].get("steps", 0)), -1)
        from wamhand_warp.tasks.case_study.variants import seed_columns, world_metrics

        return [dict(world_metrics(w, self.solver), seed=seed_columns(v, c))
                for w, v, c in zip(result["summary"]["worlds"], chunk, cfgs, strict=True)]  # fmt: skip


def _quiet_warp() -> None:
    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING


def sweep_extra_meta(base, chunk_size: int, duration: float, names=()) -> dict[str, Any]:
    """What ``sweep.json`` keeps besides the spec: solver, base config hash, duration, device."""
    return {"solver": sweep_solver(base, chunk_size, names), "base_cfg_hash": cfgmod.config_hash(base),
            "duration_s": float(duration), "device": base.sim.device,
            "record_rate_hz": min(base.record_rate_hz, SWEEP_RECORD_RATE_HZ)}  # fmt: skip


def note(base) -> str | None:
    """A line before a sweep starts when its runs judge no outcome (they end before the grasp is established)."""
    from wamhand_warp.tasks.case_study.cfg import grasp_established_time

    established = grasp_established_time(base.scenario)
    if base.run_duration <= established:
        return (f"note: the runs end at {base.run_duration:g} s, before the grasp is established at "
                f"{established:g} s: no outcome (held, dropped, twisted) will be judged")  # fmt: skip
    return None


def success_title(base, param: str) -> str:
    """An honest title for a success-rate figure: what the runs covered (grasp only, part of the motion)."""
    from wamhand_warp.tasks.case_study.cfg import grasp_established_time

    d = base.run_duration
    sc = base.scenario
    est = grasp_established_time(sc)
    if d <= est:
        return f"no outcome judged: the runs end at {d:g} s, before the grasp is established at {est:g} s ({param})"
    if d < sc.motion.start:
        what = f"object held during the grasp only (judged {est:g}-{d:g} s, no transport)"
    elif d < sc.motion.end:
        what = f"object held through grasp and part of the transport (0-{d:g} s of {sc.motion.end:g} s)"
    else:
        what = "grasp-and-transport success (paper Sec. IV task)"
    return f"{what} vs {param}"


# --------------------------------------------------------------------------------------------- replay


def replay(out_dir: str | Path, variant_id: int, dest: str | Path, *, alone: bool = False, rerun: bool = True):
    """Rerun row ``variant_id`` of the sweep in ``out_dir``; write a run folder to ``dest``.

    By default the row's whole chunk is rerun (same worlds at the same places as in the sweep) and
    the outputs of its world are written: bit for bit the row's metrics on the same machine, whatever
    the engine. ``alone=True`` runs the variant as a batch of one world (same solver, seed and noise
    key); on mujoco_warp a batch's size changes the float order of the solve, so its metrics can
    differ from the row's in the last digits.

    Returns ``(row, metrics, differences)``; ``differences`` is empty when every metric is equal.
    """
    from wamhand_warp.model.scene import scene_mjcf
    from wamhand_warp.tasks.case_study.outputs import write_outputs

    from wamhand_warp import phases

    phases.enter("replay set-up")
    out_dir = Path(out_dir)
    found = locate(out_dir, variant_id, alone=alone)
    meta, spec, row, chunk, place = found.meta, found.spec, found.row, found.chunk, found.place
    chunk_size = int(meta["chunk_size"])
    base = base_config(spec)
    if cfgmod.config_hash(base) != meta.get("base_cfg_hash", cfgmod.config_hash(base)):
        raise ValueError("variant: the sweep's base config hash differs from the one rebuilt from sweep.toml")
    run_base = chunk_base(base, chunk_size, spec.names)
    if meta.get("solver") and run_base.sim.solver != meta["solver"]:
        run_base = dataclasses.replace(run_base, sim=dataclasses.replace(run_base.sim, solver=meta["solver"]))
    run_base = dataclasses.replace(run_base, record_scene=len(chunk) <= 4)
    phases.enter("build")
    groups = build_groups(run_base, variant_cfgs(run_base, chunk))
    group = next(g for g in groups if place in g)
    case, cfgs, result = run_chunk_case(run_base, chunk, keep="all", group_of=place)
    chunk, place = [chunk[i] for i in group], group.index(place)
    from wamhand_warp.tasks.case_study.variants import seed_columns, world_metrics

    metrics = dict(world_metrics(result["summary"]["worlds"][place], run_base.sim.solver),
                   seed=seed_columns(chunk[place], cfgs[place]))  # fmt: skip
    diff = compare_row(row, metrics)
    # the run folder of this variant alone: its world's time series, summary and figures
    single = _select_world(result, place, cfgs[place])
    summary = single["summary"]
    summary["replay"] = {"sweep": str(out_dir), "variant": variant_id, "seed": int(row["seed"]),
                         "params": chunk[place]["params"], "batch_worlds": len(chunk), "place_in_batch": place,
                         "metrics_equal_row": not diff,
                         "differences": [{"metric": d[0], "row": d[1], "replay": d[2]} for d in diff]}  # fmt: skip
    cfg_single = dataclasses.replace(cfgs[place], sim=dataclasses.replace(cfgs[place].sim, world_count=1))
    phases.enter("outputs")
    write_outputs(Path(dest), cfg_single, single, rerun=rerun and "body_q" in single["record"],
                  mjcf_text=scene_mjcf(case.scene_cfg))  # fmt: skip
    return row, metrics, diff


def _select_world(result: dict, w: int, cfg) -> dict:
    """The result of world ``w`` alone: its slices of the (T, W, ...) time series, its summary."""
    import numpy as np

    rec = {}
    for key, value in result["record"].items():
        arr = np.asarray(value)
        rec[key] = arr[:, w : w + 1] if arr.ndim >= 2 and key not in ("body_names",) else arr
    summary = dict(result["summary"])
    world = dict(summary["worlds"][w], world=0)
    summary["worlds"] = [world]
    summary["world_count"] = 1
    summary.update({k: v for k, v in world.items() if k != "world"})
    summary["aggregate"] = {"held": world["held"], "dropped_count": int(bool(world.get("dropped"))),
                            "twisted_count": int(bool(world.get("twisted"))),
                            "held_fraction": None if world["held"] is None else float(world["held"]),
                            "diverged_count": int(world["diverged"]),
                            "object_slip_m_max": world["object_slip_m"], "y_error_max_m": world["y_error_max_m"]}  # fmt: skip
    return {"record": rec, "summary": summary, "phases": result["phases"]}


__all__ = ["CaseStudyChunks", "base_config", "compare_row", "replay", "success_title", "sweep_solver"]
