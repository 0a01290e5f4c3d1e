"""``wamhand bench --compare``: the project's closed loop against what a user would run instead.

In one process and one sitting, on the project's compiled model and solver settings (Newton's
compiled MuJoCo model of one world, the engine's options), from the grasp state of
:func:`wamhand_warp.tools.bench._grasp_state`:

* ``mj_step``: one world, one core (the machine's baseline);
* ``rollout``: ``mujoco.rollout`` of N worlds on every core, one step per call, state fed back;
* ``plain``: a per-environment MuJoCo C + NumPy controller loop as a user would write it
  (:class:`PlainEnv`): the paper's control law at its rates, wrist impedance (admittance) with
  static payload compensation and CLIK at 500 Hz, the finger PI force law at 100 Hz, joint PD
  servos with MuJoCo's bias forces every step; one env after another in a Python loop, in one
  process and in one process per core (the envs split between them);
* ``closed``: the project's closed loop (:func:`wamhand_warp.tools.bench._closed_rates`) at N = 1
  and N, and the default run's loop at N = 1 (:func:`wamhand_warp.tools.bench.run_loop_rate`).

The plain script's law is the project's in structure and gains, not in every detail (no fingertip
rows in its CLIK, no tactile-array model, no TorqueSwitch): it does at least the work a user's
script does, so it is a floor for what such a script costs.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

#: Arm loop (impedance, CLIK) and hand loop (finger PI force law) periods [physics steps at 1 ms].
ARM_EVERY, HAND_EVERY = 2, 10
#: Wrist admittance: mass, damping, stiffness per axis (control/impedance.py defaults).
IMP_M = np.array([4.0, 4.0, 4.0, 0.2, 0.2, 0.2])
IMP_D = np.array([72.0, 72.0, 72.0, 3.6, 3.6, 3.6])
IMP_K = np.array([400.0, 400.0, 400.0, 20.0, 20.0, 20.0])
#: CLIK gain [1/s] and damped least squares damping (control/clik.py: ks, damping_max).
CLIK_KS, CLIK_DAMPING = 5.0, 0.04
#: Finger PI force law: proportional [m/N], integral [m/(N s)], lever [m] (control/planner.py gains).
PI_KP, PI_KI, PI_LEVER = 1e-4, 5e-4, 0.05
#: Desired normal forces of finger 1, finger 2, thumb [N] (the case study's grasp).
F_DESIRED = np.array([5.0, 5.0, 10.0])


def _quat_err(qd: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation vector part of qd * conj(q) (MuJoCo quaternions w, x, y, z)."""
    w = qd[0] * q[0] + qd[1:] @ q[1:]
    v = q[0] * qd[1:] - qd[0] * q[1:] - np.cross(qd[1:], q[1:])
    return 2.0 * (v if w >= 0 else -v)


class PlainEnv:
    """One environment of the plain script: its own ``MjData``, the controller's state in NumPy."""

    def __init__(self, mujoco, m, state: np.ndarray, warm: np.ndarray, lay: dict, gains: dict, tau0: np.ndarray):
        self.mj, self.m, self.lay = mujoco, m, lay
        self.d = d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        d.qacc_warmstart[:] = warm
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        self.arm_q, self.arm_d = lay["arm_qpos"], lay["arm_dof"]
        self.hand_q, self.hand_d = lay["hand_qpos"], lay["hand_dof"]
        # references that give the torques of the grasp state (the squeeze it holds), arm and hand
        self.q_ref = d.qpos[self.arm_q] + (tau0[:7] - d.qfrc_bias[self.arm_d] + gains["arm_kd"] * d.qvel[self.arm_d]) / gains["arm_kp"]
        self.hq_ref = d.qpos[self.hand_q] + (tau0[7:] + gains["hand_kd"] * d.qvel[self.hand_d]) / gains["hand_kp"]
        pb = lay["palm"]
        self.x_d = d.xpos[pb].copy()
        self.q_d = d.xquat[pb].copy()
        self.x_c = np.zeros(6)  # compliant displacement of the wrist (admittance state)
        self.v_c = np.zeros(6)
        # static payload compensation: the weight of the hand (the palm's subtree) and the object, at
        # their joint COM, from the model at the start
        ob = lay["obj"]
        mass = m.body_subtreemass[pb] + m.body_subtreemass[ob]
        com = (m.body_subtreemass[pb] * d.subtree_com[pb] + m.body_subtreemass[ob] * d.subtree_com[ob]) / mass
        f = mass * m.opt.gravity
        self.h_comp = np.concatenate([f, np.cross(com - d.xpos[pb], f)])
        self.integral = np.zeros(3)
        self.jacp = np.zeros((3, m.nv))
        self.jacr = np.zeros((3, m.nv))
        self.force = np.zeros(6)
        self.tau = np.zeros(m.nv)
        self.k = 0

    def wrist_wrench(self) -> np.ndarray:
        """Force and torque the hand exerts on the wrist, about the palm origin (MuJoCo's cfrc_int of the
        palm body, given about the subtree COM of its root)."""
        d, pb = self.d, self.lay["palm"]
        cf = d.cfrc_int[pb]
        r = d.subtree_com[self.m.body_rootid[pb]] - d.xpos[pb]
        return -np.concatenate([cf[3:], cf[:3] + np.cross(r, cf[3:])])

    def pad_forces(self) -> np.ndarray:
        """Normal force on each finger's pad, summed over MuJoCo's contacts."""
        mj, m, d, role = self.mj, self.m, self.d, self.lay["geom_role"]
        out = np.zeros(3)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = c.geom
            for g, other in ((g1, g2), (g2, g1)):
                r = role[g]
                if 0 <= r < 3 and role[other] == 5:
                    mj.mj_contactForce(m, d, i, self.force)
                    out[r] += abs(self.force[0])
        return out

    def arm_tick(self, dt: float) -> None:
        """Wrist admittance with payload compensation, then CLIK to the compliant reference."""
        d, pb = self.d, self.lay["palm"]
        h = self.wrist_wrench() - self.h_comp
        acc = (h - IMP_D * self.v_c - IMP_K * self.x_c) / IMP_M
        self.v_c += acc * dt
        self.x_c += self.v_c * dt
        self.mj.mj_jacBody(self.m, d, self.jacp, self.jacr, pb)
        J = np.vstack([self.jacp[:, self.arm_d], self.jacr[:, self.arm_d]])
        err = np.concatenate([self.x_d + self.x_c[:3] - d.xpos[pb], _quat_err(self.q_d, d.xquat[pb]) + self.x_c[3:]])
        v = self.v_c + CLIK_KS * err
        qd = J.T @ np.linalg.solve(J @ J.T + CLIK_DAMPING**2 * np.eye(6), v)
        self.q_ref += qd * dt
        self.qd_ref = qd

    def hand_tick(self, dt: float, fingers: np.ndarray) -> None:
        """Finger PI force law: each finger's inner joint reference moves with its force error."""
        e = F_DESIRED - self.pad_forces()
        self.integral = np.clip(self.integral + e * dt, -100.0, 100.0)
        self.hq_ref[fingers] += (PI_KP * e + PI_KI * self.integral) / PI_LEVER * dt

    def step(self, gains: dict, fingers: np.ndarray) -> None:
        mj, m, d = self.mj, self.m, self.d
        self.k += 1
        if self.k % ARM_EVERY == 0:
            self.arm_tick(ARM_EVERY * m.opt.timestep)
        if self.k % HAND_EVERY == 0:
            self.hand_tick(HAND_EVERY * m.opt.timestep, fingers)
        tau = self.tau
        tau[self.arm_d] = (gains["arm_kp"] * (self.q_ref - d.qpos[self.arm_q]) - gains["arm_kd"] * d.qvel[self.arm_d]
                           + d.qfrc_bias[self.arm_d])  # fmt: skip
        tau[self.hand_d] = gains["hand_kp"] * (self.hq_ref - d.qpos[self.hand_q]) - gains["hand_kd"] * d.qvel[self.hand_d]
        d.qfrc_applied[:] = tau
        mj.mj_step(m, d)
        mj.mj_rnePostConstraint(m, d)  # cfrc_int for the wrist's F/T at the next tick


def _plain_job(args) -> tuple[float, int]:
    """Run ``count`` plain envs for ``steps`` steps (after ``warm_steps``): (wall seconds, env-steps);
    with ``start_at`` (a ``time.time()``), the timed loop starts then and the first value is its end."""
    mjb, state, warm, tau0, lay, gains, fingers, count, steps, warm_steps, start_at = args
    import mujoco

    m = mujoco.MjModel.from_binary_path(mjb)
    envs = [PlainEnv(mujoco, m, state, warm, lay, gains, tau0) for _ in range(count)]
    for _ in range(warm_steps):
        for e in envs:
            e.step(gains, fingers)
    if not start_at:
        t0 = time.perf_counter()
        for _ in range(steps):
            for e in envs:  # one env after another
                e.step(gains, fingers)
        return time.perf_counter() - t0, count * steps
    while time.time() < start_at:  # every process starts its timed loop at the same moment
        time.sleep(0.001)
    for _ in range(steps):
        for e in envs:
            e.step(gains, fingers)
    return time.time(), count * steps  # the end: a process that started late counts its delay


def plain_setup(m, d0, compiled):
    """What a plain env starts from: the state, its warm start, the layout, the gains, finger joints."""
    import mujoco

    from wamhand_warp.model import robot

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d0, state, spec)
    lay = {"arm_qpos": np.asarray(compiled.arm_qpos), "arm_dof": np.asarray(compiled.arm_dof),
           "hand_qpos": np.asarray(compiled.hand_qpos), "hand_dof": np.asarray(compiled.hand_dof),
           "palm": int(compiled.palm_body), "obj": int(compiled.obj_body), "geom_role": np.asarray(compiled.geom_role)}  # fmt: skip
    spread = ["spread" in j for j in robot.HAND_JOINT_NAMES]
    gains = {"arm_kp": robot.WAM_SERVO_KP, "arm_kd": robot.WAM_SERVO_KD,
             "hand_kp": np.where(spread, robot.SPREAD_SERVO_KP, robot.HAND_SERVO_KP),
             "hand_kd": np.where(spread, robot.SPREAD_SERVO_KD, robot.HAND_SERVO_KD)}  # fmt: skip
    fingers = np.array([robot.HAND_JOINT_NAMES.index(f"{f}_inner") for f in ("f1", "f2", "f3")])
    return state, d0.qacc_warmstart.copy(), lay, gains, fingers


def plain_rates(m, d0, compiled, tau0, n: int, steps: int, repeats: int, processes: int) -> list[float]:
    """Env-steps/s of ``n`` plain envs split over ``processes`` processes (1: in this process), from
    the grasp state ``d0`` and its servo torques ``tau0`` (arm 7, hand 8)."""
    import tempfile

    import mujoco

    state, warm, lay, gains, fingers = plain_setup(m, d0, compiled)
    rates = []
    with tempfile.TemporaryDirectory() as tmp:
        mjb = os.path.join(tmp, "model.mjb")
        mujoco.mj_saveModel(m, mjb, None)
        shares = [n // processes + (1 if i < n % processes else 0) for i in range(processes)]
        shares = [s for s in shares if s > 0]
        for _ in range(repeats):
            if len(shares) == 1:
                args = (mjb, state, warm, tau0, lay, gains, fingers, shares[0], steps, 10, 0.0)
                wall, done = _plain_job(args)
                rates.append(done / wall)
                continue
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            # one BLAS thread per process, as a script run once per core sets it (OpenBLAS's idle
            # threads spin and would take the other processes' cores)
            blas = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
            saved = {k: os.environ.get(k) for k in blas}
            os.environ.update(dict.fromkeys(blas, "1"))
            try:
                with ctx.Pool(len(shares)) as pool:
                    start_at = time.time() + 3.0 + 0.5 * len(shares)  # after every process has started
                    jobs = [(mjb, state, warm, tau0, lay, gains, fingers, s, steps, 10, start_at) for s in shares]
                    out = pool.map(_plain_job, jobs)
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
            rates.append(sum(done for _, done in out) / (max(end for end, _ in out) - start_at))
    return rates


def run_compare(n: int, *, steps: int = 500, repeats: int = 3, threads: int = 0, echo=print) -> dict:
    """The four rows (mj_step, rollout, plain 1 process / per core, closed loop) and their ratios."""
    import mujoco

    from wamhand_warp.engines.mujoco_c import default_thread_count
    from wamhand_warp.tools.bench import _closed_rates, _grasp_state, _median_rate, rollout_rate, run_loop_rate

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    nthread = threads or default_thread_count()
    eng1, m, d0, tau = _grasp_state()
    dof = np.concatenate([eng1.compiled.arm_dof, eng1.compiled.hand_dof])
    qfrc = np.zeros(m.nv)
    qfrc[dof] = tau
    d = mujoco.MjData(m)

    def baseline(k):
        mujoco.mj_copyData(d, m, d0)
        d.qfrc_applied[:] = qfrc
        for _ in range(k):
            mujoco.mj_step(m, d)

    echo(f"machine: {cores} cores usable; physics threads {nthread}; {steps} steps x {repeats} repeats, median; N = {n}")
    rows = {}
    rows["mj_step"] = _median_rate(baseline, 1, steps * 4, repeats)[0]
    echo(f"  mj_step, 1 world, 1 core:                    {rows['mj_step']:10,.0f} env-steps/s")
    rows["rollout"] = rollout_rate(m, d0, qfrc, n, nthread, steps, repeats)
    echo(f"  mujoco.rollout, N={n}, {min(nthread, n)} threads:            {rows['rollout']:10,.0f}")
    rows["plain_1"] = statistics.median(plain_rates(m, d0, eng1.compiled, tau, 1, steps, repeats, 1))
    echo(f"  plain MuJoCo C + NumPy script, N=1:          {rows['plain_1']:10,.0f}")
    rows["plain_n"] = statistics.median(plain_rates(m, d0, eng1.compiled, tau, n, steps, repeats, 1))
    echo(f"  plain script, N={n}, 1 process:               {rows['plain_n']:10,.0f}")
    procs = min(cores, n)
    rows["plain_n_procs"] = statistics.median(plain_rates(m, d0, eng1.compiled, tau, n, steps, repeats, procs))
    echo(f"  plain script, N={n}, {procs} processes:              {rows['plain_n_procs']:10,.0f}")
    eng1.close()
    rows["closed_1"] = _closed_rates(1, nthread, steps, repeats, "auto")["closed"]
    echo(f"  project closed loop (bench), N=1:            {rows['closed_1']:10,.0f}")
    rows["run_loop_1"] = statistics.median(run_loop_rate(repeats))
    echo(f"  project default run's loop, N=1:             {rows['run_loop_1']:10,.0f}")
    rows["closed_n"] = _closed_rates(n, nthread, steps, repeats, "auto")["closed"]
    echo(f"  project closed loop (bench), N={n}:           {rows['closed_n']:10,.0f}")
    ratios = {
        "rollout / mj_step": rows["rollout"] / rows["mj_step"],
        "plain N=1 / mj_step": rows["plain_1"] / rows["mj_step"],
        "run loop N=1 / plain N=1": rows["run_loop_1"] / rows["plain_1"],
        "closed N=1 / plain N=1": rows["closed_1"] / rows["plain_1"],
        f"closed N={n} / plain N={n} (1 process)": rows["closed_n"] / rows["plain_n"],
        f"closed N={n} / plain N={n} ({procs} processes)": rows["closed_n"] / rows["plain_n_procs"],
        f"closed N={n} / rollout N={n}": rows["closed_n"] / rows["rollout"],
        f"closed N={n} / plain N=1": rows["closed_n"] / rows["plain_1"],
    }
    for k, v in ratios.items():
        echo(f"  {k:<40} {v:6.2f}")
    return {"machine": {"cores": cores, "threads": nthread}, "world_count": n, "steps": steps, "repeats": repeats,
            "rows": rows, "ratios": ratios}  # fmt: skip


__all__ = ["PlainEnv", "plain_rates", "plain_setup", "run_compare"]
