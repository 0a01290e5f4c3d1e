"""Cross-checks of the control blocks and the closed loop: grasp matrix, impedance, CLIK, planner, pad contact, TorqueSwitch, closed loop."""

from __future__ import annotations

import math

import numpy as np

from wamhand_warp.model import robot
from wamhand_warp.tools.checks import (
    CheckResult,
    _result,
    _second_order_response,
)

# --------------------------------------------------------------------------------------------------
# 6. Grasp matrix at the simulated grasp
# --------------------------------------------------------------------------------------------------


def check_grasp(settle_s=0.5) -> list[CheckResult]:
    """rank G at the simulated grasp's contact points; G f = 0 for the 5/5/10 N nominal internal set."""
    from wamhand_warp.control.grasp import GraspCfg, grasp_matrix, grasp_rank
    from wamhand_warp.tasks.bare_scene import RunCfg, Simulation

    sim = Simulation(RunCfg(duration=settle_s))
    sim.advance(int(round(settle_s / sim.engine.dt)))
    s = sim.engine.signals
    count = int(s.contact_count.numpy()[0])
    pad = s.contact_pad.numpy()[0][:count]
    pts = s.contact_point.numpy()[0][:count].astype(np.float64)
    fn = s.contact_force_n.numpy()[0][:count].astype(np.float64)
    obj = s.object_pose.numpy()[0][:3].astype(np.float64)
    points = []
    for p in range(3):
        sel = pad == p
        if not sel.any():
            points.append(np.full(3, np.nan))
            continue
        wts = fn[sel] if fn[sel].sum() > 0 else np.ones(int(sel.sum()))
        points.append((wts[:, None] * pts[sel]).sum(axis=0) / wts.sum() - obj)
    points = np.array(points)
    ok = bool(np.all(np.isfinite(points)))
    rank = grasp_rank(grasp_matrix(points)) if ok else 0
    sv = np.linalg.svd(grasp_matrix(points), compute_uv=False) if ok else np.zeros(6)
    cfg = GraspCfg()
    nom_pts = np.asarray(cfg.contact_points, dtype=np.float64)
    f = (np.array([5.0, 5.0, 10.0])[:, None] * np.asarray(cfg.contact_normals)).reshape(-1)
    g = grasp_matrix(nom_pts)
    rel = np.linalg.norm(g @ f) / (np.linalg.norm(g, 2) * np.linalg.norm(f))
    return [
        _result("grasp_rank", f"rank G at the simulated grasp's contact points (per-pad mean, t = {settle_s} s; "
                f"sigma_min/sigma_max = {sv[-1] / max(sv[0], 1e-300):.3g})",
                rank, 6, "", bound="=="),
        _result("grasp_internal", "||G f|| / (||G|| ||f||) for 5/5/10 N along the nominal normals",
                rel, 1e-6, "rel"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 7. Impedance step response
# --------------------------------------------------------------------------------------------------


def _analytic_step_metrics(zeta, wn):
    wd = wn * math.sqrt(1 - zeta**2)
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    t = np.arange(0.0, 20.0 / (zeta * wn), 1e-5)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    outside = np.flatnonzero(np.abs(y - 1) > 0.02)
    return overshoot, t[outside[-1] + 1]


def check_impedance() -> list[CheckResult]:
    """WristImpedance step response along x vs zeta, omega_n; steady state K_p^-1 h; stiff axis still."""
    import warp as wp

    from wamhand_warp.control.impedance import CASE_STUDY_SELECTION, WristImpedance, WristImpedanceCfg

    m, d, k, hx, dt, steps = 4.0, 24.0, 400.0, 8.0, 0.002, 3000
    cfg = WristImpedanceCfg(mass=(m, m, m, 0.2, 0.2, 0.2), damping=(d, d, d, 1.2, 1.2, 1.2),
                            stiffness_p=(k, k, k), stiffness_o=(20.0, 20.0, 20.0),
                            selection=CASE_STUDY_SELECTION)  # fmt: skip
    imp = WristImpedance(cfg, 2, device="cpu")
    z6 = wp.zeros((2, 6), dtype=wp.float32, device="cpu")
    p_d = wp.zeros(2, dtype=wp.vec3, device="cpu")
    q_d = wp.zeros(2, dtype=wp.quat, device="cpu")
    q_d.fill_(wp.quat_identity())
    # world 0: force along the compliant x axis; world 1: force along and moment about the stiff y axis
    h = wp.array(np.array([[hx, 0, 0, 0, 0, 0], [0, 25.0, 0, 0, 3.0, 0]], np.float32), dtype=wp.float32, device="cpu")
    xs, still = [], 0.0
    for _ in range(steps):
        imp.step(p_d, q_d, z6, z6, h, z6, dt=dt)
        dp = imp.dp.numpy()
        dq = imp.dq.numpy()
        xs.append(float(dp[0, 0]))
        still = max(still, float(np.abs(dp[1]).max()), float(np.abs(dq[1, :3]).max()), float(np.abs(dp[0, 1:]).max()))
    x = np.array(xs)
    x_ss = hx / k
    zeta, wn = d / (2 * math.sqrt(m * k)), math.sqrt(k / m)
    os_an, ts_an = _analytic_step_metrics(zeta, wn)
    y = x / x_ss
    os_sim = y.max() - 1
    outside = np.flatnonzero(np.abs(y - 1) > 0.02)
    ts_sim = (outside[-1] + 1) * dt + dt  # sample j holds the state at t = (j + 1) dt
    return [
        _result("impedance_overshoot", f"overshoot {os_sim:.4f} vs exp(-pi zeta/sqrt(1-zeta^2)) = {os_an:.4f} "
                f"(zeta {zeta:g}, omega_n {wn:g})", abs(os_sim - os_an) / os_an, 0.03, "rel"),
        _result("impedance_settling", f"2% settling {ts_sim:.3f} s vs analytic {ts_an:.3f} s",
                abs(ts_sim - ts_an) / ts_an, 0.03, "rel"),
        _result("impedance_steady_state", "steady state vs K_p^-1 h", abs(x[-1] - x_ss) / x_ss, 1e-4, "rel"),
        _result("impedance_stiff_axis", "motion on non-compliant axes (s = 1,0,1,1,0,1, push along/about y)",
                still, 0.0, "m, rad"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 8. CLIK on the real WAM
# --------------------------------------------------------------------------------------------------


def _clik_refs(q_arm, q_inner):
    """Hold references of the current pose (zero task error); finger normals along each tip's motion."""
    import warp as wp

    from wamhand_warp.control.clik import arm_kinematics, finger_kinematics

    w = q_arm.shape[0]
    hq = np.zeros((w, 8))
    hq[:, list(robot.FINGER_INNER_INDEX)] = q_inner
    hq[:, list(robot.FINGER_OUTER_INDEX)] = q_inner * robot.FINGER_COUPLING
    pose = arm_kinematics(q_arm)["frames"][:, 7].astype(np.float64)
    fk = finger_kinematics(hq)
    jt = fk["tip_jacobian_coupled"].astype(np.float64)  # (w, 3, 3)
    normal = jt / np.linalg.norm(jt, axis=2, keepdims=True)
    s = np.einsum("wfk,wfk->wf", normal, fk["frames"][:, :, 3, :3].astype(np.float64))
    f = lambda x: wp.array(np.ascontiguousarray(x, dtype=np.float32), device="cpu")  # noqa: E731
    refs = dict(pose=pose, s=s, normal=normal, hand_q=hq)

    def kwargs(pose=pose, s=s):
        return dict(
            wrist_pos_ref=wp.array(pose[:, :3].astype(np.float32), dtype=wp.vec3, device="cpu"),
            wrist_quat_ref=wp.array(pose[:, 3:].astype(np.float32), dtype=wp.quat, device="cpu"),
            wrist_twist_ref=f(np.zeros((w, 6))),
            wrist_accel_ref=f(np.zeros((w, 6))),
            finger_pos_ref=f(s),
            finger_vel_ref=f(np.zeros((w, 3))),
            finger_acc_ref=f(np.zeros((w, 3))),
            finger_normal=wp.array(normal.astype(np.float32), dtype=wp.vec3, device="cpu"),
        )

    return refs, kwargs


def _w_jacobian_np(q) -> np.ndarray:
    frames = robot.wam_forward_kinematics(q)
    p = (frames[6] @ robot.hand_base_in_tool_plate())[:3, 3]
    jac = np.zeros((6, 7))
    for i in range(7):
        t = np.eye(4) if i == 0 else frames[i - 1]
        jac[:3, i] = np.cross(t[:3, 2], p - t[:3, 3])
        jac[3:, i] = t[:3, 2]
    return jac


def check_clik() -> list[CheckResult]:
    """Task error vs e'' + K_v e' + K_e e = 0 (orientation K_e/2); null-space velocity decay vs k_s."""
    from wamhand_warp.control.clik import Clik, ClikCfg
    from wamhand_warp.model.scene import SceneCfg, initial_configuration

    dt = 0.002
    q_arm = initial_configuration(SceneCfg()).arm_q[None].astype(np.float64)
    q_inner = np.array([[0.8, 1.0, 1.2]])
    # task error decay
    kv, ke = 15.0, 100.0
    clik = Clik(ClikCfg(kv=(kv,) * 9, ke=(ke,) * 9, ks=5.0), 1, device="cpu")
    refs, kwargs = _clik_refs(q_arm, q_inner)
    clik.reset(q_arm, refs["hand_q"])
    e_pos = np.array([0.01, -0.006, 0.008])
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    theta = 0.02
    pose = refs["pose"].copy()
    pose[0, :3] += e_pos
    # rotate the reference by theta about axis (world = arm frame 0): Q_r = exp(theta axis) * Q
    half = 0.5 * theta
    dq = np.array([*(math.sin(half) * axis), math.cos(half)])
    x1, y1, z1, w1 = dq
    x2, y2, z2, w2 = pose[0, 3:]
    pose[0, 3:] = [w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                   w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2]  # fmt: skip
    s_off = 0.004
    kw = kwargs(pose=pose, s=refs["s"] + s_off)
    steps = 500
    errs = []
    for _ in range(steps):
        clik.step(**kw, dt=dt)
        errs.append(clik.task_error.numpy()[0].astype(np.float64).copy())
    err = np.array(errs)
    t = np.arange(steps) * dt
    x_pos, x_ori = _second_order_response(t, kv, ke), _second_order_response(t, kv, ke / 2)
    e_o0 = math.sin(theta / 2) * axis
    dev = max(
        np.abs(err[:, :3] - e_pos * x_pos[:, None]).max() / np.abs(e_pos).max(),
        np.abs(err[:, 3:6] - e_o0 * x_ori[:, None]).max() / np.abs(e_o0).max(),
        np.abs(err[:, 6:] - s_off * x_pos[:, None]).max() / s_off,
    )
    # null-space velocity decay
    ks = 4.0
    clik = Clik(ClikCfg(ks=ks), 1, device="cpu")
    clik.reset(q_arm, refs["hand_q"])
    rng = np.random.default_rng(22)
    jac = _w_jacobian_np(q_arm[0])
    v = (np.eye(7) - np.linalg.pinv(jac) @ jac) @ rng.normal(size=7)
    qd0 = np.zeros((1, 10))
    qd0[0, :7] = 0.5 * v / np.linalg.norm(v)
    clik.qd_r.assign(qd0.astype(np.float32))
    kw = kwargs()
    nv = []
    steps = 250
    for _ in range(steps):
        clik.step(**kw, dt=dt)
        q = clik.q_r.numpy()[0, :7].astype(np.float64)
        qd = clik.qd_r.numpy()[0, :7].astype(np.float64)
        j = _w_jacobian_np(q)
        nv.append(np.linalg.norm((np.eye(7) - np.linalg.pinv(j) @ j) @ qd))
    tt = (np.arange(steps) + 1) * dt
    rate = -np.polyfit(tt, np.log(np.array(nv)), 1)[0]
    return [
        _result("clik_task_decay", f"task error (pos, ori, fingers) vs e'' + {kv:g} e' + {ke:g} e = 0 at the "
                "scene's arm pose (max deviation / e(0))", dev, 0.03, "rel"),
        _result("clik_null_space_decay", f"null-space velocity decay rate {rate:.4f} 1/s vs k_s = {ks:g}",
                abs(rate - ks) / ks, 0.03, "rel"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 9. Planner on a spring contact
# --------------------------------------------------------------------------------------------------


def check_planner() -> list[CheckResult]:
    """FingerPlanner on f = k_e x_d: zero steady-state error; 10-90 % rise time vs the closed loop."""
    import warp as wp

    from wamhand_warp.control.planner import FingerPlanner, FingerPlannerCfg

    m, kd, kp, cf, ci, ke, fd, dt, steps = 1.0, 20.0, 100.0, 2e-4, 2e-3, 1000.0, 5.0, 0.01, 1000
    cfg = FingerPlannerCfg(mass=(m,) * 3, damping=(kd,) * 3, stiffness=(kp,) * 3, force_gain=(cf,) * 3,
                           integral_gain=(ci,) * 3)  # fmt: skip
    planner = FingerPlanner(cfg, 1, device="cpu")
    f_des = wp.array(np.full((1, 3), fd, np.float32), dtype=wp.float32, device="cpu")
    f_in = wp.zeros((1, 3), dtype=wp.float32, device="cpu")
    ts_arr = wp.zeros(1, dtype=wp.float32, device="cpu")
    time_arr = wp.zeros(1, dtype=wp.float32, device="cpu")
    ts, fs = [], []
    for k in range(steps):
        t = k * dt
        f_in.assign((ke * np.maximum(0.0, planner.x_d.numpy())).astype(np.float32))
        ts_arr.fill_(t)
        time_arr.fill_(t)
        planner.step(f_des, f_in, f_in, ts_arr, time_arr, dt=dt)
        ts.append(t + dt)
        fs.append(ke * np.maximum(0.0, planner.x_d.numpy()[0].astype(np.float64)))
    t, f = np.array(ts), np.array(fs)

    def rise(tv, fv):
        def cross(level):
            i = int(np.argmax(fv >= level * fd))
            return tv[i - 1] + (level * fd - fv[i - 1]) / (fv[i] - fv[i - 1]) * (tv[i] - tv[i - 1])

        return cross(0.9) - cross(0.1)

    den = np.array([m, kd, kp * (1 + cf * ke), kp * ci * ke])
    num = np.array([ke * kp * cf, ke * kp * ci])
    poles = np.roots(den)
    tt = np.arange(0.0, 10.0, 1e-4)
    f_an = fd * (1 + sum(np.polyval(num, p) / (p * np.polyval(np.polyder(den), p)) * np.exp(p * tt) for p in poles)).real
    rt_an = rise(tt, f_an)
    rt_err = max(abs(rise(t, f[:, j]) - rt_an) / rt_an for j in range(3))
    return [
        _result("planner_steady_state", "force error after 10 s on a 1000 N/m spring contact (integral action)",
                float(np.abs(f[-1] - fd).max()), 1e-3, "N"),
        _result("planner_rise_time", f"10-90% rise time vs closed-loop M s^3 + K_d s^2 + K_p(1 + C_f k_e) s + "
                f"K_p C_I k_e ({rt_an:.3f} s)", rt_err, 0.05, "rel"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 10. Closed loop on the real scene
# --------------------------------------------------------------------------------------------------


def check_closed_loop(duration=5.0) -> list[CheckResult]:
    """Simulation + ArmHandController holding the initial palm pose, desired 5/5/10 N."""
    from wamhand_warp.control.controller import ArmHandController, ControllerCfg, DesiredWrist
    from wamhand_warp.engines.signals import pad_force_sums
    from wamhand_warp.runtime.rollout import BlockRecorder
    from wamhand_warp.tasks.bare_scene import RunCfg, Simulation, object_in_palm

    sim = Simulation(RunCfg(duration=duration))
    eng, ini = sim.engine, sim.engine.init
    ctl = ArmHandController(ControllerCfg(), 1, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)
    desired = DesiredWrist.hold(1, ini.palm_pose, "cpu")
    sim.servos.bind(eng.signals, ctl.arm_q_ref, ctl.arm_qd_ref, ctl.hand_q_ref)
    s = eng.signals
    p0, _ = object_in_palm(s.palm_pose.numpy(), s.object_pose.numpy())
    rec = BlockRecorder({"palm_pose": s.palm_pose, "object_pose": s.object_pose, "contact_pad": s.contact_pad,
                         "contact_force_n": s.contact_force_n, "tactile_force": sim.sensors.tactile_force}, 20)  # fmt: skip
    sim.rollout(ctl, desired=desired, recorders=[rec]).run(int(round(duration / eng.dt)))
    r = rec.result()
    p, _ = object_in_palm(r["palm_pose"][:, 0], r["object_pose"][:, 0])
    slip = float(np.linalg.norm(p - p0[0], axis=-1).max())
    true_f = pad_force_sums(r["contact_pad"], r["contact_force_n"])[:, 0, :3]
    est_f, times = r["tactile_force"][:, 0, :3].astype(np.float64), r["time"]
    target = np.array([5.0, 5.0, 10.0])
    final = true_f[times > duration - 0.5].mean(axis=0)
    rel = float((np.abs(final - target) / target).max())
    settled = times >= 1.0
    rms = float(np.sqrt(np.mean((est_f[settled] - true_f[settled]) ** 2, axis=0)).max())
    return [
        _result("closed_loop_forces", f"true fingertip normal forces {[round(float(x), 2) for x in final]} N (last 0.5 s) "
                f"vs 5/5/10 N, max relative error", rel, 0.10, "rel"),
        _result("closed_loop_slip", f"object displacement in the palm over {duration:g} s", slip, 0.01, "m"),
        _result("closed_loop_tactile_rms", "tactile estimate vs true normal force, RMS after 1 s (worst finger)",
                rms, 0.25, "N"),
    ]  # fmt: skip



def check_soft_contact() -> list[CheckResult]:
    """One pad pressed on a box with the nominal force, twisted by a torque ramp (MuJoCo C, the MJCF's
    pad contact parameters): the largest torque about the normal it transmits against the
    soft-finger bound ``mu_t f_n`` (= Hertz's ``(3 pi/16) mu a f_n`` at the nominal force)."""
    from wamhand_warp.model import contact_model

    r = contact_model.measure_torsion_limit()
    err = abs(r["max_torque"] / r["soft_finger_bound"] - 1.0)
    return [
        _result("pad_torsion_bound", "single-pad torque about the normal at slip vs soft-finger bound",
                err, 0.02, "rel"),
    ]


def check_torqueswitch() -> list[CheckResult]:
    """The thumb closes on a block at 0.6 rad (MuJoCo C, the TorqueSwitch servo law): the inner-joint
    torque at breakaway against ``robot.TORQUESWITCH_BREAKAWAY_TORQUE``, and the outer link's advance
    beyond the 1/3 coupling after it (the wrap)."""
    from wamhand_warp.devices import torqueswitch

    r = torqueswitch.run_finger_against_obstacle(duration=0.9)
    err = abs(r["break_torque"] / robot.TORQUESWITCH_BREAKAWAY_TORQUE - 1.0)
    wrap = float(r["q_outer"][-1] - r["q_inner"][-1] / 3.0)
    return [
        _result("torqueswitch_breakaway", "inner torque at breakaway vs breakaway torque", err, 0.05, "rel"),
        _result("torqueswitch_wrap", "outer advance beyond q_inner/3 after breakaway", wrap, 0.5, "rad", ">="),
    ]
