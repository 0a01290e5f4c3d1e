"""Wrist impedance filter (23)-(24): reference, step responses, selection, exact tracking, validation."""

import math

import numpy as np
import pytest
import warp as wp

from wamhand_warp.control.impedance import CASE_STUDY_SELECTION, WristImpedance, WristImpedanceCfg

WORLDS = 64


# ------------------------------------------------------------------------------------------------
# NumPy reference, quaternions as (w, x, y, z) with the product as a 4x4 matrix and R by Rodrigues
# ------------------------------------------------------------------------------------------------


def _qmat(q):
    """Left-multiplication matrix: q * p = _qmat(q) @ p for (w, x, y, z) quaternions."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _rot(q):
    """Rotation matrix of a unit (w, x, y, z) quaternion by Rodrigues' formula."""
    v = np.asarray(q[1:])
    s = np.linalg.norm(v)
    if s < 1e-15:
        return np.eye(3)
    ang = 2.0 * math.atan2(s, q[0])
    k = v / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(ang) * kx + (1 - math.cos(ang)) * kx @ kx


def _xyzw_to_wxyz(q):
    return np.array([q[3], q[0], q[1], q[2]])


def _wxyz_to_xyzw(q):
    return np.array([q[1], q[2], q[3], q[0]])


def _ref_step(st, inp, prm, dt):
    """Plain-loop float64 reference of one filter step: returns new state and the reference outputs."""
    n = len(st["dp"])
    out = {k: np.zeros_like(v) for k, v in st.items()}
    ref = {"p_r": np.zeros((n, 3)), "q_r": np.zeros((n, 4)), "v_r": np.zeros((n, 6)), "a_r": np.zeros((n, 6))}
    for w in range(n):
        dq = _xyzw_to_wxyz(st["dq"][w])
        eta, eps = dq[0], dq[1:]
        dv = st["dv"][w]
        kd_dv = np.array([sum(prm["damping"][w][i][j] * dv[j] for j in range(6)) for i in range(6)])
        ko_eps = prm["stiffness_o"][w] @ eps
        moment = 2.0 * (eta * ko_eps + np.cross(eps, ko_eps))  # 2 (eta I + S(eps)) K_o eps
        elastic = np.concatenate([prm["stiffness_p"][w] @ st["dp"][w], moment])
        acc = np.zeros(6)
        for i in range(6):
            h = prm["selection"][w][i] * (inp["h_h"][w][i] - inp["h_comp"][w][i])
            acc[i] = (h - kd_dv[i] - elastic[i]) / prm["mass"][w][i]
        dv_new = dv + dt * acc
        dp_new = st["dp"][w] + dt * dv_new[:3]
        th = dv_new[3:] * dt
        ang = np.linalg.norm(th)
        dexp = np.concatenate([[math.cos(ang / 2)], (math.sin(ang / 2) / ang) * th]) if ang > 0 else np.array([1.0, 0, 0, 0])
        dq_new = _qmat(dexp) @ dq
        dq_new /= np.linalg.norm(dq_new)
        out["dp"][w], out["dq"][w], out["dv"][w] = dp_new, _wxyz_to_xyzw(dq_new), dv_new
        rot = _rot(dq_new)
        om_d = rot @ inp["v_d"][w][3:]
        ref["p_r"][w] = inp["p_d"][w] + dp_new
        ref["q_r"][w] = _wxyz_to_xyzw(_qmat(dq_new) @ _xyzw_to_wxyz(inp["q_d"][w]))
        ref["v_r"][w] = np.concatenate([inp["v_d"][w][:3] + dv_new[:3], dv_new[3:] + om_d])
        ref["a_r"][w] = np.concatenate([
            inp["a_d"][w][:3] + acc[:3],
            acc[3:] + rot @ inp["a_d"][w][3:] + np.cross(dv_new[3:], om_d),
        ])  # fmt: skip
    return out, ref


def _unit_quats(rng, n, scale=1.0):
    q = rng.normal(size=(n, 4)) * np.array([scale, scale, scale, 1.0])
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _spd(rng, n, lo, hi):
    a = rng.normal(size=(n, n)) * 0.2 * lo
    return a @ a.T / n + np.diag(rng.uniform(lo, hi, n))


def _f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _random_case(rng, w=WORLDS):
    prm = {
        "mass": rng.uniform(1.0, 5.0, (w, 6)) * np.array([1, 1, 1, 0.05, 0.05, 0.05]),
        "damping": np.stack([_spd(rng, 6, 5.0, 50.0) for _ in range(w)]),
        "stiffness_p": np.stack([_spd(rng, 3, 100.0, 1000.0) for _ in range(w)]),
        "stiffness_o": np.stack([_spd(rng, 3, 5.0, 50.0) for _ in range(w)]),
        "selection": (rng.random((w, 6)) < 0.7).astype(np.float64),
    }
    st = {"dp": rng.normal(0, 0.01, (w, 3)), "dq": _unit_quats(rng, w, 0.1), "dv": rng.normal(0, 0.1, (w, 6))}
    inp = {
        "p_d": rng.normal(0, 0.5, (w, 3)),
        "q_d": _unit_quats(rng, w),
        "v_d": rng.normal(0, 0.3, (w, 6)),
        "a_d": rng.normal(0, 1.0, (w, 6)),
        "h_h": rng.normal(0, 5.0, (w, 6)),
        "h_comp": rng.normal(0, 2.0, (w, 6)),
    }
    return ({k: _f32(v) for k, v in prm.items()}, {k: _f32(v) for k, v in st.items()}, {k: _f32(v) for k, v in inp.items()})


_DTYPES = {"p_d": wp.vec3, "q_d": wp.quat, "v_d": wp.float32, "a_d": wp.float32, "h_h": wp.float32, "h_comp": wp.float32}


def _arrays(inp, device):
    return {k: wp.array(v.astype(np.float32), dtype=_DTYPES[k], device=device) for k, v in inp.items()}


def _load(imp, prm, st):
    for k, v in {**prm, **st}.items():
        getattr(imp, k).assign(v.astype(np.float32))


def test_kernel_matches_numpy_reference(device):
    """Compare one filter step with the plain-loop reference on 64 random worlds (full SPD gains)."""
    rng = np.random.default_rng(0)
    prm, st, inp = _random_case(rng)
    dt = 0.002
    imp = WristImpedance(WristImpedanceCfg(), WORLDS, device=device)
    _load(imp, prm, st)
    imp.step(**_arrays(inp, device), dt=dt)
    st_ref, out_ref = _ref_step(st, inp, prm, dt)
    for k in ("dp", "dq", "dv"):
        got = getattr(imp, k).numpy().astype(np.float64)
        np.testing.assert_allclose(got, st_ref[k], rtol=1e-5, atol=1e-5 * np.abs(st_ref[k]).max(), err_msg=k)
    for k in ("p_r", "q_r", "v_r", "a_r"):
        got = getattr(imp, k).numpy().astype(np.float64)
        np.testing.assert_allclose(got, out_ref[k], rtol=1e-5, atol=1e-5 * np.abs(out_ref[k]).max(), err_msg=k)


def _step_response(imp, device, wrench, steps, dt):
    """Apply a constant ``h_h`` from rest about a fixed desired pose; return dp, rotation vector, dv."""
    w = imp.world_count
    zeros6 = wp.zeros((w, 6), dtype=wp.float32, device=device)
    p_d = wp.zeros(w, dtype=wp.vec3, device=device)
    q_d = wp.zeros(w, dtype=wp.quat, device=device)
    q_d.fill_(wp.quat_identity())
    h = wp.array(np.broadcast_to(wrench, (w, 6)).astype(np.float32), dtype=wp.float32, device=device)
    dps, rots = [], []
    for _ in range(steps):
        imp.step(p_d, q_d, zeros6, zeros6, h, zeros6, dt=dt)
        dps.append(imp.dp.numpy().copy())
        q = imp.dq.numpy().astype(np.float64)
        s = np.linalg.norm(q[:, :3], axis=1, keepdims=True)
        ang = 2.0 * np.arctan2(s, q[:, 3:4])
        rots.append(np.where(s > 0, q[:, :3] / np.maximum(s, 1e-30) * ang, 0.0))
    return np.array(dps), np.array(rots)


def _analytic_metrics(zeta, wn):
    """Overshoot ``exp(-pi zeta/sqrt(1-zeta^2))`` and the exact 2 % settling time of a 2nd-order step."""
    wd = wn * math.sqrt(1 - zeta**2)
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    t = np.arange(0.0, 20.0 / (zeta * wn), 1e-5)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    outside = np.flatnonzero(np.abs(y - 1) > 0.02)
    return overshoot, t[outside[-1] + 1]


def _sim_metrics(x, x_ss, dt):
    y = x / x_ss
    outside = np.flatnonzero(np.abs(y - 1) > 0.02)
    return y.max() - 1, (outside[-1] + 1) * dt + dt  # sample k holds the state at t = (k + 1) dt


def test_translational_step_response(device):
    """Match K_p^-1 h at steady state and the overshoot/2 % settling time from zeta, omega_n (x axis).

    Along x: ``m x'' + d x' + k x = h`` with m=4, d=24, k=400: ``omega_n = sqrt(k/m) = 10 rad/s``,
    ``zeta = d/(2 sqrt(m k)) = 0.3``, overshoot ``exp(-pi zeta/sqrt(1-zeta^2)) = 37.2 %``.
    """
    m, d, k, hx, dt = 4.0, 24.0, 400.0, 8.0, 0.002
    cfg = WristImpedanceCfg(mass=(m, m, m, 0.2, 0.2, 0.2), damping=(d, d, d, 1.2, 1.2, 1.2),
                            stiffness_p=(k, k, k), stiffness_o=(20.0, 20.0, 20.0))  # fmt: skip
    imp = WristImpedance(cfg, 1, device=device)
    dps, rots = _step_response(imp, device, [hx, 0, 0, 0, 0, 0], 3000, dt)
    x = dps[:, 0, 0]
    np.testing.assert_allclose(x[-1], hx / k, rtol=1e-4)  # K_p^-1 h, in the direction of h
    zeta, wn = d / (2 * math.sqrt(m * k)), math.sqrt(k / m)
    os_an, ts_an = _analytic_metrics(zeta, wn)
    os_sim, ts_sim = _sim_metrics(x, hx / k, dt)
    assert abs(os_sim - os_an) < 0.03 * os_an, (os_sim, os_an)
    assert abs(ts_sim - ts_an) < 0.03 * ts_an, (ts_sim, ts_an)
    # nothing else moves
    assert np.abs(dps[:, 0, 1:]).max() == 0.0 and np.abs(rots).max() == 0.0


def test_full_stiffness_steady_state(device):
    """Settle at dp = K_p^-1 h for a full SPD K_p with all axes selected."""
    kp = np.array([[500.0, 100.0, -50.0], [100.0, 400.0, 30.0], [-50.0, 30.0, 300.0]])
    cfg = WristImpedanceCfg(stiffness_p=tuple(map(tuple, kp)), selection=(1.0,) * 6)
    imp = WristImpedance(cfg, 1, device=device)
    h = np.array([3.0, -2.0, 5.0])
    dps, _ = _step_response(imp, device, [*h, 0, 0, 0], 2500, 0.002)
    np.testing.assert_allclose(dps[-1, 0], np.linalg.solve(kp, h), rtol=1e-4, atol=1e-8)


def test_rotational_step_response(device):
    """Match theta = asin(mu/k) (~ K_o^-1 mu) and the small-angle overshoot/settling about base z.

    About z: ``m theta'' + d theta' + k sin(theta) = mu`` (the moment ``2 E^T K_o eps`` of a rotation
    ``theta`` about one axis is ``k sin(theta)``); for small ``theta`` it is the 2nd-order system with
    m=0.2, d=1.2, k=20: ``omega_n = 10``, ``zeta = 0.3``.
    """
    m, d, k, mu, dt = 0.2, 1.2, 20.0, 0.2, 0.002
    cfg = WristImpedanceCfg(mass=(4.0, 4.0, 4.0, m, m, m), damping=(24.0, 24.0, 24.0, d, d, d),
                            stiffness_o=(k, k, k))  # fmt: skip
    imp = WristImpedance(cfg, 1, device=device)
    dps, rots = _step_response(imp, device, [0, 0, 0, 0, 0, mu], 3000, dt)
    th = rots[:, 0, 2]
    np.testing.assert_allclose(th[-1], math.asin(mu / k), rtol=1e-4)
    os_an, ts_an = _analytic_metrics(d / (2 * math.sqrt(m * k)), math.sqrt(k / m))
    os_sim, ts_sim = _sim_metrics(th, math.asin(mu / k), dt)
    assert abs(os_sim - os_an) < 0.03 * os_an, (os_sim, os_an)
    assert abs(ts_sim - ts_an) < 0.03 * ts_an, (ts_sim, ts_an)
    assert np.abs(rots[:, 0, :2]).max() == 0.0 and np.abs(dps).max() == 0.0


def test_large_moment_uses_energy_consistent_stiffness(device):
    """Settle at sin(theta) = mu/k = 1/2, theta = pi/6 (K_o eps alone would give pi/3)."""
    cfg = WristImpedanceCfg(stiffness_o=(20.0, 20.0, 20.0), damping=(72.0,) * 3 + (3.6,) * 3)
    imp = WristImpedance(cfg, 1, device=device)
    _, rots = _step_response(imp, device, [0, 0, 0, 10.0, 0, 0], 3000, 0.002)
    np.testing.assert_allclose(rots[-1, 0], [math.pi / 6, 0.0, 0.0], atol=1e-4)
    q = imp.dq.numpy()[0].astype(np.float64)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-6


def test_non_compliant_axes_ignore_the_wrench(device):
    """Move nothing for a force along and a moment about base y with the case-study selection."""
    imp = WristImpedance(WristImpedanceCfg(selection=CASE_STUDY_SELECTION), 2, device=device)
    dps, rots = _step_response(imp, device, [0, 25.0, 0, 0, 3.0, 0], 500, 0.002)
    assert np.abs(dps).max() == 0.0 and np.abs(rots).max() == 0.0
    assert np.abs(imp.dv.numpy()).max() == 0.0


def _quintic(t, T):
    s = np.clip(t / T, 0, 1)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / T, (60 * s - 180 * s**2 + 120 * s**3) / T**2


def test_zero_wrench_tracks_desired_exactly(device):
    """Reproduce the desired pose, twist and acceleration bit for bit while no wrench acts."""
    w, dt, T = 3, 0.002, 1.0
    imp = WristImpedance(WristImpedanceCfg(), w, device=device)
    zeros6 = wp.zeros((w, 6), dtype=wp.float32, device=device)
    dp_goal = np.array([0.3, 0.0, -0.5])
    axis = np.array([0.0, 0.6, 0.8])
    p_d = wp.zeros(w, dtype=wp.vec3, device=device)
    q_d = wp.zeros(w, dtype=wp.quat, device=device)
    v_d = wp.zeros((w, 6), dtype=wp.float32, device=device)
    a_d = wp.zeros((w, 6), dtype=wp.float32, device=device)
    for i in range(600):
        t = (i + 1) * dt
        s, sd, sdd = _quintic(t, T)
        ang = 1.2 * s
        p = np.tile(np.array([0.5, 0.1, 0.9]) + s * dp_goal, (w, 1))
        q = np.tile(np.concatenate([math.sin(ang / 2) * axis, [math.cos(ang / 2)]]), (w, 1))
        v = np.tile(np.concatenate([sd * dp_goal, 1.2 * sd * axis]), (w, 1))
        a = np.tile(np.concatenate([sdd * dp_goal, 1.2 * sdd * axis]), (w, 1))
        for arr, val in ((p_d, p), (q_d, q), (v_d, v), (a_d, a)):
            arr.assign(val.astype(np.float32))
        imp.step(p_d, q_d, v_d, a_d, zeros6, zeros6)
        np.testing.assert_array_equal(imp.p_r.numpy(), p_d.numpy())
        np.testing.assert_array_equal(imp.q_r.numpy(), q_d.numpy())
        np.testing.assert_array_equal(imp.v_r.numpy(), v_d.numpy())
        np.testing.assert_array_equal(imp.a_r.numpy(), a_d.numpy())


def test_quaternion_stays_unit_under_fast_rotation(device):
    """Keep |Q_rd| = 1 to float32 precision over 5000 steps of a large oscillating moment."""
    cfg = WristImpedanceCfg(selection=(1.0,) * 6, damping=(72.0,) * 3 + (0.3,) * 3)
    imp = WristImpedance(cfg, 4, device=device)
    _step_response(imp, device, [0, 0, 0, 15.0, -12.0, 9.0], 5000, 0.002)
    n = np.linalg.norm(imp.dq.numpy().astype(np.float64), axis=1)
    assert np.abs(n - 1).max() < 1e-6
    assert np.abs(np.linalg.norm(imp.q_r.numpy().astype(np.float64), axis=1) - 1).max() < 1e-6


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(stiffness_p=((100.0, 0, 0), (0, -1.0, 0), (0, 0, 100.0))), r"stiffness_p: expected a symmetric positive definite"),
        (dict(stiffness_p=((100.0, 5.0, 0), (0, 100.0, 0), (0, 0, 100.0))), r"stiffness_p: .* non-symmetric"),
        (dict(stiffness_o=(10.0, 0.0, 10.0)), r"stiffness_o: expected a symmetric positive definite"),
        (dict(stiffness_o=(10.0, 10.0)), r"stiffness_o: expected 3 diagonal entries or an 3x3 matrix"),
        (dict(damping=(1.0,) * 5 + (0.0,)), r"damping: expected a symmetric positive definite"),
        (dict(mass=(1.0,) * 5), r"mass: expected 6 diagonal entries"),
        (dict(mass=(1.0,) * 5 + (-1.0,)), r"mass\[5\]: expected a finite number > 0 and <= 10000, got -1.0"),
        (dict(selection=(1, 0, 1, 1, 0)), r"selection: expected \(6,\) entries of 0 or 1"),
        (dict(selection=(1, 0, 1, 1, 0.5, 1)), r"selection: expected only 0 \(ignore the wrench\) or 1"),
        (dict(dt=-0.002), r"dt: expected a finite number > 0 and <= 0.1 s, got -0.002"),
    ],
)
def test_cfg_validation(kwargs, match):
    """Reject bad impedance parameters with a ValueError naming the field and what is allowed."""
    with pytest.raises(ValueError, match=match):
        WristImpedanceCfg(**kwargs)


def test_set_world_param_validation(device):
    """Reject per-world gains that are not SPD or selections not 0/1, naming the world; accept diagonals."""
    imp = WristImpedance(WristImpedanceCfg(), 3, device=device)
    kp = np.tile(np.eye(3) * 300.0, (3, 1, 1))
    kp[1, 2, 2] = -1.0
    with pytest.raises(ValueError, match=r"stiffness_p\[1\]: expected a symmetric positive definite"):
        imp.set_world_param("stiffness_p", kp)
    with pytest.raises(ValueError, match=r"selection: expected \(3, 6\) entries"):
        imp.set_world_param("selection", np.ones((3, 5)))
    with pytest.raises(ValueError, match=r"selection: expected only 0"):
        imp.set_world_param("selection", np.full((3, 6), 2.0))
    with pytest.raises(ValueError, match=r"mass: expected entries > 0"):
        imp.set_world_param("mass", np.zeros((3, 6)))
    with pytest.raises(ValueError, match=r"name: expected one of"):
        imp.set_world_param("Kp", kp)
    imp.set_world_param("stiffness_o", [[1.0, 2.0, 3.0]] * 3)
    np.testing.assert_allclose(imp.stiffness_o.numpy()[2], np.diag([1.0, 2.0, 3.0]))


def test_step_rejects_bad_inputs(device):
    """Reject inputs of the wrong shape or dtype before the launch."""
    imp = WristImpedance(WristImpedanceCfg(), 2, device=device)
    args = _arrays({k: np.zeros((2, 6)) if k not in ("p_d", "q_d") else np.zeros((2, 3 if k == "p_d" else 4)) for k in _DTYPES}, device)
    args["h_h"] = wp.zeros((2, 3), dtype=wp.float32, device=device)
    with pytest.raises(ValueError, match=r"h_h: expected shape \(2, 6\), got \(2, 3\)"):
        imp.step(**args)
    args["h_h"] = wp.zeros((2, 6), dtype=wp.float32, device=device)
    args["q_d"] = wp.zeros(2, dtype=wp.vec4, device=device)
    with pytest.raises(TypeError, match=r"q_d: expected dtype quat"):
        imp.step(**args)


def test_world_independence(device):
    """Perturb world k's inputs and check that only world k's outputs change."""
    rng = np.random.default_rng(4)
    prm, st, inp = _random_case(rng, 8)
    prm["selection"][:] = 1.0
    outs = []
    for perturb in (False, True):
        imp = WristImpedance(WristImpedanceCfg(), 8, device=device)
        _load(imp, prm, st)
        data = {k: v.copy() for k, v in inp.items()}
        if perturb:
            data["h_h"][6] += 1.0
            data["p_d"][6] += 0.01
        imp.step(**_arrays(data, device))
        outs.append(np.concatenate([imp.p_r.numpy(), imp.q_r.numpy(), imp.v_r.numpy(), imp.a_r.numpy()], axis=1))
    others = np.arange(8) != 6
    np.testing.assert_array_equal(outs[0][others], outs[1][others])
    assert np.abs(outs[0][6] - outs[1][6]).max() > 1e-4
