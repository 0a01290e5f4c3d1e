"""Ground-truth grasp margin and pad friction usage: the kernel against its NumPy reference on random
batches of engine-like contact slots, an analytic pad usage, batching."""

import math

import numpy as np
import pytest
import warp as wp

from wamhand_warp.control.true_margin import TrueGraspMargin, true_margin_reference
from wamhand_warp.model.contact_model import torsional_coefficient

wp.config.quiet = True
C = 8  # contact slots per world


def _arr(x, dtype=wp.float32):
    return wp.array(np.asarray(x, dtype=np.float32 if dtype is not wp.int32 else np.int32), dtype=dtype)


def _random_slots(rng, w):
    """1-2 engine contacts per pad (fingers 1, 2 opposing the thumb), a link contact sometimes, friction
    forces inside or near the cones; sensed pad points / normals near the true ones."""
    base = np.array([[-0.025, -0.05, 0.0], [0.025, -0.05, 0.0], [0.0, 0.05, 0.0]]) + np.array([0.5, 0.0, 1.0])
    normal0 = np.array([[0, 1.0, 0], [0, 1, 0], [0, -1, 0]])
    count = np.zeros(w, dtype=np.int32)
    pad = np.full((w, C), -1, dtype=np.int32)
    pt, nr, ft = np.zeros((w, C, 3)), np.zeros((w, C, 3)), np.zeros((w, C, 3))
    fn = np.zeros((w, C))
    mu = rng.uniform(0.5, 1.2, w)
    for i in range(w):
        k = 0
        for p_ in range(3):
            for _ in range(rng.integers(1, 3)):
                pad[i, k] = p_
                pt[i, k] = base[p_] + rng.normal(0, 0.004, 3)
                n = normal0[p_] + rng.normal(0, 0.03, 3)
                nr[i, k] = n / np.linalg.norm(n)
                fn[i, k] = rng.uniform(1.0, 8.0)
                t = rng.normal(0, 1.0, 3)
                t -= (t @ nr[i, k]) * nr[i, k]
                ft[i, k] = t / np.linalg.norm(t) * mu[i] * fn[i, k] * rng.uniform(0.0, 1.1)
                k += 1
        if rng.uniform() < 0.3:  # a finger link touching the object (not a pad: not in the pads' sums)
            pad[i, k], pt[i, k], nr[i, k], fn[i, k] = -1, base[0] + [0, 0, 0.03], normal0[0], 2.0
            k += 1
        count[i] = k
    sp = base[None] + rng.normal(0, 0.002, (w, 3, 3))
    sn = np.tile(normal0, (w, 1, 1)).astype(float)
    return count, pad, pt, nr, fn, ft, sp, sn, mu


def _launch(block, count, pad, pt, nr, fn, ft, sp, sn):
    block.step_arrays(_arr(count, wp.int32), _arr(pad, wp.int32), _arr(pt, wp.vec3), _arr(nr, wp.vec3), _arr(fn),
                      _arr(ft, wp.vec3), _arr(sp, wp.vec3), _arr(sn, wp.vec3))  # fmt: skip
    return {k: getattr(block, k).numpy().copy() for k in ("load", "capacity", "usage", "margin", "pad_usage", "worst_pad")}


@pytest.fixture(scope="module")
def batch():
    rng = np.random.default_rng(99)
    data = _random_slots(rng, 48)
    block = TrueGraspMargin(48, mu=data[-1])
    return data, _launch(block, *data[:-1]), block


def test_kernel_matches_numpy_reference_on_48_worlds(batch):
    """Load, pad usage, worst pad, share in use and margin on 48 random worlds; capacities on 4."""
    (count, pad, pt, nr, fn, ft, sp, sn, mu), out, _ = batch
    for w in range(48):
        k = count[w]
        mu_w = float(np.float32(mu[w]))
        r = true_margin_reference(pad[w, :k], pt[w, :k], nr[w, :k], fn[w, :k], ft[w, :k], sp[w], sn[w], mu_w,
                                  torsional_coefficient(mu_w))  # fmt: skip
        np.testing.assert_allclose(out["load"][w], r["load"], rtol=1e-4, atol=2e-5)
        np.testing.assert_allclose(out["pad_usage"][w], r["pad_usage"], rtol=1e-5)
        assert out["worst_pad"][w] == r["worst_pad"]
        assert out["usage"][w] == pytest.approx(r["usage"], rel=3e-4)
        assert out["margin"][w] == pytest.approx(r["margin"], abs=3e-4 * max(1.0, r["usage"]))
        if w < 4:
            np.testing.assert_allclose(out["capacity"][w], r["capacity"], rtol=3e-4)


def test_pad_usage_is_tangential_over_mu_normal():
    """A pad with two contacts, 4 N and 6 N normal, 2 N and 3 N tangential in opposite directions, mu 0.5:
    usage (2 + 3) / (0.5 x 10) = 1 (saturated) though the net tangential force is 1 N; a pad out of
    contact reads NaN and the worst pad is the saturated one."""
    count = np.array([3], dtype=np.int32)
    pad = np.full((1, C), -1, dtype=np.int32)
    pad[0, :3] = [0, 0, 2]
    pt = np.zeros((1, C, 3))
    pt[0, :3] = [[0.48, -0.05, 1.0], [0.52, -0.05, 1.0], [0.5, 0.05, 1.0]]
    nr = np.zeros((1, C, 3))
    nr[0, :3] = [[0, 1, 0], [0, 1, 0], [0, -1, 0]]
    fn = np.zeros((1, C))
    fn[0, :3] = [4.0, 6.0, 10.0]
    ft = np.zeros((1, C, 3))
    ft[0, :3] = [[0, 0, 2.0], [0, 0, -3.0], [0, 0, 1.0]]
    sp = np.array([[[0.48, -0.05, 1.0], [0.52, -0.05, 1.0], [0.5, 0.05, 1.0]]])
    sn = np.array([[[0, 1.0, 0], [0, 1, 0], [0, -1, 0]]])
    out = _launch(TrueGraspMargin(1, mu=0.5), count, pad, pt, nr, fn, ft, sp, sn)
    assert out["pad_usage"][0, 0] == pytest.approx(1.0, rel=1e-6)
    assert math.isnan(out["pad_usage"][0, 1])
    assert out["pad_usage"][0, 2] == pytest.approx(1.0 / 5.0, rel=1e-6)
    assert out["worst_pad"][0] == 0
    assert abs(out["load"][0, 3]) == pytest.approx(0.0, abs=1e-6)  # 10 N against 10 N along the grasp axis


def test_worlds_are_independent(batch):
    """Perturbing world 7's contacts changes world 7's outputs only, bit for bit elsewhere."""
    data, out, block = batch
    count, pad, pt, nr, fn, ft, sp, sn, mu = (np.array(x, copy=True) for x in data)
    fn[7, 0] *= 0.5
    ft[7, 1] *= 1.5
    again = _launch(block, count, pad, pt, nr, fn, ft, sp, sn)
    other = np.arange(48) != 7
    for key, val in again.items():
        np.testing.assert_array_equal(val[other], out[key][other], err_msg=key)
        assert not np.array_equal(val[7], out[key][7], equal_nan=True) or key == "worst_pad", key
