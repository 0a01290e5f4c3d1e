"""The breakaway task's descriptor (``TASK``). Cheap to import (no Warp): the build loads when called."""

from __future__ import annotations

from wamhand_warp.tasks.breakaway.series import METRICS, PER_WORLD, RECORD_BYTES_PER_WORLD_SAMPLE, SERIES
from wamhand_warp.tasks.descriptor import Task

def _config():
    from wamhand_warp.tasks.breakaway.cfg import BreakawayCfg

    return BreakawayCfg


def _build(cfg, world_params=None, noise_keys=None):
    from wamhand_warp.tasks.breakaway.ramp import BreakawayRun

    return BreakawayRun(cfg, world_params=world_params, noise_keys=noise_keys)


def _world_param(path: str):
    if path in PER_WORLD:
        return PER_WORLD[path]
    raise ValueError(f"{path}: cannot vary per world in the breakaway task (per world: {', '.join(PER_WORLD)})")


def _chunks(base, chunk_size: int, names=(), *, mujoco_log=None):
    from wamhand_warp.tasks.breakaway.sweep import BreakawayChunks

    return BreakawayChunks(base, chunk_size, names, mujoco_log=mujoco_log)


def _write_outputs(out, cfg, result, **kwargs):
    from wamhand_warp.tasks.breakaway.outputs import write_outputs

    return write_outputs(out, cfg, result, **kwargs)


def _preflight(cfg) -> None:
    from wamhand_warp.model.scene import initial_configuration

    initial_configuration(cfg.scene)  # the set-up IK: an unreachable scene is one line before any build


TASK = Task(
    name="breakaway",
    doc="the case study's grasp, wrist held: a torque ramps about an axis until the object turns 1 deg; vs the margin's capacity",
    config=_config,
    series=SERIES,
    metrics=METRICS,
    outcome="no held / not held: the breakaway torque and its ratio to the margin's capacity are the result",
    figures="wamhand_warp.tasks.breakaway.figures",
    build=_build,
    world_param=_world_param,
    chunks=_chunks,
    write_outputs=_write_outputs,
    preflight=_preflight,
    record_bytes=(RECORD_BYTES_PER_WORLD_SAMPLE, 0),
    table_note=("breakaway: the torque when the turn reached turn_deg (at: when); capacity: the margin's, at the sensed contacts (pure: "
                "without the carried load); true: at the engine's contacts (ground truth); ratio = breakaway / capacity; "
                "-: none (no turn within the ramp)"),
    sweep="wamhand_warp.tasks.breakaway.sweep",
)
