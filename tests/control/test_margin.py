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
    """Perturbed 3-pad grasps (fingers 1, 2 opposing the thumb), sensor-side wrenches, friction."""
    base = np.array([[-0.025, -0.05, 0.0], [0.025, -0.05, 0.0], [0.0, 0.05, 0.0]])
    p = base[None] + rng.normal(0, 0.004, (w, 3, 3)) + np.array([0.5, 0.0, 1.0])
    n = np.array([[0, 1.0, 0], [0, 1, 0], [0, -1, 0]])[None] + rng.normal(0, 0.08, (w, 3, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    f = np.array([5, 5, 10.0]) * rng.uniform(0.5, 1.5, (w, 3))
    h_h = rng.normal(0, [1, 1, 1, 0.03, 0.03, 0.03], (w, 6))
    off = rng.normal(0, [0.5, 0.5, 0.5, 0.02, 0.02, 0.02], (w, 6))
    h_comp = rng.normal(0, [0.5, 0.5, 0.5, 0.02, 0.02, 0.02], (w, 6))
    palm = np.c_[np.tile([0.5, 0.0, 1.12], (w, 1)) + rng.normal(0, 0.01, (w, 3)), np.zeros((w, 3)), np.ones(w)]
    mu = rng.uniform(0.6, 1.5, w)
    return p, n, f, h_h, off, h_comp, palm, mu


def _launch(block, p, n, f, h_h, off, h_comp, palm):
    block.step_arrays(_arr(p, wp.vec3), _arr(n, wp.vec3), _arr(f), _arr(h_h), _arr(off), _arr(h_comp),
                      _arr(palm, wp.transform))  # fmt: skip
    return {k: getattr(block, k).numpy().copy() for k in ("frame", "load", "capacity", "usage", "margin", "worst_axis")}


@pytest.fixture(scope="module")
def batch():
    rng = np.random.default_rng(1234)
    data = _random_grasps(rng, 64)
    block = cm.GraspMargin(64, mu=data[-1])
    return data, _launch(block, *data[:-1]), block


def test_kernel_matches_numpy_reference_on_64_worlds(batch):
    """Frame, load, share in use and margin on all 64 worlds; the six capacities and the worst axis on 4."""
    (p, n, f, h_h, off, h_comp, palm, mu), out, _ = batch
    for w in range(64):
        full = w < 4
        mu_t = torsional_coefficient(float(mu[w]))
        r = cm.margin_reference(p[w], n[w], f[w], h_h[w], off[w], h_comp[w], palm[w, :3], float(mu[w]), mu_t) if full else None
        frame = cm.grasp_frame_reference(p[w])
        np.testing.assert_allclose(out["frame"][w], frame, atol=2e-5)
        c = p[w].mean(axis=0)
        raw = h_h[w] + off[w] - h_comp[w]
        load = np.r_[frame.T @ (-raw[3:] + np.cross(palm[w, :3] - c, -raw[:3])), frame.T @ -raw[:3]]
        np.testing.assert_allclose(out["load"][w], load, rtol=1e-4, atol=1e-5)
        if full:
            np.testing.assert_allclose(out["capacity"][w], r["capacity"], rtol=2e-4)
            assert out["worst_axis"][w] == r["worst_axis"]
            u = r["usage"]
        else:
            a = cm.friction_matrix((p[w] - c) @ frame, n[w] @ frame, f[w], float(mu[w]), mu_t)
            u = cm.gauge_reference(a, load)
        assert out["usage"][w] == pytest.approx(u, rel=2e-4)
        assert out["margin"][w] == pytest.approx(1.0 - u, abs=2e-4 * max(1.0, u))


def test_worlds_are_independent(batch):
    """Perturbing world 5's inputs changes world 5's outputs only, bit for bit elsewhere."""
    data, out, block = batch
    p, n, f, h_h, off, h_comp, palm, mu = (np.array(x, copy=True) for x in data)
    f[5, 0] *= 0.5
    h_h[5, 3] += 0.1
    p[5, 2, 0] += 0.003
    again = _launch(block, p, n, f, h_h, off, h_comp, palm)
    for key, val in again.items():
        other = np.arange(64) != 5
        np.testing.assert_array_equal(val[other], out[key][other], err_msg=key)
        assert not np.array_equal(val[5], out[key][5]) or key == "worst_axis", key


def test_no_grasp_is_nan():
    """Without normal force there is no grasp: margin NaN, worst axis -1 (not a number that looks held)."""
    block = cm.GraspMargin(1)
    rng = np.random.default_rng(0)
    p, n, f, h_h, off, h_comp, palm, _ = _random_grasps(rng, 1)
    out = _launch(block, p, n, np.zeros_like(f), h_h, off, h_comp, palm)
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
