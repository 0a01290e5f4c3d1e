"""Warp kernel of the person's arm on the handle (``scenario.person.model = "arm"``).

One launch per step for all worlds; the per-step inputs live in per-block device arrays written by
the stage (:class:`wamhand_warp.tasks.case_study.stages.PersonArm`), the row in a device scalar, so the
launch is captured once and replayed. Stiffness, damping and excursion are per-world arrays (sweeps
vary them without recompiling). NumPy reference: :func:`wamhand_warp.tasks.case_study.person.arm_wrench`.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def person_arm_kernel(
    shape_block: wp.array3d[wp.float32],  # (block_len, W, 3) excursion per unit person_excursion [-], world
    rate_block: wp.array3d[wp.float32],  # (block_len, W, 3) its time derivative [1/s]
    engaged_block: wp.array2d[wp.int32],  # (block_len, W) 1 + engaged pulse index, 0: not holding
    handle_d_block: wp.array3d[wp.float32],  # (block_len, W, 3) planned handle position [m], world
    handle_vd_block: wp.array3d[wp.float32],  # (block_len, W, 3) planned handle velocity [m/s]
    row: wp.array[wp.int32],  # (1,) step within the block (written by the host before each launch)
    object_pose: wp.array[wp.transform],  # (W,) engine state (the person is the environment)
    object_twist: wp.array2d[wp.float32],  # (W, 6) [v of the object origin, omega], world
    palm_pose: wp.array[wp.transform],  # (W,)
    object_in_palm: wp.vec3,  # object origin in the palm frame at the grasp [m]
    handle_point: wp.vec3,  # where the person holds the handle, object frame [m]
    release_distance: float,  # the person lets go once the object is this far from its grasp place [m]
    stiffness: wp.array[wp.float32],  # (W,) endpoint stiffness K [N/m]
    damping: wp.array[wp.float32],  # (W,) endpoint damping D [N s/m]
    excursion: wp.array[wp.float32],  # (W,) peak excursion [m]
    # state
    grab: wp.array[wp.vec3],  # (W,) handle - planned handle when the current pulse began [m]
    grab_id: wp.array[wp.int32],  # (W,) the pulse the grab belongs to
    # outputs
    wrench: wp.array2d[wp.float32],  # (W, 6) [force, torque about the object origin], world
    target_offset: wp.array[wp.vec3],  # (W,) hand target offset from the grab point [m] (recorded)
):
    """f = K (x_t - x_h) + D (v_t - v_h) at the handle, x_t = planned handle + grab + e * shape."""
    w = wp.tid()
    r = row[0]
    q = wp.transform_get_rotation(object_pose[w])
    po = wp.transform_get_translation(object_pose[w])
    lever = wp.quat_rotate(q, handle_point)
    xh = po + lever
    vh = wp.vec3(object_twist[w, 0], object_twist[w, 1], object_twist[w, 2]) + wp.cross(
        wp.vec3(object_twist[w, 3], object_twist[w, 4], object_twist[w, 5]), lever
    )
    eng = engaged_block[r, w]
    hd = wp.vec3(handle_d_block[r, w, 0], handle_d_block[r, w, 1], handle_d_block[r, w, 2])
    f = wp.vec3(0.0)
    off = wp.vec3(0.0)
    if eng > 0:
        if grab_id[w] != eng:
            grab[w] = xh - hd
            grab_id[w] = eng
        e = excursion[w]
        off = e * wp.vec3(shape_block[r, w, 0], shape_block[r, w, 1], shape_block[r, w, 2])
        xt = hd + grab[w] + off
        vt = wp.vec3(handle_vd_block[r, w, 0], handle_vd_block[r, w, 1], handle_vd_block[r, w, 2]) + e * wp.vec3(
            rate_block[r, w, 0], rate_block[r, w, 1], rate_block[r, w, 2]
        )
        f = stiffness[w] * (xt - xh) + damping[w] * (vt - vh)
        in_grasp = wp.transform_point(palm_pose[w], object_in_palm)
        if wp.length(po - in_grasp) > release_distance:
            f = wp.vec3(0.0)
    tq = wp.cross(lever, f)
    for i in range(3):
        wrench[w, i] = f[i]
        wrench[w, 3 + i] = tq[i]
    target_offset[w] = off
