"""The committed MJCF matches the robot tables, and its kinematics match the published DH table."""

import math

import mujoco
import numpy as np
import pytest

from wamhand_warp.model import mjcf

from wamhand_warp.model import robot


def _model():
    return mujoco.MjModel.from_xml_path(str(mjcf.asset_path()))


def test_committed_asset_matches_generator():
    """Regenerate the MJCF from wamhand_warp.model.robot and compare it with the packaged file."""
    assert mjcf.asset_path().read_text() == mjcf.robot_mjcf(), "run `python -m wamhand_warp.model.mjcf`"


def test_tool_plate_pose_matches_dh_table():
    """Check the tool-plate pose of the MJCF against the DH table at 50 random configurations to 1e-6 m."""
    m = _model()
    d = mujoco.MjData(m)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool_plate")
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(robot.WAM_JOINT_LOWER, robot.WAM_JOINT_UPPER)
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        t = robot.wam_forward_kinematics(q)[-1]
        np.testing.assert_allclose(d.site_xpos[sid], t[:3, 3], atol=1e-6)
        np.testing.assert_allclose(d.site_xmat[sid].reshape(3, 3), t[:3, :3], atol=1e-6)


def test_zero_pose_tool_plate_height():
    """Put the tool plate 0.9109 m above frame 0 with the arm straight up (published DH, d7 = 0.0609)."""
    t = robot.wam_forward_kinematics(np.zeros(7))[-1]
    np.testing.assert_allclose(t[:3, 3], [0.0, 0.0, 0.9109], atol=1e-12)


def test_finger_tip_frames_match_barrett_dh():
    """Check each finger's tip site of the MJCF against Barrett's finger DH at random joint angles."""
    m = _model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(2)
    palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "bh_palm")
    for _ in range(10):
        spread = rng.uniform(0, math.pi)
        inner = rng.uniform(0, robot.INNER_RANGE[1])
        outer = rng.uniform(0, robot.OUTER_RANGE[1])
        d.qpos[:] = 0
        d.qpos[7:15] = [spread, inner, outer, spread, inner, outer, inner, outer]
        mujoco.mj_kinematics(m, d)
        r_w, p_w = d.xmat[palm].reshape(3, 3), d.xpos[palm]
        for f in range(3):
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"f{f + 1}_tip")
            local = r_w.T @ (d.site_xpos[sid] - p_w)
            tip = robot.finger_frames(f, spread if f < 2 else 0.0, inner, outer)[3]
            np.testing.assert_allclose(local, tip[:3, 3], atol=1e-6)


def test_masses_and_limits():
    """Give the arm libbarrett's link masses, the hand 1.202 kg, and the published joint stops."""
    m = _model()
    name = lambda b: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)  # noqa: E731
    masses = {name(b): m.body_mass[b] for b in range(m.nbody)}
    for i in range(7):
        assert masses[f"wam_link{i + 1}"] == pytest.approx(robot.WAM_LINK_MASS[i], rel=1e-9)
    hand = sum(v for k, v in masses.items() if k.startswith("bh_"))
    assert hand == pytest.approx(0.60858 + 2 * 0.14109 + 3 * (0.062139 + 0.04166), rel=1e-9)  # 1.202 kg (facts 2.5)
    assert masses["ft_sensor"] == pytest.approx(0.136)
    for i in range(7):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"wam_j{i + 1}")
        np.testing.assert_allclose(m.jnt_range[j], [robot.WAM_JOINT_LOWER[i], robot.WAM_JOINT_UPPER[i]])
        assert m.dof_armature[m.jnt_dofadr[j]] == pytest.approx(robot.WAM_ARMATURE[i], rel=1e-5)


def test_link_inertia_is_published_inertia_rotated():
    """Check link 3's inertia about its COM in DH frame 3 equals the libbarrett tensor."""
    m = _model()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wam_link3")
    # world inertia from the body's principal axes, then into DH frame 3 (q = 0)
    r_i = d.ximat[b].reshape(3, 3)
    inertia_world = r_i @ np.diag(m.body_inertia[b]) @ r_i.T
    r3 = robot.wam_forward_kinematics(np.zeros(7))[2][:3, :3]
    ixx, iyy, izz, ixy, ixz, iyz = robot.WAM_LINK_INERTIA[2]
    expected = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    np.testing.assert_allclose(r3.T @ inertia_world @ r3, expected, atol=1e-7)
    com = r3.T @ (d.xipos[b] - robot.wam_forward_kinematics(np.zeros(7))[2][:3, 3])
    np.testing.assert_allclose(com, robot.WAM_LINK_COM[2], atol=1e-9)


def test_finger_coupling_is_one_third():
    """Couple each outer joint to its inner joint at the published 125:375 ratio."""
    import mujoco

    m = _model()
    assert m.neq == 4  # the spread coupling and the three TorqueSwitch couplings
    for k in (1, 2, 3):
        e = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"f{k}_coupling")
        np.testing.assert_allclose(m.eq_data[e][:5], [0, 1 / 3, 0, 0, 0], atol=1e-9)


def test_spread_joints_are_one_motor():
    """F1 and F2 spread are geared to one motor: f2_spread = f1_spread (mirrored hinge axes, so the fingers
    move symmetrically); a torque on F1's spread alone moves both knuckles by the same angle."""
    import mujoco

    m = _model()
    e = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "spread_coupling")
    j1, j2 = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"f{k}_spread") for k in (1, 2))
    assert (m.eq_obj1id[e], m.eq_obj2id[e]) == (j2, j1)
    np.testing.assert_allclose(m.eq_data[e][:5], [0, 1, 0, 0, 0], atol=0)
    np.testing.assert_allclose(m.jnt_axis[j1], -m.jnt_axis[j2], atol=1e-12)  # mirrored: same angle = symmetric
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.qfrc_applied[m.jnt_dofadr[j1]] = 0.01  # opens F1's spread
    for _ in range(300):
        mujoco.mj_step(m, d)
    q1, q2 = d.qpos[m.jnt_qposadr[j1]], d.qpos[m.jnt_qposadr[j2]]
    assert q1 > 0.01 and abs(q2 - q1) < 1e-3 * q1
