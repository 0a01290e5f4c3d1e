"""Cross-checks of the model: MJCF vs DH, arm kinematics, hand model, h_comp vs the simulator, F/T sensor."""

from __future__ import annotations

import math

import numpy as np

from wamhand_warp.engines.base import EngineInputs
from wamhand_warp.model import robot
from wamhand_warp.tools.checks import (
    CheckResult,
    _quat_xyzw_to_matrix,
    _random_arm,
    _random_hand,
    _result,
    _rotation_angle,
    _vee,
    _w_pose_np,
)

# --------------------------------------------------------------------------------------------------
# 1. MJCF vs DH table
# --------------------------------------------------------------------------------------------------


def check_mjcf_tool_plate(rng, n=20) -> list[CheckResult]:
    """Tool-plate site of the generated MJCF (MuJoCo FK) vs DH frame 7 at random arm configurations."""
    import mujoco

    from wamhand_warp.model import mjcf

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
    from wamhand_warp.control.clik import arm_kinematics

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
    from wamhand_warp.control.hand_model import compute_hand_model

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

    from wamhand_warp.control.clik import arm_kinematics
    from wamhand_warp.control.hand_model import compute_hand_model
    from wamhand_warp.engines.factory import make_engine
    from wamhand_warp.model.scene import SceneCfg, SimCfg

    # the CPU engine "auto" selects: mujoco_c, or its C-free fallback mujoco_rollout (both give step_qacc)
    eng = make_engine(SceneCfg(grasp=False), SimCfg(world_count=1, device="cpu"))
    s, dt = eng.signals, eng.dt
    q0, h0 = eng.init.arm_q.copy(), eng.init.hand_q.copy()
    base = np.asarray(eng.scene_cfg.base_position, dtype=np.float64)
    from wamhand_warp.devices.sensors import Sensors, SensorCfg
    from wamhand_warp.devices.servos import JointServos
    from wamhand_warp.runtime.rollout import BlockRecorder, Rollout

    servos = JointServos(1, h0, q0, eng.init.hand_q_ref, torqueswitch=eng.scene_cfg.torqueswitch, device=eng.device)
    servos.bind(eng.signals)
    eng.bind(EngineInputs(servo_torque=servos.tau, handle_wrench=eng.inputs.handle_wrench))
    arm_ref, hand_ref = servos.arm_q_hold.numpy(), servos.hand_q_hold.numpy()  # CPU: zero-copy views

    class JointReferences:
        """Input stage: the servos' references at step k (t = k dt), arm and fingers moving."""

        def begin_block(self, k0: int, times: np.ndarray) -> None:
            pass

        def before_step(self, k: int, row: int) -> None:
            t = k * dt
            aq = q0.copy()  # float64, then stored as the servos' float32
            aq[0] += 0.3 * math.sin(2 * math.pi * 0.8 * t)
            aq[3] += 0.3 * math.sin(2 * math.pi * 1.0 * t)
            aq[5] += 0.4 * math.sin(2 * math.pi * 1.3 * t)
            hr = h0.copy()
            for f, i in enumerate(robot.FINGER_INNER_INDEX):
                hr[i] = 0.6 + 0.4 * math.sin(2 * math.pi * 1.5 * t + f)
            arm_ref[0] = aq
            hand_ref[0] = hr

    # every step on the production loop: row k is the state after step k, so the state before step k
    # is row k - 1; qacc is MuJoCo's of step k
    rec = BlockRecorder({"arm_q": s.arm_q, "arm_qd": s.arm_qd, "hand_q": s.hand_q, "hand_qd": s.hand_qd,
                         "wrench": s.wrist_wrench, "qacc": lambda: eng.step_qacc()[:1, :15].copy()},
                        1)  # fmt: skip
    Rollout(eng, Sensors(SensorCfg(), 1, device=eng.device), servos, inputs=[JointReferences()], recorders=[rec]).run(steps)
    r = rec.result()
    ks = [k for k in range(start, steps) if k % every == 0]
    pre = [np.asarray(r[name][[k - 1 for k in ks], 0], dtype=np.float64) for name in ("arm_q", "arm_qd", "hand_q", "hand_qd")]
    qacc = np.asarray(r["qacc"][ks, 0], dtype=np.float64)
    states = list(zip(*pre, qacc[:, :7], qacc[:, 7:15]))
    wrenches = list(np.asarray(r["wrench"][ks, 0], dtype=np.float64))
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
    from wamhand_warp.devices.sensors import SensorCfg
    from wamhand_warp.model.scene import SceneCfg
    from wamhand_warp.tasks.bare_scene import RunCfg, Simulation

    cfg = RunCfg(scene=SceneCfg(grasp=False), sensors=SensorCfg(ft_noise_sigma=(0.0,) * 6), duration=1.0)
    sim = Simulation(cfg)
    eng, s = sim.engine, sim.engine.signals
    f_err, m_err = 0.0, 0.0
    for k in range(orientations):
        q = eng.init.arm_q.copy()
        if k > 0:
            q[4:7] += rng.uniform(-1.0, 1.0, 3)
        sim.reset(arm_q=q[None])
        sim.advance(settle_steps)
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
