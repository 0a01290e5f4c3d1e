"""The case study's input stages: desired trajectory, the person (arm or force pulses), the hand-over support."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wamhand_warp.tasks.case_study.cfg import PUSH_RELEASE_DISTANCE

if TYPE_CHECKING:  # the stages read the built batch (a CaseStudy) through its protocol: no circle with study.py
    from wamhand_warp.tasks.descriptor import TaskRun as CaseStudy



class DesiredTrajectory:
    """Input stage: the desired object pose and the desired wrist trajectory at each step, computed
    per block of steps and written into the controller's :class:`DesiredWrist` (zero-copy views on
    the CPU); blocks in which the trajectory does not change (the grasp phase) write it once."""

    def __init__(self, case: CaseStudy) -> None:
        self.case = case
        des = case.desired
        self._arrays = {k: getattr(des, f"{k}_d") for k in ("p", "q", "v", "a")}
        cpu = case.engine.device.is_cpu
        self._views = {k: a.numpy() for k, a in self._arrays.items()} if cpu else None
        #: Desired object position / quaternion of the current step (host arrays updated in place).
        self.object_p = case._object_start[:, :3].copy()
        self.object_q = case._object_start[:, 3:].copy()
        self._block = None
        self._constant = False
        self._written = False

    def begin_block(self, k0: int, times: np.ndarray) -> None:
        if times[-1] < self.case.cfg.scenario.motion.start:
            # the grasp phase: the trajectory holds its start pose (one row is enough)
            if self._block is not None and self._constant:
                self._written = False
                return
            self._block = self.case._desired_block(times[:1])
            self._constant = True
            self._written = False
            return
        blk = self.case._desired_block(times)
        self._block = blk
        self._constant = all(np.ptp(blk[key], axis=0).max() == 0.0 for key in ("p", "q", "v", "a", "object_p", "object_q"))
        self._written = False

    def before_step(self, k: int, row: int) -> None:
        if self._constant:
            if self._written:
                return
            row = 0
        blk = self._block
        if self._views is not None:
            for key, view in self._views.items():
                view[...] = blk[key][row]
        else:
            for key, arr in self._arrays.items():
                arr.assign(blk[key][row])
        self.object_p[...] = blk["object_p"][row]
        self.object_q[...] = blk["object_q"][row]
        self._written = True


class _BlockRowStage:
    """The per-step part shared by the person's stages: while a pulse is active (and at the step after
    it, which writes the zero wrench), point the captured kernel at this step's row of the block
    arrays and replay it; between pulses nothing runs and the handle wrench stays zero."""

    def before_step(self, k: int, row: int) -> None:
        active = bool(self._active[row])
        if active or self._was_active:
            if self._row_view is not None:
                self._row_view[0] = row
            else:
                self._row.fill_(row)
            self._cmd()
        self._was_active = active


class PersonPush(_BlockRowStage):
    """Input stage: the person's pushes on the handle (forces precomputed per block; the torque about
    the object origin and the release of a dropped object computed per step in one kernel)."""

    def __init__(self, case: CaseStudy, block_len: int | None = None) -> None:
        import warp as wp

        from wamhand_warp.kernels import engine_io
        from wamhand_warp.runtime.capture import Recorded
        from wamhand_warp.runtime.rollout import BLOCK_LEN

        block_len = BLOCK_LEN if block_len is None else block_len
        self.case = case
        eng = case.engine
        w = case.world_count
        self._n = block_len
        self._forces = wp.zeros((block_len, w, 3), dtype=wp.float32, device=eng.device)
        self._active = np.zeros(block_len, dtype=bool)
        self._row = wp.zeros(1, dtype=wp.int32, device=eng.device)
        self._row_view = self._row.numpy() if eng.device.is_cpu else None
        s = eng.signals
        handle = wp.vec3(*np.asarray(case.cfg.scenario.person.handle_point, dtype=np.float32).tolist())
        offset = wp.vec3(*np.asarray(case._object_in_palm, dtype=np.float32).tolist())
        self._cmd = Recorded(
            engine_io.person_push_kernel, w,
            [self._forces, self._row, s.object_pose, s.palm_pose, offset, handle, float(PUSH_RELEASE_DISTANCE)],
            [case.push_wrench], device=eng.device,
        )  # fmt: skip
        self._was_active = False

    def begin_block(self, k0: int, times: np.ndarray) -> None:
        from wamhand_warp.tasks.case_study import scenario as sc

        f = np.zeros((self._n, self.case.world_count, 3), dtype=np.float32)
        f[: len(times)] = sc.push_force(self.case.pushes, times[:, None])
        self._active[:] = np.any(f != 0.0, axis=(1, 2))
        self._forces.assign(f)



class PersonArm(_BlockRowStage):
    """Input stage (``scenario.person.model = "arm"``): the person's hand pulls the handle toward a moving
    hand target through a human endpoint stiffness and damping. Per block the host writes the
    excursion shape, its rate, the engaged pulse and the planned handle motion (from the scenario's
    timeline, not from the engine); per step one captured launch of
    :func:`wamhand_warp.kernels.person.person_arm_kernel` reads the engine's handle pose and velocity
    (the person is the environment) and writes the wrench for all worlds."""

    def __init__(self, case: CaseStudy, block_len: int | None = None) -> None:
        import warp as wp

        from wamhand_warp.kernels import person as person_k
        from wamhand_warp.runtime.capture import Recorded
        from wamhand_warp.runtime.rollout import BLOCK_LEN

        block_len = BLOCK_LEN if block_len is None else block_len
        self.case = case
        eng = case.engine
        d = eng.device
        w = case.world_count
        self._n = block_len
        z3 = lambda: wp.zeros((block_len, w, 3), dtype=wp.float32, device=d)
        self._shape, self._rate, self._hd, self._hvd = z3(), z3(), z3(), z3()
        self._engaged = wp.zeros((block_len, w), dtype=wp.int32, device=d)
        self._active = np.zeros(block_len, dtype=bool)
        self._row = wp.zeros(1, dtype=wp.int32, device=d)
        self._row_view = self._row.numpy() if d.is_cpu else None
        self._grab = wp.zeros(w, dtype=wp.vec3, device=d)
        self._grab_id = wp.zeros(w, dtype=wp.int32, device=d)
        s = eng.signals
        handle = wp.vec3(*np.asarray(case.cfg.scenario.person.handle_point, dtype=np.float32).tolist())
        offset = wp.vec3(*np.asarray(case._object_in_palm, dtype=np.float32).tolist())
        p = case.person_params
        self._cmd = Recorded(
            person_k.person_arm_kernel, w,
            [self._shape, self._rate, self._engaged, self._hd, self._hvd, self._row, s.object_pose, s.object_twist,
             s.palm_pose, offset, handle, float(PUSH_RELEASE_DISTANCE), p["stiffness"], p["damping"], p["excursion"],
             self._grab, self._grab_id],
            [case.push_wrench, case.hand_target_offset], device=d,
        )  # fmt: skip
        self._was_active = False

    def begin_block(self, k0: int, times: np.ndarray) -> None:
        from wamhand_warp.tasks.case_study import person as pm
        from wamhand_warp.tasks.case_study import scenario as sc

        n, w = len(times), self.case.world_count
        shape, rate, engaged = pm.excursion_shape(self.case.pushes, times[:, None])
        self._active[:] = False
        self._active[:n] = np.any(engaged > 0, axis=1)
        if not self._active.any():
            if self._was_active:  # the last step of a pulse ended at the block boundary: zero once
                self._engaged.zero_()
            return
        pad = lambda x: np.concatenate([x, np.zeros((self._n - n, *x.shape[1:]), x.dtype)]).astype(x.dtype)
        hd, hvd = sc.planned_handle(self.case.cfg.scenario, times[:, None], self.case._object_start)
        self._shape.assign(pad(shape.astype(np.float32)))
        self._rate.assign(pad(rate.astype(np.float32)))
        self._engaged.assign(pad(engaged.reshape(n, w).astype(np.int32)))
        self._hd.assign(pad(hd.astype(np.float32)))
        self._hvd.assign(pad(hvd.astype(np.float32)))



class Handover:
    """Input stage (closing phase): the person holds the object until the hand has it and lets go over
    ``scenario.handover.release``: one kernel per step (:func:`wamhand_warp.tasks.case_study.scenario.handover_wrench`
    is its NumPy reference); a push at the same time adds."""

    def __init__(self, case: CaseStudy, push: PersonPush | PersonArm | None) -> None:
        import warp as wp

        from wamhand_warp.kernels import engine_io
        from wamhand_warp.runtime.capture import Recorded

        self.case = case
        self.push = push
        sc_cfg = case.cfg.scenario
        #: The let-go end per world (a sweep replicate may draw its own); one share for all when equal.
        self._ends = np.asarray(case.handover_end, dtype=np.float64).reshape(case.world_count)
        self._per_world = bool(np.any(self._ends != self._ends[0]))
        self.end = float(self._ends.max())
        self.dt = case.cfg.sim.dt
        eng = case.engine
        d = eng.device
        s = eng.signals
        self._share = wp.zeros(case.world_count if self._per_world else 1, dtype=wp.float32, device=d)
        self._share_view = self._share.numpy() if d.is_cpu else None
        self._start = wp.array(case._object_start.astype(np.float32), dtype=wp.transform, device=d)
        self._mass = wp.array(np.asarray(case._object_mass, dtype=np.float32), dtype=wp.float32, device=d)
        kp, kr = (float(x) for x in sc_cfg.handover.stiffness)
        self._cmds = [
            Recorded(engine_io.handover_wrench_kernel, case.world_count,
                     [self._share, s.object_pose, s.object_twist, self._start, self._mass, kp, kr, 9.81,
                      int(self._per_world), add],
                     [case.push_wrench], device=d)  # fmt: skip
            for add in (0, 1)
        ]
        self._shares = np.zeros(0)
        self._k0 = 0
        self._done = False

    def begin_block(self, k0: int, times: np.ndarray) -> None:
        from wamhand_warp.tasks.case_study import scenario as sc

        if self._done:
            return
        self._mass.assign(np.asarray(self.case._object_mass, dtype=np.float32))  # per-world masses may change
        self._k0 = k0
        if self._per_world:  # (T, W)
            self._shares = np.asarray(sc.handover_weight(self.case.cfg.scenario, np.asarray(times)[:, None],
                                                         end=self._ends[None, :]), dtype=np.float64)  # fmt: skip
        else:
            self._shares = np.asarray(sc.handover_weight(self.case.cfg.scenario, times), dtype=np.float64).reshape(-1)

    def before_step(self, k: int, row: int) -> None:
        if self._done:
            return
        case = self.case
        t = (k + 1) * self.dt
        pushing = self.push is not None and self.push._was_active
        if t > self.end + self.dt:
            self._done = True
            if not pushing:
                case.push_wrench.zero_()
            return
        if self._per_world:
            if self._share_view is not None:
                self._share_view[:] = self._shares[row]
            else:
                self._share.assign(self._shares[row].astype(np.float32))
        else:
            share = float(self._shares[row])
            if self._share_view is not None:
                self._share_view[0] = share
            else:
                self._share.fill_(share)
        self._cmds[1 if pushing else 0]()
