"""Low-level joint servos of the robot, as on the real WAM and BarrettHand (one launch, all worlds).

Arm: joint PD on the references plus model-based gravity compensation, as libbarrett's
``joint_position_control`` with its gravity term: ``tau = sat_pd(Kp (q_r - q) + Kd (qd_r - qd)) + tau_g(q)``,
the PD part saturated to libbarrett's control-signal limit, the sum to the joints' physical ceiling. ``tau_g`` is computed from the DH model and the link inertials of
:mod:`wamhand_warp.model.robot` (F/T sensor and hand lumped into link 7 with the fingers at their nominal
pose), i.e. the robot's own model, not the simulator's state.

Hand: each finger's puck is a position servo on the inner joint (the outer joint follows through the
TorqueSwitch coupling, which the simulator enforces); the spread puck servos both spread joints.
"""

import warp as wp

from wamhand_warp.kernels.torqueswitch import torqueswitch_references


@wp.func
def _dh(a: float, alpha: float, d: float, theta: float) -> wp.mat44:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct = wp.cos(theta)
    st = wp.sin(theta)
    ca = wp.cos(alpha)
    sa = wp.sin(alpha)
    return wp.mat44(
        ct, -st * ca, st * sa, a * ct,
        st, ct * ca, -ct * sa, a * st,
        0.0, sa, ca, d,
        0.0, 0.0, 0.0, 1.0,
    )  # fmt: skip


@wp.kernel
def joint_servo_kernel(
    arm_q: wp.array2d[wp.float32],  # (world_count, 7) measured arm joints [rad]
    arm_qd: wp.array2d[wp.float32],  # (world_count, 7) [rad/s]
    hand_q: wp.array2d[wp.float32],  # (world_count, 8) [rad], order robot.HAND_JOINT_NAMES
    hand_qd: wp.array2d[wp.float32],  # (world_count, 8) [rad/s]
    arm_q_ref: wp.array2d[wp.float32],  # (world_count, 7) [rad]
    arm_qd_ref: wp.array2d[wp.float32],  # (world_count, 7) [rad/s]
    hand_q_ref: wp.array2d[wp.float32],  # (world_count, 8) [rad]; only spread and inner entries are used
    dh: wp.array2d[wp.float32],  # (7, 3) a, alpha, d
    link_mass_com: wp.array2d[wp.float32],  # (7, 4) mass, com (frame i); link 7 includes F/T + hand
    base_rot: wp.array[wp.mat33],  # (world_count,) orientation of DH frame 0 in the world
    arm_kp: wp.array2d[wp.float32],  # (world_count, 7) [N m/rad]
    arm_kd: wp.array2d[wp.float32],  # (world_count, 7) [N m s/rad]
    arm_limit: wp.array2d[wp.float32],  # (world_count, 7) PD saturation [N m]
    arm_ceiling: wp.array2d[wp.float32],  # (world_count, 7) total torque saturation [N m]
    hand_kp: wp.array2d[wp.float32],  # (world_count, 4) [N m/rad]: finger 1, 2, thumb inner; spread
    hand_kd: wp.array2d[wp.float32],  # (world_count, 4) [N m s/rad]
    hand_limit: wp.array2d[wp.float32],  # (world_count, 4) [N m]
    gravity: float,  # [m/s^2], > 0
    gravity_comp: int,  # 1: add tau_g
    torqueswitch: int,  # 1: TorqueSwitch servo law (outer joints driven), 0: rigid coupling in the model
    breakaway: wp.array2d[wp.float32],  # (world_count, 3) TorqueSwitch breakaway torque [N m]
    outer_kp: wp.array2d[wp.float32],  # (world_count, 3) outer-joint servo [N m/rad]
    outer_kd: wp.array2d[wp.float32],  # (world_count, 3) [N m s/rad]
    torque_mode: wp.array2d[wp.int32],  # (world_count, 3) 1: the finger's puck in torque mode
    fixed_torque: wp.array2d[wp.float32],  # (world_count, 3) inner-joint torque in torque mode [N m]
    # outputs
    tau: wp.array2d[wp.float32],  # (world_count, 15) joint torques: arm 7, hand 8 (HAND_JOINT_NAMES order)
    ts_engaged: wp.array2d[wp.int32],  # (world_count, 3) clutch state, updated in place (1 engaged)
    ts_break_motor: wp.array2d[wp.float32],  # (world_count, 3) motor position at breakaway [rad], in place
):
    w = wp.tid()
    # forward kinematics: origins and z axes of frames 0..7, COMs of links 1..7 (frame 0 coordinates)
    t = wp.identity(n=4, dtype=wp.float32)
    origins = wp.matrix(shape=(8, 3), dtype=wp.float32)
    axes = wp.matrix(shape=(8, 3), dtype=wp.float32)
    coms = wp.matrix(shape=(7, 3), dtype=wp.float32)
    for i in range(8):
        if i > 0:
            c = wp.vec4(link_mass_com[i - 1, 1], link_mass_com[i - 1, 2], link_mass_com[i - 1, 3], 1.0)
            pc = t * c
            coms[i - 1, 0] = pc[0]
            coms[i - 1, 1] = pc[1]
            coms[i - 1, 2] = pc[2]
        origins[i, 0] = t[0, 3]
        origins[i, 1] = t[1, 3]
        origins[i, 2] = t[2, 3]
        axes[i, 0] = t[0, 2]
        axes[i, 1] = t[1, 2]
        axes[i, 2] = t[2, 2]
        if i < 7:
            t = t * _dh(dh[i, 0], dh[i, 1], dh[i, 2], arm_q[w, i])
    # world "up" in frame 0 coordinates
    up = wp.transpose(base_rot[w]) * wp.vec3(0.0, 0.0, 1.0)
    for j in range(7):
        tau_g = float(0.0)
        if gravity_comp != 0:
            o = wp.vec3(origins[j, 0], origins[j, 1], origins[j, 2])
            z = wp.vec3(axes[j, 0], axes[j, 1], axes[j, 2])
            for b in range(j, 7):
                cb = wp.vec3(coms[b, 0], coms[b, 1], coms[b, 2])
                tau_g += link_mass_com[b, 0] * gravity * wp.dot(up, wp.cross(z, cb - o))
        pd = arm_kp[w, j] * (arm_q_ref[w, j] - arm_q[w, j]) + arm_kd[w, j] * (arm_qd_ref[w, j] - arm_qd[w, j])
        tau[w, j] = wp.clamp(wp.clamp(pd, -arm_limit[w, j], arm_limit[w, j]) + tau_g, -arm_ceiling[w, j], arm_ceiling[w, j])
    # hand: inner joints (1, 4, 6), spread (0, 3), outer (2, 5, 7) passive
    for f in range(3):
        k = 1
        if f == 1:
            k = 4
        if f == 2:
            k = 6
        u = hand_kp[w, f] * (hand_q_ref[w, k] - hand_q[w, k]) - hand_kd[w, f] * hand_qd[w, k]
        if torque_mode[w, f] == 1:
            # force regulation off: a constant inner-joint torque (with the puck's velocity damping, zero
            # at rest); the outer link held at a third of the measured inner angle (clutch engaged)
            ui = fixed_torque[w, f] - hand_kd[w, f] * hand_qd[w, k]
            tau[w, 7 + k] = wp.clamp(ui, -hand_limit[w, f], hand_limit[w, f])
            if torqueswitch == 0:
                tau[w, 7 + k + 1] = 0.0
            else:
                qo_r = hand_q[w, k] / 3.0
                uo = outer_kp[w, f] * (qo_r - hand_q[w, k + 1]) - outer_kd[w, f] * hand_qd[w, k + 1]
                tau[w, 7 + k + 1] = wp.clamp(uo, -hand_limit[w, f], hand_limit[w, f])
        elif torqueswitch == 0:
            tau[w, 7 + k] = wp.clamp(u, -hand_limit[w, f], hand_limit[w, f])
            tau[w, 7 + k + 1] = 0.0
        else:
            # the puck's motor position is the inner reference; the clutch splits it (breakaway)
            qi_r, qo_r, e, mb = torqueswitch_references(
                hand_q_ref[w, k], u, breakaway[w, f], ts_engaged[w, f], ts_break_motor[w, f]
            )
            ts_engaged[w, f] = e
            ts_break_motor[w, f] = mb
            ui = hand_kp[w, f] * (qi_r - hand_q[w, k]) - hand_kd[w, f] * hand_qd[w, k]
            uo = outer_kp[w, f] * (qo_r - hand_q[w, k + 1]) - outer_kd[w, f] * hand_qd[w, k + 1]
            tau[w, 7 + k] = wp.clamp(ui, -hand_limit[w, f], hand_limit[w, f])
            tau[w, 7 + k + 1] = wp.clamp(uo, -hand_limit[w, f], hand_limit[w, f])
    for s in range(2):
        k = 3 * s
        u = hand_kp[w, 3] * (hand_q_ref[w, k] - hand_q[w, k]) - hand_kd[w, 3] * hand_qd[w, k]
        tau[w, 7 + k] = wp.clamp(u, -hand_limit[w, 3], hand_limit[w, 3])


@wp.kernel
def scatter_joint_torque_kernel(
    arm_qd_index: wp.array2d[wp.int32],  # (world_count, 7) index into joint_f
    hand_qd_index: wp.array2d[wp.int32],  # (world_count, 8)
    tau: wp.array2d[wp.float32],  # (world_count, 15) arm 7, hand 8
    # outputs
    joint_f: wp.array[wp.float32],  # (joint_dof_count,) Newton generalized forces, robot dofs overwritten
):
    w, j = wp.tid()
    if j < 7:
        joint_f[arm_qd_index[w, j]] = tau[w, j]
    else:
        joint_f[hand_qd_index[w, j - 7]] = tau[w, j]
