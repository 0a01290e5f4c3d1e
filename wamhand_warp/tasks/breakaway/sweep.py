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
        import numpy as np

        from wamhand_warp.tasks.breakaway.ramp import BreakawayRun, summary
        from wamhand_warp.tasks.breakaway.series import PER_WORLD
        from wamhand_warp.tasks.registry import use_task

        use_task("breakaway")  # the names resolve through this task's keys (also in a pool worker)
        if self.mujoco_log is not None:
            from wamhand_warp.engines import mujoco_log

            mujoco_log.route(self.mujoco_log)
        cfgs = [sw.apply_variant(self.base, v["params"])[0] for v in chunk]
        rows: list[dict[str, Any] | None] = [None] * len(chunk)
        for group in _groups(self.base, cfgs):
            first = cfgs[group[0]]
            run_cfg = dataclasses.replace(first, sim=dataclasses.replace(first.sim, world_count=len(group)))
            params = {name: np.array([cfgmod.get_path(cfgs[i], path) for i in group], dtype=np.float64)
                      for path, name in PER_WORLD.items()}  # fmt: skip
            run = BreakawayRun(run_cfg, world_params=params, noise_keys=[_noise_key(chunk[i]) for i in group])
            arrays, res = run.simulate()
            worlds = summary(run_cfg, arrays)["worlds"]
            diverged = np.asarray(res.get("diverged", np.zeros(len(group))), dtype=bool).reshape(-1)
            for j, i in enumerate(group):
                w = {k: v for k, v in worlds[j].items() if k != "world"}
                bad = bool(diverged[j]) if diverged.size == len(group) else False
                rows[i] = {**w, "held": None, "held_reason": NOT_JUDGED, "diverged": bad, "success": None,
                           "solver": self.solver}  # fmt: skip
        return rows  # type: ignore[return-value]


def check_base(base) -> None:
    """A sweep sets the world count itself (``--chunk-size`` worlds per batch)."""
    if base.sim.world_count != 1:
        raise ValueError(f"sim.world_count: a sweep runs one world per variant and sets sim.world_count itself; got "
                         f"{base.sim.world_count} (use --chunk-size {base.sim.world_count})")  # fmt: skip


def count_builds(run_base, chunks: list[list[dict[str, Any]]]) -> int:
    """Builds the chunks make (one per distinct build key per chunk)."""
    return sum(len(_groups(run_base, [sw.apply_variant(run_base, v["params"])[0] for v in c])) for c in chunks)


def note(base) -> str | None:
    return f"note: {NOT_JUDGED}; the rows hold breakaway_torque, capacity, ratio and the engine contacts' capacity"


def success_title(base, param: str) -> str:
    return f"breakaway: no held outcome ({param})"


def sweep_extra_meta(base, chunk_size: int, duration: float, names=()) -> dict[str, Any]:
    """What ``sweep.json`` keeps besides the spec."""
    return {"solver": dataclasses.replace(base.sim, world_count=chunk_size).resolved_solver(),
            "base_cfg_hash": cfgmod.config_hash(base), "duration_s": float(duration), "device": base.sim.device,
            "record_rate_hz": min(base.record_rate_hz, SWEEP_RECORD_RATE_HZ)}  # fmt: skip


def write_sweep_manifest(out_dir: Path, spec: sw.SweepSpec, base, *, wall_time_s: float, executor: str,
                         interrupted: bool = False, status: str | None = None) -> Path:  # fmt: skip
    """``manifest.json`` of the sweep (as the case study's)."""
    from wamhand_warp.io.manifest import write_manifest

    meta = sw.read_meta(out_dir)
    status = status or ("interrupted" if interrupted else "completed")
    return write_manifest(out_dir, cfg_hash=cfgmod.config_hash(base), seed=spec.seed, device=base.sim.device,
                          wall_time_s=wall_time_s, status=status,
                          extra={"kind": "sweep", "spec_hash": spec.hash(), "variant_count": spec.variant_count,
                                 "chunk_size": meta.get("chunk_size"), "solver": meta.get("solver"),
                                 "executor": executor, "interrupted": interrupted,
                                 "chunks_done": len(sw.chunk_files_done(out_dir, int(meta.get("chunk_count", 0))))})  # fmt: skip


def replay(out_dir, variant_id: int, dest, *, alone: bool = False, rerun: bool = True):
    raise ValueError("replay: not written for the breakaway task; rerun the row's config with wamhand run --task breakaway")
