"""Ground-truth grasp margin and pad friction usage from the engine's contacts (metrics, not control).

Launched by :class:`wamhand_warp.control.true_margin.TrueGraspMargin`; one thread per world. The same
capacity model as :mod:`wamhand_warp.kernels.margin` (soft-finger cones at the normal forces, the grasp
axis against the squeeze), evaluated at the engine's contacts instead of the sensed ones:

* per pad ``i`` (finger 1, finger 2, thumb): normal force ``F_i = sum_k f_n,k`` over its contact slots,
  point ``P_i = sum_k f_n,k p_k / F_i``, normal ``N_i = normalize(sum_k f_n,k n_k)``; a pad without an
  engine contact keeps the sensed point and normal, with no force;
* load: the pads' friction wrench on the object about ``c = mean(P_i)``, grasp frame of the ``P_i``:
  ``sum_k [(p_k - c) x t_k; t_k]`` (``t_k`` the contact's tangential force; the condim-4 torsional
  moments are not in the engine seam, so they are not in this load), and along the grasp axis the pads'
  total force ``T = sum_k (f_n,k n_k + t_k) . a1``;
* pad friction usage ``sum_k |t_k| / (mu sum_k f_n,k)`` (1: every contact of the pad at its cone), NaN
  for a pad without contact; the worst pad is the one with the largest usage (-1: none).
"""

import warp as wp

from wamhand_warp.kernels.margin import (
    FREE_AXIS, USAGE_CAP, _axis, _gauge, _regularization, _vec3d, axis_share, contact_block, grasp_frame, vec6d,
)  # fmt: skip

__all__: list[str] = []


@wp.kernel
def true_grasp_margin_kernel(
    contact_count: wp.array[wp.int32],  # (world_count,) valid engine contact slots
    contact_pad: wp.array2d[wp.int32],  # (world_count, C) pad id of each slot (0..2 fingers, 3 palm, -1 link)
    contact_point: wp.array2d[wp.vec3],  # (world_count, C) [m] world
    contact_normal: wp.array2d[wp.vec3],  # (world_count, C) unit, hand into the object, world
    contact_force_n: wp.array2d[wp.float32],  # (world_count, C) [N]
    contact_force_t: wp.array2d[wp.vec3],  # (world_count, C) [N] tangential force of the hand on the object
    sensed_point: wp.array2d[wp.vec3],  # (world_count, 3) [m] the controller's pad points (pads out of contact)
    sensed_normal: wp.array2d[wp.vec3],  # (world_count, 3) unit, the controller's pad normals
    mu: wp.array[wp.float32],  # (world_count,) sliding coefficient pad/object
    mu_t: wp.array[wp.float32],  # (world_count,) torsional coefficient [m]
    min_force: float,  # [N] total normal force below which there is no grasp (NaN)
    iterations: int,  # golden-section steps per level
    with_capacity: int,  # 1: recompute the capacities; 0: keep the last ones
    # outputs
    load: wp.array2d[wp.float32],  # (world_count, 6) pads' friction wrench on the object, grasp frame (a1: T)
    capacity: wp.array2d[wp.float32],  # (world_count, 6) pure capacity about / along each axis (in/out)
    usage: wp.array[wp.float32],  # (world_count,) max(u_friction(load), |T| / C)
    margin: wp.array[wp.float32],  # (world_count,) 1 - usage
    pad_usage: wp.array2d[wp.float32],  # (world_count, 3) sum |t| / (mu sum f_n) per pad (NaN: no contact)
    worst_pad: wp.array[wp.int32],  # (world_count,) argmax of pad_usage (-1: no pad in contact)
    pad_point: wp.array2d[wp.vec3],  # (world_count, 3) [m] the pads' force-weighted points, world
    pad_normal: wp.array2d[wp.vec3],  # (world_count, 3) the pads' force-weighted normals, world
    pad_force: wp.array2d[wp.float32],  # (world_count, 3) [N] the pads' normal forces
):
    w = wp.tid()
    n_slots = contact_count[w]
    fz = wp.float64(0.0)
    fsum = wp.vec3d(fz, fz, fz)
    psum0 = wp.vec3d()
    psum1 = wp.vec3d()
    psum2 = wp.vec3d()
    nsum0 = wp.vec3d()
    nsum1 = wp.vec3d()
    nsum2 = wp.vec3d()
    tabs = wp.vec3d()
    for k in range(n_slots):
        pad = contact_pad[w, k]
        if pad < 0 or pad > 2:
            continue
        fn = wp.float64(contact_force_n[w, k])
        p = _vec3d(contact_point[w, k])
        n = _vec3d(contact_normal[w, k])
        fsum[pad] = fsum[pad] + fn
        tabs[pad] = tabs[pad] + wp.length(_vec3d(contact_force_t[w, k]))
        if pad == 0:
            psum0 = psum0 + fn * p
            nsum0 = nsum0 + fn * n
        elif pad == 1:
            psum1 = psum1 + fn * p
            nsum1 = nsum1 + fn * n
        else:
            psum2 = psum2 + fn * p
            nsum2 = nsum2 + fn * n
    # per-pad points and normals (the sensed ones where the pad has no engine contact)
    p0 = _vec3d(sensed_point[w, 0])
    p1 = _vec3d(sensed_point[w, 1])
    p2 = _vec3d(sensed_point[w, 2])
    n0 = _vec3d(sensed_normal[w, 0])
    n1 = _vec3d(sensed_normal[w, 1])
    n2 = _vec3d(sensed_normal[w, 2])
    if fsum[0] > fz:
        p0 = psum0 / fsum[0]
        n0 = wp.normalize(nsum0)
    if fsum[1] > fz:
        p1 = psum1 / fsum[1]
        n1 = wp.normalize(nsum1)
    if fsum[2] > fz:
        p2 = psum2 / fsum[2]
        n2 = wp.normalize(nsum2)
    pad_point[w, 0] = wp.vec3(wp.float32(p0[0]), wp.float32(p0[1]), wp.float32(p0[2]))
    pad_point[w, 1] = wp.vec3(wp.float32(p1[0]), wp.float32(p1[1]), wp.float32(p1[2]))
    pad_point[w, 2] = wp.vec3(wp.float32(p2[0]), wp.float32(p2[1]), wp.float32(p2[2]))
    pad_normal[w, 0] = wp.vec3(wp.float32(n0[0]), wp.float32(n0[1]), wp.float32(n0[2]))
    pad_normal[w, 1] = wp.vec3(wp.float32(n1[0]), wp.float32(n1[1]), wp.float32(n1[2]))
    pad_normal[w, 2] = wp.vec3(wp.float32(n2[0]), wp.float32(n2[1]), wp.float32(n2[2]))
    for i in range(3):
        pad_force[w, i] = wp.float32(fsum[i])
    m_ = wp.float64(mu[w])
    worst = int(-1)
    worst_u = wp.float64(-1.0)
    for i in range(3):
        if fsum[i] > fz:
            u_i = tabs[i] / (m_ * fsum[i])
            pad_usage[w, i] = wp.float32(u_i)
            if u_i > worst_u:
                worst_u = u_i
                worst = i
        else:
            pad_usage[w, i] = wp.nan
    worst_pad[w] = worst
    c = (p0 + p1 + p2) / wp.float64(3.0)
    r = grasp_frame(p0, p1, p2)
    rt = wp.transpose(r)
    a1 = wp.vec3d(r[0, 0], r[1, 0], r[2, 0])
    # the pads' friction wrench about c, and their total force along the grasp axis
    f = wp.vec3d()
    mc = wp.vec3d()
    t_axis = fz
    for k in range(n_slots):
        pad = contact_pad[w, k]
        if pad < 0 or pad > 2:
            continue
        t = _vec3d(contact_force_t[w, k])
        f = f + t
        mc = mc + wp.cross(_vec3d(contact_point[w, k]) - c, t)
        t_axis = t_axis + wp.dot(wp.float64(contact_force_n[w, k]) * _vec3d(contact_normal[w, k]) + t, a1)
    fg = rt * f
    mg = rt * mc
    ld = vec6d(mg[0], mg[1], mg[2], t_axis, fg[1], fg[2])
    for i in range(6):
        load[w, i] = wp.float32(ld[i])
    if fsum[0] + fsum[1] + fsum[2] < wp.float64(min_force):
        for i in range(6):
            capacity[w, i] = 0.0
        usage[w] = wp.nan
        margin[w] = wp.nan
        return
    mt = wp.float64(mu_t[w])
    k1 = contact_block(rt * (p0 - c), rt * n0, fsum[0], m_, mt)
    k2 = contact_block(rt * (p1 - c), rt * n1, fsum[1], m_, mt)
    k3 = contact_block(rt * (p2 - c), rt * n2, fsum[2], m_, mt)
    reg = _regularization(k1 + k2 + k3)
    c_axis = fsum[0] * wp.abs(wp.dot(n0, a1)) + fsum[1] * wp.abs(wp.dot(n1, a1)) + fsum[2] * wp.abs(wp.dot(n2, a1))
    for i in range(6):
        if i == FREE_AXIS:
            capacity[w, i] = wp.float32(c_axis)
        elif with_capacity != 0 or not (capacity[w, i] > 0.0):
            capacity[w, i] = wp.float32(wp.float64(1.0) / wp.max(_gauge(k1, k2, k3, reg, _axis(i), iterations), wp.float64(1.0e-30)))
    u = wp.min(wp.max(_gauge(k1, k2, k3, reg, ld, iterations), axis_share(t_axis, c_axis)), wp.float64(USAGE_CAP))
    usage[w] = wp.float32(u)
    margin[w] = wp.float32(wp.float64(1.0) - u)
