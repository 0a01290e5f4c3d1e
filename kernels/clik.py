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
* J^+ = J^T (J J^T + lambda^2 I)^-1 = Q_top R^-T from a Householder QR of [J_h^T; lambda I6]
  (not from the normal equations, whose float32 solve loses eps * cond(J)^2): damped least squares
  with a per-world damping that switches on below a manipulability threshold,
  w = sqrt(det(J_h J_h^T)) = |det R| of the undamped QR,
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

__all__: list[str] = []

# Constant-range loops stay loops (unrolled nested loops make CPU compiles slow).
wp.set_module_options({"max_unroll": 1})

JOINT_COUNT = 10  # 7 arm + 3 finger inner joints
TASK_COUNT = 9  # 6 wrist + 3 finger normals

vec6f = wp.types.vector(length=6, dtype=wp.float32)
vec13f = wp.types.vector(length=13, dtype=wp.float32)
mat66f = wp.types.matrix(shape=(6, 6), dtype=wp.float32)
mat76f = wp.types.matrix(shape=(7, 6), dtype=wp.float32)
mat136f = wp.types.matrix(shape=(13, 6), dtype=wp.float32)


@wp.func
def _householder_qr(m: mat136f):
    """Householder QR of a 13x6 matrix: return (unit reflectors in the columns of V, R (6x6 upper))."""
    vs = mat136f()
    for k in range(6):
        norm2 = float(0.0)
        for i in range(k, 13):
            norm2 += m[i, k] * m[i, k]
        nrm = wp.sqrt(norm2)
        alpha = nrm
        if m[k, k] >= 0.0:
            alpha = -nrm
        vn2 = float(0.0)
        for i in range(k, 13):
            vi = m[i, k]
            if i == k:
                vi = vi - alpha
            vs[i, k] = vi
            vn2 += vi * vi
        if vn2 > 1.0e-30:
            inv = 1.0 / wp.sqrt(vn2)
            for i in range(k, 13):
                vs[i, k] = vs[i, k] * inv
            for j in range(k, 6):
                d = float(0.0)
                for i in range(k, 13):
                    d += vs[i, k] * m[i, j]
                for i in range(k, 13):
                    m[i, j] = m[i, j] - 2.0 * d * vs[i, k]
        else:
            for i in range(k, 13):
                vs[i, k] = 0.0
    r = mat66f()
    for i in range(6):
        for j in range(i, 6):
            r[i, j] = m[i, j]
    return vs, r


@wp.func
def _stack_jt(jac: kin.mat67f, lam: float) -> mat136f:
    """Return M = [J^T; lam I6] (13x6), so that M^T M = J J^T + lam^2 I."""
    m = mat136f()
    for i in range(7):
        for j in range(6):
            m[i, j] = jac[j, i]
    for j in range(6):
        m[7 + j, j] = lam
    return m


@wp.func
def _pinv_from_qr(vs: mat136f, r: mat66f) -> mat76f:
    """Return J^+ = J^T (J J^T + lam^2 I)^-1 = Q_top R^-T (7x6) from the QR of [J^T; lam I].

    Going through Q avoids the squared condition number of solving the normal equations, which in
    float32 costs eps * cond(J)^2.
    """
    qt = mat76f()
    for j in range(6):
        x = vec13f()
        x[j] = 1.0
        for kk in range(6):
            k = 5 - kk
            d = float(0.0)
            for i in range(k, 13):
                d += vs[i, k] * x[i]
            for i in range(k, 13):
                x[i] = x[i] - 2.0 * d * vs[i, k]
        for i in range(7):
            qt[i, j] = x[i]
    p = mat76f()
    for i in range(7):
        for jj in range(6):
            j = 5 - jj
            s = qt[i, j]
            for m in range(j + 1, 6):
                s -= p[i, m] * r[j, m]
            rjj = r[j, j]
            if wp.abs(rjj) < 1.0e-20:
                rjj = 1.0e-20  # only reachable with damping_max = 0 at an exact singularity
            p[i, j] = s / rjj
    return p


@wp.func
def _mat_vec76(m: mat76f, v: vec6f) -> kin.vec7f:
    out = kin.vec7f()
    for r in range(7):
        s = float(0.0)
        for c in range(6):
            s += m[r, c] * v[c]
        out[r] = s
    return out


@wp.func
def _mat_t_vec76(m: mat76f, v: kin.vec7f) -> vec6f:
    out = vec6f()
    for c in range(6):
        s = float(0.0)
        for r in range(7):
            s += m[r, c] * v[r]
        out[c] = s
    return out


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
def step_clik_kernel(
    q_r: wp.array2d[wp.float32],  # (world_count, 10) [rad] state, updated in place
    qd_r: wp.array2d[wp.float32],  # (world_count, 10) [rad/s] state, updated in place
    wrist_pos_ref: wp.array[wp.vec3],  # (world_count,) [m] reference of W's origin, arm frame 0
    wrist_quat_ref: wp.array[wp.quat],  # (world_count,) reference orientation of W, (x, y, z, w)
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
    q_e = wp.quat_from_matrix(rot_w)
    q_err = wp.mul(wrist_quat_ref[w], wp.quat_inverse(q_e))
    if q_err[3] < 0.0:
        q_err = -q_err  # shortest branch of the double cover
    e_pos = wrist_pos_ref[w] - pos_w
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

    # ---- damped pseudo-inverse (Householder QR of [J^T; lambda I]) ------------------------------
    vs0, r0 = _householder_qr(_stack_jt(jac, 0.0))
    manip = float(1.0)
    for i in range(6):
        manip = manip * wp.abs(r0[i, i])  # |det R| = sqrt(det(J J^T))
    manipulability[w] = manip
    lam2 = _dls_damping(manip, manipulability_threshold[w], damping_max[w])
    pinv = mat76f()
    if lam2 > 0.0:
        vs1, r1 = _householder_qr(_stack_jt(jac, wp.sqrt(lam2)))
        pinv = _pinv_from_qr(vs1, r1)
    else:
        pinv = _pinv_from_qr(vs0, r0)

    qdd_task = _mat_vec76(pinv, u)
    # Ndot qd = -(Jdot^T y - J^+ (Jdot J^T y + J Jdot^T y) + J^+ Jdot qd), y = A^-1 J qd = (J^+)^T qd
    y = _mat_t_vec76(pinv, qd)
    t1 = _mat_t_vec67(jdot, y)
    t2 = _mat_vec67(jdot, _mat_t_vec67(jac, y)) + _mat_vec67(jac, t1)
    ndot_qd = -(t1 - _mat_vec76(pinv, t2) + _mat_vec76(pinv, jdq))
    z = ndot_qd + ks[w] * qd
    n_z = z - _mat_vec76(pinv, _mat_vec67(jac, z))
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
