"""Direct MuJoCo C stepping of Newton's compiled model, for one world on the CPU.

Newton's ``SolverMuJoCo(use_mujoco_cpu=True)`` wraps each ``mj_step`` in per-step Python glue
(state conversion both ways, contact export through temporary Warp arrays, body-force kernels): on
this scene ~1.2 ms of a 1.3 ms step, where MuJoCo itself takes ~30 us. This module steps the *same*
``mj_model`` that Newton compiled (same MJCF conversion, options, solref, no-slip) with the same
pipeline Newton uses for its observables (``mj_forward`` -> ``mj_rnePostConstraint`` -> export ->
``mj_implicit``), and writes the engine seam directly from ``mj_data`` through zero-copy NumPy views
of the CPU Warp arrays. The joint servos are still the Warp kernel of :mod:`wamhand_warp.kernels.servo`.

Differences from Newton's path: MuJoCo's float64 state is kept between steps (Newton pushes its
float32 state back into ``mj_data`` every step), so results agree to float32 rounding, not bit for bit
(``tests/test_engine.py`` checks the agreement).
"""

from __future__ import annotations

import mujoco
import numpy as np


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return q[..., [1, 2, 3, 0]]


class MujocoFastPath:
    """Steps ``engine.solver.mj_model`` / ``mj_data`` for a one-world :class:`NewtonEngine`."""

    def __init__(self, engine) -> None:
        solver = engine.solver
        self.engine = engine
        self.m = solver.mj_model
        self.d = solver.mj_data
        self.m.opt.timestep = engine.dt
        m = self.m
        # Newton dof / joint-coordinate index of each MuJoCo dof (one world)
        dof_map = solver.mjc_dof_to_newton_dof.numpy().reshape(-1)[: m.nv]
        self.mj_dof = np.arange(m.nv)
        self.newton_dof = dof_map.astype(np.int64)
        body_map = solver.mjc_body_to_newton.numpy().reshape(-1)[: m.nbody]
        newton_to_mj_body = {int(b): i for i, b in enumerate(body_map) if b >= 0}
        self.palm = newton_to_mj_body[int(engine._palm_body[0])]
        self.obj = newton_to_mj_body[int(engine._object_body[0])]
        self.pads = np.array([newton_to_mj_body[int(b)] for b in engine._pad_body[0]])
        self.bodies = np.array([newton_to_mj_body.get(int(b), -1) for b in engine._world_bodies[0]])
        geom_map = solver.mjc_geom_to_newton_shape.numpy().reshape(-1)[: m.ngeom]
        self.geom_role = np.where(geom_map >= 0, engine._shape_role[np.maximum(geom_map, 0)], -1).astype(np.int64)
        # qpos / qvel addresses of the arm, hand and object joints (MuJoCo layout)
        jnt_map = solver.mjc_jnt_to_newton_jnt.numpy().reshape(-1)[: m.njnt]
        newton_q_start = engine.model.joint_q_start.numpy()
        q_to_mj = {}
        for j in range(m.njnt):
            q_to_mj[int(newton_q_start[jnt_map[j]])] = (int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]))
        self.arm_qpos = np.array([q_to_mj[int(i)][0] for i in engine._arm_qi[0]])
        self.arm_dof = np.array([q_to_mj[int(i)][1] for i in engine._arm_qi[0]])
        self.hand_qpos = np.array([q_to_mj[int(i)][0] for i in engine._hand_qi[0]])
        self.hand_dof = np.array([q_to_mj[int(i)][1] for i in engine._hand_qi[0]])
        self.obj_qpos, self.obj_dof = q_to_mj[int(engine._obj_qi[0, 0])]
        # Newton-layout views used by the servo kernel and the joint_f output (CPU: zero-copy)
        self.joint_q = engine.state_0.joint_q.numpy()
        self.joint_qd = engine.state_0.joint_qd.numpy()
        self.joint_f = engine.control.joint_f.numpy()
        self.newton_q_arm = engine._arm_qi[0]
        self.newton_qd_arm = engine._arm_di[0]
        self.newton_q_hand = engine._hand_qi[0]
        self.newton_qd_hand = engine._hand_di[0]
        s = engine.signals
        self.v = {name: getattr(s, name).numpy() for name in (
            "time", "arm_q", "arm_qd", "hand_q", "hand_qd", "contact_count", "contact_pad", "contact_point",
            "contact_normal", "contact_force_n", "contact_force_t", "pad_pose", "wrist_wrench", "sensor_pose",
            "palm_pose", "object_pose", "object_twist", "env_force")}  # fmt: skip
        self.object_wrench = engine.object_wrench.numpy()
        self._force = np.zeros(6)
        self.sync_from_newton()

    # ------------------------------------------------------------------------------------------
    def sync_from_newton(self) -> None:
        """Copy Newton's state (after a reset) into mj_data and refresh the seam."""
        e, m, d = self.engine, self.m, self.d
        q = e.state_0.joint_q.numpy()
        qd = e.state_0.joint_qd.numpy()
        d.qpos[self.arm_qpos] = q[self.newton_q_arm]
        d.qpos[self.hand_qpos] = q[self.newton_q_hand]
        o = int(e._obj_qi[0, 0])
        d.qpos[self.obj_qpos : self.obj_qpos + 3] = q[o : o + 3]
        x, y, z, w = q[o + 3 : o + 7]
        d.qpos[self.obj_qpos + 3 : self.obj_qpos + 7] = [w, x, y, z]
        d.qvel[:] = 0.0
        d.qvel[self.arm_dof] = qd[self.newton_qd_arm]
        d.qvel[self.hand_dof] = qd[self.newton_qd_hand]
        d.qacc_warmstart[:] = 0.0
        d.qfrc_applied[:] = 0.0
        d.xfrc_applied[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self._export(first=True)

    def step(self, push_active: bool) -> None:
        """One step: servo (Warp kernel) -> qfrc_applied, push -> xfrc_applied, forward, export, integrate."""
        e, m, d = self.engine, self.m, self.d
        jq, jqd = self.joint_q, self.joint_qd
        jq[self.newton_q_arm] = d.qpos[self.arm_qpos]
        jq[self.newton_q_hand] = d.qpos[self.hand_qpos]
        jqd[self.newton_qd_arm] = d.qvel[self.arm_dof]
        jqd[self.newton_qd_hand] = d.qvel[self.hand_dof]
        e._launch_servo()
        d.qfrc_applied[self.mj_dof] = self.joint_f[self.newton_dof]
        if push_active:
            # xfrc_applied: [force, torque] at the body COM, world frame (= the object origin here)
            d.xfrc_applied[self.obj, :3] = self.object_wrench[0, :3]
            d.xfrc_applied[self.obj, 3:] = self.object_wrench[0, 3:]
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        self._export_forces()
        mujoco.mj_implicit(m, d)
        mujoco.mj_kinematics(m, d)
        self._export(first=False)

    # ------------------------------------------------------------------------------------------
    def _export_forces(self) -> None:
        """Contacts, wrist wrench and table force of the pre-integration state (as Newton does)."""
        m, d, v = self.m, self.d, self.v
        # wrist wrench: cfrc_int[palm] = [torque about subtree_com(root), force] exerted by the parent
        root = m.body_rootid[self.palm]
        c = d.subtree_com[root]
        torque_c, f_arm = d.cfrc_int[self.palm, :3], d.cfrc_int[self.palm, 3:]
        s = d.xpos[self.palm]  # sensing frame origin = W origin
        m_s = torque_c + np.cross(c - s, f_arm)
        v["wrist_wrench"][0, :3] = -f_arm  # the hand on the arm
        v["wrist_wrench"][0, 3:] = -m_s
        # contacts between the hand and the object; table/floor on the object
        pads, pts, nrm = v["contact_pad"][0], v["contact_point"][0], v["contact_normal"][0]
        fn_out, ft_out = v["contact_force_n"][0], v["contact_force_t"][0]
        pads[:] = -1
        pts[:] = 0.0
        nrm[:] = 0.0
        fn_out[:] = 0.0
        ft_out[:] = 0.0
        n_slot = 0
        env = 0.0
        cap = pads.shape[0]
        role = self.geom_role
        for i in range(d.ncon):
            con = d.contact[i]
            r1, r2 = role[con.geom1], role[con.geom2]
            hand1 = 0 <= r1 <= 4 and r2 == 5
            hand2 = 0 <= r2 <= 4 and r1 == 5
            env_pair = (r1 == 5 and r2 == 6) or (r1 == 6 and r2 == 5)
            if not (hand1 or hand2 or env_pair):
                continue
            mujoco.mj_contactForce(m, d, i, self._force)
            frame = con.frame.reshape(3, 3)
            f2 = self._force[:3] @ frame  # force on geom2, world
            n = frame[0]
            if env_pair:
                env += abs(float(f2 @ n))
                continue
            if hand1:
                f_obj, normal, p = f2, n, con.pos - 0.5 * con.dist * n
                pad = r1
            else:
                f_obj, normal, p = -f2, -n, con.pos + 0.5 * con.dist * n
                pad = r2
            fn = float(f_obj @ normal)
            if fn <= 0.0 or n_slot >= cap:
                continue
            pads[n_slot] = -1 if pad == 4 else pad
            pts[n_slot] = p
            nrm[n_slot] = normal
            fn_out[n_slot] = fn
            ft_out[n_slot] = f_obj - fn * normal
            n_slot += 1
        v["contact_count"][0] = n_slot
        v["env_force"][0] = env

    def _export(self, first: bool) -> None:
        """Joint signals and poses of the post-integration state."""
        d, v = self.d, self.v
        if not first:
            v["time"][0] += self.engine.dt
        v["arm_q"][0] = d.qpos[self.arm_qpos]
        v["arm_qd"][0] = d.qvel[self.arm_dof]
        v["hand_q"][0] = d.qpos[self.hand_qpos]
        v["hand_qd"][0] = d.qvel[self.hand_dof]
        xpos, xquat = d.xpos, d.xquat
        v["pad_pose"][0, :, :3] = xpos[self.pads]
        v["pad_pose"][0, :, 3:] = _wxyz_to_xyzw(xquat[self.pads])
        v["palm_pose"][0, :3] = xpos[self.palm]
        v["palm_pose"][0, 3:] = _wxyz_to_xyzw(xquat[self.palm])
        v["sensor_pose"][0] = v["palm_pose"][0]
        v["object_pose"][0, :3] = xpos[self.obj]
        v["object_pose"][0, 3:] = _wxyz_to_xyzw(xquat[self.obj])
        # free-joint qvel: linear velocity of the body origin (world), angular velocity (body frame)
        lin = d.qvel[self.obj_dof : self.obj_dof + 3]
        ang_b = d.qvel[self.obj_dof + 3 : self.obj_dof + 6]
        v["object_twist"][0, :3] = lin
        v["object_twist"][0, 3:] = d.xmat[self.obj].reshape(3, 3) @ ang_b

    def body_poses(self) -> np.ndarray:
        """(1, B, 7) world poses of the engine's body list."""
        d = self.d
        out = np.zeros((1, self.bodies.size, 7))
        ok = self.bodies >= 0
        out[0, ok, :3] = d.xpos[self.bodies[ok]]
        out[0, ok, 3:] = _wxyz_to_xyzw(d.xquat[self.bodies[ok]])
        return out
