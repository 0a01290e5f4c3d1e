"""Floating-base model of the BarrettHand, eqs. (1)-(19), and the wrist compensation h_comp.

Generalized coordinates (1): ``lambda = [p_h (3), Q_h = (eta, eps) (4), q_f (8)]``, 15 in all;
``q_f`` are the 8 hand joints in ``robot.HAND_JOINT_NAMES`` order, all kept as coordinates (the
outer = inner/3 coupling is a constraint that the measured joint motion already satisfies). The
wrist frame Sigma_h is the hand base frame W (the F/T sensing frame has W's origin and axes).

Implemented forms (ERRATA):

* item 1: ``omega_h = Lbar(Q) Qdot``, ``Lbar(Q) = 2 [-eps, eta I3 + S(eps)]``, omega in world
  components; ``L_h = blockdiag(I3, Lbar)``.
* item 2: ``R(Q) = (eta^2 - eps.eps) I3 + 2 eps eps^T + 2 eta S(eps)``.
* item 3 / eq. (8): every body (palm, 2 knuckles, 3 inner, 3 outer links) enters with its full spatial
  inertia (mass, CoG offset, rotated inertia tensor), not ``diag{m I, M}`` at the wrist origin:
  ``B = sum_b J_b^T diag(m_b I3, I_b^world) J_b`` with ``J_b`` (6x15) the Jacobian of the body's
  [CoG linear velocity; angular velocity] w.r.t. lambda_dot; the quaternion columns are
  ``[Lbar_k x c_b; Lbar_k]`` (c_b = CoG offset from p_h), so ``B [0; Q; 0] = 0`` (item 4).
* C: ``C = sum_b J_b^T M_b Jdot_b + J_b^T diag(0, S(omega_b) I_b^world) J_b``; then
  ``B lambda_ddot + C lambda_dot`` is the rigid-body inertial force and ``Bdot - 2C`` is skew.
  Its component along the constraint normal [0; Q; 0] is zero (only the tangent part is meaningful,
  item 5).
* g (9): exact gradient of ``T = sum_b m_b g_a^T (p_h + R(Q) r_b)``, ``g_a = [0, 0, g]``, with the
  quadratic R(Q) of item 2 (so its radial quaternion component is that of this extension).
* item 6, full h_comp: ``h_comp = -(G_h(r_h) h_c + blockdiag(I3, Lbar/4) H_7 (B lambda_ddot +
  C lambda_dot + g))``; static form (25): ``h_comp = -(G_h(r_h) h_c + blockdiag(I3, Lbar/4) H_7 g)``.
* item 7, signs: h_h and h_comp are the wrench of the HAND ON THE ARM (what the sensor reads),
  [force; moment about p_h], world components; h_c are the forces of the fingers ON THE OBJECT at
  points r (world), so ``G_h h_c = [sum f; sum (r - p_h) x f]``. For a hand moving freely with no
  contact the measured h_h equals the full h_comp, and the impedance filter gets h_h - h_comp ~ 0.
"""

from __future__ import annotations

import warp as wp

from wamhand_warp.kernels import kinematics as kin

__all__: list[str] = []

# Constant-range loops stay loops (unrolled nested loops make CPU compiles slow).
wp.set_module_options({"max_unroll": 1})

BODY_COUNT = 9  # palm, knuckle F1, knuckle F2, inner F1/F2/F3, outer F1/F2/F3
LAMBDA_DIM = 15  # 3 + 4 + 8
INERTIA_PARAM_COUNT = 10  # mass, com xyz, Ixx Iyy Izz Ixy Ixz Iyz

vec15f = wp.types.vector(length=15, dtype=wp.float32)
mat315f = wp.types.matrix(shape=(3, 15), dtype=wp.float32)
mat1515f = wp.types.matrix(shape=(15, 15), dtype=wp.float32)


@wp.func
def _col(m: mat315f, j: int) -> wp.vec3:
    return wp.vec3(m[0, j], m[1, j], m[2, j])


@wp.func
def _set_col(m: mat315f, j: int, v: wp.vec3) -> mat315f:
    out = m
    out[0, j] = v[0]
    out[1, j] = v[1]
    out[2, j] = v[2]
    return out


@wp.func
def _finger_joint_index(finger: int, level: int) -> int:
    """Index in robot.HAND_JOINT_NAMES of ``finger``'s joint at ``level`` (1 spread, 2 inner, 3 outer)."""
    if finger == 0:
        return level - 1
    if finger == 1:
        return level + 2
    return level + 4  # thumb: inner 6, outer 7 (level 1 unused)


@wp.kernel
def compute_palm_state_kernel(
    base_pose: wp.array[wp.transform],  # (world_count,) arm frame 0 in the world
    arm_q: wp.array2d[wp.float32],  # (world_count, 7) [rad]
    arm_qd: wp.array2d[wp.float32],  # (world_count, 7) [rad/s]
    arm_qdd: wp.array2d[wp.float32],  # (world_count, 7) [rad/s^2]
    # outputs
    palm_pose: wp.array[wp.transform],  # (world_count,) hand base W in the world
    palm_twist: wp.array2d[wp.float32],  # (world_count, 6) [pdot_h; omega_h], world
    palm_accel: wp.array2d[wp.float32],  # (world_count, 6) [pddot_h; omegadot_h] = J qdd + Jdot qd
):
    """Write the pose, twist and acceleration of W from the arm joints (fixed base)."""
    w = wp.tid()
    q = kin.vec7f()
    qd = kin.vec7f()
    for i in range(7):
        q[i] = arm_q[w, i]
        qd[i] = arm_qd[w, i]
    rot_w, pos_w, jac, jdot = kin.wam_kinematics(q, qd)
    base = base_pose[w]
    rot_b = wp.quat_to_matrix(wp.transform_get_rotation(base))
    palm_pose[w] = wp.transform(
        wp.transform_point(base, pos_w), wp.normalize(wp.quat_from_matrix(rot_b * rot_w))
    )
    v = wp.vec3(0.0, 0.0, 0.0)
    om = wp.vec3(0.0, 0.0, 0.0)
    a = wp.vec3(0.0, 0.0, 0.0)
    al = wp.vec3(0.0, 0.0, 0.0)
    for c in range(7):
        col_l = wp.vec3(jac[0, c], jac[1, c], jac[2, c])
        col_a = wp.vec3(jac[3, c], jac[4, c], jac[5, c])
        dcol_l = wp.vec3(jdot[0, c], jdot[1, c], jdot[2, c])
        dcol_a = wp.vec3(jdot[3, c], jdot[4, c], jdot[5, c])
        v += col_l * qd[c]
        om += col_a * qd[c]
        a += col_l * arm_qdd[w, c] + dcol_l * qd[c]
        al += col_a * arm_qdd[w, c] + dcol_a * qd[c]
    v = rot_b * v
    om = rot_b * om
    a = rot_b * a
    al = rot_b * al
    for r in range(3):
        palm_twist[w, r] = v[r]
        palm_twist[w, r + 3] = om[r]
        palm_accel[w, r] = a[r]
        palm_accel[w, r + 3] = al[r]


@wp.kernel
def compute_hand_dynamics_kernel(
    contact_count: wp.array[wp.int32],  # (world_count,) valid contact slots
    palm_pose: wp.array[wp.transform],  # (world_count,) W in the world, quaternion (x, y, z, w)
    palm_twist: wp.array2d[wp.float32],  # (world_count, 6) [pdot_h; omega_h] world [m/s, rad/s]
    palm_accel: wp.array2d[wp.float32],  # (world_count, 6) [pddot_h; omegadot_h] world
    hand_q: wp.array2d[wp.float32],  # (world_count, 8) [rad] robot.HAND_JOINT_NAMES order
    hand_qd: wp.array2d[wp.float32],  # (world_count, 8) [rad/s]
    hand_qdd: wp.array2d[wp.float32],  # (world_count, 8) [rad/s^2]
    contact_point: wp.array2d[wp.vec3],  # (world_count, max_contacts) [m] world
    contact_force: wp.array2d[wp.vec3],  # (world_count, max_contacts) [N] finger on object, world
    body_inertia: wp.array3d[wp.float32],  # (world_count, 9, 10) per body in its Barrett frame
    full_compensation: wp.array[wp.int32],  # (world_count,) 1: full h_comp, 0: static (25)
    gravity: float,  # [m/s^2], along -z of the world
    with_matrices: int,  # 1: write B and C; 0: leave them untouched (h_comp and g are the same)
    # outputs
    mass_matrix: wp.array3d[wp.float32],  # (world_count, 15, 15) B(lambda), if with_matrices
    coriolis_matrix: wp.array3d[wp.float32],  # (world_count, 15, 15) C(lambda, lambda_dot), if with_matrices
    gravity_vector: wp.array2d[wp.float32],  # (world_count, 15) g(lambda)
    h_comp: wp.array2d[wp.float32],  # (world_count, 6) [N; N m] hand on arm, about p_h, world
):
    """Write B, C, g of (10) and h_comp for one world per thread (see the module docstring).

    H_7 (B lambda_ddot + C lambda_dot) is accumulated body by body without forming B and C, so the
    matrices are only built when ``with_matrices`` is set (h_comp does not depend on the flag).
    """
    w = wp.tid()
    # the inertial terms (velocities, Jacobian rates, H_7 (B lambda_dd + C lambda_d)) only enter the
    # full compensation and the matrices; the static form (25) needs gravity and contacts only
    inertial = full_compensation[w] != 0 or with_matrices != 0
    pose = palm_pose[w]
    p_h = wp.transform_get_translation(pose)
    quat = wp.transform_get_rotation(pose)
    eta = quat[3]
    eps = wp.vec3(quat[0], quat[1], quat[2])
    rot_h = kin.quat_rotation_paper(eta, eps)
    pd = wp.vec3(palm_twist[w, 0], palm_twist[w, 1], palm_twist[w, 2])
    om = wp.vec3(palm_twist[w, 3], palm_twist[w, 4], palm_twist[w, 5])
    pdd = wp.vec3(palm_accel[w, 0], palm_accel[w, 1], palm_accel[w, 2])
    omd = wp.vec3(palm_accel[w, 3], palm_accel[w, 4], palm_accel[w, 5])

    # Qdot = Lbar^T omega / 4, Qddot = (Lbar(Q)^T omegadot + Lbar(Qdot)^T omega) / 4
    qdot4 = wp.vec4(0.0, 0.0, 0.0, 0.0)
    for k in range(4):
        qdot4[k] = 0.25 * wp.dot(kin.quat_lbar_col(eta, eps, k), om)
    eta_d = qdot4[0]
    eps_d = wp.vec3(qdot4[1], qdot4[2], qdot4[3])
    lam_d = vec15f()
    lam_dd = vec15f()
    for r in range(3):
        lam_d[r] = pd[r]
        lam_dd[r] = pdd[r]
    for k in range(4):
        lam_d[3 + k] = qdot4[k]
        lam_dd[3 + k] = 0.25 * (
            wp.dot(kin.quat_lbar_col(eta, eps, k), omd) + wp.dot(kin.quat_lbar_col(eta_d, eps_d, k), om)
        )
    for j in range(8):
        lam_d[7 + j] = hand_qd[w, j]
        lam_dd[7 + j] = hand_qdd[w, j]

    g_a = wp.vec3(0.0, 0.0, gravity)
    bmat = mat1515f()
    cmat = mat1515f()
    gvec = vec15f()
    inert7 = vec15f()  # first 7 rows of B lambda_ddot + C lambda_dot

    for b in range(BODY_COUNT):
        # ---- body frame in W and the joint axes of its chain (W components) -------------------
        finger = int(0)
        level = int(0)
        if b >= 1 and b <= 2:
            finger = b - 1
            level = 1
        elif b >= 3 and b <= 5:
            finger = b - 3
            level = 2
        elif b >= 6:
            finger = b - 6
            level = 3
        rot_bw = wp.identity(n=3, dtype=float)
        pos_bw = wp.vec3(0.0, 0.0, 0.0)
        z1 = wp.vec3(0.0, 0.0, 0.0)
        z2 = wp.vec3(0.0, 0.0, 0.0)
        z3 = wp.vec3(0.0, 0.0, 0.0)
        o1 = wp.vec3(0.0, 0.0, 0.0)
        o2 = wp.vec3(0.0, 0.0, 0.0)
        o3 = wp.vec3(0.0, 0.0, 0.0)
        qd_s = float(0.0)
        qd_i = float(0.0)
        qd_o = float(0.0)
        if level > 0:
            spread = float(0.0)
            if finger < 2:
                spread = hand_q[w, _finger_joint_index(finger, 1)]
                qd_s = hand_qd[w, _finger_joint_index(finger, 1)]
            inner = hand_q[w, _finger_joint_index(finger, 2)]
            outer = hand_q[w, _finger_joint_index(finger, 3)]
            qd_i = hand_qd[w, _finger_joint_index(finger, 2)]
            qd_o = hand_qd[w, _finger_joint_index(finger, 3)]
            rot1, pos1 = kin.finger_base_frame(finger, spread)
            rot2, pos2, rot3, pos3, rot4, pos4 = kin.finger_link_frames(rot1, pos1, inner, outer)
            # world components of axes and of origins relative to p_h
            z1 = rot_h * (kin.FINGER_R[finger] * kin.mat_col(rot1, 2))
            z2 = rot_h * kin.mat_col(rot2, 2)
            z3 = rot_h * kin.mat_col(rot3, 2)
            o1 = rot_h * pos1
            o2 = rot_h * pos2
            o3 = rot_h * pos3
            if level == 1:
                rot_bw = rot1
                pos_bw = pos1
            elif level == 2:
                rot_bw = rot2
                pos_bw = pos2
            else:
                rot_bw = rot3
                pos_bw = pos3

        mass = body_inertia[w, b, 0]
        com_local = wp.vec3(body_inertia[w, b, 1], body_inertia[w, b, 2], body_inertia[w, b, 3])
        ixy = body_inertia[w, b, 7]
        ixz = body_inertia[w, b, 8]
        iyz = body_inertia[w, b, 9]
        inertia_local = wp.mat33(
            body_inertia[w, b, 4], ixy, ixz, ixy, body_inertia[w, b, 5], iyz, ixz, iyz, body_inertia[w, b, 6]
        )
        r_b = rot_bw * com_local + pos_bw  # CoG in W coordinates
        c = rot_h * r_b  # CoG offset from p_h, world components
        rot_b = rot_h * rot_bw
        inertia_w = rot_b * inertia_local * wp.transpose(rot_b)

        # ---- velocities (world components; offsets' rates relative to p_h) --------------------
        om1 = om + qd_s * z1
        om2 = om1 + qd_i * z2
        om3 = om2 + qd_o * z3
        do1 = wp.cross(om, o1)
        do2 = do1 + wp.cross(om1, o2 - o1)
        do3 = do2 + wp.cross(om2, o3 - o2)
        om_b = om
        dc = wp.cross(om, c)
        if level == 1:
            om_b = om1
            dc = do1 + wp.cross(om1, c - o1)
        elif level == 2:
            om_b = om2
            dc = do2 + wp.cross(om2, c - o2)
        elif level == 3:
            om_b = om3
            dc = do3 + wp.cross(om3, c - o3)

        # ---- body Jacobian columns w.r.t. lambda_dot and their time derivatives ---------------
        jl = mat315f()
        ja = mat315f()
        jld = mat315f()
        jad = mat315f()
        for k in range(3):
            e = wp.vec3(0.0, 0.0, 0.0)
            e[k] = 1.0
            jl = _set_col(jl, k, e)
        if inertial:  # the quaternion columns enter B, C and H_7 (B lambda_dd + C lambda_d) only
            for k in range(4):
                a = kin.quat_lbar_col(eta, eps, k)
                ad = kin.quat_lbar_col(eta_d, eps_d, k)
                jl = _set_col(jl, 3 + k, wp.cross(a, c))
                ja = _set_col(ja, 3 + k, a)
                jld = _set_col(jld, 3 + k, wp.cross(ad, c) + wp.cross(a, dc))
                jad = _set_col(jad, 3 + k, ad)
        for lev in range(1, 4):
            if lev <= level and (lev != 1 or finger != 2):
                z = z1
                o = o1
                do = do1
                zd = wp.cross(om, z1)
                if lev == 2:
                    z = z2
                    o = o2
                    do = do2
                    zd = wp.cross(om1, z2)
                elif lev == 3:
                    z = z3
                    o = o3
                    do = do3
                    zd = wp.cross(om2, z3)
                col = 7 + _finger_joint_index(finger, lev)
                jl = _set_col(jl, col, wp.cross(z, c - o))
                if inertial:
                    ja = _set_col(ja, col, z)
                    jld = _set_col(jld, col, wp.cross(zd, c - o) + wp.cross(z, dc - do))
                    jad = _set_col(jad, col, zd)

        # ---- B and C (optional), and the first 7 rows of B lambda_ddot + C lambda_dot ----------
        if with_matrices != 0:
            for j in range(LAMBDA_DIM):
                ia_j = inertia_w * _col(ja, j)
                d_j = inertia_w * _col(jad, j) + wp.cross(om_b, ia_j)
                l_j = _col(jl, j)
                ld_j = _col(jld, j)
                for i in range(LAMBDA_DIM):
                    l_i = _col(jl, i)
                    a_i = _col(ja, i)
                    bmat[i, j] = bmat[i, j] + mass * wp.dot(l_i, l_j) + wp.dot(a_i, ia_j)
                    cmat[i, j] = cmat[i, j] + mass * wp.dot(l_i, ld_j) + wp.dot(a_i, d_j)
        # matrix-free rows: sum_b J_b^T [m (J_b lambda_dd + Jdot_b lambda_d); I a + omega x I omega],
        # identical to H_7 (B lambda_ddot + C lambda_dot) term by term, O(15) instead of O(15^2)
        if inertial:
            acc_l = wp.vec3(0.0, 0.0, 0.0)
            acc_a = wp.vec3(0.0, 0.0, 0.0)
            om_c = wp.vec3(0.0, 0.0, 0.0)
            for j in range(LAMBDA_DIM):
                acc_l += _col(jl, j) * lam_dd[j] + _col(jld, j) * lam_d[j]
                acc_a += _col(ja, j) * lam_dd[j] + _col(jad, j) * lam_d[j]
                om_c += _col(ja, j) * lam_d[j]
            f_b = mass * acc_l
            t_b = inertia_w * acc_a + wp.cross(om_c, inertia_w * om_c)
            for i in range(7):
                inert7[i] = inert7[i] + wp.dot(_col(jl, i), f_b) + wp.dot(_col(ja, i), t_b)
        mg = mass * g_a
        for r in range(3):
            gvec[r] = gvec[r] + mg[r]
        # d/dQ of mg . R(Q) r_b (quadratic R of ERRATA item 2)
        gvec[3] = gvec[3] + wp.dot(mg, 2.0 * eta * r_b + 2.0 * wp.cross(eps, r_b))
        ge = (
            -2.0 * eps * wp.dot(r_b, mg)
            + 2.0 * wp.dot(eps, r_b) * mg
            + 2.0 * r_b * wp.dot(eps, mg)
            + 2.0 * eta * wp.cross(r_b, mg)
        )
        for r in range(3):
            gvec[4 + r] = gvec[4 + r] + ge[r]
        for j in range(8):
            gvec[7 + j] = gvec[7 + j] + wp.dot(mg, _col(jl, 7 + j))

    for i in range(LAMBDA_DIM):
        gravity_vector[w, i] = gvec[i]
        if with_matrices != 0:
            for j in range(LAMBDA_DIM):
                mass_matrix[w, i, j] = bmat[i, j]
                coriolis_matrix[w, i, j] = cmat[i, j]

    # ---- h_comp: first 7 equations of (16), mapped by blockdiag(I3, Lbar/4) -------------------
    y = vec15f()
    for i in range(7):
        y[i] = gvec[i]
        if full_compensation[w] != 0:
            y[i] = y[i] + inert7[i]
    force = wp.vec3(y[0], y[1], y[2])
    moment = wp.vec3(0.0, 0.0, 0.0)
    for k in range(4):
        moment += 0.25 * y[3 + k] * kin.quat_lbar_col(eta, eps, k)
    n_contacts = wp.min(contact_count[w], contact_point.shape[1])
    for ci in range(n_contacts):
        f = contact_force[w, ci]
        force += f
        moment += wp.cross(contact_point[w, ci] - p_h, f)
    for r in range(3):
        h_comp[w, r] = -force[r]
        h_comp[w, r + 3] = -moment[r]
