"""Grasp margin: the kernel's dual search vs the NumPy primal interior point, analytic cases, batching."""

import math

import numpy as np
import pytest
import warp as wp

from wamhand_warp.control import margin as cm
from wamhand_warp.kernels import margin as km
from wamhand_warp.model.contact_model import torsional_coefficient

wp.config.quiet = True


def _arr(x, dtype=wp.float32):
    return wp.array(np.asarray(x, dtype=np.float32), dtype=dtype)


def _capacity_kernel(points_g, normals_g, force_n, wrench, mu, mu_t, iterations=cm.DEFAULT_ITERATIONS):
    w = len(points_g)
    cap, usage = wp.zeros((w, 6)), wp.zeros(w)
    wp.launch(km.grasp_capacity_kernel, dim=w,
              inputs=[_arr(points_g, wp.vec3), _arr(normals_g, wp.vec3), _arr(force_n), _arr(wrench), _arr(mu),
                      _arr(mu_t), iterations], outputs=[cap, usage])  # fmt: skip
    return cap.numpy(), usage.numpy()


def test_two_opposed_fingers_analytic():
    """Two pads opposed along x (the grasp axis): torsion capacity mu_t (f1 + f2), tangential force
    capacity mu (f1 + f2) for equal forces, and the combined share is the ellipse sqrt((tau/T)^2 + (F/Fc)^2)."""
    mu, mu_t = 0.8, 1.5e-3
    cases = [(5.0, 5.0), (3.0, 7.0), (10.0, 10.0)]
    pts, nrm, fns, wr = [], [], [], []
    for f1, f2 in cases:
        pts.append([[-0.05, 0, 0], [0.0, 0.0, 0.02], [0.05, 0, 0]])
        nrm.append([[1, 0, 0], [0, 0, 1.0], [-1, 0, 0]])
        fns.append([f1, 0.0, f2])  # the middle pad carries nothing
        wr.append([0.004, 0, 0, 0, 0.5 * min(f1, f2), 0])
    cap, usage = _capacity_kernel(pts, nrm, fns, wr, [mu] * 3, [mu_t] * 3)
    for (f1, f2), c, u, w in zip(cases, cap, usage, wr):
        assert c[0] == pytest.approx(mu_t * (f1 + f2), rel=5e-4)  # torsion about the grasp axis
        # pure tangential force: no moment allowed, so both pads push equally: 2 mu min(f)
        assert c[4] == pytest.approx(2 * mu * min(f1, f2), rel=5e-4)
        assert c[5] == pytest.approx(2 * mu * min(f1, f2), rel=5e-4)
        assert math.isinf(c[3])  # along the normals: carried by the normal forces
        if f1 == f2:
            assert c[4] == pytest.approx(mu * (f1 + f2), rel=5e-4)
            assert u == pytest.approx(math.hypot(w[0] / (mu_t * (f1 + f2)), w[4] / (mu * (f1 + f2))), rel=5e-4)
    # the NumPy reference agrees on the first case
    ref = cm.capacity_reference(np.array(pts[0]), np.array(nrm[0]), np.array(fns[0]), mu, mu_t)
    np.testing.assert_allclose(ref[[0, 4, 5]], cap[0][[0, 4, 5]], rtol=1e-5)


def _random_grasps(rng, w):
    """Perturbed 3-pad grasps (fingers 1, 2 opposing the thumb), sensor-side wrenches, friction; the
    sensed normals share a common tilt (as the tactile ones do), ``F`` the normal force vectors h_comp used."""
    base = np.array([[-0.025, -0.05, 0.0], [0.025, -0.05, 0.0], [0.0, 0.05, 0.0]])
    p = base[None] + rng.normal(0, 0.004, (w, 3, 3)) + np.array([0.5, 0.0, 1.0])
    tilt = rng.normal(0, 0.05, (w, 1, 3))
    n = np.array([[0, 1.0, 0], [0, 1, 0], [0, -1, 0]])[None] + tilt + rng.normal(0, 0.03, (w, 3, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    f = np.array([5, 5, 10.0]) * rng.uniform(0.5, 1.5, (w, 3))
    h_h = rng.normal(0, [1, 1, 1, 0.03, 0.03, 0.03], (w, 6))
    off = rng.normal(0, [0.5, 0.5, 0.5, 0.02, 0.02, 0.02], (w, 6))
    h_comp = rng.normal(0, [0.5, 0.5, 0.5, 0.02, 0.02, 0.02], (w, 6))
    palm = np.c_[np.tile([0.5, 0.0, 1.12], (w, 1)) + rng.normal(0, 0.01, (w, 3)), np.zeros((w, 3)), np.ones(w)]
    mu = rng.uniform(0.6, 1.5, w)
    big_f = f[..., None] * n
    return p, n, f, big_f, h_h, off, h_comp, palm, mu


def _launch(block, p, n, f, big_f, h_h, off, h_comp, palm):
    block.step_arrays(_arr(p, wp.vec3), _arr(n, wp.vec3), _arr(f), _arr(big_f, wp.vec3), _arr(h_h), _arr(off),
                      _arr(h_comp), _arr(palm, wp.transform))  # fmt: skip
    return {k: getattr(block, k).numpy().copy() for k in ("frame", "load", "capacity", "usage", "margin", "worst_axis")}


@pytest.fixture(scope="module", params=cm.NORMALS)
def batch(request):
    rng = np.random.default_rng(1234)
    data = _random_grasps(rng, 64)
    block = cm.GraspMargin(64, mu=data[-1], normals=request.param)
    return data, _launch(block, *data[:-1]), block


def test_kernel_matches_numpy_reference_on_64_worlds(batch):
    """Frame, load (grasp axis: the pads' total force), share in use (friction gauge or the grasp axis's
    |T| / C) and margin on all 64 worlds; the six capacities and the worst axis on 4; both normals."""
    (p, n, f, big_f, h_h, off, h_comp, palm, mu), out, block = batch
    opposed = block.normals == "opposed"
    for w in range(64):
        full = w < 4
        mu_t = torsional_coefficient(float(mu[w]))
        g = cm.load_reference(p[w], n[w], f[w], h_h[w], off[w], h_comp[w], palm[w, :3], big_f[w], opposed)
        np.testing.assert_allclose(out["frame"][w], g["frame"], atol=2e-5)
        np.testing.assert_allclose(out["load"][w], g["load"], rtol=1e-4, atol=2e-5)
        if full:
            r = cm.margin_reference(p[w], n[w], f[w], h_h[w], off[w], h_comp[w], palm[w, :3], float(mu[w]), mu_t,
                                    big_f[w], opposed)  # fmt: skip
            np.testing.assert_allclose(out["capacity"][w], r["capacity"], rtol=2e-4)
            assert out["worst_axis"][w] == r["worst_axis"]
            u = r["usage"]
        else:
            u = cm.usage_reference(g["points"], g["normals"], g["force_n"], g["load"], float(mu[w]), mu_t)
        assert out["usage"][w] == pytest.approx(u, rel=2e-4)
        assert out["margin"][w] == pytest.approx(1.0 - u, abs=2e-4 * max(1.0, u))


def test_opposed_normals_cancel_a_common_tilt():
    """Tilt every sensed normal of a balanced grasp by 3 deg towards +z: the sensed-normal load along the
    grasp normal axis moves by -(f1 + f2 + f3) sin(3 deg); the opposed-normal load is the true one (the weight)."""
    palm_p = np.array([0.5, 0.0, 1.12])
    p = np.array([[[-0.025, -0.05, 0.0], [0.025, -0.05, 0.0], [0.0, 0.05, 0.0]]]) + np.array([0.5, 0.0, 1.0])
    c = p[0].mean(axis=0)
    f = np.array([[5.0, 5.0, 10.0]])
    th = math.radians(3.0)
    tilted = np.array([[[0, math.cos(th), math.sin(th)], [0, math.cos(th), math.sin(th)], [0, -math.cos(th), math.sin(th)]]])
    big_f = f[..., None] * tilted
    weight = 2.94  # the pads' friction holds it up; the true normal forces (along +-y) cancel
    # massless hand: h_h = the object's wrench on the hand (friction -W ez at c); h_comp = -sum [F_i; (r_i - p) x F_i]
    h_h = np.r_[[0, 0, -weight], -np.cross(c - palm_p, [0, 0, weight])][None]
    h_comp = -np.r_[big_f[0].sum(axis=0), np.cross(p[0] - palm_p, big_f[0]).sum(axis=0)][None]
    palm = np.r_[palm_p, 0, 0, 0, 1][None]
    out = {}
    for mode in cm.NORMALS:
        block = cm.GraspMargin(1, normals=mode)
        out[mode] = _launch(block, p, tilted, f, big_f, h_h, np.zeros((1, 6)), h_comp, palm)["load"][0]
    a3 = cm.grasp_frame_reference(p[0])[:, 2]
    sign = float(np.sign(a3[2]))
    assert abs(a3[2]) > 0.999
    assert sign * out["opposed"][5] == pytest.approx(weight, abs=1e-5)
    assert sign * out["sensed"][5] == pytest.approx(weight - 20.0 * math.sin(th), abs=1e-5)
    np.testing.assert_allclose(out["opposed"][:3], 0.0, atol=1e-6)  # no moment about the centre


def test_grasp_axis_capacity_is_the_squeeze_and_flags_an_unloading_pad():
    """Along the grasp axis: capacity f1 + f2 + f3 (normals on the axis); a balanced grasp uses none of it,
    a pull that unloads the thumb (fingers 10 N, thumb 0.5 N) uses 19/21 of it."""
    p = np.array([[[-0.025, -0.05, 0.0], [0.025, -0.05, 0.0], [0.0, 0.05, 0.0]]] * 2) + np.array([0.5, 0.0, 1.0])
    n = np.array([[[0, 1.0, 0], [0, 1, 0], [0, -1, 0]]] * 2)
    f = np.array([[5.0, 5.0, 10.0], [5.0, 5.0, 0.5]])
    big_f = f[..., None] * n
    h_comp = np.stack([np.r_[-big_f[w].sum(axis=0), np.zeros(3)] for w in range(2)])
    h_h = h_comp.copy()  # no friction load
    palm = np.array([[0.5, 0.0, 1.12, 0, 0, 0, 1]] * 2)
    block = cm.GraspMargin(2, normals="opposed")
    out = _launch(block, p, n, f, big_f, h_h, np.zeros((2, 6)), h_comp, palm)
    np.testing.assert_allclose(out["capacity"][:, 3], [20.0, 10.5], rtol=1e-5)
    assert abs(out["load"][0, 3]) < 1e-5 and out["margin"][0] == pytest.approx(1.0, abs=1e-4)
    assert abs(out["load"][1, 3]) == pytest.approx(9.5, rel=1e-5)
    assert out["usage"][1] == pytest.approx(9.5 / 10.5, rel=1e-4) and out["worst_axis"][1] == 3


def test_worlds_are_independent(batch):
    """Perturbing world 5's inputs changes world 5's outputs only, bit for bit elsewhere."""
    data, out, block = batch
    p, n, f, big_f, h_h, off, h_comp, palm, mu = (np.array(x, copy=True) for x in data)
    f[5, 0] *= 0.5
    h_h[5, 3] += 0.1
    p[5, 2, 0] += 0.003
    again = _launch(block, p, n, f, big_f, h_h, off, h_comp, palm)
    for key, val in again.items():
        other = np.arange(64) != 5
        np.testing.assert_array_equal(val[other], out[key][other], err_msg=key)
        assert not np.array_equal(val[5], out[key][5]) or key == "worst_axis", key


def test_no_grasp_is_nan():
    """Without normal force there is no grasp: margin NaN, worst axis -1 (not a number that looks held)."""
    block = cm.GraspMargin(1)
    rng = np.random.default_rng(0)
    p, n, f, big_f, h_h, off, h_comp, palm, _ = _random_grasps(rng, 1)
    out = _launch(block, p, n, np.zeros_like(f), big_f, h_h, off, h_comp, palm)
    assert math.isnan(out["margin"][0]) and out["worst_axis"][0] == -1


def test_breakaway_kernel_matches_reference():
    """Breakaway from a gravity-like preload along +-each torque axis: kernel vs primal reference."""
    rng = np.random.default_rng(7)
    p, n, f, *_, mu = _random_grasps(rng, 2)
    block = cm.GraspMargin(2, mu=mu)
    pre = np.zeros((2, 6))
    pre[:, 5] = 0.3 * 9.81 * rng.uniform(0.5, 1.0, 2)  # weight along the normal axis, within capacity

    class Ctl:  # what step_breakaway reads from the controller
        contact_point, contact_normal, _force_n = _arr(p, wp.vec3), _arr(n, wp.vec3), _arr(f)

    br = block.step_breakaway(Ctl, preload=_arr(pre)).numpy()
    for w in range(2):
        frame = cm.grasp_frame_reference(p[w])
        c = p[w].mean(axis=0)
        a = cm.friction_matrix((p[w] - c) @ frame, n[w] @ frame, f[w], float(mu[w]), torsional_coefficient(float(mu[w])))
        for ax in (0, 1, 2):
            for sgn in (0, 1):
                e = np.eye(6)[ax] * (1 - 2 * sgn)
                assert br[w, 2 * ax + sgn] == pytest.approx(cm.breakaway_reference(a, pre[w], e), rel=5e-4)
        assert math.isinf(br[w, 6]) and math.isinf(br[w, 7])


def test_torque_breakaway_about_any_axis_matches_reference():
    """Capacity 1/u(e) and breakaway from a weight-like preload about a random world torque axis (and
    about the grasp axis, where it equals the per-axis kernel's column): kernel vs primal reference."""
    rng = np.random.default_rng(11)
    p, n, f, big_f, *_, mu = _random_grasps(rng, 3)
    block = cm.GraspMargin(3, mu=mu, normals="sensed")
    pre = np.zeros((3, 6))
    pre[:, 5] = 0.3 * 9.81 * rng.uniform(0.5, 1.0, 3)
    axes = rng.normal(size=(3, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    frames = np.stack([cm.grasp_frame_reference(p[w]) for w in range(3)])
    axes[0] = frames[0][:, 0]  # world 0 about its grasp axis
    cap, brk = block.torque_breakaway(_arr(p, wp.vec3), _arr(n, wp.vec3), _arr(f), axes, preload=_arr(pre))
    for w in range(3):
        c = p[w].mean(axis=0)
        mu_t = torsional_coefficient(float(np.float32(mu[w])))
        a = cm.friction_matrix((p[w] - c) @ frames[w], n[w] @ frames[w], f[w], float(np.float32(mu[w])), mu_t)
        e = np.r_[frames[w].T @ axes[w], np.zeros(3)]
        assert cap[w] == pytest.approx(1.0 / cm.gauge_reference(a, e), rel=5e-4)
        assert brk[w] == pytest.approx(cm.breakaway_reference(a, pre[w], e), rel=5e-4)

    class Ctl:
        contact_point, contact_normal, _force_n = _arr(p, wp.vec3), _arr(n, wp.vec3), _arr(f)

    col = block.step_breakaway(Ctl, preload=_arr(pre)).numpy()[0, 0]
    assert brk[0] == pytest.approx(col, rel=1e-5)
