"""The C-free fallback of the ``mujoco_c`` engine: the same worlds, stepped through MuJoCo's Python bindings.

Chosen automatically (one warning line) by :func:`wamhand_warp.engines.factory.make_engine` when the
native library is missing: no built extension and no C compiler, a library that does not match the
installed mujoco, or ``WAMHAND_NATIVE=off``; or asked for with ``--solver mujoco_py``.

It is :class:`~wamhand_warp.engines.mujoco_c.MujocoBatchEngine` (Newton's compiled model, one copy and
one ``MjData`` per world, per-world parameters, resets) with the native pool replaced: each physics
step runs, per world, the pipeline ``native/mjbatch.c`` runs in C — inputs -> ``qfrc_applied`` /
``xfrc_applied``, ``mj_forward``, ``mj_rnePostConstraint``, export of contacts / wrist wrench / table
force, ``mj_implicit``, ``mj_kinematics``, export of joints and poses — and fills the same
:class:`~wamhand_warp.engines.signals.EngineSignals` (float32 views of the same Warp arrays), with the
contact forces decoded like ``mj_contactForce``, the arithmetic on Python floats in the C code's order. Same dynamics calls in the same order: a
world's trajectory matches ``mujoco_c`` to float rounding (``tests/engines/test_fallback.py`` states
the band).

Why not ``mujoco.rollout`` / ``mujoco.batch`` (MuJoCo's threaded stepping): they return the state,
sensor data and fixed-size derived fields, but not the contact list nor the constraint forces, and the
seam needs both at the pre-step state together with the post-step poses; getting them would cost a
second ``mj_forward`` per world and step in Python, which is slower on any core count this project runs
on than the single pass here. The bindings hold the GIL inside ``mj_forward`` (two Python threads ran
slower than one), so this engine runs on one core, with a loop over worlds in Python: ``wamhand
bench`` measures it (mode ``fallback``) and benchmarks/RESULTS.md records the rate.
"""

from __future__ import annotations

import numpy as np

from wamhand_warp.engines.mujoco_c import MujocoBatchEngine

_FLAG_PUSH = 1
ROLE_HAND, ROLE_OBJECT, ROLE_ENV = 4, 5, 6


class MujocoPythonEngine(MujocoBatchEngine):
    """N worlds of the ``mujoco_c`` scene stepped through the mujoco Python bindings (no C compiler)."""

    solver_name = "mujoco_py"

    # ------------------------------------------------------------------------------------------
    def _start_backend(self) -> None:
        mj = self._mj
        self.thread_count = 1
        self._pyramidal = int(self._base_model.opt.cone) == int(mj.mjtCone.mjCONE_PYRAMIDAL)
        lay = self._layout
        self._root_of_palm = int(self._base_model.body_rootid[lay["palm"]])
        self._arm_dof = np.asarray(lay["arm_dof"], dtype=np.intp)
        self._hand_dof = np.asarray(lay["hand_dof"], dtype=np.intp)
        self._arm_qpos = np.asarray(lay["arm_qpos"], dtype=np.intp)
        self._hand_qpos = np.asarray(lay["hand_qpos"], dtype=np.intp)
        self._pads = np.asarray(lay["pads"], dtype=np.intp)
        self._body_ids = np.asarray(self._bodies, dtype=np.intp)
        self._body_ok = self._body_ids >= 0
        self._role_list = [int(r) for r in self._roles]
        self._cap = int(self.signals.contact_pad.shape[1])
        s = self.signals
        # host views of the seam's Warp arrays (CPU: the same memory)
        self._out = {name: getattr(s, name).numpy() for name in (
            "time", "arm_q", "arm_qd", "hand_q", "hand_qd", "contact_count", "contact_pad", "contact_point",
            "contact_normal", "contact_force_n", "contact_force_t", "pad_pose", "wrist_wrench", "sensor_pose",
            "palm_pose", "object_pose", "object_twist", "env_force")}  # fmt: skip
        self._status = self.status.numpy()
        self._body_out = self.body_pose.numpy()

    def _bind_backend(self) -> None:
        self._tau = self.inputs.servo_torque.numpy()
        self._push = self.inputs.handle_wrench.numpy()

    def _refresh(self) -> None:
        mj = self._mj
        for k in range(self.world_count):
            m, d = self.models[k], self.datas[k]
            mj.mj_forward(m, d)
            mj.mj_rnePostConstraint(m, d)
            self._export_forces(k, m, d)
            self._export_state(k, d)
            self._export_world_bodies(k, d)

    def _export_bodies(self) -> None:
        for k in range(self.world_count):
            self._export_world_bodies(k, self.datas[k])

    def _step_backend(self, flags: int) -> int:
        mj, lay = self._mj, self._layout
        obj = lay["obj"]
        push = bool(flags & _FLAG_PUSH)
        for k in range(self.world_count):  # the fallback's loop over worlds (the native engine has none)
            if self._status[k] != 0:
                continue  # a diverged world is frozen; the others go on
            m, d = self.models[k], self.datas[k]
            tau = self._tau[k].astype(np.float64)
            d.qfrc_applied[self._arm_dof] = tau[:7]
            d.qfrc_applied[self._hand_dof] = tau[7:]
            d.xfrc_applied[obj] = self._push[k] if push else 0.0
            mj.mj_forward(m, d)
            mj.mj_rnePostConstraint(m, d)
            self._export_forces(k, m, d)
            mj.mj_implicit(m, d)
            mj.mj_kinematics(m, d)
            # NaN in qvel fails the comparison too
            if not (np.isfinite(d.qpos).all() and np.abs(d.qvel).max(initial=0.0) <= 1e4):
                self._status[k] = 1
                self._out["object_pose"][k] = np.nan
                continue
            self._export_state(k, d)
        return int(np.count_nonzero(self._status))

    def _stop_backend(self) -> None:
        pass

    # ------------------------------------------------------------------------------------------
    def _export_forces(self, k: int, m, d) -> None:
        """Wrist wrench, hand-object contact slots and table force of world ``k``: mjbatch's
        export_forces line by line, on Python floats (doubles, the C code's order of operations)."""
        o, lay = self._out, self._layout
        palm = lay["palm"]
        cf = d.cfrc_int[palm].tolist()
        c = d.subtree_com[self._root_of_palm].tolist()
        sp = d.xpos[palm].tolist()
        r0, r1_, r2_ = c[0] - sp[0], c[1] - sp[1], c[2] - sp[2]
        f0, f1, f2_ = cf[3], cf[4], cf[5]
        o["wrist_wrench"][k] = (-f0, -f1, -f2_, -(cf[0] + r1_ * f2_ - r2_ * f1), -(cf[1] + r2_ * f0 - r0 * f2_),
                                -(cf[2] + r0 * f1 - r1_ * f0))  # fmt: skip
        cap = self._cap
        ncon = int(d.ncon)
        env = 0.0
        pads, pts, nrms, fns, fts = [], [], [], [], []
        if ncon:
            con = d.contact
            geom = con.geom.tolist()
            role = self._role_list
            efc = None
            for i in range(ncon):
                g1, g2 = geom[i]
                ra, rb = role[g1], role[g2]
                hand1 = 0 <= ra <= ROLE_HAND and rb == ROLE_OBJECT
                hand2 = 0 <= rb <= ROLE_HAND and ra == ROLE_OBJECT
                env_pair = (ra == ROLE_OBJECT and rb == ROLE_ENV) or (ra == ROLE_ENV and rb == ROLE_OBJECT)
                if not (hand1 or hand2 or env_pair):
                    continue
                if efc is None:
                    efc = d.efc_force
                    frames, adrs, dims = con.frame.tolist(), con.efc_address.tolist(), con.dim.tolist()
                    poss, dists, mus = con.pos.tolist(), con.dist.tolist(), con.friction.tolist()
                fa, fb, fc = _contact_force(efc, adrs[i], dims[i], mus[i], self._pyramidal)
                fr = frames[i]  # rows: normal, tangent 1, tangent 2
                w0 = fa * fr[0] + fb * fr[3] + fc * fr[6]  # force on geom 2, world
                w1 = fa * fr[1] + fb * fr[4] + fc * fr[7]
                w2 = fa * fr[2] + fb * fr[5] + fc * fr[8]
                n0, n1, n2 = fr[0], fr[1], fr[2]
                if env_pair:
                    env += abs(w0 * n0 + w1 * n1 + w2 * n2)
                    continue
                q, dd = poss[i], dists[i]
                if hand1:
                    fo = (w0, w1, w2)
                    no = (n0, n1, n2)
                    pt = (q[0] - 0.5 * dd * n0, q[1] - 0.5 * dd * n1, q[2] - 0.5 * dd * n2)
                    pad = ra
                else:
                    fo = (-w0, -w1, -w2)
                    no = (-n0, -n1, -n2)
                    pt = (q[0] + 0.5 * dd * n0, q[1] + 0.5 * dd * n1, q[2] + 0.5 * dd * n2)
                    pad = rb
                fnv = fo[0] * no[0] + fo[1] * no[1] + fo[2] * no[2]
                if fnv <= 0.0 or len(pads) >= cap:
                    continue
                pads.append(-1 if pad == ROLE_HAND else pad)
                pts.append(pt)
                nrms.append(no)
                fts.append((fo[0] - fnv * no[0], fo[1] - fnv * no[1], fo[2] - fnv * no[2]))
                fns.append(fnv)
        n = len(pads)
        o["contact_count"][k] = n
        o["env_force"][k] = env
        o["contact_pad"][k] = -1
        for name in ("contact_point", "contact_normal", "contact_force_n", "contact_force_t"):
            o[name][k] = 0.0
        if n:
            o["contact_pad"][k, :n] = pads
            o["contact_point"][k, :n] = pts
            o["contact_normal"][k, :n] = nrms
            o["contact_force_n"][k, :n] = fns
            o["contact_force_t"][k, :n] = fts

    def _export_state(self, k: int, d) -> None:
        o, lay = self._out, self._layout
        o["time"][k] = d.time
        o["arm_q"][k] = d.qpos[self._arm_qpos]
        o["arm_qd"][k] = d.qvel[self._arm_dof]
        o["hand_q"][k] = d.qpos[self._hand_qpos]
        o["hand_qd"][k] = d.qvel[self._hand_dof]
        o["pad_pose"][k] = _pose7(d.xpos[self._pads], d.xquat[self._pads])
        pb, ob = lay["palm"], lay["obj"]
        o["palm_pose"][k] = _pose7(d.xpos[pb], d.xquat[pb])
        o["sensor_pose"][k] = o["palm_pose"][k]
        o["object_pose"][k] = _pose7(d.xpos[ob], d.xquat[ob])
        v = d.qvel[lay["obj_dof"] : lay["obj_dof"] + 6]
        o["object_twist"][k, :3] = v[:3]
        o["object_twist"][k, 3:] = d.xmat[ob].reshape(3, 3) @ v[3:]

    def _export_world_bodies(self, k: int, d) -> None:
        out = self._body_out[k]
        ids = self._body_ids
        ok = self._body_ok
        out[~ok] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        if ok.any():
            out[ok] = _pose7(d.xpos[ids[ok]], d.xquat[ids[ok]])


def _pose7(pos, quat_wxyz) -> np.ndarray:
    """[p, q xyzw] rows from MuJoCo positions and (w, x, y, z) quaternions."""
    pos = np.asarray(pos)
    q = np.asarray(quat_wxyz)
    return np.concatenate([pos, q[..., 1:4], q[..., :1]], axis=-1)


def _contact_force(efc, adr: int, dim: int, mu, pyramidal: bool) -> tuple[float, float, float]:
    """Normal and two tangential forces of one contact in its frame (``mj_contactForce``, torsional
    parts dropped): its constraint forces, decoded from the pyramid when the cone is pyramidal; zero
    for a contact excluded from the constraints."""
    if adr < 0:
        return 0.0, 0.0, 0.0
    if dim == 1:
        return float(efc[adr]), 0.0, 0.0
    if pyramidal:
        pyr = efc[adr : adr + 2 * (dim - 1)].tolist()
        s = 0.0
        for x in pyr:  # the order of mju_decodePyramid's sum
            s += x
        t1 = (pyr[0] - pyr[1]) * mu[0]
        t2 = (pyr[2] - pyr[3]) * mu[1] if dim > 2 else 0.0
        return s, t1, t2
    f = efc[adr : adr + 3].tolist()
    return f[0], f[1], (f[2] if dim > 2 else 0.0)


__all__ = ["MujocoPythonEngine"]
