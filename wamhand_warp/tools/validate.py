"""Physics cross-checks of the real robot model, scene and controller blocks (``wamhand validate``).

Each check computes one number from the real WAM / BH8-280 (``robot.py``), the generated MJCF, the
Newton scene or a controller block, and compares it with an answer obtained independently (the DH
table, finite differences of the NumPy kinematics, the published mass properties, the simulator's
joint wrench, a closed-form linear response). Each would fail if the equation behind it were wrong.

    results = run_validation(quick=False)   # list[CheckResult]
    print(format_table(results))

``quick=True`` shortens the simulator checks (h_comp cross-check on a shorter trajectory, one F/T
orientation) and skips the 5 s closed loop, for the test suite.

Comparison kinds (``CheckResult.bound``): ``"<="`` the measured error must not exceed the tolerance;
``">="`` the measured value must reach it (a ratio, a smallest eigenvalue); ``"=="`` equality (a rank).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from wamhand_warp.spatial import quat_to_matrix, rotation_angle

from wamhand_warp import robot

__all__ = ["CheckResult", "format_table", "run_validation"]


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one cross-check."""

    name: str
    """Short identifier, e.g. ``"hcomp_force"``."""
    description: str
    """What was compared with what."""
    error: float
    """Measured error (or measured value for ``bound`` ``">="`` / ``"=="``)."""
    tolerance: float
    """Tolerance (or the bound to reach / the exact value)."""
    unit: str
    """Unit of ``error`` and ``tolerance`` ("m", "N", "rel", ...)."""
    passed: bool
    """Whether the check passed."""
    bound: str = "<="
    """How ``error`` is compared with ``tolerance``: ``"<="``, ``">="`` or ``"=="``."""


def _result(name, description, error, tolerance, unit, bound="<=") -> CheckResult:
    error = float(error)
    if bound == "<=":
        ok = math.isfinite(error) and error <= tolerance
    elif bound == ">=":
        ok = math.isfinite(error) and error >= tolerance
    elif bound == "==":
        ok = error == tolerance
    else:  # pragma: no cover - programming error
        raise ValueError(f"bound: expected '<=', '>=' or '==', got {bound!r}")
    return CheckResult(name, description, error, float(tolerance), unit, bool(ok), bound)


def format_table(results) -> str:
    """Return a plain-text table with one row per check: check, measured error, tolerance, pass/fail."""
    header = ("check", "measured error", "tolerance", "pass/fail")
    rows = []
    for r in results:
        rows.append(
            (
                r.name,
                f"{r.error:.3g} {r.unit}".rstrip(),
                f"{r.bound} {r.tolerance:.3g} {r.unit}".rstrip(),
                "PASS" if r.passed else "FAIL",
            )
        )
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    out = [line(header), line(["-" * w for w in widths])]
    out += [line(row) for row in rows]
    n_fail = sum(not r.passed for r in results)
    out.append(f"{len(results) - n_fail}/{len(results)} checks passed")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------------
# small NumPy helpers (float64)
# --------------------------------------------------------------------------------------------------


def _vee(m: np.ndarray) -> np.ndarray:
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def _quat_xyzw_to_matrix(q) -> np.ndarray:
    return quat_to_matrix(np.asarray(q, dtype=np.float64))


def _rotation_angle(r: np.ndarray) -> float:
    return float(rotation_angle(r))


def _w_pose_np(q) -> np.ndarray:
    """Hand base frame W in arm frame 0 by the DH table (4x4)."""
    return robot.wam_forward_kinematics(q)[6] @ robot.hand_base_in_tool_plate()


def _random_arm(rng, n, margin=0.2) -> np.ndarray:
    return rng.uniform(robot.WAM_JOINT_LOWER + margin, robot.WAM_JOINT_UPPER - margin, (n, robot.ARM_DOF_COUNT))


def _random_hand(rng, n) -> np.ndarray:
    hq = np.zeros((n, robot.HAND_DOF_COUNT))
    for i in robot.SPREAD_INDEX:
        hq[:, i] = rng.uniform(*robot.SPREAD_RANGE, n)
    for i in robot.FINGER_INNER_INDEX:
        hq[:, i] = rng.uniform(*robot.INNER_RANGE, n)
    for i in robot.FINGER_OUTER_INDEX:
        hq[:, i] = rng.uniform(*robot.OUTER_RANGE, n)
    return hq


def _second_order_response(t, kv, ke):
    """x'' + kv x' + ke x = 0, x(0) = 1, x'(0) = 0."""
    disc = kv * kv - 4 * ke
    s = -kv / 2
    if disc < 0:
        om = math.sqrt(-disc) / 2
        return np.exp(s * t) * (np.cos(om * t) - s / om * np.sin(om * t))
    if disc == 0:
        return np.exp(s * t) * (1 - s * t)
    r1, r2 = s + math.sqrt(disc) / 2, s - math.sqrt(disc) / 2
    return (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)


# --------------------------------------------------------------------------------------------------
# 1. MJCF vs DH table
# --------------------------------------------------------------------------------------------------


def check_mjcf_tool_plate(rng, n=20) -> list[CheckResult]:
    """Tool-plate site of the generated MJCF (MuJoCo FK) vs DH frame 7 at random arm configurations."""
    import mujoco

    from wamhand_warp import mjcf

    model = mujoco.MjModel.from_xml_path(str(mjcf.asset_path()))
    data = mujoco.MjData(model)
    adr = [model.joint(f"wam_j{i + 1}").qposadr[0] for i in range(robot.ARM_DOF_COUNT)]
    site = model.site("tool_plate").id
    pos_err, rot_err = 0.0, 0.0
    for q in _random_arm(rng, n, margin=0.0):
        data.qpos[:] = 0.0
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        t = robot.wam_forward_kinematics(q)[6]
        pos_err = max(pos_err, float(np.abs(data.site_xpos[site] - t[:3, 3]).max()))
        r = data.site_xmat[site].reshape(3, 3)
        rot_err = max(rot_err, _rotation_angle(r.T @ t[:3, :3]))
    return [
        _result("mjcf_tool_plate_position", f"MJCF tool-plate site vs DH table, {n} random q (MuJoCo FK)",
                pos_err, 1e-6, "m"),
        _result("mjcf_tool_plate_rotation", f"MJCF tool-plate orientation vs DH table, {n} random q",
                rot_err, 1e-6, "rad"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 2. Warp arm kinematics vs NumPy FK
# --------------------------------------------------------------------------------------------------


def check_arm_kinematics(rng, n=16) -> list[CheckResult]:
    """Warp DH frames 1..7 and W vs robot.wam_forward_kinematics; W Jacobian vs central differences."""
    from wamhand_warp.clik import arm_kinematics

    qs = _random_arm(rng, n, margin=0.0)
    kin = arm_kinematics(qs)
    fk_err, jac_err = 0.0, 0.0
    h = 1e-6
    for i, q in enumerate(qs):
        frames = robot.wam_forward_kinematics(q)
        w_np = frames[6] @ robot.hand_base_in_tool_plate()
        for j, t in enumerate([*frames, w_np]):
            fk_err = max(fk_err, float(np.abs(kin["frames"][i, j, :3] - t[:3, 3]).max()))
        jac_fd = np.zeros((6, 7))
        for k in range(7):
            e = np.zeros(7)
            e[k] = h
            tp, tm = _w_pose_np(q + e), _w_pose_np(q - e)
            jac_fd[:3, k] = (tp[:3, 3] - tm[:3, 3]) / (2 * h)
            jac_fd[3:, k] = _vee((tp[:3, :3] - tm[:3, :3]) / (2 * h) @ w_np[:3, :3].T)
        jac = kin["jacobian"][i].astype(np.float64)
        jac_err = max(jac_err, float(np.abs(jac - jac_fd).max() / np.abs(jac_fd).max()))
    return [
        _result("arm_fk", f"Warp arm FK (frames 1..7, W) vs robot.wam_forward_kinematics, {n} random q",
                fk_err, 1e-5, "m"),
        _result("arm_jacobian", "Warp W-frame Jacobian vs central differences of the float64 FK",
                jac_err, 1e-3, "rel"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 3. Hand model structure and gravity vector
# --------------------------------------------------------------------------------------------------


def _potential(pos, quat_xyzw, hand_q) -> float:
    """Eq. (9) from robot.py's mass properties: U = m_hand g z_com (world z up)."""
    mass, com_w = robot.hand_mass_properties(hand_q)
    com = _quat_xyzw_to_matrix(quat_xyzw) @ com_w + pos
    return 9.81 * mass * float(com[2])


def check_hand_model(rng, n=16) -> list[CheckResult]:
    """B symmetric, B [0; Q; 0] = 0, B > 0 on the tangent space; g vs the gradient of (9)."""
    from wamhand_warp.hand_model import compute_hand_model

    pos = rng.normal(0.0, 0.5, (n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    hq = _random_hand(rng, n)
    z6 = np.zeros((n, 6))
    z8 = np.zeros((n, 8))
    out = compute_hand_model(pos, quat, z6, z6, hq, z8, z8)
    sym, null, min_eig, g_pos, g_fin = 0.0, 0.0, math.inf, 0.0, 0.0
    h = 1e-6
    for i in range(n):
        b = out["mass_matrix"][i]
        scale = np.abs(b).max()
        sym = max(sym, float(np.abs(b - b.T).max() / scale))
        nvec = np.zeros(15)
        nvec[3:7] = [quat[i, 3], *quat[i, :3]]  # lambda's Q is (eta, eps)
        null = max(null, float(np.linalg.norm(b @ nvec) / scale))
        basis = np.linalg.svd(np.eye(15) - np.outer(nvec, nvec))[0][:, :14]
        min_eig = min(min_eig, float(np.linalg.eigvalsh(basis.T @ (0.5 * (b + b.T)) @ basis).min()))
        g = out["gravity_vector"][i]
        mass, _ = robot.hand_mass_properties(hq[i])
        g_ref_pos = np.array([0.0, 0.0, 9.81 * mass])
        g_pos = max(g_pos, float(np.abs(g[:3] - g_ref_pos).max() / np.abs(g_ref_pos).max()))
        g_ref_fin = np.zeros(8)
        for k in range(8):
            e = np.zeros(8)
            e[k] = h
            g_ref_fin[k] = (_potential(pos[i], quat[i], hq[i] + e) - _potential(pos[i], quat[i], hq[i] - e)) / (2 * h)
        g_fin = max(g_fin, float(np.abs(g[7:] - g_ref_fin).max() / np.abs(g_ref_fin).max()))
    return [
        _result("hand_B_symmetric", f"B(lambda) symmetry |B - B^T|/|B|, {n} random states of the BH8-280",
                sym, 1e-6, "rel"),
        _result("hand_B_null_Q", "||B [0; Q; 0]|| / |B| (ERRATA 4: B only PSD)", null, 1e-5, "rel"),
        _result("hand_B_tangent_pd", "smallest eigenvalue of B on the unit-quaternion tangent space (> 0)",
                min_eig, 0.0, "", bound=">="),
        _result("hand_g_position", "g position part vs gradient of (9) from robot.py mass properties",
                g_pos, 1e-4, "rel"),
        _result("hand_g_fingers", "g finger-joint part vs central differences of (9) from robot.py",
                g_fin, 1e-4, "rel"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 4. Full h_comp vs the simulator's wrist joint wrench
# --------------------------------------------------------------------------------------------------


def check_hcomp(steps=1500, start=600, every=10) -> list[CheckResult]:
    """Full h_comp vs the Newton wrist wrench, fingers moving while the wrist accelerates, no contact.

    The state (q, qd of arm and hand) is read before each step; the joint accelerations are MuJoCo's
    ``qacc`` of that step; the palm twist and acceleration are ``J qd`` and ``J qdd + Jdot qd`` of the
    arm kinematics, shifted by the base offset; the wrench is the engine's after the step.
    """
    import warp as wp

    from wamhand_warp.clik import arm_kinematics
    from wamhand_warp.hand_model import compute_hand_model
    from wamhand_warp.mujoco_batch import MujocoBatchEngine
    from wamhand_warp.scene import SceneCfg, SimCfg

    eng = MujocoBatchEngine(SceneCfg(grasp=False), SimCfg(world_count=1, device="cpu", solver="mujoco_c"))
    s, dt, data = eng.signals, eng.dt, eng.datas[0]
    q0, h0 = eng.init.arm_q.copy(), eng.init.hand_q.copy()
    base = np.asarray(eng.scene_cfg.base_position, dtype=np.float64)
    from wamhand_warp.servos import JointServos

    servos = JointServos(1, h0, q0, eng.init.hand_q_ref, torqueswitch=eng.scene_cfg.torqueswitch, device=eng.device)
    servos.bind(eng.signals)
    eng.bind_inputs(servos.tau)
    arm_ref, hand_ref = servos.arm_q_hold.numpy(), servos.hand_q_hold.numpy()  # CPU: zero-copy views
    states, wrenches = [], []
    for k in range(steps):
        t = k * dt
        aq = q0.copy()
        aq[0] += 0.3 * math.sin(2 * math.pi * 0.8 * t)
        aq[3] += 0.3 * math.sin(2 * math.pi * 1.0 * t)
        aq[5] += 0.4 * math.sin(2 * math.pi * 1.3 * t)
        hr = h0.copy()
        for f, i in enumerate(robot.FINGER_INNER_INDEX):
            hr[i] = 0.6 + 0.4 * math.sin(2 * math.pi * 1.5 * t + f)
        arm_ref[0] = aq
        hand_ref[0] = hr
        servos.step()
        sample = k >= start and k % every == 0
        if sample:
            pre = [a.numpy()[0].astype(np.float64).copy() for a in (s.arm_q, s.arm_qd, s.hand_q, s.hand_qd)]
        eng.step()
        if sample:
            qacc = np.asarray(data.qacc, dtype=np.float64).copy()
            states.append((*pre, qacc[:7], qacc[7:15]))
            wrenches.append(s.wrist_wrench.numpy()[0].astype(np.float64).copy())
    qa, qad, qh, qhd, qaa, qha = (np.array(x) for x in zip(*states))
    kin = arm_kinematics(qa, qad)
    frames = kin["frames"][:, 7].astype(np.float64)
    jac = kin["jacobian"].astype(np.float64)
    twist = np.einsum("wij,wj->wi", jac, qad)
    accel = np.einsum("wij,wj->wi", jac, qaa) + kin["jacobian_dot_qd"].astype(np.float64)
    pos, quat = frames[:, :3] + base, frames[:, 3:]
    full = compute_hand_model(pos, quat, twist, accel, qh, qhd, qha, full=True)["h_comp"]
    static = compute_hand_model(pos, quat, twist, accel, qh, qhd, qha, full=False)["h_comp"]
    w = np.array(wrenches)
    ef, em = np.abs(w - full)[:, :3].max(), np.abs(w - full)[:, 3:].max()
    sf, sm = np.abs(w - static)[:, :3].max(), np.abs(w - static)[:, 3:].max()
    ratio = min(sf / max(ef, 1e-12), sm / max(em, 1e-12))
    n = len(w)
    what = f"{n} samples over {steps * dt:.1f} s, fingers moving, wrist accelerating"
    return [
        _result("hcomp_force", f"full h_comp force vs Newton wrist wrench ({what})", ef, 0.01, "N"),
        _result("hcomp_moment", "full h_comp moment vs Newton wrist wrench (same samples)", em, 0.005, "N m"),
        _result("hcomp_static_ratio",
                f"static (25) residual / full residual, min of force ({sf:.3g} N) and moment ({sm:.3g} N m)",
                ratio, 20.0, "x", bound=">="),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 5. F/T sensor vs the open hand's weight
# --------------------------------------------------------------------------------------------------


def check_ft_sensor(rng, orientations=3, settle_steps=1500) -> list[CheckResult]:
    """Noise-free F/T reading vs the open hand's weight and COM moment, several wrist orientations."""
    from wamhand_warp.scene import SceneCfg
    from wamhand_warp.sensors import SensorCfg
    from wamhand_warp.simulation import RunCfg, Simulation

    cfg = RunCfg(scene=SceneCfg(grasp=False), sensors=SensorCfg(ft_noise_sigma=(0.0,) * 6), duration=1.0)
    sim = Simulation(cfg)
    eng, s = sim.engine, sim.engine.signals
    f_err, m_err = 0.0, 0.0
    for k in range(orientations):
        q = eng.init.arm_q.copy()
        if k > 0:
            q[4:7] += rng.uniform(-1.0, 1.0, 3)
        sim.reset(arm_q=q[None])
        for _ in range(settle_steps):
            sim.step()
        sensor = s.sensor_pose.numpy()[0].astype(np.float64)
        r = _quat_xyzw_to_matrix(sensor[3:])
        mass, com_w = robot.hand_mass_properties(s.hand_q.numpy()[0].astype(np.float64))
        palm = s.palm_pose.numpy()[0].astype(np.float64)
        com = _quat_xyzw_to_matrix(palm[3:]) @ com_w + palm[:3]
        f = np.array([0.0, 0.0, -9.81 * mass])
        expected = np.concatenate([r.T @ f, r.T @ np.cross(com - sensor[:3], f)])
        err = np.abs(sim.sensors.ft_wrench.numpy()[0].astype(np.float64) - expected)
        f_err, m_err = max(f_err, float(err[:3].max())), max(m_err, float(err[3:].max()))
    return [
        _result("ft_weight_force", f"F/T force (noise off) vs open hand's weight, {orientations} wrist orientations",
                f_err, float(robot.FT_RESOLUTION[:3].min()), "N"),
        _result("ft_weight_moment", "F/T moment vs the hand COM's moment about the sensor origin",
                m_err, float(robot.FT_RESOLUTION[3:].min()), "N m"),
    ]  # fmt: skip


# --------------------------------------------------------------------------------------------------
# 6. Grasp matrix at the simulated grasp
# --------------------------------------------------------------------------------------------------


def check_grasp(settle_s=0.5) -> list[CheckResult]:
    """rank G at the simulated grasp's contact points; G f = 0 for the 5/5/10 N nominal internal set."""
    from wamhand_warp.grasp import GraspCfg, grasp_matrix, grasp_rank
    from wamhand_warp.simulation import RunCfg, Simulation

    sim = Simulation(RunCfg(duration=settle_s))
    for _ in range(int(round(settle_s / sim.engine.dt))):
        sim.step()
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

    from wamhand_warp.impedance import CASE_STUDY_SELECTION, WristImpedance, WristImpedanceCfg

    m, d, k, hx, dt, steps = 4.0, 24.0, 400.0, 8.0, 0.002, 3000
    cfg = WristImpedanceCfg(mass=(m, m, m, 0.2, 0.2, 0.2), damping=(d, d, d, 1.2, 1.2, 1.2),
                            stiffness_p=(k, k, k), stiffness_o=(20.0, 20.0, 20.0),
                            selection=CASE_STUDY_SELECTION)  # fmt: skip
    imp = WristImpedance(cfg, 2, "cpu")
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

    from wamhand_warp.clik import arm_kinematics, finger_kinematics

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
    from wamhand_warp.clik import Clik, ClikCfg
    from wamhand_warp.scene import SceneCfg, initial_configuration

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

    from wamhand_warp.planner import FingerPlanner, FingerPlannerCfg

    m, kd, kp, cf, ci, ke, fd, dt, steps = 1.0, 20.0, 100.0, 2e-4, 2e-3, 1000.0, 5.0, 0.01, 1000
    cfg = FingerPlannerCfg(mass=(m,) * 3, damping=(kd,) * 3, stiffness=(kp,) * 3, force_gain=(cf,) * 3,
                           integral_gain=(ci,) * 3)  # fmt: skip
    planner = FingerPlanner(cfg, 1, "cpu")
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
    from wamhand_warp.controller import ArmHandController, ControllerCfg, DesiredWrist
    from wamhand_warp.simulation import RunCfg, Simulation, object_in_palm

    sim = Simulation(RunCfg(duration=duration))
    eng, ini = sim.engine, sim.engine.init
    ctl = ArmHandController(ControllerCfg(), 1, "cpu", ini.arm_q, ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)
    desired = DesiredWrist.hold(1, ini.palm_pose, "cpu")
    sim.servos.bind(eng.signals, ctl.arm_q_ref, ctl.arm_qd_ref, ctl.hand_q_ref)
    s = eng.signals
    p0, _ = object_in_palm(s.palm_pose.numpy(), s.object_pose.numpy())
    slip, true_f, est_f, times = 0.0, [], [], []
    steps = int(round(duration / eng.dt))
    for k in range(steps):
        sim.step()
        ctl.step(sim.sensors, (k + 1) * eng.dt, desired)
        if (k + 1) % 20 == 0:
            p, _ = object_in_palm(s.palm_pose.numpy(), s.object_pose.numpy())
            slip = max(slip, float(np.linalg.norm(p - p0)))
            true_f.append(sim.true_pad_forces()[0, :3])
            est_f.append(sim.sensors.tactile_force.numpy()[0, :3].astype(np.float64))
            times.append((k + 1) * eng.dt)
    true_f, est_f, times = np.array(true_f), np.array(est_f), np.array(times)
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
    from wamhand_warp import contact_model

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
    from wamhand_warp import torqueswitch

    r = torqueswitch.run_finger_against_obstacle(duration=0.9)
    err = abs(r["break_torque"] / robot.TORQUESWITCH_BREAKAWAY_TORQUE - 1.0)
    wrap = float(r["q_outer"][-1] - r["q_inner"][-1] / 3.0)
    return [
        _result("torqueswitch_breakaway", "inner torque at breakaway vs breakaway torque", err, 0.05, "rel"),
        _result("torqueswitch_wrap", "outer advance beyond q_inner/3 after breakaway", wrap, 0.5, "rad", ">="),
    ]

# --------------------------------------------------------------------------------------------------


def run_validation(quick: bool = False, echo=print) -> list[CheckResult]:
    """Run the physics cross-checks; return one CheckResult per measured quantity.

    Args:
        quick: shorten the simulator checks (h_comp over 0.8 s, one F/T orientation) and skip the
            5 s closed loop.
        echo: called with one progress line per check group (``None``: silent).
    """
    import warp as wp

    wp.config.quiet = True
    rng = np.random.default_rng(20240611)
    groups = [
        ("MJCF vs DH table", lambda: check_mjcf_tool_plate(rng)),
        ("arm kinematics", lambda: check_arm_kinematics(rng)),
        ("hand model", lambda: check_hand_model(rng)),
        ("h_comp vs simulator", (lambda: check_hcomp(steps=800, start=400, every=20)) if quick else check_hcomp),
        ("F/T sensor", (lambda: check_ft_sensor(rng, orientations=1, settle_steps=1000)) if quick
         else (lambda: check_ft_sensor(rng))),
        ("grasp matrix", check_grasp),
        ("impedance", check_impedance),
        ("CLIK", check_clik),
        ("planner", check_planner),
        ("soft-finger pad contact", check_soft_contact),
        ("TorqueSwitch", check_torqueswitch),
    ]  # fmt: skip
    if not quick:
        groups.append(("closed loop", check_closed_loop))
    results: list[CheckResult] = []
    for label, fn in groups:
        t0 = time.perf_counter()
        out = fn()
        results.extend(out)
        if echo is not None:
            status = "ok" if all(r.passed for r in out) else "FAIL"
            echo(f"{label}: {status} ({time.perf_counter() - t0:.1f} s)")
    return results
