"""Kinematics of the WAM 7-DOF and of the BarrettHand fingers, as ``@wp.func`` helpers (+ 2 kernels).

Conventions (all from :mod:`wamhand_warp.model.robot`):

* WAM: standard (distal) DH, ``T(i-1 -> i) = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; joint i turns
  about ``z_{i-1}``; frame 0 is the arm base (J1/J2 intersection, z up). Frame 7 is the tool plate.
* Hand base frame W = tool plate + ``robot.HAND_MOUNT_POS`` along z7, rotated ``HAND_MOUNT_YAW``
  about z7. The F/T sensing frame has W's origin (tool-side face of the 12 mm sensor disc) and W's
  axes, so its pose equals W's.
* Fingers: Barrett modified DH ``T(i-1 -> i) = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``,
  frames 1 (knuckle), 2 (inner link), 3 (outer link), 4 (fingertip, on the pad side) in W;
  ``theta1 = r * spread - j * pi/2``, so the spread joint turns about ``r * z1`` (thumb: r = 0, no
  spread joint). Joint i of the finger turns about ``z_i`` (modified DH).
* Controller-side finger model: ONE actuated coordinate per finger, the inner joint; the outer joint
  follows ``outer = robot.FINGER_COUPLING * inner`` (TorqueSwitch before breakaway).

Rotations are ``wp.mat33`` (active, frame axes in columns), positions ``wp.vec3``; velocities are
world (base) components. Jacobians are the geometric Jacobian ``[v; omega] = J qd`` of the origin
of the frame named.
"""

from __future__ import annotations

import math

import warp as wp

from wamhand_warp.model import robot

__all__: list[str] = []

# Constant-range loops stay loops (unrolled nested loops make CPU compiles slow).
wp.set_module_options({"max_unroll": 1})

vec7f = wp.types.vector(length=7, dtype=wp.float32)
mat67f = wp.types.matrix(shape=(6, 7), dtype=wp.float32)

WAM_DH_A = wp.constant(vec7f(*[float(v) for v in robot.WAM_DH[:, 0]]))
WAM_DH_ALPHA = wp.constant(vec7f(*[float(v) for v in robot.WAM_DH[:, 1]]))
WAM_DH_D = wp.constant(vec7f(*[float(v) for v in robot.WAM_DH[:, 2]]))
HAND_MOUNT_POS = wp.constant(wp.vec3(*[float(v) for v in robot.HAND_MOUNT_POS]))
HAND_MOUNT_YAW = wp.constant(float(robot.HAND_MOUNT_YAW))

FINGER_R = wp.constant(wp.vec3(*[float(v) for v in robot.HAND_R]))
FINGER_J = wp.constant(wp.vec3(*[float(v) for v in robot.HAND_J]))
HAND_AW = wp.constant(float(robot.HAND_AW))
HAND_A1 = wp.constant(float(robot.HAND_A1))
HAND_A2 = wp.constant(float(robot.HAND_A2))
HAND_A3 = wp.constant(float(robot.HAND_A3))
HAND_D3 = wp.constant(float(robot.HAND_D3))
HAND_DW = wp.constant(float(robot.HAND_DW))
HAND_PHI2 = wp.constant(float(robot.HAND_PHI2))
HAND_PHI3 = wp.constant(float(robot.HAND_PHI3))
FINGER_COUPLING = wp.constant(float(robot.FINGER_COUPLING))
HALF_PI = wp.constant(0.5 * math.pi)

#: Rows of the arm-frame output of ``evaluate_arm_kinematics_kernel``: DH frames 1..7 (7 = tool
#: plate), then the hand base W, then the F/T sensing frame.
ARM_FRAME_COUNT = 9
ARM_FRAME_W = 7
ARM_FRAME_SENSOR = 8


# --------------------------------------------------------------------------------------------------
# small helpers (kept here, not in spatial.py, which another module owns)
# --------------------------------------------------------------------------------------------------


@wp.func
def skew3(v: wp.vec3) -> wp.mat33:
    """Return S(v), the matrix with S(v) x = v x x."""
    return wp.mat33(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)


@wp.func
def rot_x(a: float) -> wp.mat33:
    c = wp.cos(a)
    s = wp.sin(a)
    return wp.mat33(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


@wp.func
def rot_z(a: float) -> wp.mat33:
    c = wp.cos(a)
    s = wp.sin(a)
    return wp.mat33(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


@wp.func
def mat_col(m: wp.mat33, j: int) -> wp.vec3:
    return wp.vec3(m[0, j], m[1, j], m[2, j])


@wp.func
def quat_rotation_paper(eta: float, eps: wp.vec3) -> wp.mat33:
    """Return R(Q) = (eta^2 - eps.eps) I + 2 eps eps^T + 2 eta S(eps) (ERRATA item 2).

    Quadratic in Q, so for a non-unit Q it is |Q|^2 times a rotation (this is the extension used for
    the gradient of the potential (9)).
    """
    return (eta * eta - wp.dot(eps, eps)) * wp.identity(n=3, dtype=float) + 2.0 * wp.outer(
        eps, eps
    ) + 2.0 * eta * skew3(eps)


@wp.func
def quat_lbar_col(eta: float, eps: wp.vec3, k: int) -> wp.vec3:
    """Return column k (0..3) of Lbar(Q) = 2 [-eps, eta I3 + S(eps)] (ERRATA item 1: omega world)."""
    if k == 0:
        return -2.0 * eps
    e = wp.vec3(0.0, 0.0, 0.0)
    e[k - 1] = 1.0
    return 2.0 * (eta * e + wp.cross(eps, e))


# --------------------------------------------------------------------------------------------------
# WAM
# --------------------------------------------------------------------------------------------------


@wp.func
def wam_dh_step(rot: wp.mat33, pos: wp.vec3, i: int, q_i: float):
    """Return frame i+1 (rotation, origin) from frame i, standard DH row i (0-based) at angle q_i."""
    a = WAM_DH_A[i]
    c = wp.cos(q_i)
    s = wp.sin(q_i)
    pos_next = pos + rot * wp.vec3(a * c, a * s, WAM_DH_D[i])
    rot_next = rot * rot_z(q_i) * rot_x(WAM_DH_ALPHA[i])
    return rot_next, pos_next


@wp.func
def wam_hand_base(rot7: wp.mat33, pos7: wp.vec3):
    """Return the hand base frame W (= F/T sensing frame pose) from the tool-plate frame 7."""
    return rot7 * rot_z(HAND_MOUNT_YAW), pos7 + rot7 * HAND_MOUNT_POS


@wp.func
def wam_kinematics(q: vec7f, qd: vec7f):
    """Return (R_W, p_W, J, Jdot) of the hand base frame W in arm frame 0.

    J (6x7) is the geometric Jacobian of W's origin, ``[v_W; omega] = J qd``, column i =
    ``[z_{i-1} x (p_W - p_{i-1}); z_{i-1}]``. Jdot is its exact time derivative along qd:
    ``zdot_{i-1} = omega_{i-1} x z_{i-1}`` and ``d/dt (p_W - p_{i-1}) = v_W - v_{i-1}``, with the
    link angular velocities and origin velocities propagated outwards. ``Jdot qd`` is the
    velocity-product acceleration of W.
    """
    rot = wp.identity(n=3, dtype=float)
    pos = wp.vec3(0.0, 0.0, 0.0)
    omega = wp.vec3(0.0, 0.0, 0.0)
    vel = wp.vec3(0.0, 0.0, 0.0)
    # frame i-1 data for each joint i: axis, origin, axis rate, origin velocity
    axes = mat67f()
    for i in range(7):
        z = mat_col(rot, 2)
        for r in range(3):
            axes[r, i] = z[r]
            axes[r + 3, i] = pos[r]
        rot, pos_next = wam_dh_step(rot, pos, i, q[i])
        omega = omega + z * qd[i]
        vel = vel + wp.cross(omega, pos_next - pos)
        pos = pos_next
    rot_w, pos_w = wam_hand_base(rot, pos)
    vel_w = vel + wp.cross(omega, pos_w - pos)

    # second pass: columns and their rates, re-propagating omega_{i-1} and v_{i-1}
    jac = mat67f()
    jdot = mat67f()
    om = wp.vec3(0.0, 0.0, 0.0)
    v_prev = wp.vec3(0.0, 0.0, 0.0)
    p_prev = wp.vec3(0.0, 0.0, 0.0)
    for i in range(7):
        z = wp.vec3(axes[0, i], axes[1, i], axes[2, i])
        p_i = wp.vec3(axes[3, i], axes[4, i], axes[5, i])
        v_i = v_prev + wp.cross(om, p_i - p_prev)
        zdot = wp.cross(om, z)
        lin = wp.cross(z, pos_w - p_i)
        lin_dot = wp.cross(zdot, pos_w - p_i) + wp.cross(z, vel_w - v_i)
        for r in range(3):
            jac[r, i] = lin[r]
            jac[r + 3, i] = z[r]
            jdot[r, i] = lin_dot[r]
            jdot[r + 3, i] = zdot[r]
        om = om + z * qd[i]
        v_prev = v_i
        p_prev = p_i
    return rot_w, pos_w, jac, jdot


# --------------------------------------------------------------------------------------------------
# fingers
# --------------------------------------------------------------------------------------------------


@wp.func
def finger_base_frame(finger: int, spread: float):
    """Return Barrett frame 1 (knuckle) of ``finger`` (0, 1, 2 = F1, F2, thumb) in W.

    ``spread`` is the finger's own spread joint value (unused for the thumb, r = 0).
    """
    r = FINGER_R[finger]
    theta1 = r * spread - FINGER_J[finger] * HALF_PI
    return rot_z(theta1), wp.vec3(r * HAND_AW, 0.0, HAND_DW)


@wp.func
def finger_link_frames(rot1: wp.mat33, pos1: wp.vec3, inner: float, outer: float):
    """Return frames 2, 3, 4 (rotation, origin pairs) from frame 1, Barrett modified DH."""
    rot1x = rot1 * rot_x(HALF_PI)
    pos2 = pos1 + rot1x * wp.vec3(HAND_A1, 0.0, 0.0)
    rot2 = rot1x * rot_z(inner + HAND_PHI2)
    pos3 = pos2 + rot2 * wp.vec3(HAND_A2, 0.0, 0.0)
    rot3 = rot2 * rot_z(outer + HAND_PHI3)
    pos4 = pos3 + rot3 * wp.vec3(HAND_A3, HAND_D3, 0.0)
    rot4 = rot3 * rot_x(-HALF_PI)
    return rot2, pos2, rot3, pos3, rot4, pos4


@wp.func
def finger_tip_jacobian(finger: int, spread: float, inner: float, outer: float):
    """Return (p_tip, j_spread, j_inner, j_outer): tip (frame 4 origin) position in W and its columns.

    Uncoupled position Jacobian relative to the palm, W components: ``pdot_tip = j_s sd + j_i id +
    j_o od``; ``j_s = r z1 x (p - o1)`` is zero for the thumb.
    """
    rot1, pos1 = finger_base_frame(finger, spread)
    rot2, pos2, rot3, pos3, rot4, pos4 = finger_link_frames(rot1, pos1, inner, outer)
    j_s = FINGER_R[finger] * wp.cross(mat_col(rot1, 2), pos4 - pos1)
    j_i = wp.cross(mat_col(rot2, 2), pos4 - pos2)
    j_o = wp.cross(mat_col(rot3, 2), pos4 - pos3)
    return pos4, j_s, j_i, j_o


@wp.func
def finger_tip_coupled(finger: int, spread: float, inner: float):
    """Return (p_tip, j, dj) for the one-coordinate finger (outer = FINGER_COUPLING * inner).

    ``j = d p_tip / d inner = j_inner + c j_outer`` (W components, spread held) and
    ``dj = d j / d inner`` analytically: with z2, o2 fixed, ``d/dq [z2 x (p - o2)] = z2 x j`` and
    ``d/dq [z3 x (p - o3)] = z2 x z3 x (p - o3) + z3 x (j - z2 x (o3 - o2))`` (z3 = z2 here since
    alpha_2 = 0, kept general). So ``Jdot qd = dj * qd^2`` along the coupled coordinate.
    """
    c = FINGER_COUPLING
    rot1, pos1 = finger_base_frame(finger, spread)
    rot2, pos2, rot3, pos3, rot4, pos4 = finger_link_frames(rot1, pos1, inner, c * inner)
    z2 = mat_col(rot2, 2)
    z3 = mat_col(rot3, 2)
    j = wp.cross(z2, pos4 - pos2) + c * wp.cross(z3, pos4 - pos3)
    dz3 = wp.cross(z2, z3)
    do3 = wp.cross(z2, pos3 - pos2)
    dj = wp.cross(z2, j) + c * (wp.cross(dz3, pos4 - pos3) + wp.cross(z3, j - do3))
    return pos4, j, dj


# --------------------------------------------------------------------------------------------------
# evaluation kernels (outputs for logging, tests and the palm state)
# --------------------------------------------------------------------------------------------------


@wp.kernel
def evaluate_arm_kinematics_kernel(
    arm_q: wp.array2d[wp.float32],  # (world_count, 7) [rad]
    arm_qd: wp.array2d[wp.float32],  # (world_count, 7) [rad/s]
    # outputs
    frames: wp.array2d[wp.transform],  # (world_count, ARM_FRAME_COUNT) in arm frame 0
    jacobian: wp.array3d[wp.float32],  # (world_count, 6, 7) of W's origin, frame-0 components
    jacobian_dot_qd: wp.array2d[wp.float32],  # (world_count, 6) [m/s^2, rad/s^2]
):
    """Write DH frames 1..7, W and the F/T sensing frame, J of W and Jdot qd, one world per thread."""
    w = wp.tid()
    q = vec7f()
    qd = vec7f()
    for i in range(7):
        q[i] = arm_q[w, i]
        qd[i] = arm_qd[w, i]
    rot = wp.identity(n=3, dtype=float)
    pos = wp.vec3(0.0, 0.0, 0.0)
    for i in range(7):
        rot, pos = wam_dh_step(rot, pos, i, q[i])
        frames[w, i] = wp.transform(pos, wp.quat_from_matrix(rot))
    rot_w, pos_w, jac, jdot = wam_kinematics(q, qd)
    tw = wp.transform(pos_w, wp.quat_from_matrix(rot_w))
    frames[w, ARM_FRAME_W] = tw
    frames[w, ARM_FRAME_SENSOR] = tw
    for r in range(6):
        acc = float(0.0)
        for c in range(7):
            jacobian[w, r, c] = jac[r, c]
            acc += jdot[r, c] * qd[c]
        jacobian_dot_qd[w, r] = acc


@wp.kernel
def evaluate_finger_kinematics_kernel(
    hand_q: wp.array2d[wp.float32],  # (world_count, 8) [rad], robot.HAND_JOINT_NAMES order
    # outputs
    frames: wp.array3d[wp.transform],  # (world_count, 3, 4): frames 1..4 of each finger, in W
    tip_jacobian: wp.array4d[wp.float32],  # (world_count, 3, 3, 3): [finger, xyz, (spread, inner, outer)]
    tip_jacobian_coupled: wp.array3d[wp.float32],  # (world_count, 3, 3): [finger, xyz] d p_tip/d inner
    tip_jacobian_coupled_derivative: wp.array3d[wp.float32],  # (world_count, 3, 3): d^2 p_tip/d inner^2
):
    """Write the finger frames in W and the fingertip position Jacobians relative to the palm.

    The full Jacobian uses the measured outer joint; the coupled one (and its derivative w.r.t. the
    inner joint) assumes outer = inner / 3 and ignores the measured outer joint.
    """
    w, f = wp.tid()
    spread = float(0.0)
    inner = float(0.0)
    outer = float(0.0)
    if f == 0:
        spread = hand_q[w, 0]
        inner = hand_q[w, 1]
        outer = hand_q[w, 2]
    elif f == 1:
        spread = hand_q[w, 3]
        inner = hand_q[w, 4]
        outer = hand_q[w, 5]
    else:
        inner = hand_q[w, 6]
        outer = hand_q[w, 7]
    rot1, pos1 = finger_base_frame(f, spread)
    rot2, pos2, rot3, pos3, rot4, pos4 = finger_link_frames(rot1, pos1, inner, outer)
    frames[w, f, 0] = wp.transform(pos1, wp.quat_from_matrix(rot1))
    frames[w, f, 1] = wp.transform(pos2, wp.quat_from_matrix(rot2))
    frames[w, f, 2] = wp.transform(pos3, wp.quat_from_matrix(rot3))
    frames[w, f, 3] = wp.transform(pos4, wp.quat_from_matrix(rot4))
    p, j_s, j_i, j_o = finger_tip_jacobian(f, spread, inner, outer)
    pc, jc, djc = finger_tip_coupled(f, spread, inner)
    for r in range(3):
        tip_jacobian[w, f, r, 0] = j_s[r]
        tip_jacobian[w, f, r, 1] = j_i[r]
        tip_jacobian[w, f, r, 2] = j_o[r]
        tip_jacobian_coupled[w, f, r] = jc[r]
        tip_jacobian_coupled_derivative[w, f, r] = djc[r]
