"""Glue kernels of the controller of Fig. 1 (frames, contacts, finger references); see wamhand_warp.control.controller."""

import warp as wp


@wp.kernel
def rotate_wrist_wrench_kernel(
    palm_pose: wp.array[wp.transform],  # (world_count,) W (= F/T sensing frame) in the world
    ft_wrench: wp.array2d[wp.float32],  # (world_count, 6) [N, N m] sensing-frame components
    wrench_offset: wp.array2d[wp.float32],  # (world_count, 6) [N, N m] world: tare of the interaction wrench
    # outputs
    h_h: wp.array2d[wp.float32],  # (world_count, 6) [N, N m] world components, moment about W's origin
):
    w = wp.tid()
    q = wp.transform_get_rotation(palm_pose[w])
    f = wp.quat_rotate(q, wp.vec3(ft_wrench[w, 0], ft_wrench[w, 1], ft_wrench[w, 2]))
    m = wp.quat_rotate(q, wp.vec3(ft_wrench[w, 3], ft_wrench[w, 4], ft_wrench[w, 5]))
    for i in range(3):
        h_h[w, i] = f[i] - wrench_offset[w, i]
        h_h[w, 3 + i] = m[i] - wrench_offset[w, 3 + i]


@wp.kernel
def finger_reference_kernel(
    normal_w: wp.array2d[wp.vec3],  # (world_count, 3) unit normals, W components
    rest_tip_w: wp.array2d[wp.vec3],  # (world_count, 3) [m] rest (x_s = 0) tip positions in W
    x_d: wp.array2d[wp.float32],  # (world_count, 3) [m] planner displacement along the normal
    nu: wp.array2d[wp.float32],  # (world_count, 3) [m/s]
    nu_dot: wp.array2d[wp.float32],  # (world_count, 3) [m/s^2]
    # outputs
    s_r: wp.array2d[wp.float32],  # (world_count, 3) [m] n . r_s + x_d
    s_r_dot: wp.array2d[wp.float32],  # (world_count, 3) [m/s]
    s_r_ddot: wp.array2d[wp.float32],  # (world_count, 3) [m/s^2]
):
    w, j = wp.tid()
    s_r[w, j] = wp.dot(normal_w[w, j], rest_tip_w[w, j]) + x_d[w, j]
    s_r_dot[w, j] = nu[w, j]
    s_r_ddot[w, j] = nu_dot[w, j]


@wp.kernel
def world_to_base_kernel(
    base_pose: wp.array[wp.transform],  # (world_count,) arm frame 0 in the world
    p_r: wp.array[wp.vec3],  # (world_count,) [m] world
    q_r: wp.array[wp.quat],  # (world_count,) world
    v_r: wp.array2d[wp.float32],  # (world_count, 6) world components
    a_r: wp.array2d[wp.float32],  # (world_count, 6) world components
    # outputs
    p_0: wp.array[wp.vec3],  # (world_count,) [m] frame 0
    q_0: wp.array[wp.quat],  # (world_count,)
    v_0: wp.array2d[wp.float32],  # (world_count, 6) frame-0 components
    a_0: wp.array2d[wp.float32],  # (world_count, 6)
):
    w = wp.tid()
    inv = wp.transform_inverse(base_pose[w])
    qi = wp.transform_get_rotation(inv)
    p_0[w] = wp.transform_point(inv, p_r[w])
    q_0[w] = wp.normalize(qi * q_r[w])
    for k in range(2):
        v = wp.quat_rotate(qi, wp.vec3(v_r[w, 3 * k], v_r[w, 3 * k + 1], v_r[w, 3 * k + 2]))
        a = wp.quat_rotate(qi, wp.vec3(a_r[w, 3 * k], a_r[w, 3 * k + 1], a_r[w, 3 * k + 2]))
        for i in range(3):
            v_0[w, 3 * k + i] = v[i]
            a_0[w, 3 * k + i] = a[i]


@wp.kernel
def copy_rows_kernel(
    src: wp.array2d[wp.float32],  # (world_count, n)
    # outputs
    dst: wp.array2d[wp.float32],  # (world_count, n)
):
    w, j = wp.tid()
    dst[w, j] = src[w, j]
