"""Second-order CLIK, eqs. (26)-(27) with the stacked arm + hand Jacobian of section IV.

Task (9): the hand base frame W of the arm (6: position of W's origin, orientation, world = arm
frame 0 components) and, per finger, the fingertip displacement along its contact normal (1):
``s_j = n_j . p_tip,j(q_fj)``, p_tip the finger's frame-4 origin relative to W and n_j the unit
contact normal, both in W components; n_j is held constant over a step (its rate is not an input).
Joints (10): 7 arm + the 3 finger inner joints (outer = inner / 3, spread held at the given value).

    J = blockdiag(J_h (6x7), J_f^n = diag(n_j . dp_tip,j/dq_j))
    qdd_r = J^+ (vdot_r + K_v e_v + K_e e_p - Jdot qd_r) - N_J (Ndot_J + k_s) qd_r          (27)

* e_p = [p_r - p_W(q_r); vec(Q_r * Q_e^-1); s_r - s(q_r)], the quaternion error taken on the
  shortest branch (its sign flipped when its scalar part is < 0); e_v = v_r - J qd_r. For a small
  orientation error vec(Q~) ~ theta/2, so the orientation error obeys e'' + K_v e' + (K_e/2) e ~ 0
  while position and finger errors obey e'' + K_v e' + K_e e = 0.
* J^+ = J^T (J J^T + lambda^2 I)^-1, damped least squares with a per-world damping that switches on
  below a manipulability threshold: w = sqrt(det(J_h J_h^T)),
  ``lambda^2 = lambda_max^2 (1 - (w/w_0)^2)`` if w < w_0 else 0 (Nakamura-Hanafusa); for each finger
  the same law on |J_fj^n| with its own lambda_max, threshold. Above the threshold J^+ is the exact
  right pseudo-inverse and Appendix A holds: ||N_J qd_r|| decays as exp(-k_s t).
* N_J = I - J^+ J, and ``Ndot_J qd = -(d(J^+)/dt J qd + J^+ Jdot qd)`` analytically, with
  ``d(J^+)/dt = Jdot^T A^-1 - J^T A^-1 (Jdot J^T + J Jdot^T) A^-1``, A = J J^T + lambda^2 I; the
  damping lambda^2 is treated as constant over the step (its rate is not included: exact where the
  damping is off).
* Semi-implicit Euler at the arm rate: ``qd += dt qdd; q += dt qd``. Joint limits: q_r is clamped to
  [lower + margin, upper - margin] and the velocity component into the limit is zeroed.
"""

from __future__ import annotations

import warp as wp

from wamhand_warp.kernels import kinematics as kin

wp.set_module_options({"max_unroll": 1})

JOINT_COUNT = 10  # 7 arm + 3 finger inner joints
TASK_COUNT = 9  # 6 wrist + 3 finger normals

vec6f = wp.types.vector(length=6, dtype=wp.float32)
mat66f = wp.types.matrix(shape=(6, 6), dtype=wp.float32)


@wp.func
def _cholesky6(a: mat66f):
    """Return (L, prod of L_ii) of a symmetric PSD 6x6; pivots clamped at 1e-30 (singular -> w ~ 0)."""
    l = mat66f()
    prod = float(1.0)
    for j in range(6):
        s = a[j, j]
        for kk in range(j):
            s -= l[j, kk] * l[j, kk]
        d = wp.sqrt(wp.max(s, 1.0e-30))
        l[j, j] = d
        prod = prod * d
        for i in range(j + 1, 6):
            t = a[i, j]
            for kk in range(j):
                t -= l[i, kk] * l[j, kk]
            l[i, j] = t / d
    return l, prod


@wp.func
def _cholesky_solve6(l: mat66f, b: vec6f) -> vec6f:
    """Solve L L^T x = b."""
    y = vec6f()
    for i in range(6):
        s = b[i]
        for kk in range(i):
            s -= l[i, kk] * y[kk]
        y[i] = s / l[i, i]
    x = vec6f()
    for ii in range(6):
        i = 5 - ii
        s = y[i]
        for kk in range(i + 1, 6):
            s -= l[kk, i] * x[kk]
        x[i] = s / l[i, i]
    return x


@wp.func
def _mat_vec67(m: kin.mat67f, v: kin.vec7f) -> vec6f:
    out = vec6f()
    for r in range(6):
        s = float(0.0)
        for c in range(7):
            s += m[r, c] * v[c]
        out[r] = s
    return out


@wp.func
def _mat_t_vec67(m: kin.mat67f, v: vec6f) -> kin.vec7f:
    out = kin.vec7f()
    for c in range(7):
        s = float(0.0)
        for r in range(6):
            s += m[r, c] * v[r]
        out[c] = s
    return out


@wp.func
def _dls_damping(w: float, threshold: float, damping_max: float) -> float:
    """Return lambda^2 = lambda_max^2 (1 - (w/w_0)^2) below the threshold w_0, else 0."""
    if w >= threshold:
        return 0.0
    r = w / threshold
    return damping_max * damping_max * (1.0 - r * r)


@wp.kernel
def _step_clik_kernel(
    q_r: wp.array2d[wp.float32],  # (world_count, 10) [rad] state, updated in place
    qd_r: wp.array2d[wp.float32],  # (world_count, 10) [rad/s] state, updated in place
    wrist_pose_ref: wp.array[wp.transform],  # (world_count,) W reference in arm frame 0, quat (x, y, z, w)
    wrist_twist_ref: wp.array2d[wp.float32],  # (world_count, 6) [m/s; rad/s] frame 0
    wrist_accel_ref: wp.array2d[wp.float32],  # (world_count, 6) [m/s^2; rad/s^2] frame 0
    finger_pos_ref: wp.array2d[wp.float32],  # (world_count, 3) [m] s_r = n . p_tip reference
    finger_vel_ref: wp.array2d[wp.float32],  # (world_count, 3) [m/s]
    finger_acc_ref: wp.array2d[wp.float32],  # (world_count, 3) [m/s^2]
    finger_normal: wp.array2d[wp.vec3],  # (world_count, 3) unit contact normals, W components
    spread: wp.array[wp.float32],  # (world_count,) [rad] spread of F1/F2 (held)
    kv: wp.array2d[wp.float32],  # (world_count, 9) [1/s]
    ke: wp.array2d[wp.float32],  # (world_count, 9) [1/s^2]
    ks: wp.array[wp.float32],  # (world_count,) [1/s]
    damping_max: wp.array[wp.float32],  # (world_count,) lambda_max of the arm DLS
    manipulability_threshold: wp.array[wp.float32],  # (world_count,) w_0
    finger_damping_max: wp.array[wp.float32],  # (world_count,) [m/rad]
    finger_threshold: wp.array[wp.float32],  # (world_count,) [m/rad]
    q_lower: wp.array2d[wp.float32],  # (world_count, 10) [rad] limits, margin included
    q_upper: wp.array2d[wp.float32],  # (world_count, 10) [rad]
    dt: float,  # [s]
    # outputs
    arm_q_ref: wp.array2d[wp.float32],  # (world_count, 7) [rad]
    arm_qd_ref: wp.array2d[wp.float32],  # (world_count, 7) [rad/s]
    arm_qdd_ref: wp.array2d[wp.float32],  # (world_count, 7) [rad/s^2]
    hand_q_ref: wp.array2d[wp.float32],  # (world_count, 8) [rad] robot.HAND_JOINT_NAMES order
    hand_qd_ref: wp.array2d[wp.float32],  # (world_count, 8) [rad/s]
    task_error: wp.array2d[wp.float32],  # (world_count, 9) e_p before the step
    task_velocity_error: wp.array2d[wp.float32],  # (world_count, 9) e_v before the step
    manipulability: wp.array[wp.float32],  # (world_count,) w = sqrt(det(J_h J_h^T))
):
    """Advance q_r, qd_r of one world by one step of (27) (see the module docstring)."""
    w = wp.tid()
    q = kin.vec7f()
    qd = kin.vec7f()
    for i in range(7):
        q[i] = q_r[w, i]
        qd[i] = qd_r[w, i]

    # ---- arm: wrist task -------------------------------------------------------------------------
    rot_w, pos_w, jac, jdot = kin.wam_kinematics(q, qd)
    ref = wrist_pose_ref[w]
    q_e = wp.quat_from_matrix(rot_w)
    q_err = wp.mul(wp.transform_get_rotation(ref), wp.quat_inverse(q_e))
    if q_err[3] < 0.0:
        q_err = -q_err
    e_pos = wp.transform_get_translation(ref) - pos_w
    v = _mat_vec67(jac, qd)
    jdq = _mat_vec67(jdot, qd)
    u = vec6f()
    for r in range(6):
        e_p = float(0.0)
        if r < 3:
            e_p = e_pos[r]
        else:
            e_p = q_err[r - 3]
        e_v = wrist_twist_ref[w, r] - v[r]
        task_error[w, r] = e_p
        task_velocity_error[w, r] = e_v
        u[r] = wrist_accel_ref[w, r] + kv[w, r] * e_v + ke[w, r] * e_p - jdq[r]

    # ---- damped pseudo-inverse -----------------------------------------------------------------
    a0 = mat66f()
    for i in range(6):
        for j in range(6):
            s = float(0.0)
            for c in range(7):
                s += jac[i, c] * jac[j, c]
            a0[i, j] = s
    l0, manip = _cholesky6(a0)
    manipulability[w] = manip
    lam2 = _dls_damping(manip, manipulability_threshold[w], damping_max[w])
    a = a0
    for i in range(6):
        a[i, i] = a0[i, i] + lam2
    chol, unused = _cholesky6(a)

    qdd_task = _mat_t_vec67(jac, _cholesky_solve6(chol, u))
    # Ndot qd = -(Jdot^T y - J^T A^-1 (Jdot J^T y + J Jdot^T y) + J^T A^-1 Jdot qd), y = A^-1 J qd
    y = _cholesky_solve6(chol, v)
    t1 = _mat_t_vec67(jdot, y)
    t2 = _mat_vec67(jdot, _mat_t_vec67(jac, y)) + _mat_vec67(jac, t1)
    ndot_qd = -(t1 - _mat_t_vec67(jac, _cholesky_solve6(chol, t2)) + _mat_t_vec67(jac, _cholesky_solve6(chol, jdq)))
    z = ndot_qd + ks[w] * qd
    n_z = z - _mat_t_vec67(jac, _cholesky_solve6(chol, _mat_vec67(jac, z)))
    qdd = qdd_task - n_z

    # ---- integrate the arm (semi-implicit Euler) with limit clamping -------------------------------
    for i in range(7):
        qd_new = qd[i] + dt * qdd[i]
        q_new = q[i] + dt * qd_new
        if q_new < q_lower[w, i]:
            q_new = q_lower[w, i]
            qd_new = wp.max(qd_new, 0.0)
        if q_new > q_upper[w, i]:
            q_new = q_upper[w, i]
            qd_new = wp.min(qd_new, 0.0)
        q_r[w, i] = q_new
        qd_r[w, i] = qd_new
        arm_q_ref[w, i] = q_new
        arm_qd_ref[w, i] = qd_new
        arm_qdd_ref[w, i] = qdd[i]

    # ---- fingers: one coordinate each, task along the contact normal -----------------------------
    for f in range(3):
        qf = q_r[w, 7 + f]
        qdf = qd_r[w, 7 + f]
        sp = float(0.0)
        if f < 2:
            sp = spread[w]
        p_tip, jv, djv = kin.finger_tip_coupled(f, sp, qf)
        n = finger_normal[w, f]
        jn = wp.dot(n, jv)
        jn_dot = wp.dot(n, djv) * qdf
        e_p = finger_pos_ref[w, f] - wp.dot(n, p_tip)
        e_v = finger_vel_ref[w, f] - jn * qdf
        task_error[w, 6 + f] = e_p
        task_velocity_error[w, 6 + f] = e_v
        uf = finger_acc_ref[w, f] + kv[w, 6 + f] * e_v + ke[w, 6 + f] * e_p - jn_dot * qdf
        lf2 = _dls_damping(wp.abs(jn), finger_threshold[w], finger_damping_max[w])
        den = jn * jn + lf2
        jpinv = float(0.0)
        nf = float(1.0)
        nf_dot = float(0.0)
        if den > 0.0:
            jpinv = jn / den
            nf = lf2 / den
            nf_dot = -2.0 * lf2 * jn * jn_dot / (den * den)
        qddf = jpinv * uf - nf * (nf_dot + ks[w]) * qdf
        qd_new = qdf + dt * qddf
        q_new = qf + dt * qd_new
        if q_new < q_lower[w, 7 + f]:
            q_new = q_lower[w, 7 + f]
            qd_new = wp.max(qd_new, 0.0)
        if q_new > q_upper[w, 7 + f]:
            q_new = q_upper[w, 7 + f]
            qd_new = wp.min(qd_new, 0.0)
        q_r[w, 7 + f] = q_new
        qd_r[w, 7 + f] = qd_new
        inner_idx = 6
        if f == 0:
            inner_idx = 1
            hand_q_ref[w, 0] = sp
            hand_qd_ref[w, 0] = 0.0
        elif f == 1:
            inner_idx = 4
            hand_q_ref[w, 3] = sp
            hand_qd_ref[w, 3] = 0.0
        hand_q_ref[w, inner_idx] = q_new
        hand_qd_ref[w, inner_idx] = qd_new
        hand_q_ref[w, inner_idx + 1] = kin.FINGER_COUPLING * q_new
        hand_qd_ref[w, inner_idx + 1] = kin.FINGER_COUPLING * qd_new
