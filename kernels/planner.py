"""Finger dynamic-planner kernel, paper eq. (22) projected on the contact normal (section IV).

Launched by :class:`wamhand_warp.control.planner.FingerPlanner`. One thread per world and finger
(``dim=(world_count, 3)``).
"""

import warp as wp

__all__: list[str] = []


@wp.kernel
def integrate_finger_reference_kernel(
    f_desired: wp.array2d[wp.float32],  # (world_count, 3) [N] desired internal normal force f_Id
    f_internal: wp.array2d[wp.float32],  # (world_count, 3) [N] internal normal force f_I (held sample)
    f_measured: wp.array2d[wp.float32],  # (world_count, 3) [N] measured normal force (held sample)
    sample_time: wp.array[wp.float32],  # (world_count,) [s] time of the held tactile sample
    time: wp.array[wp.float32],  # (world_count,) [s] current time
    mass: wp.array2d[wp.float32],  # (world_count, 3) M_df [N s^2/m]
    damping: wp.array2d[wp.float32],  # (world_count, 3) K_df [N s/m]
    stiffness: wp.array2d[wp.float32],  # (world_count, 3) K_pf [N/m]
    force_gain: wp.array2d[wp.float32],  # (world_count, 3) C_f [m/N]
    integral_gain: wp.array2d[wp.float32],  # (world_count, 3) C_I [m/(N s)]
    integral_limit: wp.array2d[wp.float32],  # (world_count, 3) [N s], |integral| <= limit
    reference_min: wp.array2d[wp.float32],  # (world_count, 3) [m] lower bound of x_d
    reference_max: wp.array2d[wp.float32],  # (world_count, 3) [m] upper bound of x_d
    contact_threshold: wp.array2d[wp.float32],  # (world_count, 3) [N] contact when f_measured >= this
    contact_timeout: wp.array2d[wp.float32],  # (world_count, 3) [s] contact lost after this long below
    approach_speed: wp.array2d[wp.float32],  # (world_count, 3) [m/s] speed of the re-approach, > 0
    dt: float,  # [s] planner period (100 Hz: 0.01)
    # outputs; x_d, nu, integral, contact_time, contact_lost are the state, read and updated in place
    x_d: wp.array2d[wp.float32],  # (world_count, 3) [m] reference displacement along the normal
    nu: wp.array2d[wp.float32],  # (world_count, 3) [m/s] its velocity
    integral: wp.array2d[wp.float32],  # (world_count, 3) [N s] integral of f_Id - f_I
    contact_time: wp.array2d[wp.float32],  # (world_count, 3) [s] time of the last sample in contact
    nu_dot: wp.array2d[wp.float32],  # (world_count, 3) [m/s^2] acceleration used in this step
    contact_lost: wp.array2d[wp.int32],  # (world_count, 3) 1 while in the re-approach mode (state too)
):
    """Advance ``M nu_dot + K_d nu + K_p (x_d - x_s) = K_p x_f`` by one semi-implicit Euler step.

    Projected (22), rest ``x_s = 0``: ``x_f = C_f e + C_I int e``, ``e = f_Id - f_I``. In contact:
    ``nu_dot = (K_p (x_f - x_d) - K_d nu) / M``, ``nu += dt nu_dot``, ``x_d += dt nu``,
    ``int e += dt e`` (the held 40 Hz sample is used at each 100 Hz step).

    Anti-windup: the integral is clamped to ``+-integral_limit``; when ``x_d`` would leave
    ``[reference_min, reference_max]`` it is clamped there, the velocity component pointing out is
    zeroed, and the integral is not updated while the error pushes further out (conditional
    integration).

    Contact lost: ``contact_time`` is the time of the latest tactile sample with ``f_measured >=
    contact_threshold``. Once ``time - contact_time > contact_timeout`` the integral is frozen and
    the velocity relaxes toward ``+approach_speed`` (into the object) with the filter's own time
    constant ``M/K_d`` (``nu += min(1, dt K_d/M) (v_app - nu)``), so ``|nu|`` stays bounded and the
    finger closes slowly until a sample shows contact again. On that first step back in contact
    the integral is re-initialized so that ``x_f = x_d`` (bumpless transfer; clamped to the limit),
    otherwise the frozen integral would pull the finger back off the object it has just found.
    """
    w, j = wp.tid()
    x = x_d[w, j]
    v = nu[w, j]
    z = integral[w, j]
    e = f_desired[w, j] - f_internal[w, j]

    tc = contact_time[w, j]
    if f_measured[w, j] >= contact_threshold[w, j]:
        tc = wp.max(tc, sample_time[w])
    lost = (time[w] - tc) > contact_timeout[w, j]

    m = mass[w, j]
    kd = damping[w, j]
    a = float(0.0)
    z_new = z
    if lost:
        alpha = wp.min(1.0, dt * kd / m)
        a = alpha * (approach_speed[w, j] - v) / dt
    else:
        lim = integral_limit[w, j]
        if contact_lost[w, j] == 1:
            # bumpless return from the re-approach: restart (22) with x_f = x_d at the contact found
            z = float(0.0)  # C_I = 0: the integral term is off, x_f = C_f e from here
            if integral_gain[w, j] > 0.0:
                z = wp.clamp((x - force_gain[w, j] * e) / integral_gain[w, j], -lim, lim)
        xf = force_gain[w, j] * e + integral_gain[w, j] * z
        a = (stiffness[w, j] * (xf - x) - kd * v) / m
        z_new = wp.clamp(z + dt * e, -lim, lim)

    v_new = v + dt * a
    x_new = x + dt * v_new
    hi = reference_max[w, j]
    lo = reference_min[w, j]
    if x_new >= hi:
        x_new = hi
        v_new = wp.min(v_new, 0.0)
        if e > 0.0:
            z_new = z  # conditional integration: the error drives further into saturation
    elif x_new <= lo:
        x_new = lo
        v_new = wp.max(v_new, 0.0)
        if e < 0.0:
            z_new = z

    x_d[w, j] = x_new
    nu[w, j] = v_new
    integral[w, j] = z_new
    contact_time[w, j] = tc
    nu_dot[w, j] = (v_new - v) / dt
    if lost:
        contact_lost[w, j] = 1
    else:
        contact_lost[w, j] = 0
