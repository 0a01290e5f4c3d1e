"""The engine seam: engine-independent raw signals, one row per world.

Every engine (Newton today, plain MuJoCo C later) fills an :class:`EngineSignals` after each
physics step; sensors and controller read nothing else. All arrays are ``wp.array`` on the engine's
device, float32, shaped ``(world_count, ...)``. Quaternions are Warp's ``(x, y, z, w)`` order
(the paper writes ``{eta, eps}`` = ``(w, x, y, z)``). Everything is in the world frame unless said.

Contact slots: each world has ``MAX_CONTACTS`` slots; ``contact_count[w]`` of them are valid, the
rest are zero with ``contact_pad = -1``. Only contacts between the hand and the object are reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

#: Per-world contact slots between the hand and the object.
MAX_CONTACTS = 32
# Pad ids (finger 1, finger 2, thumb, palm; PAD_NONE: a hand link without a pad), defined in model.names.
from wamhand_warp.model.names import PAD_COUNT, PAD_FINGER1, PAD_FINGER2, PAD_NONE, PAD_PALM, PAD_THUMB  # noqa: E402, F401


@dataclass
class EngineSignals:
    """Raw per-world signals written by an engine after each step (views are stable: bind once)."""

    world_count: int
    time: wp.array  # (world_count,) float32 [s], simulation time of each world
    arm_q: wp.array2d  # (world_count, 7) [rad]
    arm_qd: wp.array2d  # (world_count, 7) [rad/s]
    hand_q: wp.array2d  # (world_count, 8) [rad], order robot.HAND_JOINT_NAMES
    hand_qd: wp.array2d  # (world_count, 8) [rad/s]
    contact_count: wp.array  # (world_count,) int32
    contact_pad: wp.array2d  # (world_count, MAX_CONTACTS) int32: PAD_* of the hand body touched
    contact_point: wp.array2d  # (world_count, MAX_CONTACTS) vec3 [m], on the hand surface
    contact_normal: wp.array2d  # (world_count, MAX_CONTACTS) vec3, unit, from the hand into the object
    contact_force_n: wp.array2d  # (world_count, MAX_CONTACTS) float32 [N] >= 0, normal force of hand on object
    contact_force_t: wp.array2d  # (world_count, MAX_CONTACTS) vec3 [N], tangential force of hand on object
    pad_pose: wp.array2d  # (world_count, PAD_COUNT) transform: outer-link frame 3 of each finger; hand base W for the palm
    wrist_wrench: wp.array2d  # (world_count, 6) [N, N m]: wrench of the hand on the arm through the F/T sensor,
    #                            world components, moment about the sensor origin
    sensor_pose: wp.array  # (world_count,) transform: F/T sensing frame in the world
    palm_pose: wp.array  # (world_count,) transform: hand base frame W in the world
    object_pose: wp.array  # (world_count,) transform: object body frame in the world
    object_twist: wp.array2d  # (world_count, 6): [linear velocity of the object frame origin, angular velocity], world
    env_force: wp.array  # (world_count,) float32 [N]: normal force of the table and floor on the object

    @classmethod
    def allocate(cls, world_count: int, device) -> "EngineSignals":
        """Allocate zeroed signals for ``world_count`` worlds on ``device``."""
        z = lambda shape, dtype=wp.float32: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        w = world_count
        pad = wp.full((w, MAX_CONTACTS), PAD_NONE, dtype=wp.int32, device=device)
        return cls(
            world_count=w,
            time=z(w),
            arm_q=z((w, 7)),
            arm_qd=z((w, 7)),
            hand_q=z((w, 8)),
            hand_qd=z((w, 8)),
            contact_count=z(w, wp.int32),
            contact_pad=pad,
            contact_point=z((w, MAX_CONTACTS), wp.vec3),
            contact_normal=z((w, MAX_CONTACTS), wp.vec3),
            contact_force_n=z((w, MAX_CONTACTS)),
            contact_force_t=z((w, MAX_CONTACTS), wp.vec3),
            pad_pose=z((w, PAD_COUNT), wp.transform),
            wrist_wrench=z((w, 6)),
            sensor_pose=z(w, wp.transform),
            palm_pose=z(w, wp.transform),
            object_pose=z(w, wp.transform),
            object_twist=z((w, 6)),
            env_force=z(w),
        )


def pad_forces(signals: EngineSignals):
    """(world_count, PAD_COUNT) engine normal force per pad [N] (finger 1, finger 2, thumb, palm),
    summed over the contact slots; a host-side reduction for records and checks."""

    return pad_force_sums(signals.contact_pad.numpy(), signals.contact_force_n.numpy())


def pad_force_sums(contact_pad, contact_force_n):
    """(..., PAD_COUNT) normal force per pad [N] from contact slots (..., MAX_CONTACTS) of pad ids and
    normal forces (any leading dims: worlds, or time x worlds)."""
    import numpy as np

    pad = np.asarray(contact_pad)
    fn = np.asarray(contact_force_n, dtype=np.float64)
    return np.stack([(fn * (pad == p)).sum(axis=-1) for p in range(PAD_COUNT)], axis=-1)
