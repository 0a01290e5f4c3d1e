"""Kernels that turn Newton's flat state, contacts and observables into the per-world engine seam.

Newton stores all worlds in flat arrays (joints, bodies, contacts); these kernels gather them into the
``(world_count, ...)`` arrays of :class:`wamhand_warp.engines.signals.EngineSignals` through index tables
built once at scene construction. Nothing here allocates.
"""

import warp as wp

MAX_CONTACTS = wp.constant(32)  # must equal wamhand_warp.engines.signals.MAX_CONTACTS


@wp.kernel
def gather_joint_signals_kernel(
    arm_q_index: wp.array2d[wp.int32],  # (world_count, 7)
    arm_qd_index: wp.array2d[wp.int32],  # (world_count, 7)
    hand_q_index: wp.array2d[wp.int32],  # (world_count, 8)
    hand_qd_index: wp.array2d[wp.int32],  # (world_count, 8)
    pad_body: wp.array2d[wp.int32],  # (world_count, 4) body of each pad frame (outer links, palm)
    palm_body: wp.array[wp.int32],  # (world_count,)
    object_body: wp.array[wp.int32],  # (world_count,)
    joint_q: wp.array[wp.float32],
    joint_qd: wp.array[wp.float32],
    body_q: wp.array[wp.transform],  # (body_count,) body frames in the world
    body_qd: wp.array[wp.spatial_vector],  # (body_count,) (linear of COM, angular), world
    body_com: wp.array[wp.vec3],  # (body_count,) COM in the body frame
    body_parent_f: wp.array[wp.spatial_vector],  # (body_count,) joint wrench on the body, world, about COM
    sensor_in_palm: wp.transform,  # F/T sensing frame in the palm frame
    dt: float,
    # outputs
    time: wp.array[wp.float32],
    arm_q: wp.array2d[wp.float32],
    arm_qd: wp.array2d[wp.float32],
    hand_q: wp.array2d[wp.float32],
    hand_qd: wp.array2d[wp.float32],
    pad_pose: wp.array2d[wp.transform],
    wrist_wrench: wp.array2d[wp.float32],
    sensor_pose: wp.array[wp.transform],
    palm_pose: wp.array[wp.transform],
    object_pose: wp.array[wp.transform],
    object_twist: wp.array2d[wp.float32],
):
    w = wp.tid()
    time[w] = time[w] + dt
    for j in range(7):
        arm_q[w, j] = joint_q[arm_q_index[w, j]]
        arm_qd[w, j] = joint_qd[arm_qd_index[w, j]]
    for j in range(8):
        hand_q[w, j] = joint_q[hand_q_index[w, j]]
        hand_qd[w, j] = joint_qd[hand_qd_index[w, j]]
    for p in range(4):
        pad_pose[w, p] = body_q[pad_body[w, p]]
    pb = palm_body[w]
    x_palm = body_q[pb]
    palm_pose[w] = x_palm
    x_sensor = wp.transform_multiply(x_palm, sensor_in_palm)
    sensor_pose[w] = x_sensor
    # body_parent_f is the wrench the arm applies to the palm, about the palm COM. The sensor reads the
    # opposite (the wrench of the hand on the arm), moved to the sensor origin: m_s = m_c + (c - s) x f.
    f_arm = wp.spatial_top(body_parent_f[pb])
    m_arm = wp.spatial_bottom(body_parent_f[pb])
    c = wp.transform_point(x_palm, body_com[pb])
    s = wp.transform_get_translation(x_sensor)
    f = -f_arm
    m = -(m_arm + wp.cross(c - s, f_arm))
    for k in range(3):
        wrist_wrench[w, k] = f[k]
        wrist_wrench[w, 3 + k] = m[k]
    ob = object_body[w]
    x_obj = body_q[ob]
    object_pose[w] = x_obj
    v_com = wp.spatial_top(body_qd[ob])
    omega = wp.spatial_bottom(body_qd[ob])
    # velocity of the object frame origin from that of its COM
    r = wp.transform_get_translation(x_obj) - wp.transform_point(x_obj, body_com[ob])
    v_o = v_com + wp.cross(omega, r)
    for k in range(3):
        object_twist[w, k] = v_o[k]
        object_twist[w, 3 + k] = omega[k]


@wp.kernel
def clear_contact_slots_kernel(
    contact_count: wp.array[wp.int32],
    contact_pad: wp.array2d[wp.int32],
    contact_force_n: wp.array2d[wp.float32],
    env_force: wp.array[wp.float32],
):
    w, i = wp.tid()
    if i == 0:
        contact_count[w] = 0
        env_force[w] = 0.0
    contact_pad[w, i] = -2
    contact_force_n[w, i] = 0.0


@wp.kernel
def gather_hand_contacts_kernel(
    shape_role: wp.array[wp.int32],  # (shape_count,) 0..3 pad id, 4 other hand shape, 5 object, 6 table/floor, -1 other
    shape_world: wp.array[wp.int32],  # (shape_count,) world of each shape
    shape_body: wp.array[wp.int32],  # (shape_count,)
    rigid_contact_count: wp.array[wp.int32],  # (1,)
    shape0: wp.array[wp.int32],
    shape1: wp.array[wp.int32],
    point0: wp.array[wp.vec3],  # body-frame point on shape 0
    point1: wp.array[wp.vec3],
    normal: wp.array[wp.vec3],  # from shape 0 to shape 1
    contact_f: wp.array[wp.spatial_vector],  # wrench on shape 0, world
    body_q: wp.array[wp.transform],
    # outputs
    contact_count: wp.array[wp.int32],  # (world_count,)
    contact_pad: wp.array2d[wp.int32],
    contact_point: wp.array2d[wp.vec3],
    contact_normal: wp.array2d[wp.vec3],
    contact_force_n: wp.array2d[wp.float32],
    contact_force_t: wp.array2d[wp.vec3],
    env_force: wp.array[wp.float32],  # (world_count,) normal force of the table/floor on the object [N]
):
    c = wp.tid()
    if c >= rigid_contact_count[0]:
        return
    s0 = shape0[c]
    s1 = shape1[c]
    if s0 < 0 or s1 < 0:
        return
    r0 = shape_role[s0]
    r1 = shape_role[s1]
    if (r0 == 5 and r1 == 6) or (r0 == 6 and r1 == 5):
        fe = wp.abs(wp.dot(wp.spatial_top(contact_f[c]), normal[c]))
        wp.atomic_add(env_force, shape_world[s0], fe)
        return
    hand_is_0 = r0 >= 0 and r0 <= 4 and r1 == 5
    hand_is_1 = r1 >= 0 and r1 <= 4 and r0 == 5
    if not (hand_is_0 or hand_is_1):
        return
    n = normal[c]
    f0 = wp.spatial_top(contact_f[c])
    hand_shape = s0
    p_local = point0[c]
    # force of the hand on the object and the normal from the hand into the object
    f_obj = -f0
    if hand_is_1:
        hand_shape = s1
        p_local = point1[c]
        n = -n
        f_obj = f0
    fn = wp.dot(f_obj, n)
    if fn <= 0.0:
        return  # a contact row with no compressive force (MuJoCo reports margin contacts too)
    w = shape_world[hand_shape]
    slot = wp.atomic_add(contact_count, w, 1)
    if slot >= MAX_CONTACTS:
        return
    role = shape_role[hand_shape]
    pad = role
    if role == 4:
        pad = -1
    contact_pad[w, slot] = pad
    contact_point[w, slot] = wp.transform_point(body_q[shape_body[hand_shape]], p_local)
    contact_normal[w, slot] = n
    contact_force_n[w, slot] = fn
    contact_force_t[w, slot] = f_obj - fn * n


@wp.kernel
def finish_contact_slots_kernel(
    contact_count: wp.array[wp.int32],
    contact_pad: wp.array2d[wp.int32],
    contact_point: wp.array2d[wp.vec3],
    contact_normal: wp.array2d[wp.vec3],
    contact_force_t: wp.array2d[wp.vec3],
):
    w, i = wp.tid()
    if i == 0 and contact_count[w] > MAX_CONTACTS:
        contact_count[w] = MAX_CONTACTS
    if contact_pad[w, i] == -2:  # unused slot
        contact_pad[w, i] = -1
        contact_point[w, i] = wp.vec3(0.0)
        contact_normal[w, i] = wp.vec3(0.0)
        contact_force_t[w, i] = wp.vec3(0.0)


@wp.kernel
def apply_object_wrench_kernel(
    object_body: wp.array[wp.int32],
    wrench: wp.array2d[wp.float32],
    body_f: wp.array[wp.spatial_vector],
):
    w = wp.tid()
    b = object_body[w]
    body_f[b] = wp.spatial_vector(
        wp.vec3(wrench[w, 0], wrench[w, 1], wrench[w, 2]), wp.vec3(wrench[w, 3], wrench[w, 4], wrench[w, 5])
    )


@wp.kernel
def person_push_kernel(
    force_block: wp.array3d[wp.float32],  # (block_len, world_count, 3) the person's force per step [N], world
    row: wp.array[wp.int32],  # (1,) step within the block (written by the host before each launch)
    object_pose: wp.array[wp.transform],  # (world_count,) engine ground truth (the person's hand follows it)
    palm_pose: wp.array[wp.transform],  # (world_count,)
    object_in_palm: wp.vec3,  # object origin in the palm frame at the grasp [m]
    handle_point: wp.vec3,  # where the person holds the handle, object frame [m]
    release_distance: float,  # the person lets go once the object is this far from its grasp place [m]
    # outputs
    wrench: wp.array2d[wp.float32],  # (world_count, 6) [force, torque about the object origin], world
):
    """The person's push on the handle: force f at the handle point, torque (R p_h) x f about the
    object origin; zero once the object has left the grasp (a person does not push a dropped object)."""
    w = wp.tid()
    r = row[0]
    f = wp.vec3(force_block[r, w, 0], force_block[r, w, 1], force_block[r, w, 2])
    po = wp.transform_get_translation(object_pose[w])
    in_grasp = wp.transform_point(palm_pose[w], object_in_palm)
    if wp.length(po - in_grasp) > release_distance:
        f = wp.vec3(0.0)
    lever = wp.quat_rotate(wp.transform_get_rotation(object_pose[w]), handle_point)
    tq = wp.cross(lever, f)
    for i in range(3):
        wrench[w, i] = f[i]
        wrench[w, 3 + i] = tq[i]


@wp.kernel
def handover_wrench_kernel(
    share: wp.array[wp.float32],  # (1,) or (world_count,) the person's share of the support this step, 0..1
    object_pose: wp.array[wp.transform],  # (world_count,) engine ground truth (the person's hand holds it)
    object_twist: wp.array2d[wp.float32],  # (world_count, 6) [v, omega] world
    start_pose: wp.array[wp.transform],  # (world_count,) where the person holds it
    mass: wp.array[wp.float32],  # (world_count,) object mass [kg]
    kp: float,  # translational stiffness [N/m]
    kr: float,  # rotational stiffness [N m/rad]
    gravity: float,  # [m/s^2]
    share_stride: int,  # 0: one share for every world; 1: a share per world
    add_push: int,  # 1: a push is active; add the push already in ``wrench``
    # outputs
    wrench: wp.array2d[wp.float32],  # (world_count, 6) [force, torque about the object origin], world
):
    """The person's hand holding the object during the closing phase (scenario.handover_wrench): its
    weight plus a critically damped spring to the start pose, scaled by the share."""
    w = wp.tid()
    s = share[w * share_stride]
    m = mass[w]
    p = wp.transform_get_translation(object_pose[w])
    q = wp.transform_get_rotation(object_pose[w])
    p0 = wp.transform_get_translation(start_pose[w])
    q0 = wp.transform_get_rotation(start_pose[w])
    v = wp.vec3(object_twist[w, 0], object_twist[w, 1], object_twist[w, 2])
    om = wp.vec3(object_twist[w, 3], object_twist[w, 4], object_twist[w, 5])
    inertia = m * 0.1 * 0.1 / 6.0
    f = kp * (p0 - p) - 2.0 * wp.sqrt(kp * m) * v + wp.vec3(0.0, 0.0, m * gravity)
    e = q0 * wp.quat_inverse(q)
    ev = wp.vec3(e[0], e[1], e[2])
    if e[3] < 0.0:
        ev = -ev
    tq = kr * 2.0 * ev - 2.0 * wp.sqrt(kr * inertia) * om
    for i in range(3):
        fi = s * f[i]
        ti = s * tq[i]
        if add_push != 0:
            fi += wrench[w, i]
            ti += wrench[w, 3 + i]
        wrench[w, i] = fi
        wrench[w, 3 + i] = ti
