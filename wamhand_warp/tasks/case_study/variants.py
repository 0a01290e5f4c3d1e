"""Batches of variants (sweeps): one world per variant, per-world parameters from config paths.

The chunk runner that runs such a batch is :class:`wamhand_warp.tasks.case_study.sweep_chunks.CaseStudyChunks`."""

from __future__ import annotations

import dataclasses

import numpy as np

from wamhand_warp.engines.base import WORLD_PARAMS
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.study import CaseStudy

#: Controller keys the controller sets per world (:meth:`ArmHandController.set_world_param`, its blocks'
#: ``PARAMS``; the impedance selection is derived from the scenario). Kept here as names so that the
#: rule imports no Warp; tests/tasks check them against the blocks.
CONTROLLER_WORLD_PARAMS = (
    "grasp.desired_normal_forces",
    *(f"planner.{p}" for p in ("mass", "damping", "stiffness", "force_gain", "integral_gain", "integral_limit",
                               "reference_min", "reference_max", "contact_threshold", "contact_timeout",
                               "approach_speed")),
    *(f"impedance.{p}" for p in ("mass", "damping", "stiffness_p", "stiffness_o")),
    "clik.kv", "clik.ke", "clik.ks",
)  # fmt: skip
#: The push profile's keys that may differ per world (each world's profile is its own; the pulse
#: count, the bump shape and on/off must be one per batch).
PUSH_WORLD_KEYS = ("seed", "window", "duration_range", "force_range", "axis_scale", "direction_jitter",
                   "amplitude_scale", "yaw")  # fmt: skip


def world_param(path: str) -> str | None:
    """The :meth:`CaseStudy.set_world_param` name a config path sets per world, or None where the path
    changes the person's per-world push profile: the one rule that maps what a sweep may vary onto the
    runtime's per-world arrays. ``ValueError`` for a path that changes the build (the sweep groups its
    values: one build per distinct value)."""
    head, _, rest = path.partition(".")
    if path.startswith("scenario.push.") and path.removeprefix("scenario.push.") in PUSH_WORLD_KEYS:
        return None
    if head == "scene" and rest in WORLD_PARAMS:
        return rest
    if head == "sensors":
        return path
    if head == "controller" and rest in CONTROLLER_WORLD_PARAMS:
        return path
    if path == "scenario.grasp.desired_normal_forces":  # the case study derives the controller's value from it
        return "controller.grasp.desired_normal_forces"
    if path in ("scenario.person.stiffness", "scenario.person.damping", "scenario.person.excursion"):
        return path.removeprefix("scenario.")
    if path == HANDOVER_PATH:  # the person's let-go, drawn per replicate (nuisance "handover")
        return "handover.release"
    raise ValueError(f"{path}: cannot vary per world (it changes the build)")


def per_world_target(path: str) -> tuple[bool, str | None]:
    """``(True, name)`` for a path :func:`world_param` allows per world, ``(False, None)`` for one of the build."""
    try:
        return True, world_param(path)
    except ValueError:
        return False, None


#: The config paths the nuisance seeds set (:data:`~wamhand_warp.sweep.spec.NUISANCE_SOURCES`): the
#: person's push seed, and the hand-over's release window (its end drawn per replicate).
PERSON_SEED_PATH = "scenario.push.seed"
HANDOVER_PATH = "scenario.handover.release"


def noise_key(variant: dict) -> int:
    """The sensor-noise stream key of a variant's world: its ``noise`` nuisance seed, 0 (the key of a lone
    ``wamhand run``) where the base config's noise holds; a variant without nuisance seeds (made before
    they existed) keeps its row seed."""
    nuisance = variant.get("nuisance")
    if nuisance is None:
        return int(variant["seed"])
    return 0 if nuisance.get("noise") is None else int(nuisance["noise"])


def handover_release(cfg: ExperimentCfg, seed: int) -> tuple[float, float]:
    """The release window a ``handover`` nuisance seed draws: the start as configured (the grasp's force
    regulation starts then in every world of a batch), the end ``release[1] + U(-j, j)`` with ``j =
    handover.release_jitter``, kept in (start + 10 % of the window, grasp.end]."""
    ho = cfg.scenario.handover
    lo, hi = (float(x) for x in ho.release)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x4A0D]))
    end = hi + float(rng.uniform(-ho.release_jitter, ho.release_jitter))
    return (lo, float(min(max(end, lo + 0.1 * (hi - lo)), float(cfg.scenario.grasp.end))))


def with_nuisance(cfg: ExperimentCfg, variant: dict) -> ExperimentCfg:
    """``cfg`` with the variant's nuisance seeds where drawn: ``person`` as the person's push seed,
    ``handover`` as its own let-go end (:func:`handover_release`)."""
    from wamhand_warp import config as cfgmod

    nuisance = variant.get("nuisance") or {}
    if nuisance.get("person") is not None:
        cfg = cfgmod.replace_path(cfg, PERSON_SEED_PATH, int(nuisance["person"]))
    if nuisance.get("handover") is not None:
        cfg = cfgmod.replace_path(cfg, HANDOVER_PATH, handover_release(cfg, int(nuisance["handover"])))
    return cfg


def seed_columns(variant: dict, cfg: ExperimentCfg) -> dict[str, int]:
    """The nuisance seeds a row ran with, as its ``seed.noise`` / ``seed.person`` / ``seed.handover``
    columns (``seed.handover`` 0: the configured release)."""
    from wamhand_warp import config as cfgmod

    handover = (variant.get("nuisance") or {}).get("handover")
    return {"noise": noise_key(variant), "person": int(cfgmod.get_path(cfg, PERSON_SEED_PATH)),
            "handover": 0 if handover is None else int(handover)}  # fmt: skip


def batch_of_variants(base: ExperimentCfg, variant_cfgs: list[ExperimentCfg], keys: list[int] | None = None) -> CaseStudy:
    """A :class:`CaseStudy` with one world per variant config (all built from ``base``).

    Variants may differ only in paths :func:`world_param` allows per world; world k then gets
    variant k's values as per-world arrays (no rebuild, no recompile). ``keys`` (e.g. variant ids)
    set each world's sensor-noise stream, so a variant draws the same noise alone or in any batch.

    Raises:
        ValueError: a variant differs from ``base`` in a field that cannot vary per world.
    """
    from wamhand_warp import config as cfgmod

    n = len(variant_cfgs)
    if n < 1:
        raise ValueError("variants: expected at least one variant, got 0")
    flat_base = cfgmod.to_dict(base)
    targets: dict[str, str] = {}
    for i, v in enumerate(variant_cfgs):
        diff = _diff_paths(flat_base, cfgmod.to_dict(v))
        bad = []
        for path in sorted(p for p in diff if not p.startswith("sim.")):
            ok, target = per_world_target(path)
            if not ok:
                bad.append(path)
            elif target is not None:
                targets[path] = target
        if bad:
            raise ValueError(f"variant {i}: {', '.join(bad)} cannot vary per world (one build per distinct value)")
    cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, world_count=n))
    case = CaseStudy(cfg, noise_keys=keys)
    for path, target in sorted(targets.items()):
        values = [cfgmod.get_path(v, path) for v in variant_cfgs]
        case.set_world_param(target, np.asarray(values, dtype=np.float64))
    from wamhand_warp.tasks.case_study import scenario as sc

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
