"""Sweeps of the breakaway task (a grasp-quality benchmark): the chunk runner and the sweep hooks.

Each variant is one world; variants that differ only in per-world keys (the engine's parameters:
friction keys, object mass, table height) run as one batch, others as one batch per distinct build
key. A row holds the task's per-world numbers (``breakaway_torque``, ``capacity``, ``ratio``, ...);
the task has no held / not held outcome, so ``success`` is None (not judged) with the reason.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from wamhand_warp import config as cfgmod
from wamhand_warp import sweep as sw
from wamhand_warp.sweep.runner import write_sweep_manifest  # noqa: F401 (the task's sweep module names it: descriptor.Task)

#: The record rate of a sweep's chunks [Hz] (the turn's detection needs no more).
SWEEP_RECORD_RATE_HZ = 500.0
NOT_JUDGED = "the breakaway task has no held / not held outcome (its numbers are the result)"


def _build_key(base, cfg) -> tuple:
    from wamhand_warp.tasks.breakaway.series import PER_WORLD

    a, b = cfgmod.to_dict(base), cfgmod.to_dict(cfg)
    flat_a, flat_b = dict(_flat(a)), dict(_flat(b))
    return tuple(sorted((k, repr(v)) for k, v in flat_b.items()
                        if flat_a.get(k) != v and k not in PER_WORLD and not k.startswith("sim.")))  # fmt: skip


def _flat(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _groups(base, cfgs) -> list[list[int]]:
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(cfgs):
        groups.setdefault(_build_key(base, c), []).append(i)
    return list(groups.values())


def _noise_key(variant: dict) -> int:
    """The sensor-noise key of a variant's world: its ``noise`` nuisance seed, 0 (a lone run's) where the
    replicates do not vary the noise; a variant without nuisance seeds keeps its row seed (as the case study's)."""
    nuisance = variant.get("nuisance")
    if nuisance is None:
        return int(variant["seed"])
    return 0 if nuisance.get("noise") is None else int(nuisance["noise"])


class BreakawayChunks:
    """``run_chunk`` of a breakaway sweep (picklable: it carries the base config only)."""

    def __init__(self, base, chunk_size: int, names=(), *, mujoco_log: str | None = None):
        check_base(base)
        self.solver = dataclasses.replace(base.sim, world_count=chunk_size).resolved_solver()
        self.base = dataclasses.replace(base, sim=dataclasses.replace(base.sim, solver=self.solver),
                                        record_rate_hz=min(base.record_rate_hz, SWEEP_RECORD_RATE_HZ))  # fmt: skip
        self.mujoco_log = mujoco_log

    def __call__(self, chunk: list[dict[str, Any]]) -> list[dict[str, Any]]:

        from wamhand_warp.tasks.registry import use_task

        use_task("breakaway")  # the names resolve through this task's keys (also in a pool worker)
        if self.mujoco_log is not None:
            from wamhand_warp.engines import mujoco_log

            mujoco_log.route(self.mujoco_log)
        cfgs = [sw.apply_variant(self.base, v["params"])[0] for v in chunk]
        rows: list[dict[str, Any] | None] = [None] * len(chunk)
        for group in _groups(self.base, cfgs):
            run = _group_run(chunk, cfgs, group)
            arrays, res = run.simulate()
            for i, row in zip(group, _rows(run.cfg, arrays, res, self.solver), strict=True):
                rows[i] = row
        return rows  # type: ignore[return-value]


def _group_run(chunk: list[dict[str, Any]], cfgs: list, group: list[int]):
    """The batch of the variants ``group`` of ``chunk`` (one world each, their per-world parameters and
    noise keys, the first one's build)."""
    import numpy as np

    from wamhand_warp.tasks.breakaway.ramp import BreakawayRun
    from wamhand_warp.tasks.breakaway.series import PER_WORLD

    first = cfgs[group[0]]
    run_cfg = dataclasses.replace(first, sim=dataclasses.replace(first.sim, world_count=len(group)))
    params = {name: np.array([cfgmod.get_path(cfgs[i], path) for i in group], dtype=np.float64)
              for path, name in PER_WORLD.items()}  # fmt: skip
    return BreakawayRun(run_cfg, world_params=params, noise_keys=[_noise_key(chunk[i]) for i in group])


def _rows(run_cfg, arrays: dict, res: dict, solver: str) -> list[dict[str, Any]]:
    """The metrics rows of a batch's worlds, in its order."""
    import numpy as np

    from wamhand_warp.tasks.breakaway.ramp import summary

    worlds = summary(run_cfg, arrays)["worlds"]
    n = len(worlds)
    diverged = np.asarray(res.get("diverged", np.zeros(n)), dtype=bool).reshape(-1)
    return [{**{k: v for k, v in w.items() if k != "world"}, "held": None, "held_reason": NOT_JUDGED,
             "diverged": bool(diverged[j]) if diverged.size == n else False, "success": None, "solver": solver}
            for j, w in enumerate(worlds)]  # fmt: skip


def check_base(base) -> None:
    """A sweep sets the world count itself (``--chunk-size`` worlds per batch)."""
    if base.sim.world_count != 1:
        raise ValueError(f"sim.world_count: a sweep runs one world per variant and sets sim.world_count itself; got "
                         f"{base.sim.world_count} (use --chunk-size {base.sim.world_count})")  # fmt: skip


def count_builds(run_base, chunks) -> int:
    """Builds the chunks make (one per distinct build key per chunk; a sweep's lazy chunks counted per
    distinct combination of per-build values: :func:`wamhand_warp.sweep.builds.count_per_chunk`)."""
    from wamhand_warp.sweep.builds import count_per_chunk

    return count_per_chunk(chunks, lambda v: _build_key(run_base, sw.apply_variant(run_base, v["params"])[0]))


def note(base) -> str | None:
    return f"note: {NOT_JUDGED}; the rows hold breakaway_torque, capacity, ratio and the engine contacts' capacity"


def success_title(base, param: str) -> str:
    return f"breakaway: no held outcome ({param})"


def sweep_extra_meta(base, chunk_size: int, duration: float, names=()) -> dict[str, Any]:
    """What ``sweep.json`` keeps besides the spec."""
    return {"solver": dataclasses.replace(base.sim, world_count=chunk_size).resolved_solver(),
            "base_cfg_hash": cfgmod.config_hash(base), "duration_s": float(duration), "device": base.sim.device,
            "record_rate_hz": min(base.record_rate_hz, SWEEP_RECORD_RATE_HZ)}  # fmt: skip


def replay(out_dir, variant_id: int, dest, *, alone: bool = False, rerun: bool = True):
    """Rerun row ``variant_id`` of the breakaway sweep in ``out_dir``; write a run folder to ``dest``.

    By default the batch the row ran in is rerun (the chunk's variants of its build, at the same
    places): bit for bit the row's metrics on the same machine. ``alone=True`` runs the variant as a
    batch of one world (same solver and noise key). ``rerun`` is accepted for the common signature:
    the task writes no recording. Returns ``(row, metrics, differences)``, as the case study's."""
    from wamhand_warp import phases
    from wamhand_warp.sweep.replay import compare_row, locate
    from wamhand_warp.tasks.breakaway.cfg import BreakawayCfg
    from wamhand_warp.tasks.breakaway.outputs import write_outputs

    phases.enter("replay set-up")
    out_dir = Path(out_dir)
    found = locate(out_dir, variant_id, alone=alone)
    meta, chunk, place = found.meta, found.chunk, found.place
    base = cfgmod.apply_overrides(BreakawayCfg(), list(found.spec.overrides))
    if cfgmod.config_hash(base) != meta.get("base_cfg_hash", cfgmod.config_hash(base)):
        raise ValueError("variant: the sweep's base config hash differs from the one rebuilt from sweep.toml")
    runner = BreakawayChunks(base, int(meta["chunk_size"]))
    run_base, solver = runner.base, runner.solver
    if meta.get("solver") and solver != meta["solver"]:
        solver = meta["solver"]
        run_base = dataclasses.replace(run_base, sim=dataclasses.replace(run_base.sim, solver=solver))
    phases.enter("build")
    cfgs = [sw.apply_variant(run_base, v["params"])[0] for v in chunk]
    group = next(g for g in _groups(run_base, cfgs) if place in g)
    run = _group_run(chunk, cfgs, group)
    phases.enter("loop")
    arrays, res = run.simulate()
    j = group.index(place)
    metrics = _rows(run.cfg, arrays, res, solver)[j]
    diff = compare_row(found.row, metrics)
    cfg = cfgs[place]
    single = _select_world(run.result(arrays, res), j, cfg, bool(metrics["diverged"]))
    single["summary"]["replay"] = {
        "sweep": str(out_dir), "variant": variant_id, "seed": int(found.row["seed"]), "params": chunk[place]["params"],
        "batch_worlds": len(group), "place_in_batch": j, "metrics_equal_row": not diff,
        "differences": [{"metric": d[0], "row": d[1], "replay": d[2]} for d in diff]}  # fmt: skip
    phases.enter("outputs")
    write_outputs(Path(dest), dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, world_count=1)), single,
                  rerun=False)  # fmt: skip
    return found.row, metrics, diff


def _select_world(result: dict, w: int, cfg, diverged: bool) -> dict:
    """The result of world ``w`` alone (config ``cfg``): its columns of the (time, world) series, its summary."""
    import numpy as np

    from wamhand_warp.tasks.breakaway.ramp import verdict

    rec = {k: (np.asarray(v)[:, w : w + 1] if np.asarray(v).ndim == 2 else np.asarray(v)) for k, v in result["record"].items()}
    s = dict(result["summary"])
    world = dict(s["worlds"][w], world=0)
    s.update({k: v for k, v in world.items() if k != "world"}, worlds=[world], world_count=1, verdict=verdict(cfg, world),
             aggregate={"diverged_count": int(diverged), "held_fraction": None})  # fmt: skip
    return {"record": rec, "summary": s, "phases": result["phases"]}
