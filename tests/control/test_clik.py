"""Second-order CLIK (26)-(27): NumPy reference, task convergence, null-space decay, damping, limits."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.control.clik import Clik, ClikCfg, arm_kinematics

DT = 0.002


# --------------------------------------------------------------------------------------------------
# NumPy reference (float64, from robot.py's FK; no kernel code)
# --------------------------------------------------------------------------------------------------


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def exp_so3(phi):
    th = np.linalg.norm(phi)
    if th < 1e-12:
        return np.eye(3) + skew(phi)
    k = skew(phi / th)
    return np.eye(3) + np.sin(th) * k + (1.0 - np.cos(th)) * k @ k


def quat_from_rot(r):
    """(w, x, y, z) of a rotation matrix (Shepperd)."""
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.zeros(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    return np.asarray(q)


def quat_mul(a, b):
    wa, va = a[0], a[1:]
    wb, vb = b[0], b[1:]
    return np.concatenate([[wa * wb - va @ vb], wa * vb + wb * va + np.cross(va, vb)])


def w_pose(q):
    t = robot.wam_forward_kinematics(q)[6] @ robot.hand_base_in_tool_plate()
    return t[:3, :3], t[:3, 3]


def arm_jacobian(q):
    frames = robot.wam_forward_kinematics(q)
    r, p = w_pose(q)
    jac = np.zeros((6, 7))
    for i in range(7):
        t = np.eye(4) if i == 0 else frames[i - 1]
        z, o = t[:3, 2], t[:3, 3]
        jac[:3, i] = np.cross(z, p - o)
        jac[3:, i] = z
    return jac


def dls(jac, lam2):
    return jac.T @ np.linalg.inv(jac @ jac.T + lam2 * np.eye(jac.shape[0]))


def damping(w, w0, lmax):
    return 0.0 if w >= w0 else lmax**2 * (1.0 - (w / w0) ** 2)


def tip(f, spread, inner):
    return robot.finger_frames(f, spread if f < 2 else 0.0, inner, robot.FINGER_COUPLING * inner)[3][:3, 3]


def tip_jac(f, spread, inner, h=1e-6):
    return (tip(f, spread, inner + h) - tip(f, spread, inner - h)) / (2 * h)


def reference_step(q, qd, ref, p, dt=DT):
    """One step of (27) with semi-implicit Euler and clamping; returns (q_new, qd_new, qdd)."""
    qa, qda = q[:7], qd[:7]
    jac = arm_jacobian(qa)
    h = 1e-6
    jdot = (arm_jacobian(qa + h * qda) - arm_jacobian(qa - h * qda)) / (2 * h)
    w = np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0))
    lam2 = damping(w, p["w0"], p["lmax"])
    jp = dls(jac, lam2)

    def nproj(qq):
        j = arm_jacobian(qq)
        return np.eye(7) - dls(j, lam2) @ j

    ndot = (nproj(qa + h * qda) - nproj(qa - h * qda)) / (2 * h)
    r, pos = w_pose(qa)
    q_err = quat_mul(ref["quat_wxyz"], quat_from_rot(r) * np.array([1, -1, -1, -1]))
    if q_err[0] < 0:
        q_err = -q_err
    e_p = np.concatenate([ref["pos"] - pos, q_err[1:]])
    e_v = ref["twist"] - jac @ qda
    u = ref["accel"] + p["kv"][:6] * e_v + p["ke"][:6] * e_p - jdot @ qda
    qdd = np.zeros(10)
    qdd[:7] = jp @ u - nproj(qa) @ (ndot @ qda + p["ks"] * qda)
    for f in range(3):
        qf, qdf = q[7 + f], qd[7 + f]
        n = ref["normal"][f]
        jn = n @ tip_jac(f, p["spread"], qf)
        jn_dot = n @ (tip_jac(f, p["spread"], qf + 1e-5) - tip_jac(f, p["spread"], qf - 1e-5)) / 2e-5 * qdf
        lf2 = damping(abs(jn), p["fw0"], p["flmax"])
        e = ref["s"][f] - n @ tip(f, p["spread"], qf)
        ev = ref["sd"][f] - jn * qdf
        uf = ref["sdd"][f] + p["kv"][6 + f] * ev + p["ke"][6 + f] * e - jn_dot * qdf
        nf = lf2 / (jn * jn + lf2)
        nf_dot = -2 * lf2 * jn * jn_dot / (jn * jn + lf2) ** 2
        qdd[7 + f] = jn / (jn * jn + lf2) * uf - nf * (nf_dot + p["ks"]) * qdf
    qd_new = qd + dt * qdd
    q_new = q + dt * qd_new
    lo, hi = p["lower"], p["upper"]
    qd_new = np.where(q_new < lo, np.maximum(qd_new, 0.0), qd_new)
    qd_new = np.where(q_new > hi, np.minimum(qd_new, 0.0), qd_new)
    return np.clip(q_new, lo, hi), qd_new, qdd


# --------------------------------------------------------------------------------------------------
# helpers driving the kernel
# --------------------------------------------------------------------------------------------------


class Refs:
    """Reference arrays for w worlds (constant unless changed)."""

    def __init__(self, w, device):
        self.w, self.device = w, device
        self.pose = np.zeros((w, 7), np.float32)
        self.pose[:, 6] = 1.0
        self.twist = np.zeros((w, 6), np.float32)
        self.accel = np.zeros((w, 6), np.float32)
        self.s = np.zeros((w, 3), np.float32)
        self.sd = np.zeros((w, 3), np.float32)
        self.sdd = np.zeros((w, 3), np.float32)
        self.normal = np.tile(np.array([0.0, 0.0, 1.0], np.float32), (w, 3, 1))

    def kwargs(self):
        d = self.device
        f = lambda x: wp.array(x.astype(np.float32), device=d)  # noqa: E731
        return dict(
            wrist_pos_ref=wp.array(self.pose[:, :3].astype(np.float32), dtype=wp.vec3, device=d),
            wrist_quat_ref=wp.array(self.pose[:, 3:].astype(np.float32), dtype=wp.quat, device=d),
            wrist_twist_ref=f(self.twist),
            wrist_accel_ref=f(self.accel),
            finger_pos_ref=f(self.s),
            finger_vel_ref=f(self.sd),
            finger_acc_ref=f(self.sdd),
            finger_normal=wp.array(self.normal.astype(np.float32), dtype=wp.vec3, device=d),
        )


def hold_pose_refs(q_arm, q_inner, device):
    """References equal to the current pose (zero task error); finger normals along each tip's motion."""
    w = q_arm.shape[0]
    refs = Refs(w, device)
    refs.pose[:] = arm_kinematics(q_arm, device=device)["frames"][:, 7]
    for i in range(w):
        for f in range(3):
            j = tip_jac(f, 0.0, q_inner[i, f])
            n = j / np.linalg.norm(j)
            refs.normal[i, f] = n
            refs.s[i, f] = n @ tip(f, 0.0, q_inner[i, f])
    return refs


def well_conditioned_arm(rng, n, w_min=0.03):
    out = []
    while len(out) < n:
        q = rng.uniform(robot.WAM_JOINT_LOWER + 0.4, robot.WAM_JOINT_UPPER - 0.4)
        jac = arm_jacobian(q)
        if np.sqrt(np.linalg.det(jac @ jac.T)) > w_min:
            out.append(q)
    return np.array(out)


def run(clik, refs, steps, record=None):
    kwargs = refs.kwargs()
    rows = []
    for _ in range(steps):
        clik.step(**kwargs)
        if record is not None:
            rows.append(record(clik))
    return rows if rows and isinstance(rows[0], tuple) else np.array(rows)


def snapshot(clik):
    return clik.q_r.numpy().copy(), clik.qd_r.numpy().copy(), clik.task_error.numpy().copy()


def null_velocity_norm(q_r, qd_r):
    out = []
    for q, qd in zip(q_r, qd_r):
        jac = arm_jacobian(q[:7].astype(np.float64))
        n = np.eye(7) - np.linalg.pinv(jac) @ jac
        out.append(np.linalg.norm(n @ qd[:7]))
    return np.array(out)


def second_order_response(t, kv, ke):
    """x'' + kv x' + ke x = 0, x(0) = 1, x'(0) = 0."""
    disc = kv * kv - 4 * ke
    s = -kv / 2
    if disc < 0:
        om = np.sqrt(-disc) / 2
        return np.exp(s * t) * (np.cos(om * t) - s / om * np.sin(om * t))
    r1, r2 = s + np.sqrt(disc) / 2, s - np.sqrt(disc) / 2
    return (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)


# --------------------------------------------------------------------------------------------------
# tests
# --------------------------------------------------------------------------------------------------


def test_step_matches_numpy_reference(device):
    """Compare one step of the kernel with the NumPy law on 64 random worlds (some damped)."""
    rng = np.random.default_rng(20)
    w = 64
    cfg = ClikCfg()
    clik = Clik(cfg, w, device=device)
    q_arm = rng.uniform(robot.WAM_JOINT_LOWER + 0.2, robot.WAM_JOINT_UPPER - 0.2, (w, 7))
    q_arm[:4, 1:] = 0.0  # near the straight-up singularity: damped worlds
    q_arm[:4, 3] = rng.uniform(0.02, 0.1, 4)
    q_inner = rng.uniform(0.3, 2.0, (w, 3))
    qd = rng.normal(size=(w, 10)) * 0.5
    kv = rng.uniform(10, 50, (w, 9))
    ke = rng.uniform(100, 500, (w, 9))
    ks = rng.uniform(1, 10, w)
    clik.set_gains(kv=kv, ke=ke, ks=ks)
    q0 = np.concatenate([q_arm, q_inner], axis=1)
    clik.q_r.assign(q0.astype(np.float32))
    clik.qd_r.assign(qd.astype(np.float32))
    q0, qd = clik.q_r.numpy().astype(np.float64), clik.qd_r.numpy().astype(np.float64)  # float32-rounded
    refs = Refs(w, device)
    for i in range(w):
        r, pos = w_pose(q0[i, :7])
        r_ref = exp_so3(rng.normal(size=3) * 0.05) @ r
        qw = quat_from_rot(r_ref)
        refs.pose[i] = [*(pos + rng.normal(size=3) * 0.02), *qw[1:], qw[0]]
        for f in range(3):
            n = rng.normal(size=3)
            refs.normal[i, f] = n / np.linalg.norm(n)
    refs.twist[:] = rng.normal(size=(w, 6)) * 0.1
    refs.accel[:] = rng.normal(size=(w, 6))
    refs.s[:] = rng.normal(size=(w, 3)) * 0.05
    refs.sd[:] = rng.normal(size=(w, 3)) * 0.05
    refs.sdd[:] = rng.normal(size=(w, 3)) * 0.5
    clik.step(**refs.kwargs())
    params = dict(
        w0=cfg.manipulability_threshold,
        lmax=cfg.damping_max,
        fw0=cfg.finger_threshold,
        flmax=cfg.finger_damping_max,
        spread=cfg.spread,
        lower=clik.q_lower.numpy()[0],
        upper=clik.q_upper.numpy()[0],
    )
    qdd_k = np.concatenate([clik.arm_qdd_ref.numpy(), np.zeros((w, 3))], axis=1)
    q_k, qd_k = clik.q_r.numpy(), clik.qd_r.numpy()
    damped = 0
    err_qdd, err_qd, err_q = 0.0, 0.0, 0.0
    for i in range(w):
        ref = dict(
            pos=refs.pose[i, :3].astype(np.float64),
            quat_wxyz=np.array([refs.pose[i, 6], *refs.pose[i, 3:6]], np.float64),
            twist=refs.twist[i],
            accel=refs.accel[i],
            s=refs.s[i],
            sd=refs.sd[i],
            sdd=refs.sdd[i],
            normal=refs.normal[i].astype(np.float64),
        )
        p = dict(params, kv=kv[i], ke=ke[i], ks=ks[i])
        q_n, qd_n, qdd = reference_step(q0[i], qd[i], ref, p)
        jac = arm_jacobian(q0[i, :7])
        damped += np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0)) < cfg.manipulability_threshold
        err_qdd = max(err_qdd, np.abs(qdd_k[i, :7] - qdd[:7]).max() / np.abs(qdd[:7]).max())
        err_qd = max(err_qd, np.abs(qd_k[i] - qd_n).max() / np.abs(qd_n).max())
        err_q = max(err_q, np.abs(q_k[i] - q_n).max())
    assert damped >= 3
    assert err_qdd < 5e-5, err_qdd  # float32: measured 1.8e-5 at cond(J_h) ~ 40
    assert err_qd < 1e-5, err_qd
    assert err_q < 1e-6, err_q
    # joint references: outer = inner / 3, spread held
    hq = clik.hand_q_ref.numpy()
    np.testing.assert_allclose(hq[:, [1, 4, 6]], q_k[:, 7:], rtol=0, atol=0)
    np.testing.assert_allclose(hq[:, [2, 5, 7]], q_k[:, 7:] * robot.FINGER_COUPLING, rtol=1e-6)
    assert np.all(hq[:, [0, 3]] == cfg.spread)
    np.testing.assert_array_equal(clik.arm_q_ref.numpy(), q_k[:, :7])


def test_task_errors_follow_second_order_dynamics(device):
    """Check position, orientation and finger errors against e'' + K_v e' + K_e e = 0 (orientation: K_e/2)."""
    rng = np.random.default_rng(21)
    w = 3
    kv, ke = 15.0, 100.0
    clik = Clik(ClikCfg(kv=(kv,) * 9, ke=(ke,) * 9, ks=5.0), w, device=device)
    q_arm = well_conditioned_arm(rng, w)
    q_inner = rng.uniform(0.5, 1.5, (w, 3))
    clik.reset(q_arm, _hand(q_inner))
    refs = hold_pose_refs(q_arm, q_inner, device)
    e_pos = np.array([0.01, -0.006, 0.008])
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    theta = 0.02
    for i in range(w):
        refs.pose[i, :3] += e_pos
        r = quat_xyzw_matrix(refs.pose[i, 3:])
        qw = quat_from_rot(exp_so3(axis * theta) @ r)
        refs.pose[i, 3:] = [*qw[1:], qw[0]]
    refs.s += 0.004
    steps = 500
    err = run(clik, refs, steps, record=lambda c: c.task_error.numpy().copy())
    t = np.arange(steps) * DT
    x_pos = second_order_response(t, kv, ke)
    x_ori = second_order_response(t, kv, ke / 2)
    pos_dev = np.abs(err[:, :, :3] - e_pos * x_pos[:, None, None]).max() / np.abs(e_pos).max()
    e_o0 = np.sin(theta / 2) * axis
    ori_dev = np.abs(err[:, :, 3:6] - e_o0 * x_ori[:, None, None]).max() / np.abs(e_o0).max()
    fin_dev = np.abs(err[:, :, 6:] - 0.004 * x_pos[:, None, None]).max() / 0.004
    assert pos_dev < 0.02, pos_dev
    assert ori_dev < 0.02, ori_dev
    assert fin_dev < 0.02, fin_dev
    # a wrong stiffness (K_e instead of K_e/2 for orientation) would be far off
    assert np.abs(err[:, :, 3:6] - e_o0 * x_pos[:, None, None]).max() / np.abs(e_o0).max() > 0.2


def _hand(q_inner):
    hq = np.zeros((q_inner.shape[0], 8))
    hq[:, list(robot.FINGER_INNER_INDEX)] = q_inner
    hq[:, list(robot.FINGER_OUTER_INDEX)] = q_inner * robot.FINGER_COUPLING
    return hq


def quat_xyzw_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def null_space_start(rng, q_arm, speed=0.5):
    """Initial arm velocities in the null space of J_h, norm ``speed``."""
    qd = np.zeros((q_arm.shape[0], 10))
    for i, q in enumerate(q_arm):
        jac = arm_jacobian(q)
        v = (np.eye(7) - np.linalg.pinv(jac) @ jac) @ rng.normal(size=7)
        qd[i, :7] = speed * v / np.linalg.norm(v)
    return qd


def test_null_space_velocity_decays_at_ks(device):
    """Check ||N_J qd_r|| ~ exp(-k_s t) (Appendix A) to 3 %, with the task held."""
    rng = np.random.default_rng(22)
    w = 3
    ks = np.array([2.0, 4.0, 8.0])
    clik = Clik(ClikCfg(ks=1.0), w, device=device)
    clik.set_gains(ks=ks)
    q_arm = well_conditioned_arm(rng, w, w_min=0.05)
    q_inner = rng.uniform(0.5, 1.5, (w, 3))
    clik.reset(q_arm, _hand(q_inner))
    clik.qd_r.assign(null_space_start(rng, q_arm).astype(np.float32))
    refs = hold_pose_refs(q_arm, q_inner, device)
    steps = 250
    rec = run(clik, refs, steps, record=snapshot)
    q_hist = np.array([r[0] for r in rec])
    qd_hist = np.array([r[1] for r in rec])
    task = np.array([r[2] for r in rec])
    t = (np.arange(steps) + 1) * DT
    for i in range(w):
        nv = null_velocity_norm(q_hist[:, i], qd_hist[:, i])
        rate = -np.polyfit(t, np.log(nv), 1)[0]
        assert abs(rate - ks[i]) < 0.03 * ks[i], (rate, ks[i])
    assert np.abs(task[:, :, :3]).max() < 1e-4  # the wrist stays put while the elbow swings


def test_task_unaffected_by_null_space_term(device):
    """Check that runs with different k_s and initial null-space velocity give the same task trajectory."""
    rng = np.random.default_rng(23)
    q_arm = np.repeat(well_conditioned_arm(rng, 1, w_min=0.05), 3, axis=0)
    q_inner = np.full((3, 3), 1.0)
    clik = Clik(ClikCfg(kv=(20.0,) * 9, ke=(150.0,) * 9), 3, device=device)
    clik.set_gains(ks=np.array([1.0, 10.0, 3.0]))
    clik.reset(q_arm, _hand(q_inner))
    qd = null_space_start(rng, q_arm, speed=0.4)
    qd[0] = 0.0
    clik.qd_r.assign(qd.astype(np.float32))
    refs = hold_pose_refs(q_arm, q_inner, device)
    refs.pose[:, :3] += [0.02, 0.01, -0.015]
    err = run(clik, refs, 400, record=lambda c: c.task_error.numpy().copy())
    scale = 0.02
    dev = np.abs(err[:, 1:, :6] - err[:, :1, :6]).max() / scale
    assert dev < 0.01, dev
    # and the null-space motion did differ: the joint trajectories are not the same
    q = clik.q_r.numpy()
    assert np.abs(q[1, :7] - q[0, :7]).max() > 0.01


def test_damping_bounds_acceleration_at_singularity(device):
    """Check that at q = 0 (arm straight up) the damped J^+ keeps |qdd| <= |u| / (2 lambda_max)."""
    w = 2
    cfg = ClikCfg(kv=(20.0,) * 9, ke=(100.0,) * 9)
    clik = Clik(cfg, w, device=device)
    clik.reset(np.zeros((w, 7)), _hand(np.ones((w, 3))))
    refs = hold_pose_refs(np.zeros((w, 7)), np.ones((w, 3)), device)
    refs.pose[0, :3] += [0.0, 0.0, 0.05]  # beyond reach along the stretched arm
    refs.pose[1, :3] += [0.05, 0.0, 0.0]
    clik.step(**refs.kwargs())
    assert np.all(clik.manipulability.numpy() < 1e-6)
    qdd = clik.arm_qdd_ref.numpy()
    u = 100.0 * 0.05
    assert np.all(np.isfinite(qdd))
    assert np.linalg.norm(qdd, axis=1).max() <= u / (2 * cfg.damping_max) * 1.001
    # the undamped pseudo-inverse would exceed that bound (sigma_min of J_h here is 0.036 < 2 lambda)
    jac = arm_jacobian(np.zeros(7))
    undamped = np.linalg.pinv(jac, rcond=1e-6) @ [0, 0, u, 0, 0, 0]
    assert np.linalg.norm(undamped) > 2.0 * u / (2 * cfg.damping_max)
    assert np.linalg.norm(qdd[1]) > 1.0  # it still moves where it can
    run(clik, refs, 200)
    assert np.all(np.isfinite(clik.qd_r.numpy())) and np.abs(clik.qd_r.numpy()).max() < 50.0


def test_joint_limits_respected(device):
    """Check q_r stays inside the stops minus the margin and the velocity into the stop is zeroed."""
    cfg = ClikCfg(arm_limit_margin=0.05)
    clik = Clik(cfg, 2, device=device)
    q_arm = np.array([[2.5, 0.3, 0.2, 1.0, 0.1, 0.3, 0.2], [0.2, 0.3, 0.2, 1.0, 0.1, 0.3, -2.9]])
    q_inner = np.array([[0.05, 1, 1], [2.40, 1, 1]])
    clik.reset(q_arm, _hand(q_inner))
    qd = np.zeros((2, 10))
    qd[0, 0] = 3.0
    qd[1, 6] = -3.0
    qd[0, 7] = -5.0
    qd[1, 7] = 5.0
    clik.qd_r.assign(qd.astype(np.float32))
    refs = hold_pose_refs(q_arm, q_inner, device)
    lo, hi = clik.q_lower.numpy(), clik.q_upper.numpy()
    hit = np.zeros((2, 10), bool)
    for _ in range(100):
        clik.step(**refs.kwargs())
        q = clik.q_r.numpy()
        assert np.all(q >= lo - 1e-7) and np.all(q <= hi + 1e-7)
        hit |= (q <= lo + 1e-7) | (q >= hi - 1e-7)
    assert hit[0, 0] and hit[1, 6] and hit[0, 7] and hit[1, 7]
    assert not hit[:, 1:6].any()
    np.testing.assert_allclose(hi[0, 0], robot.WAM_JOINT_UPPER[0] - 0.05, rtol=1e-6)
    assert np.all(clik.hand_q_ref.numpy()[:, [1, 4, 6]] >= robot.INNER_RANGE[0])


def test_reference_quaternion_sign_is_irrelevant(device):
    """Check that Q_r and -Q_r (same orientation) give the same step: the error takes the short branch."""
    rng = np.random.default_rng(25)
    q_arm = well_conditioned_arm(rng, 2)
    q_arm[1] = q_arm[0]
    q_inner = np.ones((2, 3))
    clik = Clik(ClikCfg(), 2, device=device)
    clik.reset(q_arm, _hand(q_inner))
    refs = hold_pose_refs(q_arm, q_inner, device)
    r = quat_xyzw_matrix(refs.pose[0, 3:])
    qw = quat_from_rot(exp_so3(np.array([0.05, -0.02, 0.03])) @ r)
    refs.pose[0, 3:] = [*qw[1:], qw[0]]
    refs.pose[1, 3:] = -refs.pose[0, 3:]
    clik.step(**refs.kwargs())
    err = clik.task_error.numpy()
    np.testing.assert_allclose(err[1], err[0], atol=1e-7)
    assert np.abs(err[0, 3:6]).max() > 0.01
    np.testing.assert_allclose(clik.arm_qdd_ref.numpy()[1], clik.arm_qdd_ref.numpy()[0], rtol=1e-5)


def test_world_independence(device):
    """Perturb world k's reference: only world k's references change."""
    rng = np.random.default_rng(24)
    q_arm = well_conditioned_arm(rng, 5)
    q_inner = np.ones((5, 3))
    outs = []
    for bump in (0.0, 0.01):
        clik = Clik(ClikCfg(), 5, device=device)
        clik.reset(q_arm, _hand(q_inner))
        refs = hold_pose_refs(q_arm, q_inner, device)
        refs.pose[3, 1] += bump
        refs.s[3, 2] += bump
        run(clik, refs, 3)
        outs.append(np.concatenate([clik.arm_q_ref.numpy(), clik.hand_q_ref.numpy()], axis=1))
    diff = np.abs(outs[0] - outs[1]).max(axis=1)
    assert diff[3] > 1e-6 and np.all(np.delete(diff, 3) == 0.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kv": (1.0,) * 8}, r"kv: expected length 9, got length 8"),
        ({"ke": (1.0,) * 8 + (0.0,)}, r"ke\[8\]: expected a finite number > 0 and <= 1e\+07 1/s\^2, got 0.0"),
        ({"kv": (-1.0,) * 9}, r"kv\[0\]: expected a finite number > 0 and <= 100000 1/s, got -1.0"),
        ({"ks": 0.0}, r"ks: expected a finite number > 0 and <= 10000 1/s, got 0.0"),
        ({"ks": -2.0}, r"ks: expected a finite number > 0 and <= 10000 1/s, got -2.0"),
        ({"damping_max": -0.1}, r"damping_max: expected a finite number >= 0 and <= 10, got -0.1"),
        ({"manipulability_threshold": 0.0}, r"manipulability_threshold: expected a finite number > 0 and <= 10, got 0.0"),
        ({"dt": 0.0}, r"dt: expected a finite number > 0 and <= 0.1 s, got 0.0"),
        ({"arm_limit_margin": 2.0}, r"arm_limit_margin: expected 0 <= margin <"),
        ({"spread": 4.0}, r"spread: expected a finite number >= 0 and <= 3.14159 rad, got 4.0"),
    ],
)
def test_config_validation(kwargs, match):
    """Reject bad gains and settings with a ValueError naming the field and what is allowed."""
    with pytest.raises(ValueError, match=match):
        ClikCfg(**kwargs)


def test_runtime_validation(device):
    """Reject bad per-world gains and wrong-shaped inputs with a ValueError naming them."""
    clik = Clik(ClikCfg(), 2, device=device)
    with pytest.raises(ValueError, match=r"kv: expected shape \(9,\) or \(2, 9\), got \(8,\)"):
        clik.set_gains(kv=np.ones(8))
    with pytest.raises(ValueError, match=r"ks: expected finite values > 0"):
        clik.set_gains(ks=np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match=r"arm_q: expected shape \(2, 7\), got \(2, 6\)"):
        clik.reset(np.zeros((2, 6)))
    refs = Refs(2, device).kwargs()
    refs["finger_pos_ref"] = wp.zeros((2, 2), dtype=wp.float32, device=device)
    with pytest.raises(ValueError, match=r"finger_pos_ref: expected shape \(2, 3\), got \(2, 2\)"):
        clik.step(**refs)
