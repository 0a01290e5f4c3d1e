"""Second-order closed-loop inverse kinematics (26)-(27) for the WAM + BarrettHand (section IV).

See :class:`Clik`; kernels in :mod:`wamhand_warp.kernels.clik` and :mod:`wamhand_warp.kernels.kinematics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp._checks import check_array as _check_array
from wamhand_warp.config import Bounds, check_fields
from wamhand_warp.kernels import clik as k
from wamhand_warp.kernels import kinematics as kin

__all__ = ["JOINT_COUNT", "TASK_COUNT", "Clik", "ClikCfg", "arm_kinematics", "finger_kinematics"]

JOINT_COUNT = k.JOINT_COUNT
TASK_COUNT = k.TASK_COUNT


@dataclass(kw_only=True, frozen=True)
class ClikCfg:
    """Configuration of the second-order CLIK (values copied into per-world arrays)."""

    kv: Annotated[tuple[float, ...], Bounds(gt=0.0, le=1e5, unit="1/s")] = (40.0,) * 9
    """K_v, diagonal, length 9: wrist linear (3), wrist angular (3), finger normals (3) [1/s]. > 0."""

    ke: Annotated[tuple[float, ...], Bounds(gt=0.0, le=1e7, unit="1/s^2")] = (400.0,) * 9
    """K_e, diagonal, length 9, same order [1/s^2]. > 0. The orientation error is vec(Q~) ~ theta/2,
    so the wrist orientation behaves like stiffness K_e/2."""

    ks: Annotated[float, Bounds(gt=0.0, le=1e4, unit="1/s")] = 5.0
    """k_s of (27): null-space velocity decay rate [1/s]. > 0."""

    damping_max: Annotated[float, Bounds(ge=0.0, le=10.0)] = 0.04
    """lambda_max of the arm's damped least squares (J mixes m and rad: unit of J). >= 0."""

    manipulability_threshold: Annotated[float, Bounds(gt=0.0, le=10.0)] = 0.01
    """w_0: the arm damping is on where sqrt(det(J_h J_h^T)) < w_0. > 0."""

    finger_damping_max: Annotated[float, Bounds(ge=0.0, le=1.0, unit="m/rad")] = 0.005
    """lambda_max of each finger's 1-D pseudo-inverse [m/rad]. >= 0."""

    finger_threshold: Annotated[float, Bounds(gt=0.0, le=1.0, unit="m/rad")] = 0.005
    """The finger damping is on where |n_j . dp_tip/dq_j| < this [m/rad]. > 0."""

    arm_limit_margin: Annotated[float, Bounds(ge=0.0, unit="rad")] = 0.05
    """q_r is kept in [WAM_JOINT_LOWER + margin, WAM_JOINT_UPPER - margin] [rad]. >= 0."""

    finger_limit_margin: Annotated[float, Bounds(ge=0.0, unit="rad")] = 0.0
    """The inner-joint references are kept in INNER_RANGE shrunk by this [rad]. >= 0."""

    spread: Annotated[float, Bounds(ge=robot.SPREAD_RANGE[0], le=robot.SPREAD_RANGE[1], unit="rad")] = 0.0
    """Spread of fingers 1 and 2 held during the task [rad] (the paper keeps it at 0), in SPREAD_RANGE."""

    dt: Annotated[float, Bounds(gt=0.0, le=0.1, unit="s")] = 0.002
    """Integration step [s] (arm rate 500 Hz). > 0."""

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("kv", "ke"):
            if len(getattr(self, name)) != TASK_COUNT:
                raise ValueError(f"{name}: expected length {TASK_COUNT}, got length {len(getattr(self, name))}")
        half_arm = 0.5 * float(np.min(robot.WAM_JOINT_UPPER - robot.WAM_JOINT_LOWER))
        if not (math.isfinite(self.arm_limit_margin) and 0.0 <= self.arm_limit_margin < half_arm):
            raise ValueError(
                f"arm_limit_margin: expected 0 <= margin < {half_arm:g} rad, got {self.arm_limit_margin}"
            )
        half_inner = 0.5 * (robot.INNER_RANGE[1] - robot.INNER_RANGE[0])
        if not (math.isfinite(self.finger_limit_margin) and 0.0 <= self.finger_limit_margin < half_inner):
            got = self.finger_limit_margin
            raise ValueError(f"finger_limit_margin: expected 0 <= margin < {half_inner:g} rad, got {got}")


class Clik:
    """Second-order CLIK with null-space damping, (27), all worlds in one launch per step.

        qdd_r = J^+ (vdot_r + K_v e_v + K_e e_p - Jdot qd_r) - N_J (Ndot_J + k_s) qd_r
        qd_r += dt qdd_r;   q_r += dt qd_r   (semi-implicit Euler), then joint-limit clamp

    with J = blockdiag(J_h, J_f^n): J_h the 6x7 geometric Jacobian of the hand base frame W (origin
    velocity, angular velocity, arm frame 0 components), J_fj^n = n_j^T J_fj^p for the one-coordinate
    finger (inner joint, outer = inner/3). e_p = [p_r - p_W; vec(Q_r * Q_e^-1) (shortest branch);
    s_r - n . p_tip], e_v = v_r - J qd_r. J^+ is damped least squares, switched on below a
    manipulability threshold; Ndot_J is analytic with the damping held constant over a step (see
    :mod:`wamhand_warp.kernels.clik`). Joint limits: q_r clamped to the stops shrunk by a margin, the
    velocity into the stop zeroed.

    State ``q_r``, ``qd_r`` (world_count, 10): 7 arm joints then the inner joints of F1, F2, thumb.
    Outputs (overwritten each step): ``arm_q_ref``, ``arm_qd_ref``, ``arm_qdd_ref`` (world_count, 7);
    ``hand_q_ref``, ``hand_qd_ref`` (world_count, 8) in robot.HAND_JOINT_NAMES order (spread = the held
    spread, outer = inner/3); ``task_error``, ``task_velocity_error`` (world_count, 9) before the step;
    ``manipulability`` (world_count,).

    Args:
        world_count: number of worlds.
        cfg: configuration; gains are copied into per-world arrays (see :meth:`set_gains`).
        device: Warp device.
    """

    def __init__(self, cfg: ClikCfg | None, world_count: int, *, device=None) -> None:
        if not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an int >= 1, got {world_count!r}")
        self.cfg = cfg if cfg is not None else ClikCfg()
        self.world_count = world_count
        self.device = wp.get_device(device)
        c, w, d = self.cfg, world_count, self.device

        def per_world(value, n=None):
            shape = (w,) if n is None else (w, n)
            host = np.broadcast_to(np.asarray(value, dtype=np.float32), shape).copy()
            return wp.array(host, dtype=wp.float32, device=d)

        self.kv = per_world(c.kv, TASK_COUNT)
        self.ke = per_world(c.ke, TASK_COUNT)
        self.ks = per_world(c.ks)
        self.damping_max = per_world(c.damping_max)
        self.manipulability_threshold = per_world(c.manipulability_threshold)
        self.finger_damping_max = per_world(c.finger_damping_max)
        self.finger_threshold = per_world(c.finger_threshold)
        self.spread = per_world(c.spread)
        inner_lo = robot.INNER_RANGE[0] + c.finger_limit_margin
        inner_hi = robot.INNER_RANGE[1] - c.finger_limit_margin
        lower = np.concatenate([robot.WAM_JOINT_LOWER + c.arm_limit_margin, [inner_lo] * 3])
        upper = np.concatenate([robot.WAM_JOINT_UPPER - c.arm_limit_margin, [inner_hi] * 3])
        self._lower_np, self._upper_np = lower, upper
        self.q_lower = per_world(lower, JOINT_COUNT)
        self.q_upper = per_world(upper, JOINT_COUNT)
        # state
        self.q_r = wp.zeros((w, JOINT_COUNT), dtype=wp.float32, device=d)
        self.qd_r = wp.zeros((w, JOINT_COUNT), dtype=wp.float32, device=d)
        # outputs
        self.arm_q_ref = wp.zeros((w, robot.ARM_DOF_COUNT), dtype=wp.float32, device=d)
        self.arm_qd_ref = wp.zeros((w, robot.ARM_DOF_COUNT), dtype=wp.float32, device=d)
        self.arm_qdd_ref = wp.zeros((w, robot.ARM_DOF_COUNT), dtype=wp.float32, device=d)
        self.hand_q_ref = wp.zeros((w, robot.HAND_DOF_COUNT), dtype=wp.float32, device=d)
        self.hand_qd_ref = wp.zeros((w, robot.HAND_DOF_COUNT), dtype=wp.float32, device=d)
        self.task_error = wp.zeros((w, TASK_COUNT), dtype=wp.float32, device=d)
        self.task_velocity_error = wp.zeros((w, TASK_COUNT), dtype=wp.float32, device=d)
        self.manipulability = wp.zeros(w, dtype=wp.float32, device=d)

    # ---------------------------------------------------------------------------------------------
    def set_gains(self, *, kv=None, ke=None, ks=None) -> None:
        """Set gains for all worlds ((9,) / scalar) or per world ((world_count, 9) / (world_count,)), > 0."""
        w = self.world_count
        table = (("kv", kv, TASK_COUNT, self.kv), ("ke", ke, TASK_COUNT, self.ke), ("ks", ks, None, self.ks))
        for name, value, n, arr in table:
            if value is None:
                continue
            a = np.asarray(value, dtype=np.float64)
            full = (w,) if n is None else (w, n)
            allowed = ((),) if n is None else ((n,),)
            if a.shape not in (*allowed, full):
                raise ValueError(f"{name}: expected shape {allowed[0]} or {full}, got {a.shape}")
            if not np.all(np.isfinite(a)) or np.any(a <= 0.0):
                raise ValueError(f"{name}: expected finite values > 0, got min {a.min():g}")
            arr.assign(np.broadcast_to(a, full).astype(np.float32))

    def reset(self, arm_q, hand_q=None, *, arm_qd=None, finger_qd=None) -> None:
        """Set q_r from measured joints (arm (world_count, 7); inner joints from hand_q (world_count, 8)).

        Velocities default to zero; values are clamped into the limits. Accepts NumPy or wp arrays.
        """
        w = self.world_count

        def host(name, x, n):
            a = x.numpy() if isinstance(x, wp.array) else np.asarray(x, dtype=np.float64)
            if a.shape != (w, n):
                raise ValueError(f"{name}: expected shape ({w}, {n}), got {a.shape}")
            return a

        q = np.zeros((w, JOINT_COUNT))
        qd = np.zeros((w, JOINT_COUNT))
        q[:, :7] = host("arm_q", arm_q, 7)
        if hand_q is not None:
            q[:, 7:] = host("hand_q", hand_q, robot.HAND_DOF_COUNT)[:, list(robot.FINGER_INNER_INDEX)]
        if arm_qd is not None:
            qd[:, :7] = host("arm_qd", arm_qd, 7)
        if finger_qd is not None:
            qd[:, 7:] = host("finger_qd", finger_qd, 3)
        q = np.clip(q, self._lower_np, self._upper_np)
        self.q_r.assign(q.astype(np.float32))
        self.qd_r.assign(qd.astype(np.float32))

    def step(
        self,
        *,
        wrist_pos_ref: wp.array,
        wrist_quat_ref: wp.array,
        wrist_twist_ref: wp.array,
        wrist_accel_ref: wp.array,
        finger_pos_ref: wp.array,
        finger_vel_ref: wp.array,
        finger_acc_ref: wp.array,
        finger_normal: wp.array,
        dt: float | None = None,
    ) -> None:
        """Advance q_r, qd_r by one step and write the joint references.

        Args:
            wrist_pos_ref: (world_count,) vec3 [m], reference of W's origin in arm frame 0.
            wrist_quat_ref: (world_count,) quat (x, y, z, w), reference orientation of W (unit).
            wrist_twist_ref, wrist_accel_ref: (world_count, 6) [linear; angular], frame 0.
            finger_pos_ref, finger_vel_ref, finger_acc_ref: (world_count, 3) reference of
                s_j = n_j . p_tip,j [m] (tip relative to W, W components) and its rates; from the
                planner's displacement x_d along the normal, s_r = n_j . r_s,j + x_d with r_s,j the
                rest (contact) tip position.
            finger_normal: (world_count, 3) vec3, unit contact normals in W components.
            dt: step [s]; default cfg.dt.
        """
        w = self.world_count
        _check_array("wrist_pos_ref", wrist_pos_ref, (w,), wp.vec3)
        _check_array("wrist_quat_ref", wrist_quat_ref, (w,), wp.quat)
        _check_array("wrist_twist_ref", wrist_twist_ref, (w, 6), wp.float32)
        _check_array("wrist_accel_ref", wrist_accel_ref, (w, 6), wp.float32)
        _check_array("finger_pos_ref", finger_pos_ref, (w, 3), wp.float32)
        _check_array("finger_vel_ref", finger_vel_ref, (w, 3), wp.float32)
        _check_array("finger_acc_ref", finger_acc_ref, (w, 3), wp.float32)
        _check_array("finger_normal", finger_normal, (w, 3), wp.vec3)
        step = self.cfg.dt if dt is None else float(dt)
        if not (math.isfinite(step) and step > 0.0):
            raise ValueError(f"dt: expected a finite value > 0 [s], got {dt}")
        wp.launch(
            k.step_clik_kernel,
            dim=w,
            inputs=[
                self.q_r,
                self.qd_r,
                wrist_pos_ref,
                wrist_quat_ref,
                wrist_twist_ref,
                wrist_accel_ref,
                finger_pos_ref,
                finger_vel_ref,
                finger_acc_ref,
                finger_normal,
                self.spread,
                self.kv,
                self.ke,
                self.ks,
                self.damping_max,
                self.manipulability_threshold,
                self.finger_damping_max,
                self.finger_threshold,
                self.q_lower,
                self.q_upper,
                step,
            ],
            outputs=[
                self.arm_q_ref,
                self.arm_qd_ref,
                self.arm_qdd_ref,
                self.hand_q_ref,
                self.hand_qd_ref,
                self.task_error,
                self.task_velocity_error,
                self.manipulability,
            ],
            device=self.device,
        )


def arm_kinematics(arm_q, arm_qd=None, *, device="cpu") -> dict[str, np.ndarray]:
    """Evaluate the WAM kinematics on NumPy inputs (world_count, 7).

    Returns "frames" (world_count, 9, 7) [p, quat x y z w] in arm frame 0: DH frames 1..7 (7 = tool
    plate), W, F/T sensing frame; "jacobian" (world_count, 6, 7) of W's origin; "jacobian_dot_qd"
    (world_count, 6).
    """
    q = np.atleast_2d(np.asarray(arm_q, dtype=np.float32))
    qd = np.zeros_like(q) if arm_qd is None else np.atleast_2d(np.asarray(arm_qd, dtype=np.float32))
    if q.shape[1:] != (7,) or qd.shape != q.shape:
        raise ValueError(f"arm_q/arm_qd: expected shape (world_count, 7), got {q.shape} and {qd.shape}")
    w = q.shape[0]
    frames = wp.zeros((w, kin.ARM_FRAME_COUNT), dtype=wp.transform, device=device)
    jac = wp.zeros((w, 6, 7), dtype=wp.float32, device=device)
    jdq = wp.zeros((w, 6), dtype=wp.float32, device=device)
    wp.launch(
        kin.evaluate_arm_kinematics_kernel,
        dim=w,
        inputs=[wp.array(q, device=device), wp.array(qd, device=device)],
        outputs=[frames, jac, jdq],
        device=device,
    )
    return {
        "frames": frames.numpy().reshape(w, -1, 7),
        "jacobian": jac.numpy(),
        "jacobian_dot_qd": jdq.numpy(),
    }


def finger_kinematics(hand_q, *, device="cpu") -> dict[str, np.ndarray]:
    """Evaluate the finger kinematics on NumPy hand joints (world_count, 8), HAND_JOINT_NAMES order.

    Returns "frames" (world_count, 3, 4, 7) Barrett frames 1..4 of each finger in W [p, quat x y z w];
    "tip_jacobian" (world_count, 3, 3, 3) [finger, xyz, (spread, inner, outer)]; "tip_jacobian_coupled"
    (world_count, 3, 3) d p_tip / d inner with outer = inner/3 (W components);
    "tip_jacobian_coupled_derivative" (world_count, 3, 3) its derivative w.r.t. the inner joint.
    """
    hq = np.atleast_2d(np.asarray(hand_q, dtype=np.float32))
    if hq.shape[1:] != (8,):
        raise ValueError(f"hand_q: expected shape (world_count, 8), got {hq.shape}")
    w = hq.shape[0]
    frames = wp.zeros((w, 3, 4), dtype=wp.transform, device=device)
    tj = wp.zeros((w, 3, 3, 3), dtype=wp.float32, device=device)
    tjc = wp.zeros((w, 3, 3), dtype=wp.float32, device=device)
    tjd = wp.zeros((w, 3, 3), dtype=wp.float32, device=device)
    wp.launch(
        kin.evaluate_finger_kinematics_kernel,
        dim=(w, 3),
        inputs=[wp.array(hq, device=device)],
        outputs=[frames, tj, tjc, tjd],
        device=device,
    )
    return {
        "frames": frames.numpy().reshape(w, 3, 4, 7),
        "tip_jacobian": tj.numpy(),
        "tip_jacobian_coupled": tjc.numpy(),
        "tip_jacobian_coupled_derivative": tjd.numpy(),
    }
