"""Set-up geometry of the case-study grasp (NumPy, run once at scene build, never per step).

* :func:`solve_arm_ik` places the hand base frame W at a target pose by damped least squares on the
  DH model of :mod:`wamhand_warp.model.robot` (a set-up tool; the controller's CLIK is the run-time IK).
* :func:`finger_contact_angle` finds the inner-joint angle (outer = inner/3) at which a finger's
  pad capsule touches a plane face of the object, so the scene can start with the fingers on the
  object and the fingertips symmetric about its centre, as in the paper's Fig. 2.
"""

from __future__ import annotations

import math

import numpy as np

from wamhand_warp.model import robot

#: Pad capsule of the outer link in frame 3 (must match wamhand_warp.model.mjcf): segment x in [0.02, 0.048]
#: at y = D3 - radius, radius 8 mm.
PAD_CAPSULE_X = (0.02, 0.048)
PAD_CAPSULE_RADIUS = 0.008


def hand_base_pose(q: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """Return the 4x4 pose of the hand base frame W for arm joints ``q`` (base = pose of DH frame 0)."""
    base = np.eye(4) if base is None else base
    return base @ robot.wam_forward_kinematics(q)[-1] @ robot.hand_base_in_tool_plate()


def _pose_error(t: np.ndarray, target: np.ndarray) -> np.ndarray:
    dp = target[:3, 3] - t[:3, 3]
    r_err = target[:3, :3] @ t[:3, :3].T
    # axis-angle vector of r_err (small and large angles)
    angle = math.acos(max(-1.0, min(1.0, (np.trace(r_err) - 1) / 2)))
    if angle < 1e-9:
        w = np.zeros(3)
    else:
        w = np.array([r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]])
        w *= angle / (2 * math.sin(angle)) if angle < math.pi - 1e-6 else 1.0
    return np.concatenate([dp, w])


def solve_arm_ik(
    target: np.ndarray,
    q0: np.ndarray,
    base: np.ndarray | None = None,
    *,
    iterations: int = 300,
    damping: float = 1e-3,
    rest_weight: float = 1e-2,
) -> np.ndarray:
    """Return arm joints that put W at ``target`` (4x4), starting from ``q0``, within the joint stops.

    Raises:
        ValueError: the target is not reached to 1e-6 m / 1e-6 rad (out of reach or outside the stops).
    """
    q = np.array(q0, dtype=float)
    lo, hi = robot.WAM_JOINT_LOWER + 0.05, robot.WAM_JOINT_UPPER - 0.05
    eps = 1e-6
    for it in range(iterations):
        t = hand_base_pose(q, base)
        e = _pose_error(t, target)
        if np.linalg.norm(e) < 1e-9:
            break
        jac = np.zeros((6, robot.ARM_DOF_COUNT))
        for i in range(robot.ARM_DOF_COUNT):
            dq = np.zeros(robot.ARM_DOF_COUNT)
            dq[i] = eps
            jac[:, i] = (_pose_error(t, hand_base_pose(q + dq, base)) - _pose_error(t, hand_base_pose(q - dq, base))) / (
                2 * eps
            )
        # DLS step on the task + a small pull toward q0 in the null space (keeps the elbow where asked)
        jj = jac @ jac.T + damping * np.eye(6)
        step = jac.T @ np.linalg.solve(jj, e)
        null = np.eye(robot.ARM_DOF_COUNT) - jac.T @ np.linalg.solve(jj, jac)
        if it < iterations // 2:  # then polish on the task alone
            step += rest_weight * null @ (np.asarray(q0) - q)
        q = np.clip(q + step, lo, hi)
    err = _pose_error(hand_base_pose(q, base), target)
    if np.linalg.norm(err) > 1e-6:
        raise ValueError(f"arm IK: target pose not reached (residual {np.linalg.norm(err):.3g}); out of reach or joint stops")
    return q


def pad_capsule_segment(finger: int, inner: float, spread: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Return the two end points of a finger's pad capsule axis in W, for inner angle (outer coupled)."""
    t3 = robot.finger_frames(finger, spread, inner, inner * robot.FINGER_COUPLING)[2]
    y = robot.HAND_D3 - PAD_CAPSULE_RADIUS
    a = t3[:3, :3] @ np.array([PAD_CAPSULE_X[0], y, 0.0]) + t3[:3, 3]
    b = t3[:3, :3] @ np.array([PAD_CAPSULE_X[1], y, 0.0]) + t3[:3, 3]
    return a, b


def finger_contact_angle(finger: int, half_width: float, spread: float = 0.0) -> float:
    """Inner-joint angle at which the finger's pad capsule first touches the face ``|y_W| = half_width``.

    Fingers 1 and 2 close from the -y side toward +y, the thumb from +y toward -y, so the face is
    ``y = -half_width`` for fingers 1, 2 and ``y = +half_width`` for the thumb.
    """
    sign = -1.0 if finger < 2 else 1.0

    def gap(inner: float) -> float:
        a, b = pad_capsule_segment(finger, inner, spread)
        # distance of the capsule surface to the face, measured toward the object (+ means not touching)
        return min(sign * (a[1] - sign * half_width), sign * (b[1] - sign * half_width)) - PAD_CAPSULE_RADIUS

    lo, hi = robot.INNER_RANGE[0] + 1e-6, robot.INNER_RANGE[1]
    if gap(lo) <= 0.0:
        raise ValueError(f"object half width {half_width:.4g} m: the open hand already overlaps the object")
    if gap(hi) > 0.0:
        raise ValueError(f"object half width {half_width:.4g} m: too small, the closed finger does not reach it")
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def finger_contact_angle_on(finger: int, distance, spread: float = 0.0, samples: int = 33) -> float:
    """Inner-joint angle at which the finger's pad capsule first touches a surface given by its signed
    distance ``distance(points (..., 3) in W) -> (...)`` [m] (< 0 inside), sampled at ``samples`` points
    of the pad's 28 mm axis (0.9 mm apart: on a side of 4 cm radius the gap between samples is under
    3 micrometres).

    Raises:
        ValueError: the open hand already overlaps the object, or the closed finger does not reach it.
    """
    t = np.linspace(0.0, 1.0, samples)[:, None]

    def gap(inner: float) -> float:
        a, b = pad_capsule_segment(finger, inner, spread)
        return float(np.min(distance(a[None, :] + t * (b - a)[None, :]))) - PAD_CAPSULE_RADIUS

    lo = robot.INNER_RANGE[0] + 1e-6
    if gap(lo) <= 0.0:
        raise ValueError("too big for the open hand: the open fingers already overlap it")
    # the first touch along the closing sweep (a pad can pass a small or curved object and leave it again)
    hi = None
    for ang in np.linspace(lo, robot.INNER_RANGE[1], 121)[1:]:
        if gap(float(ang)) <= 0.0:
            hi = float(ang)
            break
        lo = float(ang)
    if hi is None:
        raise ValueError("too small for the pads: the closed finger does not reach it")
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def contact_height(finger: int, inner: float, spread: float = 0.0) -> float:
    """Height (z in W) of the touching end of the pad capsule at the contact angle."""
    a, b = pad_capsule_segment(finger, inner, spread)
    sign = -1.0 if finger < 2 else 1.0
    return float(a[2] if sign * a[1] > sign * b[1] else b[2])
