"""Contacts the controller sees: tactile pads placed by the forward kinematics of the measured joints.

See :mod:`wamhand_warp.control.controller` ("Contacts"). No engine pose enters: the pad frame (Barrett frame 3 of
each finger) comes from the hand encoders, the palm frame W from the arm encoders, and the contact
point and normal from the pad's sampled pressure distribution.
"""

import warp as wp

from wamhand_warp.kernels.kinematics import finger_base_frame, finger_link_frames


@wp.func
def _finger_spread(hand_q: wp.array2d[wp.float32], w: int, j: int) -> float:
    s = float(0.0)
    if j == 0:
        s = hand_q[w, 0]
    if j == 1:
        s = hand_q[w, 3]
    return s


@wp.kernel
def estimate_pad_contacts_kernel(
    cell_pos: wp.array2d[wp.vec3],  # (pad_count, cell_count) [m], pad frame
    cell_normal: wp.array2d[wp.vec3],  # (pad_count, cell_count), pad frame, outward
    cell_area_cm2: wp.array2d[wp.float32],  # (pad_count, cell_count) [cm^2]
    palm_pose: wp.array[wp.transform],  # (world_count,) W in the world, FK of the measured arm joints
    hand_q: wp.array2d[wp.float32],  # (world_count, 8) measured hand joints, robot.HAND_JOINT_NAMES order
    pressure: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2] sampled reading
    tare: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2]
    tactile_force: wp.array2d[wp.float32],  # (world_count, pad_count) [N] pad force estimates
    nominal_point_w: wp.array2d[wp.vec3],  # (world_count, 3) [m] nominal contact points, W components
    nominal_normal_w: wp.array2d[wp.vec3],  # (world_count, 3) nominal normals, W components
    threshold: wp.array2d[wp.float32],  # (world_count, 3) [N] estimates used above this
    use_tactile_normal: int,  # 1: normals from the pressure distribution; 0: nominal normals
    # outputs
    contact_point: wp.array2d[wp.vec3],  # (world_count, 3) [m] world
    contact_normal: wp.array2d[wp.vec3],  # (world_count, 3) world, from the finger into the object
    contact_force: wp.array2d[wp.vec3],  # (world_count, 3) [N] f_n n, finger on object, world
    force_n: wp.array2d[wp.float32],  # (world_count, 3) [N]
    object_point: wp.array[wp.vec3],  # (world_count,) [m] mean of the contact points
    contact_count: wp.array[wp.int32],  # (world_count,) always 3
    pad_pose: wp.array2d[wp.transform],  # (world_count, 3) pad frame 3 in the world, from the encoders
):
    """Contact point, normal and force of each fingertip from the tactile reading and the encoders.

    Pad frame: ``T_W * T_3(q_hand)`` (Barrett modified DH of the measured spread / inner / outer
    joints). With cell forces ``F_i+ = max(0, p_i - tare_i) A_i``, the contact point is the centre of
    pressure ``sum F_i+ c_i / sum F_i+`` and the normal the pad's surface normal there, estimated as
    the force-weighted mean of the cell normals ``unit(sum F_i+ n_i)`` (on the flat part of the pad all
    cells share one normal; towards the rounded tip it turns with the pressure). Below the threshold
    (no contact seen) the nominal point and normal of the initial grasp, held in W, are used.
    """
    w = wp.tid()
    xf = palm_pose[w]
    q = wp.transform_get_rotation(xf)
    mean = wp.vec3(0.0, 0.0, 0.0)
    for j in range(3):
        rot1, pos1 = finger_base_frame(j, _finger_spread(hand_q, w, j))
        inner = hand_q[w, 1]
        outer = hand_q[w, 2]
        if j == 1:
            inner = hand_q[w, 4]
            outer = hand_q[w, 5]
        if j == 2:
            inner = hand_q[w, 6]
            outer = hand_q[w, 7]
        rot2, pos2, rot3, pos3, rot4, pos4 = finger_link_frames(rot1, pos1, inner, outer)
        pad_w = wp.transform_multiply(xf, wp.transform(pos3, wp.quat_from_matrix(rot3)))
        pad_pose[w, j] = pad_w
        positive = float(0.0)
        moment = wp.vec3(0.0)
        nsum = wp.vec3(0.0)
        for i in range(cell_pos.shape[1]):
            f_i = wp.max(pressure[w, j, i] - tare[w, j, i], 0.0) * cell_area_cm2[j, i]
            positive += f_i
            moment += f_i * cell_pos[j, i]
            nsum += f_i * cell_normal[j, i]
        fn = wp.max(tactile_force[w, j], 0.0)
        p = wp.transform_point(xf, nominal_point_w[w, j])
        n = wp.quat_rotate(q, nominal_normal_w[w, j])
        if fn >= threshold[w, j] and positive > 0.0:
            p = wp.transform_point(pad_w, moment / positive)
            if use_tactile_normal != 0 and wp.length(nsum) > 0.0:
                n = wp.quat_rotate(wp.transform_get_rotation(pad_w), wp.normalize(nsum))
        contact_point[w, j] = p
        contact_normal[w, j] = n
        contact_force[w, j] = fn * n
        force_n[w, j] = fn
        mean = mean + p
    object_point[w] = mean / 3.0
    contact_count[w] = 3
