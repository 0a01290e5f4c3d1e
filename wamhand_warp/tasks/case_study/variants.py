"""Batches of variants (sweeps): one world per variant, per-world parameters from config paths.

The chunk runner that runs such a batch is :class:`wamhand_warp.tasks.case_study.sweep_chunks.CaseStudyChunks`."""

from __future__ import annotations

import dataclasses

import numpy as np

from wamhand_warp.engines.base import WORLD_PARAMS
from wamhand_warp.sweep.spec import REGISTRY
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.study import CaseStudy

#: Config paths that may differ between the variants of one batch, and how each becomes a per-world
#: parameter of :meth:`CaseStudy.set_world_param` (everything else must be equal across the batch).
def world_param(path: str) -> str | None:
    """The :meth:`CaseStudy.set_world_param` name a config path sets per world, or None where the path
    is one of the person's push profile (:data:`PUSH_PATHS`): the one rule that maps what a sweep may
    vary onto the runtime's per-world arrays."""
    head, _, rest = path.partition(".")
    if path.startswith("scenario.push."):
        return None
    if head == "scene" and rest in WORLD_PARAMS:
        return rest
    if head in ("sensors", "controller"):
        return path
    if path == "scenario.grasp.desired_normal_forces":  # the case study derives the controller's value from it
        return "controller.grasp.desired_normal_forces"
    if path in ("scenario.person.stiffness", "scenario.person.damping", "scenario.person.excursion"):
        return path.removeprefix("scenario.")
    raise ValueError(f"{path}: cannot vary per world (not a physical, sensor, controller or person parameter)")


#: Config paths that may differ between the variants of one batch, and the per-world parameter each
#: becomes (everything else must be equal across the batch): derived from the one registry of what may
#: vary, the sweep's :data:`~wamhand_warp.sweep.spec.REGISTRY`.
PER_WORLD_PATHS = {path: world_param(path) for p in REGISTRY.values() for path in p.paths if world_param(path)}
#: Scenario paths that change the per-world push profiles (the registry's, and the seed a randomized
#: variant draws its pushes from).
#: The config path the ``person`` nuisance seed sets (:data:`~wamhand_warp.sweep.spec.NUISANCE_SOURCES`).
PERSON_SEED_PATH = "scenario.push.seed"
PUSH_PATHS = tuple(sorted({path for p in REGISTRY.values() for path in p.paths if world_param(path) is None}
                          | {PERSON_SEED_PATH}))  # fmt: skip


def noise_key(variant: dict) -> int:
    """The sensor-noise stream key of a variant's world: its ``noise`` nuisance seed, 0 (the key of a lone
    ``wamhand run``) where the base config's noise holds; a variant without nuisance seeds (made before
    they existed) keeps its row seed."""
    nuisance = variant.get("nuisance")
    if nuisance is None:
        return int(variant["seed"])
    return 0 if nuisance.get("noise") is None else int(nuisance["noise"])


def with_nuisance(cfg: ExperimentCfg, variant: dict) -> ExperimentCfg:
    """``cfg`` with the variant's ``person`` nuisance seed (where drawn) as the person's push seed."""
    from wamhand_warp import config as cfgmod

    person = (variant.get("nuisance") or {}).get("person")
    return cfg if person is None else cfgmod.replace_path(cfg, PERSON_SEED_PATH, int(person))


def seed_columns(variant: dict, cfg: ExperimentCfg) -> dict[str, int]:
    """The nuisance seeds a row ran with, as its ``seed.noise`` / ``seed.person`` columns."""
    from wamhand_warp import config as cfgmod

    return {"noise": noise_key(variant), "person": int(cfgmod.get_path(cfg, PERSON_SEED_PATH))}


def batch_of_variants(base: ExperimentCfg, variant_cfgs: list[ExperimentCfg], keys: list[int] | None = None) -> CaseStudy:
    """A :class:`CaseStudy` with one world per variant config (all built from ``base``).

    Variants may differ only in :data:`PER_WORLD_PATHS` and :data:`PUSH_PATHS`; world k then gets
    variant k's values as per-world arrays (no rebuild, no recompile). ``keys`` (e.g. variant ids)
    set each world's sensor-noise stream, so a variant draws the same noise alone or in any batch.

    Raises:
        ValueError: a variant differs from ``base`` in a field that cannot vary per world.
    """
    from wamhand_warp import config as cfgmod
    from wamhand_warp.tasks.case_study import scenario as sc

    n = len(variant_cfgs)
    if n < 1:
        raise ValueError("variants: expected at least one variant, got 0")
    allowed = set(PER_WORLD_PATHS) | set(PUSH_PATHS)
    flat_base = cfgmod.to_dict(base)
    for i, v in enumerate(variant_cfgs):
        diff = _diff_paths(flat_base, cfgmod.to_dict(v))
        bad = sorted(p for p in diff if p not in allowed and not p.startswith("sim."))
        if bad:
            raise ValueError(f"variant {i}: {', '.join(bad)} cannot vary per world; allowed: {', '.join(sorted(allowed))}")
    cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, world_count=n))
    case = CaseStudy(cfg, noise_keys=keys)
    for path, target in PER_WORLD_PATHS.items():
        values = [cfgmod.get_path(v, path) for v in variant_cfgs]
        if all(np.array_equal(np.asarray(x), np.asarray(cfgmod.get_path(base, path))) for x in values):
            continue
        case.set_world_param(target, np.asarray(values, dtype=np.float64))
    profiles = [
        sc.push_profile(v.scenario, v.scenario.push.seed, amplitude_scale=v.scenario.push.amplitude_scale,
                        yaw=v.scenario.push.yaw, unit=v.scenario.person.model == "arm")
        for v in variant_cfgs
    ]
    case.pushes = sc.stack_profiles(profiles)
    case.desired_forces = np.asarray([v.scenario.grasp.desired_normal_forces for v in variant_cfgs], dtype=np.float32)
    return case


def _diff_paths(a: dict, b: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key in set(a) | set(b):
        path = f"{prefix}{key}"
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out |= _diff_paths(va, vb, path + ".")
        elif va != vb:
            out.add(path)
    return out


def world_metrics(world: dict, solver: str | None = None) -> dict:
    """A sweep row's metrics from one world of a summary: every key but ``world``; ``success`` = held
    and not diverged, None where no outcome was judged (a run that ends before the grasp is
    established, :func:`wamhand_warp.sweep.analysis.judged_mask`); ``solver`` where given."""
    metrics = {k: v for k, v in world.items() if k != "world"}
    judged = world["held"] is not None or bool(world["diverged"])
    metrics["success"] = bool(world["held"] and not world["diverged"]) if judged else None
    if solver is not None:
        metrics["solver"] = solver
    return metrics
