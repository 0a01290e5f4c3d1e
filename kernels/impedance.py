"""Wrist impedance-filter kernel, paper eqs. (23)-(24).

Launched by :class:`wamhand_warp.control.impedance.WristImpedance`. One thread per world (``dim=world_count``),
6x6 work in loops inside.
"""

import warp as wp

from wamhand_warp.kernels.spatial import (
    quat_exp_world,
    quat_mul,
    quat_normalize,
    quat_stiffness_moment,
    quat_to_matrix,
    vec3_from_row,
)

__all__: list[str] = []


@wp.kernel
def integrate_wrist_impedance_kernel(
    p_d: wp.array[wp.vec3],  # (world_count,) [m] desired wrist position, world
    q_d: wp.array[wp.quat],  # (world_count,) desired wrist orientation, Warp (x, y, z, w)
    v_d: wp.array2d[wp.float32],  # (world_count, 6) desired twist [m/s; rad/s], world
    a_d: wp.array2d[wp.float32],  # (world_count, 6) desired acceleration [m/s^2; rad/s^2], world
    h_h: wp.array2d[wp.float32],  # (world_count, 6) measured wrist wrench [N; N m], hand on arm, world
    h_comp: wp.array2d[wp.float32],  # (world_count, 6) compensation (25) [N; N m], same convention
    mass: wp.array2d[wp.float32],  # (world_count, 6) diagonal of M_d [kg; kg m^2]
    damping: wp.array[wp.spatial_matrix],  # (world_count,) K_d, 6x6 [N s/m | N m s/rad]
    stiffness_p: wp.array[wp.mat33],  # (world_count,) K_p [N/m]
    stiffness_o: wp.array[wp.mat33],  # (world_count,) K_o [N m/rad]
    selection: wp.array2d[wp.float32],  # (world_count, 6) 1 compliant axis, 0 axis ignores the wrench
    dt: float,  # [s] arm period (500 Hz: 0.002)
    # outputs; dp, dq, dv are the filter state, read and updated in place
    dp: wp.array[wp.vec3],  # (world_count,) [m] p_r - p_d
    dq: wp.array[wp.quat],  # (world_count,) Q_rd = Q_r * Q_d^-1
    dv: wp.array2d[wp.float32],  # (world_count, 6) [pdot_r - pdot_d; w_rd]
    p_r: wp.array[wp.vec3],  # (world_count,) [m] reference wrist position
    q_r: wp.array[wp.quat],  # (world_count,) reference orientation
    v_r: wp.array2d[wp.float32],  # (world_count, 6) reference twist
    a_r: wp.array2d[wp.float32],  # (world_count, 6) reference acceleration
):
    """Advance the impedance error one semi-implicit Euler step and output the wrist reference.

    ``M_d dv_dot + K_d dv + [K_p dp; K'_o eps_rd] = s o (h_h - h_comp)`` with the error of the
    reference with respect to the desired frame: ``dp = p_r - p_d``, ``Q_rd = {eta, eps_rd} = Q_r *
    Q_d^-1`` (world components), ``dv = [pdot_r - pdot_d; w_rd]``, ``w_rd = omega_r - R(Q_rd) omega_d``
    the angular velocity of ``Q_rd`` (``Q_rd_dot = 1/2 {0, w_rd} * Q_rd``, ``= omega_r - omega_d`` to
    first order) and ``K'_o = 2 (eta I + S(eps_rd)) K_o`` (Siciliano et al. ch. 9). The paper's (23)-
    (24) write the error as desired minus reference; with ``h_h`` the wrench of the hand on the arm
    (ERRATA item 7) that sign would move the wrist against a push, so the reference-minus-desired
    error is used: a steady wrench ``h`` on a compliant axis gives ``dp = K_p^-1 h`` (and
    ``k sin(theta) = mu`` about a rotational axis). ``s`` zeroes the unselected wrench components.

    Step: ``dv_dot = M_d^-1 (s o h - K_d dv - elastic)``, ``dv += dt dv_dot``, ``dp += dt dv_lin``,
    ``Q_rd = exp(dt w_rd) * Q_rd`` (unit-norm exponential map, renormalized). Output at the new time:
    ``p_r = p_d + dp``, ``Q_r = Q_rd * Q_d``, ``pdot_r = pdot_d + dv_lin``, ``omega_r = w_rd + R omega_d``,
    ``pddot_r = pddot_d + dv_dot_lin``, ``omegadot_r = w_rd_dot + R omegadot_d + w_rd x (R omega_d)``.
    With zero wrench and zero error the error stays exactly zero: the reference equals the desired.
    """
    w = wp.tid()

    e_p = dp[w]
    e_q = dq[w]
    e_v = wp.spatial_vector(dv[w, 0], dv[w, 1], dv[w, 2], dv[w, 3], dv[w, 4], dv[w, 5])
    kd_ev = damping[w] * e_v
    f_el = stiffness_p[w] * e_p
    m_el = quat_stiffness_moment(e_q, stiffness_o[w])

    acc = wp.spatial_vector()
    for i in range(6):
        el = float(0.0)
        if i < 3:
            el = f_el[i]
        else:
            el = m_el[i - 3]
        h = selection[w, i] * (h_h[w, i] - h_comp[w, i])
        acc[i] = (h - kd_ev[i] - el) / mass[w, i]

    ev_new = e_v + dt * acc
    lin = wp.vec3(ev_new[0], ev_new[1], ev_new[2])
    ang = wp.vec3(ev_new[3], ev_new[4], ev_new[5])
    ep_new = e_p + dt * lin
    # renormalize the product: float32 rounding would otherwise let |Q_rd| random-walk away from 1
    eq_new = quat_normalize(quat_mul(quat_exp_world(ang, dt), e_q))

    dp[w] = ep_new
    dq[w] = eq_new
    for i in range(6):
        dv[w, i] = ev_new[i]

    rot = quat_to_matrix(eq_new)
    om_d = rot * vec3_from_row(v_d, w, 3)
    om_r = ang + om_d
    al_r = wp.vec3(acc[3], acc[4], acc[5]) + rot * vec3_from_row(a_d, w, 3) + wp.cross(ang, om_d)
    p_r[w] = p_d[w] + ep_new
    q_r[w] = quat_mul(eq_new, q_d[w])
    for i in range(3):
        v_r[w, i] = v_d[w, i] + lin[i]
        a_r[w, i] = a_d[w, i] + acc[i]
        v_r[w, 3 + i] = om_r[i]
        a_r[w, 3 + i] = al_r[i]
