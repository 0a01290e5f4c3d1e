"""The case study's task descriptor (``TASK``): the paper's section IV experiment, declared once.

Cheap to import (no Warp): the config class, the build and the outputs load when called.
"""

from __future__ import annotations

from wamhand_warp.tasks.case_study.series import (
    RECORD_BYTES_PER_WORLD_SAMPLE,
    RECORDING_KEYS,
    SCENE_BYTES_PER_WORLD_SAMPLE,
    SERIES,
)
from wamhand_warp.tasks.descriptor import Metric, Task

_FINGERS = "per finger (finger1, finger2, thumb)"

#: The summary's per-world metrics (summary.json ``worlds[k]``; a sweep row's columns).
METRICS = {
    "held": Metric(unit="bool", doc="neither dropped nor twisted since the grasp is established (None: not judged)"),
    "dropped": Metric(unit="bool", doc="lost contact (< 0.05 N for > 0.1 s) or moved > 10 mm in the palm"),
    "twisted": Metric(unit="bool", doc="in-hand rotation above 5 deg"),
    "diverged": Metric(unit="bool", doc="the world's simulation blew up (its metrics are masked)"),
    "grasp_force_rms_error_n": Metric(unit="N", doc=f"RMS normal-force error in the grasp window, {_FINGERS}"),
    "carry_force_rms_error_n": Metric(unit="N", doc=f"RMS normal-force error during the motion, {_FINGERS}"),
    "tactile_estimate_rms_error_n": Metric(unit="N", doc=f"RMS tactile estimate error vs the true force, {_FINGERS}"),
    "object_slip_m": Metric(unit="m", doc="largest object displacement in the palm (ground truth)"),
    "object_twist_deg_max": Metric(unit="deg", doc="largest in-hand rotation (ground truth)"),
    "y_error_max_m": Metric(unit="m", doc="largest object position error along the stiff y axis"),
    "table_contact_time_s": Metric(unit="s", doc="first table contact"),
    "table_press_force_n": Metric(unit="N", doc="mean table force while pressed"),
    "min_normal_force_motion_n": Metric(unit="N", doc=f"least true normal force during the motion, {_FINGERS}"),
    "steady_orientation_error_deg": Metric(unit="deg", doc="object orientation error at the end"),
    "grasp_margin_min": Metric(unit="1", doc="least grasp margin (1 - load / capacity) and when (grasp_margin_min_time_s)"),
    "grasp_margin_deficit_s": Metric(unit="s", doc="integral of the sensed overload max(0, -margin) over the grasp window"),
    "true_grasp_margin_min": Metric(unit="1", doc="least grasp margin at the engine's contacts (ground truth)"),
    "pad_friction_usage_max": Metric(unit="1", doc="largest pad friction usage sum|f_t| / (mu sum f_n) (ground truth), "
                                                   "its pad in pad_friction_usage_worst_pad"),
    "pad_saturated_s": Metric(unit="s", doc="time some pad sits at its friction cone, usage >= 0.99 (ground truth)"),
}


def _config():
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    return ExperimentCfg


def _build(cfg, world_params=None, noise_keys=None):
    from wamhand_warp.tasks.case_study.study import CaseStudy

    extra = {k: v for k, v in (("world_params", world_params), ("noise_keys", noise_keys)) if v is not None}
    return CaseStudy(cfg, **extra)


def _world_param(path: str):
    from wamhand_warp.tasks.case_study.variants import world_param

    return world_param(path)


def _chunks(base, chunk_size: int, names=(), *, mujoco_log=None):
    from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks

    return CaseStudyChunks(base, chunk_size, names, mujoco_log=mujoco_log)


def _write_outputs(out, cfg, result, **kwargs):
    from wamhand_warp.tasks.case_study.outputs import write_outputs

    return write_outputs(out, cfg, result, **kwargs)


def _preflight(cfg) -> None:
    from wamhand_warp.tasks.case_study.preflight import check_before_build

    check_before_build(cfg)


def _sweep_params():
    from wamhand_warp.tasks.case_study.sweep_params import SWEEP_PARAMS

    return SWEEP_PARAMS


TASK = Task(
    name="case_study",
    doc="the paper's case study: grasp 0-24 s, quintic transport with a person pushing 24-40 s, table press",
    config=_config,
    series=SERIES,
    metrics=METRICS,
    outcome="held = neither dropped (lost contact, or slid > 10 mm) nor twisted (> 5 deg), from the grasp's first tare",
    figures="wamhand_warp.tasks.case_study.figures",
    build=_build,
    world_param=_world_param,
    chunks=_chunks,
    write_outputs=_write_outputs,
    preflight=_preflight,
    sweep_params=_sweep_params,
    record_bytes=(RECORD_BYTES_PER_WORLD_SAMPLE, SCENE_BYTES_PER_WORLD_SAMPLE),
    recording_keys=RECORDING_KEYS,
    sweep="wamhand_warp.tasks.case_study.sweep_chunks",
)
