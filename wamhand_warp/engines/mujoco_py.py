"""The C-free fallback of the ``mujoco_c`` engine: the same worlds, stepped through MuJoCo's Python bindings.

Chosen automatically (one warning line) by :func:`wamhand_warp.engines.newton.make_engine` when the
native library is missing: no built extension and no C compiler, a library that does not match the
installed mujoco, or ``WAMHAND_NATIVE=off``; or asked for with ``--solver mujoco_py``.

It is :class:`~wamhand_warp.engines.mujoco_c.MujocoBatchEngine` (Newton's compiled model, one copy and
one ``MjData`` per world, per-world parameters, resets) with the native pool replaced: each physics
step runs, per world, the pipeline ``native/mjbatch.c`` runs in C — inputs -> ``qfrc_applied`` /
``xfrc_applied``, ``mj_forward``, ``mj_rnePostConstraint``, export of contacts / wrist wrench / table
force, ``mj_implicit``, ``mj_kinematics``, export of joints and poses — and fills the same
:class:`~wamhand_warp.engines.signals.EngineSignals` (float32 views of the same Warp arrays), with the
contact forces decoded like ``mj_contactForce`` in NumPy. Same dynamics calls in the same order: a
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
        s = self.signals
        # host views of the seam's Warp arrays (CPU: the same memory)
        self._out = {name: getattr(s, name).numpy() for name in (
            "time", "arm_q", "arm_qd", "hand_q", "hand_qd", "contact_count", "contact_pad", "contact_point",
            "contact_normal", "contact_force_n", "contact_force_t", "pad_pose", "wrist_wrench", "sensor_pose",
            "palm_pose", "object_pose", "object_twist", "env_force")}  # fmt: skip
        self._status = self.status.numpy()
        self._body_out = self.body_pose.numpy()

    def _bind_backend(self) -> None:
        self._tau = self.tau.numpy()
        self._push = self.object_wrench.numpy()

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
            if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all() and np.abs(d.qvel).max(initial=0.0) <= 1e4):
                self._status[k] = 1
                self._out["object_pose"][k] = np.nan
                continue
            self._export_state(k, d)
        return int(np.count_nonzero(self._status))

    def _stop_backend(self) -> None:
        pass

    # ------------------------------------------------------------------------------------------
    def _export_forces(self, k: int, m, d) -> None:
        """Wrist wrench, hand-object contact slots and table force of world ``k`` (mjbatch's export_forces)."""
        o, lay = self._out, self._layout
        palm = lay["palm"]
        cf = d.cfrc_int[palm]
        r = d.subtree_com[self._root_of_palm] - d.xpos[palm]
        f = cf[3:]
        ms = cf[:3] + np.cross(r, f)
        o["wrist_wrench"][k, :3] = -f
        o["wrist_wrench"][k, 3:] = -ms
        cap = o["contact_pad"].shape[1]
        o["contact_pad"][k] = -1
        o["contact_point"][k] = 0.0
        o["contact_normal"][k] = 0.0
        o["contact_force_n"][k] = 0.0
        o["contact_force_t"][k] = 0.0
        ncon = int(d.ncon)
        if ncon == 0:
            o["contact_count"][k] = 0
            o["env_force"][k] = 0.0
            return
        con = d.contact
        geom = np.asarray(con.geom[:ncon])
        role = self._roles[geom]
        r1, r2 = role[:, 0], role[:, 1]
        hand1 = (r1 >= 0) & (r1 <= ROLE_HAND) & (r2 == ROLE_OBJECT)
        hand2 = (r2 >= 0) & (r2 <= ROLE_HAND) & (r1 == ROLE_OBJECT)
        env = ((r1 == ROLE_OBJECT) & (r2 == ROLE_ENV)) | ((r1 == ROLE_ENV) & (r2 == ROLE_OBJECT))
        keep = hand1 | hand2 | env
        if not keep.any():
            o["contact_count"][k] = 0
            o["env_force"][k] = 0.0
            return
        idx = np.nonzero(keep)[0]
        force = _contact_forces(d, con, idx, self._pyramidal)  # (n, 3) in the contact frame
        frame = np.asarray(con.frame[idx]).reshape(-1, 3, 3)  # rows: normal, tangent 1, tangent 2
        f2 = np.einsum("ni,nij->nj", force, frame)  # force on geom 2, world
        n = frame[:, 0]
        e = env[idx]
        o["env_force"][k] = float(np.abs((f2[e] * n[e]).sum(axis=1)).sum()) if e.any() else 0.0
        h = ~e
        if not h.any():
            o["contact_count"][k] = 0
            return
        h1 = hand1[idx][h]
        sign = np.where(h1, 1.0, -1.0)[:, None]
        fo = sign * f2[h]
        no = sign * n[h]
        dist = np.asarray(con.dist[idx])[h][:, None]
        p = np.asarray(con.pos[idx])[h] - sign * 0.5 * dist * n[h]
        pad = np.where(h1, r1[idx][h], r2[idx][h])
        fnv = (fo * no).sum(axis=1)
        ok = np.nonzero(fnv > 0.0)[0][:cap]
        c = ok.size
        o["contact_count"][k] = c
        if c == 0:
            return
        o["contact_pad"][k, :c] = np.where(pad[ok] == ROLE_HAND, -1, pad[ok])
        o["contact_point"][k, :c] = p[ok]
        o["contact_normal"][k, :c] = no[ok]
        o["contact_force_t"][k, :c] = fo[ok] - fnv[ok, None] * no[ok]
        o["contact_force_n"][k, :c] = fnv[ok]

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


def _contact_forces(d, con, idx: np.ndarray, pyramidal: bool) -> np.ndarray:
    """(n, 3) normal and two tangential forces of contacts ``idx`` in their frames (``mj_contactForce``,
    torsional parts dropped): the constraint forces, decoded from the pyramid when the cone is
    pyramidal; zero for a contact excluded from the constraints."""
    out = np.zeros((idx.size, 3))
    adr = np.asarray(con.efc_address[idx])
    dim = np.asarray(con.dim[idx])
    mu = np.asarray(con.friction[idx])
    efc = d.efc_force
    for j in range(idx.size):  # a few contacts per world
        a, dm = int(adr[j]), int(dim[j])
        if a < 0:
            continue
        if dm == 1:
            out[j, 0] = efc[a]
        elif pyramidal:
            pyr = efc[a : a + 2 * (dm - 1)]
            s = 0.0
            for x in pyr:  # the order of mju_decodePyramid's sum
                s += x
            out[j, 0] = s
            for i in range(min(2, dm - 1)):
                out[j, 1 + i] = (pyr[2 * i] - pyr[2 * i + 1]) * mu[j, i]
        else:
            out[j, : min(3, dm)] = efc[a : a + min(3, dm)]
    return out


__all__ = ["MujocoPythonEngine"]
