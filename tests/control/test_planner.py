"""Finger dynamic planner (22), projected on the contact normal: reference, closed loop, anti-windup."""

import numpy as np
import pytest
import warp as wp

from wamhand_warp.control.planner import FingerPlanner, FingerPlannerCfg

WORLDS = 64
PARAMS = FingerPlanner.PARAMS


def _ref_step(state, inp, prm, dt):
    """Plain-loop float64 reference of one planner step; returns the new state and outputs."""
    x_d, nu, z_int, tc_all = (state[k].copy() for k in ("x_d", "nu", "integral", "contact_time"))
    was_lost = state["contact_lost"]
    nu_dot = np.zeros_like(x_d)
    lost_out = np.zeros(x_d.shape, dtype=np.int32)
    for w in range(x_d.shape[0]):
        for j in range(3):
            p = {k: prm[k][w, j] for k in PARAMS}
            x, v, z, tc = x_d[w, j], nu[w, j], z_int[w, j], tc_all[w, j]
            e = inp["f_desired"][w, j] - inp["f_internal"][w, j]
            if inp["f_measured"][w, j] >= p["contact_threshold"]:
                tc = max(tc, inp["sample_time"][w])
            lost = inp["time"][w] - tc > p["contact_timeout"]
            zn = z
            if lost:
                a = min(1.0, dt * p["damping"] / p["mass"]) * (p["approach_speed"] - v) / dt
            else:
                if was_lost[w, j]:  # bumpless transfer: x_f = x_d (no integral with C_I = 0)
                    z = 0.0 if p["integral_gain"] == 0 else min(max((x - p["force_gain"] * e) / p["integral_gain"],
                                                                     -p["integral_limit"]), p["integral_limit"])  # fmt: skip
                xf = p["force_gain"] * e + p["integral_gain"] * z
                a = (p["stiffness"] * (xf - x) - p["damping"] * v) / p["mass"]
                zn = min(max(z + dt * e, -p["integral_limit"]), p["integral_limit"])
            vn = v + dt * a
            xn = x + dt * vn
            if xn >= p["reference_max"]:
                xn, vn = p["reference_max"], min(vn, 0.0)
                zn = z if e > 0 else zn
            elif xn <= p["reference_min"]:
                xn, vn = p["reference_min"], max(vn, 0.0)
                zn = z if e < 0 else zn
            x_d[w, j], nu[w, j], z_int[w, j], tc_all[w, j] = xn, vn, zn, tc
            nu_dot[w, j] = (vn - v) / dt
            lost_out[w, j] = int(lost)
    return dict(x_d=x_d, nu=nu, integral=z_int, contact_time=tc_all, nu_dot=nu_dot, contact_lost=lost_out)


def _f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _random_case(rng, w=WORLDS):
    prm = {
        "mass": rng.uniform(0.5, 2.0, (w, 3)),
        "damping": rng.uniform(10.0, 40.0, (w, 3)),
        "stiffness": rng.uniform(50.0, 300.0, (w, 3)),
        "force_gain": rng.uniform(1e-4, 5e-4, (w, 3)),
        "integral_gain": rng.uniform(1e-4, 2e-3, (w, 3)),
        "integral_limit": rng.uniform(5.0, 20.0, (w, 3)),
        "reference_min": rng.uniform(-0.03, -0.01, (w, 3)),
        "reference_max": rng.uniform(0.02, 0.05, (w, 3)),
        "contact_threshold": rng.uniform(0.1, 0.5, (w, 3)),
        "contact_timeout": rng.uniform(0.1, 0.3, (w, 3)),
        "approach_speed": rng.uniform(0.005, 0.02, (w, 3)),
    }
    time = rng.uniform(1.0, 2.0, w)
    inp = {
        "f_desired": rng.uniform(2.0, 10.0, (w, 3)),
        "f_internal": rng.uniform(0.0, 12.0, (w, 3)),
        # a third of the fingers read below threshold (some of those are past the timeout)
        "f_measured": np.where(rng.random((w, 3)) < 0.33, 0.0, rng.uniform(1.0, 12.0, (w, 3))),
        "sample_time": time - rng.uniform(0.0, 0.02, w),
        "time": time,
    }
    state = {
        "x_d": rng.uniform(-0.005, 0.015, (w, 3)),
        "nu": rng.uniform(-0.05, 0.05, (w, 3)),
        "integral": rng.uniform(-4.0, 4.0, (w, 3)),
        "contact_time": time[:, None] - rng.uniform(0.0, 0.6, (w, 3)),
        "contact_lost": (rng.random((w, 3)) < 0.3).astype(np.float64),
    }
    # a few fingers about to saturate at either bound, and integrals at their clamp
    state["x_d"][::7, 0] = prm["reference_max"][::7, 0] - 1e-4
    state["nu"][::7, 0] = 0.05
    state["x_d"][3::7, 1] = prm["reference_min"][3::7, 1] + 1e-4
    state["nu"][3::7, 1] = -0.05
    state["integral"][5::9, 2] = prm["integral_limit"][5::9, 2] - 1e-3
    return ({k: _f32(v) for k, v in prm.items()}, {k: _f32(v) for k, v in inp.items()}, {k: _f32(v) for k, v in state.items()})


def _load(planner, prm, state, device):
    for k, v in prm.items():
        getattr(planner, k).assign(v.astype(np.float32))
    for k, v in state.items():
        getattr(planner, k).assign(v.astype(np.int32 if k == "contact_lost" else np.float32))


def _arrays(inp, device):
    return [wp.array(inp[k].astype(np.float32), dtype=wp.float32, device=device)
            for k in ("f_desired", "f_internal", "f_measured", "sample_time", "time")]  # fmt: skip


def test_kernel_matches_numpy_reference(device):
    """Compare one planner step with the plain-loop reference on 64 random worlds, all branches hit."""
    rng = np.random.default_rng(0)
    prm, inp, state = _random_case(rng)
    prm["integral_gain"][::5, 1] = 0.0  # a term switched off in some worlds (the bumpless branch too)
    prm["force_gain"][2::5, 2] = 0.0
    dt = 0.01
    planner = FingerPlanner(FingerPlannerCfg(), WORLDS, device=device)
    _load(planner, prm, state, device)
    planner.step(*_arrays(inp, device), dt=dt)
    ref = _ref_step(state, inp, prm, dt)
    assert 0 < ref["contact_lost"].sum() < ref["contact_lost"].size  # both modes present
    np.testing.assert_array_equal(planner.contact_lost.numpy(), ref["contact_lost"])
    for k, atol in (("x_d", 1e-9), ("nu", 1e-8), ("integral", 1e-6), ("contact_time", 1e-7), ("nu_dot", 1e-5)):
        np.testing.assert_allclose(planner.__dict__[k].numpy(), ref[k], rtol=1e-5, atol=atol, err_msg=k)
    # saturation and clamp branches were exercised
    assert np.any(np.isclose(ref["x_d"], prm["reference_max"])) and np.any(np.isclose(ref["x_d"], prm["reference_min"]))


def _spring_loop(planner, device, f_d, k_env, x_contact, steps, dt, tactile_period=None, t0=0.0):
    """Simulate fingers pressing springs ``f = k_env max(0, x_d - x_contact)`` at the planner rate.

    ``x_contact`` may be a callable of time. With ``tactile_period`` the force is sampled and held
    like the 40 Hz tactile pads. Returns times and the (held) forces, shape (steps, W, 3).
    """
    w = planner.world_count
    f_des = wp.array(np.broadcast_to(f_d, (w, 3)).astype(np.float32), dtype=wp.float32, device=device)
    f_held = np.zeros((w, 3), dtype=np.float32)
    t_sample = np.full(w, t0, dtype=np.float32)
    f_in = wp.zeros((w, 3), dtype=wp.float32, device=device)
    ts_arr = wp.zeros(w, dtype=wp.float32, device=device)
    time_arr = wp.zeros(w, dtype=wp.float32, device=device)
    ts, fs, xs, zs, nus, lost = [], [], [], [], [], []
    next_sample = t0
    for k in range(steps):
        t = t0 + k * dt
        xc = x_contact(t) if callable(x_contact) else x_contact
        f_now = k_env * np.maximum(0.0, planner.x_d.numpy() - xc)
        if tactile_period is None or t >= next_sample - 1e-9:
            f_held = f_now.astype(np.float32)
            t_sample[:] = t
            next_sample += tactile_period or 0.0
        f_in.assign(f_held)
        ts_arr.assign(t_sample)
        time_arr.fill_(t)
        planner.step(f_des, f_in, f_in, ts_arr, time_arr, dt=dt)
        ts.append(t + dt)
        fs.append(k_env * np.maximum(0.0, planner.x_d.numpy() - xc))
        xs.append(planner.x_d.numpy().copy())
        zs.append(planner.integral.numpy().copy())
        nus.append(planner.nu.numpy().copy())
        lost.append(planner.contact_lost.numpy().copy())
    return np.array(ts), np.array(fs), np.array(xs), np.array(zs), np.array(nus), np.array(lost)


def _rise_time(t, f, target):
    def cross(level):
        i = int(np.argmax(f >= level * target))
        return t[i - 1] + (level * target - f[i - 1]) / (f[i] - f[i - 1]) * (t[i] - t[i - 1])

    return cross(0.9) - cross(0.1)


def test_spring_contact_converges_with_rise_time_of_the_gains(device):
    """Regulate the force on a spring contact to f_Id with zero steady-state error and the analytic rise time.

    With ``x_d`` tracked exactly and ``f = k_e x_d`` (contact at ``x = 0``), (22) projected reads
    ``M x'' + K_d x' + K_p x = K_p (C_f (f_d - k_e x) + C_I z)``, ``z' = f_d - k_e x``. Differentiating,
    ``M x''' + K_d x'' + K_p (1 + C_f k_e) x' + K_p C_I k_e x = K_p C_I f_d``: the closed-loop
    characteristic polynomial is ``M s^3 + K_d s^2 + K_p (1 + C_f k_e) s + K_p C_I k_e`` and
    ``F/F_d = k_e K_p (C_f s + C_I) / (that polynomial)``, DC gain 1 (zero steady-state error). With
    M=1, K_d=20, K_p=100, C_f=2e-4, C_I=2e-3, k_e=1000 it is ``s^3 + 20 s^2 + 120 s + 200 =
    (s + 10)(s^2 + 10 s + 20)``, poles -10, -5 -+ sqrt(5): no overshoot, 10-90 % rise time 0.884 s
    (from the residues below). A second world doubles C_I (poles of ``s^3+20s^2+120s+400``).
    """
    m, kd, kp, cf, ke, fd, dt = 1.0, 20.0, 100.0, 2e-4, 1000.0, 5.0, 0.01
    ci = np.array([2e-3, 4e-3])
    cfg = FingerPlannerCfg(mass=(m,) * 3, damping=(kd,) * 3, stiffness=(kp,) * 3, force_gain=(cf,) * 3,
                           integral_gain=(2e-3,) * 3)  # fmt: skip
    planner = FingerPlanner(cfg, 2, device=device)
    planner.set_world_param("integral_gain", ci)
    t, f, *_ = _spring_loop(planner, device, fd, ke, 0.0, 1000, dt)

    tt = np.arange(0.0, 10.0, 1e-4)
    for w in range(2):
        den = np.array([m, kd, kp * (1 + cf * ke), kp * ci[w] * ke])
        num = np.array([ke * kp * cf, ke * kp * ci[w]])
        poles = np.roots(den)
        if w == 0:
            np.testing.assert_allclose(np.sort(poles.real), [-10.0, -5 - np.sqrt(5), -5 + np.sqrt(5)], atol=1e-9)
        f_an = fd * (1 + sum(np.polyval(num, p) / (p * np.polyval(np.polyder(den), p)) * np.exp(p * tt) for p in poles)).real
        for j in range(3):
            fw = f[:, w, j]
            assert abs(fw[-1] - fd) < 1e-4  # zero steady-state error after 10 s
            rt_sim, rt_an = _rise_time(t, fw, fd), _rise_time(tt, f_an, fd)
            assert abs(rt_sim - rt_an) < 0.02 * rt_an, (w, rt_sim, rt_an)
            # the whole transient follows the continuous closed loop (100 Hz semi-implicit Euler)
            assert np.abs(fw - np.interp(t, tt, f_an)).max() < 0.02 * fd
            assert abs(fw.max() - f_an.max()) < 0.01 * fd


def test_held_40hz_tactile_samples_still_converge(device):
    """Converge to the set point with zero steady-state error on 40 Hz sample-and-hold force data."""
    planner = FingerPlanner(FingerPlannerCfg(), 1, device=device)
    t, f, *_ = _spring_loop(planner, device, np.array([5.0, 5.0, 10.0]), 2000.0, 0.0, 1500, 0.01, tactile_period=0.025)
    np.testing.assert_allclose(f[-1, 0], [5.0, 5.0, 10.0], atol=1e-3)
    assert np.abs(f[-100:, 0] - [5.0, 5.0, 10.0]).max() < 1e-2


def test_contact_lost_freezes_integral_and_reapproaches(device):
    """Freeze the integral after the timeout, approach at the bounded speed and regain the force."""
    cfg = FingerPlannerCfg(contact_timeout=(0.25,) * 3, approach_speed=(0.01,) * 3)
    planner = FingerPlanner(cfg, 1, device=device)
    dt, ke, fd = 0.01, 2000.0, 5.0
    t_lose = 10.0

    def x_contact(t):  # the object is pulled 2 cm away at t_lose (contact lost)
        return 0.0 if t < t_lose else 0.02

    t, f, x, z, nu, lost = _spring_loop(planner, device, fd, ke, x_contact, 2200, dt)
    f, x, z, nu, lost = f[:, 0, 0], x[:, 0, 0], z[:, 0, 0], nu[:, 0, 0], lost[:, 0, 0] == 1
    before = t <= t_lose
    assert abs(f[before][-1] - fd) < 2e-3 * fd
    lim = cfg.integral_limit[0]
    assert np.abs(z).max() <= lim + 1e-5
    # the re-approach mode starts one timeout after the last sample in contact, lasts until the
    # finger has closed the 2 cm gap at ~1 cm/s, and freezes the integral all along
    assert not lost[before].any()
    t_in = t[lost]
    assert t_lose + 0.25 - dt <= t_in[0] <= t_lose + 0.25 + 2 * dt
    assert lost.sum() > 100 and np.all(np.diff(np.flatnonzero(lost)) == 1)  # one episode, no chatter
    assert np.ptp(z[lost]) == 0.0
    # (f is read after each step: at most one approach step, k_e v_app dt = 0.2 N, above the threshold)
    assert f[lost].max() <= 0.2 + ke * 0.01 * dt + 1e-5
    # the finger approaches at a bounded velocity that settles at +approach_speed
    i0 = int(np.argmax(lost))
    assert np.abs(nu[lost]).max() <= max(abs(nu[i0 - 1]), 0.01) + 1e-7
    assert abs(nu[lost][-1] - 0.01) < 1e-6
    # and contact is re-established; the force is regulated again
    assert abs(f[-1] - fd) < 1e-2 * fd


def test_no_runaway_when_object_is_gone(device):
    """Keep the integral frozen and the reference at its bound when the contact never returns."""
    planner = FingerPlanner(FingerPlannerCfg(), 1, device=device)
    t, f, x, z, nu, _ = _spring_loop(planner, device, 5.0, 2000.0, lambda t: 0.0 if t < 5.0 else 1.0, 3000, 0.01)
    late = t > 10.0
    assert np.ptp(z[late]) == 0.0
    np.testing.assert_allclose(x[late], 0.05)  # reference_max
    assert np.all(nu[late] == 0.0)
    assert np.abs(z).max() <= 100.0


def test_reference_saturation_stops_integration(device):
    """Hold the integral while x_d sits at reference_max and the error pushes further; release at once."""
    cfg = FingerPlannerCfg(reference_max=(0.002,) * 3)  # the spring gives 4 N at the bound: 5 N unreachable
    planner = FingerPlanner(cfg, 1, device=device)
    t, f, x, z, nu, _ = _spring_loop(planner, device, 5.0, 2000.0, 0.0, 800, 0.01)
    sat = np.isclose(x[:, 0, 0], 0.002)
    assert sat[-300:].all()
    assert np.ptp(z[-300:, 0, 0]) == 0.0  # conditional integration: no windup while saturated
    assert abs(z[-1, 0, 0]) < 100.0
    # a reachable target pulls the reference off the bound within a few steps (no windup to unwind)
    t2, f2, x2, *_ = _spring_loop(planner, device, 2.0, 2000.0, 0.0, 100, 0.01, t0=8.0)
    assert x2[10, 0, 0] < 0.002


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(mass=(1.0, 0.0, 1.0)), r"mass\[1\]: expected a finite number > 0 and <= 10000 N s\^2/m, got 0.0"),
        (dict(damping=(-1.0, 1.0, 1.0)), r"damping\[0\]: expected a finite number > 0 and <= 1e\+06 N s/m, got -1.0"),
        (dict(stiffness=(1.0, 1.0)), r"stiffness: expected length 3, got 2"),
        (dict(force_gain=(-1e-4, 0.0, 0.0)), r"force_gain\[0\]: expected a finite number >= 0 and <= 1 m/N, got -0.0001"),
        (dict(integral_gain=(1e-3, 1e-3, -1e-3)), r"integral_gain\[2\]: expected a finite number >= 0 and <= 1 m/\(N s\), got -0.001"),
        (dict(integral_limit=(0.0, 1.0, 1.0)), r"integral_limit\[0\]: expected a finite number > 0 and <= 1e\+06 N s, got 0.0"),
        (dict(reference_min=(0.01, 0.0, 0.0)), r"reference_min\[0\]: expected a finite number >= -0.2 and <= 0 m, got 0.01"),
        (dict(reference_max=(0.0, 0.05, 0.05)), r"reference_max\[0\]: expected a finite number > 0 and <= 0.2 m, got 0.0"),
        (dict(contact_threshold=(-0.1, 0.2, 0.2)), r"contact_threshold\[0\]: expected a finite number >= 0 and <= 100 N, got -0.1"),
        (dict(approach_speed=(0.0, 0.01, 0.01)), r"approach_speed\[0\]: expected a finite number > 0 and <= 1 m/s, got 0.0"),
        (dict(dt=0.0), r"dt: expected a finite number > 0 and <= 0.1 s, got 0.0"),
        (dict(stiffness=(1e5, 1e5, 1e5)), r"stiffness: semi-implicit Euler at dt=0.01 is unstable"),
    ],
)
def test_cfg_validation(kwargs, match):
    """Reject bad planner parameters with a ValueError naming the field and what is allowed."""
    with pytest.raises(ValueError, match=match):
        FingerPlannerCfg(**kwargs)


def test_set_world_param_validation(device):
    """Reject per-world gains of the wrong shape, sign or stability; accept (W,) broadcast to fingers."""
    planner = FingerPlanner(FingerPlannerCfg(), 4, device=device)
    with pytest.raises(ValueError, match=r"stiffness: expected shape \(4, 3\) or \(4,\)"):
        planner.set_world_param("stiffness", np.ones((4, 2)))
    with pytest.raises(ValueError, match=r"damping: expected values > 0"):
        planner.set_world_param("damping", [1.0, 1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"stiffness: semi-implicit Euler .* unstable"):
        planner.set_world_param("stiffness", [400.0, 400.0, 1e6, 400.0])
    with pytest.raises(ValueError, match=r"name: expected one of"):
        planner.set_world_param("kp", [1.0] * 4)
    planner.set_world_param("stiffness", [100.0, 200.0, 300.0, 400.0])
    np.testing.assert_allclose(planner.stiffness.numpy()[:, 2], [100, 200, 300, 400])


def test_world_independence(device):
    """Perturb world k's inputs and check that only world k's outputs change."""
    rng = np.random.default_rng(3)
    prm, inp, state = _random_case(rng, 8)
    outs = []
    for perturb in (False, True):
        planner = FingerPlanner(FingerPlannerCfg(), 8, device=device)
        _load(planner, prm, state, device)
        data = {k: v.copy() for k, v in inp.items()}
        if perturb:
            data["f_internal"][4] += 0.5
            data["f_desired"][4] += 0.5 + np.array([0.1, 0.2, 0.3])
        planner.step(*_arrays(data, device), dt=0.01)
        outs.append(np.stack([planner.x_d.numpy(), planner.nu.numpy(), planner.integral.numpy()]))
    others = np.arange(8) != 4
    np.testing.assert_array_equal(outs[0][:, others], outs[1][:, others])
    assert np.abs(outs[0][:, 4] - outs[1][:, 4]).max() > 0


def test_integral_term_off_leaves_the_proportional_steady_state(device):
    """Set C_I = 0 on a spring contact: the force settles where x_d = C_f (f_d - f), i.e. at
    f = k C_f f_d / (1 + k C_f) (the steady error of a proportional loop; C_f = 0 entries are in the
    random reference test)."""
    k_env, f_d, c_f = 20000.0, 5.0, 1e-4
    planner = FingerPlanner(FingerPlannerCfg(force_gain=(c_f,) * 3, integral_gain=(0.0,) * 3), 4, device=device)
    planner.contact_time.fill_(0.0)
    _, f, *_ = _spring_loop(planner, device, f_d, k_env, 0.0, 600, 0.01)
    assert f[-1, 0, 0] == pytest.approx(k_env * c_f * f_d / (1.0 + k_env * c_f), rel=1e-3)
