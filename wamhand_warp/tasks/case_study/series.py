"""What the case study records: its time series (dims, units) and the per-sample sizes the memory
estimate counts (:func:`wamhand_warp.io.limits.run_bytes`).

The names, dims and units are those of ``timeseries.h5`` and of :func:`wamhand_warp.simulate`'s
Dataset; ``world`` is the batch's world index. The label coordinates of the dims (pad, finger,
component, ...) are :data:`wamhand_warp.io.timeseries.LABELS`.
"""

from __future__ import annotations

from wamhand_warp.tasks.descriptor import Series

_W = ("time", "world")

#: name -> dims and unit of the case study's time series.
SERIES: dict[str, Series] = {
    "true_force": Series(dims=(*_W, "pad"), unit="N", doc="engine normal force per pad (ground truth)"),
    "tactile_force": Series(dims=(*_W, "pad"), unit="N", doc="tactile estimate of the normal force per pad"),
    "desired_force": Series(dims=(*_W, "finger"), unit="N", doc="desired normal force per finger"),
    "interaction_wrench": Series(dims=(*_W, "component"), unit="N | N m", doc="h_h - h_comp, base frame (Fig. 5)"),
    "ft_wrench": Series(dims=(*_W, "component"), unit="N | N m", doc="the wrist F/T reading"),
    "clik_error": Series(dims=(*_W, "clik_component"), unit="m | rad", doc="CLIK task error (Fig. 6)"),
    "object_pose_error": Series(dims=(*_W, "error_component"), unit="m | rad", doc="object pose error (Fig. 7)"),
    "object_pose": Series(dims=(*_W, "pose_component"), unit="m | quaternion xyzw", doc="object pose (ground truth)"),
    "palm_pose": Series(dims=(*_W, "pose_component"), unit="m | quaternion xyzw", doc="measured palm pose"),
    "push_wrench": Series(dims=(*_W, "component"), unit="N | N m", doc="the person's wrench on the object"),
    "hand_target_offset": Series(dims=(*_W, "axis"), unit="m", doc="the person's hand target excursion (arm model)"),
    "env_force": Series(dims=_W, unit="N", doc="table force on the object"),
    "arm_q": Series(dims=(*_W, "arm_joint"), unit="rad", doc="WAM joint angles"),
    "hand_q": Series(dims=(*_W, "hand_joint"), unit="rad", doc="hand joint angles"),
    "body_q": Series(dims=(*_W, "body", "pose_component"), unit="m | quaternion xyzw", doc="body poses (scene record)"),
    "contact_point": Series(dims=(*_W, "contact", "axis"), unit="m", doc="contact points (scene record)"),
    "contact_force": Series(dims=(*_W, "contact", "axis"), unit="N", doc="the hand's force on the object per contact"),
    "contact_count": Series(dims=_W, unit="1", doc="contacts in use"),
    "tactile_pressure": Series(dims=(*_W, "pad", "cell"), unit="N/cm^2", doc="tactile cell pressures (scene record)"),
    # the grasp margin (control/margin.py), from the controller's sensed contacts and wrenches
    "grasp_margin": Series(dims=_W, unit="1", doc="1 - load / capacity of the worst grasp axis"),
    "grasp_load": Series(dims=(*_W, "grasp_axis"), unit="N m | N", doc="load per grasp-frame direction"),
    "grasp_capacity": Series(dims=(*_W, "grasp_axis"), unit="N m | N", doc="capacity per grasp-frame direction"),
    "grasp_worst_axis": Series(dims=_W, unit="1", doc="index of the worst grasp axis"),
    # ground truth (engine contacts, control/true_margin.py): the margin there and each pad's friction usage
    "true_grasp_margin": Series(dims=_W, unit="1", doc="the grasp margin at the true contacts (ground truth)"),
    "true_grasp_load": Series(dims=(*_W, "grasp_axis"), unit="N m | N", doc="load at the true contacts"),
    "true_grasp_capacity": Series(dims=(*_W, "grasp_axis"), unit="N m | N", doc="capacity at the true contacts"),
    "true_pad_friction_usage": Series(dims=(*_W, "finger"), unit="1", doc="tangential / (mu normal) per pad"),
    "true_worst_pad": Series(dims=_W, unit="1", doc="index of the pad nearest sliding"),
}

#: The derived record: name -> (values per world and sample, bytes per value). Kept in step with
#: :meth:`CaseStudy.recorder` by tests/tasks/test_task.py (a real record's shapes and dtypes).
RECORD_FIELDS = {
    "true_force": (4, 8), "tactile_force": (4, 4), "desired_force": (3, 4), "interaction_wrench": (6, 8),
    "ft_wrench": (6, 4), "clik_error": (9, 4), "object_pose_error": (6, 8), "object_pose": (7, 8),
    "palm_pose": (7, 8), "push_wrench": (6, 8), "hand_target_offset": (3, 8), "env_force": (1, 4),
    "arm_q": (7, 4), "hand_q": (8, 4), "grasp_margin": (1, 8), "grasp_load": (6, 8), "grasp_capacity": (6, 8),
    "grasp_worst_axis": (1, 4), "true_grasp_margin": (1, 8), "true_grasp_load": (6, 8),
    "true_grasp_capacity": (6, 8), "true_pad_friction_usage": (3, 8), "true_worst_pad": (1, 4),
}  # fmt: skip
#: Extra derived fields when the scene is recorded (world counts <= ``limits.SCENE_MAX_WORLDS``).
SCENE_FIELDS = {"body_q": (19 * 7, 4), "contact_point": (32 * 3, 4), "contact_force": (32 * 3, 4),
                "contact_count": (1, 4), "tactile_pressure": (4 * 24, 4)}  # fmt: skip
RECORD_BYTES_PER_WORLD_SAMPLE = sum(n * b for n, b in RECORD_FIELDS.values())
SCENE_BYTES_PER_WORLD_SAMPLE = sum(n * b for n, b in SCENE_FIELDS.values())

#: The keys of a record that the recording reads (besides the figures' time series, for its plots).
RECORDING_KEYS = ("time", "body_q", "body_names", "contact_point", "contact_force", "contact_count", "tactile_pressure",
                  "true_force", "tactile_force", "desired_force", "interaction_wrench", "clik_error",
                  "object_pose_error", "push_wrench")  # fmt: skip

__all__ = ["RECORDING_KEYS", "RECORD_FIELDS", "SCENE_FIELDS", "SERIES"]
