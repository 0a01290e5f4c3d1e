"""Kernels of the ``mujoco_rollout`` engine: its inputs into ``rollout``'s control rows, and ``rollout``'s
returned state and sensor data into the engine seam.

``mujoco.rollout`` steps every world one ``mj_step`` and returns the state after it (time, qpos, qvel,
float64) and the sensor data of the step's ``mj_forward`` (the state before it). The seam wants what
``native/mjbatch.c`` exports: contacts, wrist wrench and table force at the pre-step state (the
sensors), joints and body poses at the post-step state. The poses are MuJoCo's ``mj_kinematics`` of
the returned ``qpos`` (hinge and free joints, mocap bodies), computed here in float64 for every body.
The sensor data also gives the frame orientations and angular accelerations of every body (and the
linear one of the free body), from which :func:`export_rollout_seam_kernel` rebuilds the step's
``qacc``: the solver's warm start for the next step, which ``rollout`` takes but does not return.

* hinge j (body b, parent p): ``qacc_j = a_j . (alpha_b - alpha_p)`` with ``a_j`` the joint axis in
  the world; the velocity-product term of the child's angular acceleration, ``(omega_p x a_j) qd_j``,
  has no component along ``a_j``;
* free joint: ``qacc = [a_origin - g, R^T alpha]`` (MuJoCo's frame accelerations carry ``-g``: the world
  body's acceleration is ``-gravity``; its angular dofs are in the body frame).

One thread per world, everything in the world's own rows: a world depends only on its own data.
"""

import warp as wp

MAX_CONTACTS = wp.constant(32)  # must equal wamhand_warp.engines.signals.MAX_CONTACTS
HAND_FIELDS = wp.constant(14)  # must equal wamhand_warp.engines.rollout_model.HAND_FIELDS
ENV_FIELDS = wp.constant(4)  # must equal wamhand_warp.engines.rollout_model.ENV_FIELDS
JNT_FREE = wp.constant(0)
JNT_HINGE = wp.constant(3)


@wp.kernel
def write_rollout_control_kernel(
    dof: wp.array[wp.int32],  # (15,) MuJoCo dof of each servo torque: arm 7, hand 8
    xfrc_col: int,  # column of the object's xfrc_applied in a control row (nv + 6 * body)
    tau: wp.array2d[wp.float32],  # (world_count, 15) [N m]
    push: wp.array2d[wp.float32],  # (world_count, 6) [N, N m] on the object, world, at its COM
    # outputs
    control: wp.array2d[wp.float64],  # (world_count, ncontrol): qfrc_applied (nv), xfrc_applied (6 nbody)
):
    """The servo torques and the handle wrench into each world's control row."""
    w = wp.tid()
    for k in range(15):
        control[w, dof[k]] = wp.float64(tau[w, k])
    for k in range(6):
        control[w, xfrc_col + k] = wp.float64(push[w, k])


@wp.func
def _quat_wxyz(a: wp.array2d[wp.float64], w: int, i: int):
    """MuJoCo's (w, x, y, z) quaternion at column i of row w, as Warp's (x, y, z, w)."""
    return wp.quatd(a[w, i + 1], a[w, i + 2], a[w, i + 3], a[w, i])


@wp.func
def _vec3(a: wp.array2d[wp.float64], w: int, i: int):
    return wp.vec3d(a[w, i], a[w, i + 1], a[w, i + 2])


@wp.func
def _pose32(p: wp.vec3d, q: wp.quatd):
    return wp.transform(wp.vec3(wp.float32(p[0]), wp.float32(p[1]), wp.float32(p[2])),
                        wp.quat(wp.float32(q[0]), wp.float32(q[1]), wp.float32(q[2]), wp.float32(q[3])))  # fmt: skip


@wp.func
def _vec32(v: wp.vec3d):
    return wp.vec3(wp.float32(v[0]), wp.float32(v[1]), wp.float32(v[2]))


@wp.struct
class RolloutTables:
    """The export kernel's model, seam and sensor tables (one world: every world's model has the same
    structure). Packed in one struct: a CPU launch costs ~1.6 us per argument."""

    body_parent: wp.array(dtype=wp.int32)  # (nbody,)
    body_mocap: wp.array(dtype=wp.int32)  # (nbody,) mocap id or -1
    body_pos: wp.array(dtype=wp.vec3d)  # (nbody,) in the parent frame
    body_quat: wp.array(dtype=wp.quatd)  # (nbody,) in the parent frame, Warp order
    mocap_pos: wp.array(dtype=wp.vec3d)  # (nmocap,)
    mocap_quat: wp.array(dtype=wp.quatd)  # (nmocap,)
    body_jnt: wp.array(dtype=wp.int32)  # (nbody,) the body's joint or -1
    jnt_type: wp.array(dtype=wp.int32)  # (njnt,)
    jnt_qpos: wp.array(dtype=wp.int32)  # (njnt,)
    jnt_dof: wp.array(dtype=wp.int32)  # (njnt,)
    jnt_pos: wp.array(dtype=wp.vec3d)  # (njnt,) anchor in the body frame
    jnt_axis: wp.array(dtype=wp.vec3d)  # (njnt,) in the body frame
    qpos0: wp.array(dtype=wp.float64)  # (nq,)
    gravity: wp.vec3d
    arm_qpos: wp.array(dtype=wp.int32)  # (7,)
    arm_dof: wp.array(dtype=wp.int32)
    hand_qpos: wp.array(dtype=wp.int32)  # (8,)
    hand_dof: wp.array(dtype=wp.int32)
    pad_body: wp.array(dtype=wp.int32)  # (4,)
    palm_body: int
    obj_body: int
    obj_dof: int
    rec_body: wp.array(dtype=wp.int32)  # (B,) recorded bodies, -1: none
    hand_adr: wp.array(dtype=wp.int32)  # (H,) first column of each hand geom's contact sensor
    hand_pad: wp.array(dtype=wp.int32)  # (H,) its pad id, -1 for a hand link without a pad
    hand_slots: int
    env_adr: wp.array(dtype=wp.int32)  # (E,) first column of each environment geom's contact sensor
    env_slots: int
    ft_force: int  # column of the F/T site's force (site frame)
    ft_torque: int  # column of its torque (about the site, site frame)
    ft_quat: int  # column of its orientation (wxyz)
    quat_adr: wp.array(dtype=wp.int32)  # (nbody,) column of each body's frame orientation, -1 for the world
    angacc_adr: wp.array(dtype=wp.int32)  # (nbody,) column of each body's angular acceleration, -1 for the world
    linacc_adr: wp.array(dtype=wp.int32)  # (nbody,) column of the linear acceleration (free bodies), else -1


@wp.struct
class RolloutSeam:
    """The engine seam's arrays (:class:`~wamhand_warp.engines.signals.EngineSignals`) and the recorded bodies' poses."""

    time: wp.array(dtype=wp.float32)
    arm_q: wp.array2d(dtype=wp.float32)
    arm_qd: wp.array2d(dtype=wp.float32)
    hand_q: wp.array2d(dtype=wp.float32)
    hand_qd: wp.array2d(dtype=wp.float32)
    contact_count: wp.array(dtype=wp.int32)
    contact_pad: wp.array2d(dtype=wp.int32)
    contact_point: wp.array2d(dtype=wp.vec3)
    contact_normal: wp.array2d(dtype=wp.vec3)
    contact_force_n: wp.array2d(dtype=wp.float32)
    contact_force_t: wp.array2d(dtype=wp.vec3)
    pad_pose: wp.array2d(dtype=wp.transform)
    wrist_wrench: wp.array2d(dtype=wp.float32)
    sensor_pose: wp.array(dtype=wp.transform)
    palm_pose: wp.array(dtype=wp.transform)
    object_pose: wp.array(dtype=wp.transform)
    object_twist: wp.array2d(dtype=wp.float32)
    env_force: wp.array(dtype=wp.float32)
    body_pose: wp.array2d(dtype=wp.transform)  # (world_count, B)


@wp.kernel
def export_rollout_seam_kernel(
    t: RolloutTables,
    nq: int,
    nv: int,
    stepped: int,  # 1: after a step (state, warm start, divergence); 0: a refresh at the current state
    new_state: wp.array2d[wp.float64],  # (world_count, nstate) time, qpos, qvel after the step
    sensordata: wp.array2d[wp.float64],  # (world_count, nsensordata) at the pre-step state
    state: wp.array2d[wp.float64],  # (world_count, nstate) next step's initial state (live worlds)
    warmstart: wp.array2d[wp.float64],  # (world_count, nv) next step's warm start (qacc of this step)
    xpos: wp.array2d[wp.vec3d],  # (world_count, nbody) scratch: body frames after the step
    xquat: wp.array2d[wp.quatd],  # (world_count, nbody)
    status: wp.array[wp.int32],  # (world_count,) 0 ok, 1 diverged (frozen)
    overflow: wp.array[wp.int32],  # (world_count,) set to 1 by contacts beyond the sensor slots or the seam's
    o: RolloutSeam,
):
    """The seam of world w from ``rollout``'s outputs (the pipeline of ``native/mjbatch.c``'s step)."""
    w = wp.tid()
    if status[w] != 0:
        return  # a diverged world is frozen; the others go on
    sd = sensordata
    # --- pre-step: wrist wrench (hand on the arm, world components, about the sensor origin)
    rs = _quat_wxyz(sd, w, t.ft_quat)
    f = wp.quat_rotate(rs, _vec3(sd, w, t.ft_force))
    m = wp.quat_rotate(rs, _vec3(sd, w, t.ft_torque))
    for k in range(3):
        o.wrist_wrench[w, k] = wp.float32(-f[k])
        o.wrist_wrench[w, 3 + k] = wp.float32(-m[k])
    # --- pre-step: hand-object contacts into slots (force > 0), table / floor force summed
    slot = int(0)
    over = int(0)
    for s in range(t.hand_adr.shape[0]):
        a = t.hand_adr[s]
        if wp.int32(sd[w, a]) > t.hand_slots:
            over = 1
        for i in range(t.hand_slots):
            b = a + i * HAND_FIELDS
            fn = sd[w, b + 1]
            if fn > wp.float64(0.0):
                if slot < MAX_CONTACTS:
                    n = _vec3(sd, w, b + 8)
                    t1 = _vec3(sd, w, b + 11)
                    ft = sd[w, b + 2] * t1 + sd[w, b + 3] * wp.cross(n, t1)
                    pt = _vec3(sd, w, b + 5) - wp.float64(0.5) * sd[w, b + 4] * n
                    o.contact_pad[w, slot] = t.hand_pad[s]
                    o.contact_point[w, slot] = _vec32(pt)
                    o.contact_normal[w, slot] = _vec32(n)
                    o.contact_force_n[w, slot] = wp.float32(fn)
                    o.contact_force_t[w, slot] = _vec32(ft)
                    slot += 1
                else:
                    over = 1
    o.contact_count[w] = slot
    for i in range(slot, MAX_CONTACTS):
        o.contact_pad[w, i] = -1
        o.contact_point[w, i] = wp.vec3(0.0)
        o.contact_normal[w, i] = wp.vec3(0.0)
        o.contact_force_n[w, i] = 0.0
        o.contact_force_t[w, i] = wp.vec3(0.0)
    env = wp.float64(0.0)
    for s in range(t.env_adr.shape[0]):
        a = t.env_adr[s]
        if wp.int32(sd[w, a]) > t.env_slots:
            over = 1
        for i in range(t.env_slots):
            env += wp.abs(sd[w, a + i * ENV_FIELDS + 1])
    o.env_force[w] = wp.float32(env)
    if over != 0:
        overflow[w] = 1
    # --- post-step state: finite and bounded, else the world is frozen (object pose NaN)
    x = new_state
    if stepped != 0:
        ok = int(1)
        for i in range(nq):
            if not wp.isfinite(x[w, 1 + i]):
                ok = 0
        for i in range(nv):
            v = x[w, 1 + nq + i]
            if not wp.isfinite(v) or wp.abs(v) > wp.float64(1e4):
                ok = 0
        if ok == 0:
            status[w] = 1
            nan = wp.float32(wp.nan)
            o.object_pose[w] = wp.transform(wp.vec3(nan), wp.quat(nan, nan, nan, nan))
            return
        # warm start: this step's qacc from the pre-step frame accelerations
        for b in range(1, t.body_parent.shape[0]):
            j = t.body_jnt[b]
            if j < 0:
                continue
            d = t.jnt_dof[j]
            qb = _quat_wxyz(sd, w, t.quat_adr[b])
            ab = _vec3(sd, w, t.angacc_adr[b])
            if t.jnt_type[j] == JNT_HINGE:
                pb = t.body_parent[b]
                ap = wp.vec3d(wp.float64(0.0))
                if t.angacc_adr[pb] >= 0:
                    ap = _vec3(sd, w, t.angacc_adr[pb])
                warmstart[w, d] = wp.dot(wp.quat_rotate(qb, t.jnt_axis[j]), ab - ap)
            else:
                la = _vec3(sd, w, t.linacc_adr[b]) + t.gravity
                aa = wp.quat_rotate_inv(qb, ab)
                for k in range(3):
                    warmstart[w, d + k] = la[k]
                    warmstart[w, d + 3 + k] = aa[k]
        for i in range(state.shape[1]):
            state[w, i] = x[w, i]
    # --- post-step kinematics (mj_kinematics of the hinge / free / mocap bodies), float64
    xpos[w, 0] = wp.vec3d(wp.float64(0.0))
    xquat[w, 0] = wp.quatd(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0), wp.float64(1.0))
    for b in range(1, t.body_parent.shape[0]):
        par = t.body_parent[b]
        mc = t.body_mocap[b]
        pos = wp.vec3d(wp.float64(0.0))
        q = wp.quatd(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0), wp.float64(1.0))
        if mc >= 0:
            pos = t.mocap_pos[mc]
            q = wp.normalize(t.mocap_quat[mc])
        else:
            pos = xpos[w, par] + wp.quat_rotate(xquat[w, par], t.body_pos[b])
            q = xquat[w, par] * t.body_quat[b]
        j = t.body_jnt[b]
        if j >= 0:
            a = t.jnt_qpos[j]
            if t.jnt_type[j] == JNT_FREE:
                pos = wp.vec3d(x[w, 1 + a], x[w, 2 + a], x[w, 3 + a])
                q = wp.normalize(wp.quatd(x[w, 5 + a], x[w, 6 + a], x[w, 7 + a], x[w, 4 + a]))
            else:
                anchor = pos + wp.quat_rotate(q, t.jnt_pos[j])
                q = q * wp.quat_from_axis_angle(t.jnt_axis[j], x[w, 1 + a] - t.qpos0[a])
                pos = anchor - wp.quat_rotate(q, t.jnt_pos[j])
        xpos[w, b] = pos
        xquat[w, b] = wp.normalize(q)
    # --- post-step seam: joints, frames, object twist, recorded bodies
    o.time[w] = wp.float32(x[w, 0])
    for k in range(7):
        o.arm_q[w, k] = wp.float32(x[w, 1 + t.arm_qpos[k]])
        o.arm_qd[w, k] = wp.float32(x[w, 1 + nq + t.arm_dof[k]])
    for k in range(8):
        o.hand_q[w, k] = wp.float32(x[w, 1 + t.hand_qpos[k]])
        o.hand_qd[w, k] = wp.float32(x[w, 1 + nq + t.hand_dof[k]])
    for k in range(4):
        o.pad_pose[w, k] = _pose32(xpos[w, t.pad_body[k]], xquat[w, t.pad_body[k]])
    o.palm_pose[w] = _pose32(xpos[w, t.palm_body], xquat[w, t.palm_body])
    o.sensor_pose[w] = o.palm_pose[w]
    o.object_pose[w] = _pose32(xpos[w, t.obj_body], xquat[w, t.obj_body])
    ang = wp.quat_rotate(xquat[w, t.obj_body], wp.vec3d(x[w, 1 + nq + t.obj_dof + 3], x[w, 1 + nq + t.obj_dof + 4], x[w, 1 + nq + t.obj_dof + 5]))
    for k in range(3):
        o.object_twist[w, k] = wp.float32(x[w, 1 + nq + t.obj_dof + k])
        o.object_twist[w, 3 + k] = wp.float32(ang[k])
    for k in range(t.rec_body.shape[0]):
        rb = t.rec_body[k]
        if rb < 0:
            o.body_pose[w, k] = wp.transform_identity()
        else:
            o.body_pose[w, k] = _pose32(xpos[w, rb], xquat[w, rb])
