"""WAM and finger kinematics (kernels/kinematics.py) against robot.py's NumPy FK and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from wamhand_warp.model import robot
from wamhand_warp.control.clik import arm_kinematics, finger_kinematics


def quat_xyzw_to_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def vee(m):
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def w_frame(q):
    """Hand base frame W in frame 0 (NumPy reference)."""
    return robot.wam_forward_kinematics(q)[6] @ robot.hand_base_in_tool_plate()


def random_arm(rng, n):
    return rng.uniform(robot.WAM_JOINT_LOWER, robot.WAM_JOINT_UPPER, (n, 7))


def random_hand(rng, n):
    lo = np.array([0, 0, 0, 0, 0, 0, 0, 0.0])
    hi = np.array([np.pi, 2.44, 0.83, np.pi, 2.44, 0.83, 2.44, 0.83])
    return rng.uniform(lo, hi, (n, 8))


def finger_joints(hq):
    """(spread, inner, outer) per finger from HAND_JOINT_NAMES order (the thumb has no spread)."""
    return [(hq[0], hq[1], hq[2]), (hq[3], hq[4], hq[5]), (0.0, hq[6], hq[7])]


def test_arm_fk_matches_robot(device):
    """Compare DH frames 1..7, W and the sensor frame with robot.wam_forward_kinematics (1e-5 m, 1e-5)."""
    rng = np.random.default_rng(10)
    q = random_arm(rng, 64)
    frames = arm_kinematics(q, device=device)["frames"]
    pos_err, rot_err = 0.0, 0.0
    for i in range(64):
        ref = robot.wam_forward_kinematics(q[i])
        ref = ref + [ref[6] @ robot.hand_base_in_tool_plate()] * 2
        for f in range(9):
            pos_err = max(pos_err, np.abs(frames[i, f, :3] - ref[f][:3, 3]).max())
            rot_err = max(rot_err, np.abs(quat_xyzw_to_matrix(frames[i, f, 3:]) - ref[f][:3, :3]).max())
    assert pos_err < 1e-5, pos_err
    assert rot_err < 1e-5, rot_err
    # the DH check of the facts file: q = 0 puts the tool plate at z = 0.9109
    tool = arm_kinematics(np.zeros(7), device=device)["frames"][0, 6]
    np.testing.assert_allclose(tool[:3], [0, 0, 0.9109], atol=1e-6)


def test_arm_jacobian_matches_finite_differences(device):
    """Compare J of W with central differences of the NumPy FK (position and rotation)."""
    rng = np.random.default_rng(11)
    q = random_arm(rng, 64)
    jac = arm_kinematics(q, device=device)["jacobian"]
    h = 1e-6
    err = 0.0
    for i in range(64):
        t0 = w_frame(q[i])
        fd = np.zeros((6, 7))
        for c in range(7):
            e = np.zeros(7)
            e[c] = h
            tp, tm = w_frame(q[i] + e), w_frame(q[i] - e)
            fd[:3, c] = (tp[:3, 3] - tm[:3, 3]) / (2 * h)
            fd[3:, c] = vee((tp[:3, :3] - tm[:3, :3]) / (2 * h) @ t0[:3, :3].T)
        err = max(err, np.abs(jac[i] - fd).max())
    assert err < 1e-5, err


def test_arm_jacobian_dot_qd_matches_finite_differences(device):
    """Compare Jdot qd with the FD acceleration of W along q(t) = q + qd t (qdd = 0)."""
    rng = np.random.default_rng(12)
    q = random_arm(rng, 64)
    qd = rng.normal(size=(64, 7))
    jdq = arm_kinematics(q, qd, device=device)["jacobian_dot_qd"]
    h = 1e-4
    err, scale = 0.0, 0.0
    for i in range(64):
        def omega(t, hh=1e-5):
            tp, tm = w_frame(q[i] + qd[i] * (t + hh)), w_frame(q[i] + qd[i] * (t - hh))
            t0 = w_frame(q[i] + qd[i] * t)
            return vee((tp[:3, :3] - tm[:3, :3]) / (2 * hh) @ t0[:3, :3].T)

        p = [w_frame(q[i] + qd[i] * s)[:3, 3] for s in (-h, 0.0, h)]
        lin = (p[2] - 2 * p[1] + p[0]) / h**2
        ang = (omega(h) - omega(-h)) / (2 * h)
        ref = np.concatenate([lin, ang])
        err = max(err, np.abs(jdq[i] - ref).max())
        scale = max(scale, np.abs(ref).max())
    assert err < 1e-5 * scale, (err, scale)


def test_finger_fk_matches_robot(device):
    """Compare finger frames 1..4 in W with robot.finger_frames (1e-6 m)."""
    rng = np.random.default_rng(13)
    hq = random_hand(rng, 64)
    frames = finger_kinematics(hq, device=device)["frames"]
    err = 0.0
    for i in range(64):
        for f, (s, a, b) in enumerate(finger_joints(hq[i])):
            ref = robot.finger_frames(f, s, a, b)
            for k in range(4):
                err = max(err, np.abs(frames[i, f, k, :3] - ref[k][:3, 3]).max())
                err = max(err, np.abs(quat_xyzw_to_matrix(frames[i, f, k, 3:]) - ref[k][:3, :3]).max())
    assert err < 1e-6, err


def test_finger_tip_jacobians_match_finite_differences(device):
    """Compare the tip Jacobian (spread, inner, outer), the coupled column and its derivative with FD."""
    rng = np.random.default_rng(14)
    hq = random_hand(rng, 64)
    out = finger_kinematics(hq, device=device)
    h = 1e-6
    c = robot.FINGER_COUPLING

    def tip(f, s, a, b):
        return robot.finger_frames(f, s, a, b)[3][:3, 3]

    def coupled(f, s, a, hh=1e-6):
        return (tip(f, s, a + hh, c * (a + hh)) - tip(f, s, a - hh, c * (a - hh))) / (2 * hh)

    err = 0.0
    for i in range(64):
        for f, (s, a, b) in enumerate(finger_joints(hq[i])):
            fd = np.stack(
                [
                    (tip(f, s + h, a, b) - tip(f, s - h, a, b)) / (2 * h),
                    (tip(f, s, a + h, b) - tip(f, s, a - h, b)) / (2 * h),
                    (tip(f, s, a, b + h) - tip(f, s, a, b - h)) / (2 * h),
                ],
                axis=1,
            )
            err = max(err, np.abs(out["tip_jacobian"][i, f] - fd).max())
            err = max(err, np.abs(out["tip_jacobian_coupled"][i, f] - coupled(f, s, a)).max())
            dd = (coupled(f, s, a + 1e-4) - coupled(f, s, a - 1e-4)) / 2e-4
            err = max(err, np.abs(out["tip_jacobian_coupled_derivative"][i, f] - dd).max())
    assert err < 1e-5, err
    # the thumb has no spread joint
    assert np.all(out["tip_jacobian"][:, 2, :, 0] == 0.0)


def test_world_independence(device):
    """Perturb world k's joints: only world k's kinematics change."""
    rng = np.random.default_rng(15)
    q = random_arm(rng, 5)
    qd = rng.normal(size=(5, 7))
    a = arm_kinematics(q, qd, device=device)
    q2 = q.copy()
    q2[2, 3] += 0.1
    b = arm_kinematics(q2, qd, device=device)
    for key in a:
        diff = np.abs(a[key] - b[key]).reshape(5, -1).max(axis=1)
        assert diff[2] > 1e-3 and np.all(np.delete(diff, 2) == 0.0)


def test_shape_validation():
    """Reject wrong-length joint arrays with a ValueError naming the input."""
    with pytest.raises(ValueError, match=r"arm_q/arm_qd: expected shape \(world_count, 7\)"):
        arm_kinematics(np.zeros((2, 6)))
    with pytest.raises(ValueError, match=r"hand_q: expected shape \(world_count, 8\)"):
        finger_kinematics(np.zeros((2, 7)))
