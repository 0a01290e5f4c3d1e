"""The C-free engine ``mujoco_rollout``: the ``mujoco_c`` worlds stepped by ``mujoco.rollout``.

Chosen automatically (one warning line) by :func:`wamhand_warp.engines.factory.make_engine` when the
native library is missing: no built extension and no C compiler, a library that does not match the
installed mujoco, or ``WAMHAND_NATIVE=off``; or asked for with ``--solver mujoco_rollout``. It needs
nothing but the mujoco wheel and Warp (Warp's CPU kernels are compiled by Warp's own bundled
compiler).

It is :class:`~wamhand_warp.engines.mujoco_c.MujocoBatchEngine` (one model copy and one ``MjData`` per
world, per-world parameters, resets) with the native pool replaced by MuJoCo's own: one
``mujoco.rollout.Rollout`` call per physics step steps every world once (``nstep=1``; the servo
torques and the handle wrench are new at every step) on a persistent pool of threads, the GIL
released. Each step is three calls, none a loop over worlds in Python:

1. a Warp kernel writes the inputs into the control rows (``qfrc_applied``, ``xfrc_applied``);
2. ``rollout`` runs ``mj_step`` (``mj_forward``, then the implicit-fast integration: the calls of
   ``native/mjbatch.c``) from each world's state and warm start;
3. a Warp kernel turns the returned state (post-step) and sensor data (pre-step) into the seam
   (:mod:`wamhand_warp.kernels.rollout_seam`): contacts, wrist wrench and table force from the seam's
   MuJoCo sensors (:mod:`wamhand_warp.engines.rollout_model`) at the pre-step state, as ``mujoco_c``
   exports them; joints from the state and body poses from a float64 forward-kinematics pass over
   the returned ``qpos`` (the post-step poses ``mujoco_c`` takes from ``mj_kinematics``); and the
   next step's warm start, the step's ``qacc`` rebuilt from the frame-acceleration sensors.

So a step is the same ``mj_step`` of the same model as ``mujoco_c``'s, and only the warm start
(rebuilt to ~1e-13 relative) differs from the native engine's: fed ``mujoco_c``'s own warm start,
300 steps of two held worlds are bit-identical in float64; with the rebuilt one the float64 states
differ by ~2e-15 rad after 300 steps and the float32 seam is bit-identical
(``tests/engines/test_rollout.py`` states the band: 1e-6 rad / m, 1e-4 N). The closed loop amplifies
that rounding as any perturbation: the 40 s case study gives the same verdict (held), object slip
1.6485 / 1.6486 mm, rotation 3.2893 / 3.2893 deg, table press 9.9651 / 9.9652 N, and its touchiest
metric, the thumb's least normal force in the motion window, 8.904 / 8.800 N (mujoco_c / rollout). The sensors also make MuJoCo compute the sensor stage in every ``mj_forward``
(``mj_rnePostConstraint`` included, which ``mujoco_c`` calls too). Contact slots come sensor by
sensor (hand geom by hand geom), not in MuJoCo's contact order. :attr:`contact_overflow` flags a
world that had more contacts than the sensors' slots or the seam's since the reset.

A world whose state blows up (non-finite, or a joint speed over 1e4) is flagged and frozen, as in
``mujoco_c``: MuJoCo's auto-reset is disabled on these models (``mj_step`` would otherwise put such a
world back at ``qpos0`` silently), and from then on ``rollout`` steps the live worlds only.

``reset`` and ``set_world_param`` refresh the seam at the current state with one ``mj_forward`` per
world (not a physics step).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from wamhand_warp.engines.mujoco_c import MujocoBatchEngine


class MujocoRolloutEngine(MujocoBatchEngine):
    """N worlds of the ``mujoco_c`` scene stepped by ``mujoco.rollout`` (no C compiler)."""

    solver_name = "mujoco_rollout"

    def _world_model(self):
        import mujoco

        seam = self.compiled.seam_model
        if seam is None:
            raise ValueError("solver: 'mujoco_rollout' needs the scene's sensed model, which could not be built")
        # mj_step resets a world whose qacc / qvel / qpos blows up; mujoco_c's calls do not check. Without
        # the reset the blow-up reaches the state, the export flags the world diverged and freezes it.
        seam.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        return seam

    # ------------------------------------------------------------------------------------------
    def _start_backend(self) -> None:
        import mujoco
        from mujoco import rollout

        from wamhand_warp.kernels import rollout_seam as ks

        self._ks = ks
        m = self._base_model
        w, lay = self.world_count, self._layout
        dev = self.device
        st = mujoco.mjtState
        self._state_spec = int(st.mjSTATE_FULLPHYSICS)
        self._control_spec = int(st.mjSTATE_QFRC_APPLIED) | int(st.mjSTATE_XFRC_APPLIED)
        nstate = mujoco.mj_stateSize(m, self._state_spec)
        ncontrol = mujoco.mj_stateSize(m, self._control_spec)
        self._nq, self._nv = int(m.nq), int(m.nv)
        # rollout's buffers (float64, C order); the Warp arrays alias them (CPU: the same memory)
        self._state = np.zeros((w, nstate))
        self._warm = np.zeros((w, m.nv))
        self._control = np.zeros((w, 1, ncontrol))
        self._new_state = np.zeros((w, 1, nstate))
        self._sensordata = np.zeros((w, 1, m.nsensordata))
        f64 = lambda a: wp.array(a.reshape(w, -1), dtype=wp.float64, device=dev, copy=False)  # noqa: E731
        self._wp_state, self._wp_warm = f64(self._state), f64(self._warm)
        self._wp_control, self._wp_new_state, self._wp_sensordata = f64(self._control), f64(self._new_state), f64(self._sensordata)
        self._xpos = wp.zeros((w, m.nbody), dtype=wp.vec3d, device=dev)
        self._xquat = wp.zeros((w, m.nbody), dtype=wp.quatd, device=dev)
        #: (world_count,) 1 where a step since the last reset had more contacts than the sensors' slots
        #: or the seam's (some were left out of the seam).
        self.contact_overflow = wp.zeros(w, dtype=wp.int32, device=dev)
        i32 = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.int32), dtype=wp.int32, device=dev)  # noqa: E731
        self._dof = i32(np.r_[lay["arm_dof"], lay["hand_dof"]])
        self._xfrc_col = int(m.nv + 6 * lay["obj"])
        self._tables = self._model_tables(m, i32)
        threads = self.thread_count
        self._pool = rollout.Rollout(nthread=0 if threads <= 1 else threads)
        self._thread_datas = [mujoco.MjData(m) for _ in range(max(1, threads))]
        self._chunk = max(1, w // (max(1, threads) * 4))
        self._status_np = self.status.numpy()  # a view (CPU)
        self._export_cmd = [None, None]
        self._record_exports()

    def _model_tables(self, m, i32):
        """The export kernel's model, seam and sensor tables (a ``RolloutTables``)."""
        import mujoco

        from wamhand_warp.engines.rollout_model import HAND_SLOTS, ENV_SLOTS, ft_site

        lay, dev = self._layout, self.device
        sens = mujoco.mjtSensor
        ob = mujoco.mjtObj
        typ, objtype, objid, adr = m.sensor_type, m.sensor_objtype, m.sensor_objid, m.sensor_adr
        nb = m.nbody
        hand_adr, hand_pad, env_adr = [], [], []
        quat_adr, angacc_adr, linacc_adr = np.full(nb, -1), np.full(nb, -1), np.full(nb, -1)
        site = ft_site(m, lay["palm"])
        ft = {}
        for s in range(m.nsensor):
            t, o, i = int(typ[s]), int(objtype[s]), int(objid[s])
            if t == sens.mjSENS_CONTACT and o == ob.mjOBJ_GEOM:
                role = int(self._roles[i])
                hand_adr.append(adr[s])
                hand_pad.append(-1 if role == 4 else role)
            elif t == sens.mjSENS_CONTACT:
                env_adr.append(adr[s])
            elif o == ob.mjOBJ_SITE and i == site:
                ft[t] = int(adr[s])
            elif o == ob.mjOBJ_XBODY and t == sens.mjSENS_FRAMEQUAT:
                quat_adr[i] = adr[s]
            elif o == ob.mjOBJ_XBODY and t == sens.mjSENS_FRAMEANGACC:
                angacc_adr[i] = adr[s]
            elif o == ob.mjOBJ_XBODY and t == sens.mjSENS_FRAMELINACC:
                linacc_adr[i] = adr[s]
        body_jnt = np.where(m.body_jntnum > 0, m.body_jntadr, -1)
        quat = lambda a: np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 4)[:, [1, 2, 3, 0]])  # noqa: E731
        v3 = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 3), dtype=wp.vec3d, device=dev)  # noqa: E731
        mocap_body = np.nonzero(m.body_mocapid >= 0)[0][np.argsort(m.body_mocapid[m.body_mocapid >= 0])]
        values = [
            i32(m.body_parentid), i32(m.body_mocapid), v3(m.body_pos), wp.array(quat(m.body_quat), dtype=wp.quatd, device=dev),
            v3(m.body_pos[mocap_body]), wp.array(quat(m.body_quat[mocap_body]), dtype=wp.quatd, device=dev),
            i32(body_jnt), i32(m.jnt_type), i32(m.jnt_qposadr), i32(m.jnt_dofadr), v3(m.jnt_pos), v3(m.jnt_axis),
            wp.array(np.asarray(m.qpos0, dtype=np.float64), dtype=wp.float64, device=dev),
            wp.vec3d(*[float(g) for g in m.opt.gravity]),
            i32(lay["arm_qpos"]), i32(lay["arm_dof"]), i32(lay["hand_qpos"]), i32(lay["hand_dof"]), i32(lay["pads"]),
            int(lay["palm"]), int(lay["obj"]), int(lay["obj_dof"]), i32(self._bodies),
            i32(hand_adr), i32(hand_pad), HAND_SLOTS, i32(env_adr), ENV_SLOTS,
            ft[int(sens.mjSENS_FORCE)], ft[int(sens.mjSENS_TORQUE)], ft[int(sens.mjSENS_FRAMEQUAT)],
            i32(quat_adr), i32(angacc_adr), i32(linacc_adr),
        ]  # fmt: skip
        tables = self._ks.RolloutTables()
        for field, value in zip(self._ks.RolloutTables.vars, values, strict=True):
            setattr(tables, field, value)
        return tables

    def _bind_backend(self) -> None:
        inp = self.inputs
        self._control_cmd = wp.launch(self._ks.write_rollout_control_kernel, dim=self.world_count, device=self.device,
                                      inputs=[self._dof, self._xfrc_col, inp.servo_torque, inp.handle_wrench, self._wp_control],
                                      record_cmd=True)  # fmt: skip

    def _record_exports(self) -> None:
        """The export kernel's two launches (after a step; a refresh), recorded once: every array is bound."""
        seam = self._ks.RolloutSeam()
        for field in self._ks.RolloutSeam.vars:
            setattr(seam, field, self.body_pose if field == "body_pose" else getattr(self.signals, field))
        for stepped in (0, 1):
            cmd = wp.launch(self._ks.export_rollout_seam_kernel, dim=self.world_count, device=self.device, inputs=[
                self._tables, self._nq, self._nv, stepped, self._wp_new_state if stepped else self._wp_state,
                self._wp_sensordata, self._wp_state, self._wp_warm, self._xpos, self._xquat, self.status,
                self.contact_overflow, seam,
            ], record_cmd=True)  # fmt: skip
            self._export_cmd[stepped] = cmd

    def _export(self, stepped: int) -> None:
        self._export_cmd[stepped].launch()

    def reset(self, arm_q: np.ndarray | None = None, object_pose: np.ndarray | None = None) -> None:
        self._warm[...] = 0.0  # mj_resetData's warm start: the first step starts cold, as mujoco_c's
        self.contact_overflow.zero_()
        super().reset(arm_q, object_pose)

    def _refresh(self) -> None:
        """The seam at the current state: one ``mj_forward`` per world (reset / parameter change only)."""
        mj = self._mj
        for k, (m, d) in enumerate(zip(self.models, self.datas)):
            mj.mj_forward(m, d)
            mj.mj_getState(m, d, self._state[k], self._state_spec)
            self._sensordata[k, 0] = d.sensordata
        self._export(0)

    def step_qacc(self) -> np.ndarray:
        """(world_count, nv) joint accelerations of the last step: the rebuilt ``qacc`` (the warm start)."""
        return self._warm.copy()

    def sync_from_datas(self) -> None:
        """Take the state and warm start a caller wrote into :attr:`datas` (one per world) as the next
        step's start (``mujoco_c`` steps its datas in place; this engine steps its own state rows)."""
        for k, d in enumerate(self.datas):
            self._warm[k] = d.qacc_warmstart
        self._refresh()

    def _export_bodies(self) -> None:
        pass  # every export writes body_pose

    def _set_backend_models(self) -> None:
        pass  # every step passes self.models to rollout

    def _step_backend(self, flags: int) -> int:
        del flags  # the handle wrench is always applied
        self._control_cmd.launch()
        if not self._status_np.any():
            self._pool.rollout(self.models, self._thread_datas, self._state, self._control, control_spec=self._control_spec,
                               skip_checks=True, nstep=1, initial_warmstart=self._warm, state=self._new_state,
                               sensordata=self._sensordata, chunk_size=self._chunk)  # fmt: skip
        else:
            self._step_live_worlds()
        self._export(1)
        return int(np.count_nonzero(self._status_np))

    def _step_live_worlds(self) -> None:
        """The step once a world has diverged: ``rollout`` over the live worlds only (a frozen world is
        not stepped again, as in ``mujoco_c``); their rows gathered and scattered back (the rare path)."""
        live = np.flatnonzero(self._status_np == 0)
        if live.size == 0:
            return
        new_state = np.empty((live.size,) + self._new_state.shape[1:])
        sensordata = np.empty((live.size,) + self._sensordata.shape[1:])
        self._pool.rollout([self.models[k] for k in live], self._thread_datas, np.ascontiguousarray(self._state[live]),
                           np.ascontiguousarray(self._control[live]), control_spec=self._control_spec, skip_checks=True,
                           nstep=1, initial_warmstart=np.ascontiguousarray(self._warm[live]), state=new_state,
                           sensordata=sensordata, chunk_size=self._chunk)  # fmt: skip
        self._new_state[live] = new_state
        self._sensordata[live] = sensordata

    def _stop_backend(self) -> None:
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.close()
            self._pool = None


__all__ = ["MujocoRolloutEngine"]
