"""Grasp model (20)-(21): grasp matrix, rank, internal/external split, desired forces, GFO."""

import itertools

import numpy as np
import pytest
import warp as wp

from wamhand_warp.control.grasp import (
    CASE_STUDY_CONTACT_NORMALS,
    CASE_STUDY_CONTACT_POINTS,
    GraspCfg,
    GraspModel,
    friction_pyramid,
    grasp_matrix,
    grasp_rank,
    optimize_grasp_forces,
)

WORLDS = 64


# ------------------------------------------------------------------------------------------------
# NumPy reference (plain loops, float64), written apart from the kernel's centroid/Schur form
# ------------------------------------------------------------------------------------------------


def _ref_grasp(po, pts, nrm, fn):
    w_count = len(po)
    g_out = np.zeros((w_count, 6, 9))
    fi_out = np.zeros((w_count, 3, 3))
    fin_out = np.zeros((w_count, 3))
    for w in range(w_count):
        g = np.zeros((6, 9))
        fc = np.zeros(9)
        for i in range(3):
            r = pts[w, i] - po[w]
            for a in range(3):
                g[a, 3 * i + a] = 1.0
            # S(r) column by column: S(r) e_b = r x e_b
            for b in range(3):
                e = np.zeros(3)
                e[b] = 1.0
                g[3:, 3 * i + b] = np.cross(r, e)
            fc[3 * i : 3 * i + 3] = fn[w, i] * nrm[w, i]
        fi = fc - np.linalg.pinv(g) @ (g @ fc)
        g_out[w] = g
        for i in range(3):
            fi_out[w, i] = fi[3 * i : 3 * i + 3]
            fin_out[w, i] = np.dot(nrm[w, i], fi[3 * i : 3 * i + 3])
    return g_out, fi_out, fin_out


def _random_batch(rng, w_count=WORLDS):
    """Return well-conditioned random grasps: contacts ~5 cm apart, not close to collinear."""
    po = rng.uniform(-0.5, 0.5, (w_count, 3))
    pts = np.zeros((w_count, 3, 3))
    for w in range(w_count):
        while True:
            d = rng.normal(0.0, 0.05, (3, 3))
            p = sum(np.dot(x - d.mean(0), x - d.mean(0)) * np.eye(3) - np.outer(x - d.mean(0), x - d.mean(0)) for x in d)
            ev = np.linalg.eigvalsh(p)
            if ev[0] > 0.2 * ev[-1]:
                break
        pts[w] = po[w] + d
    nrm = rng.normal(size=(w_count, 3, 3))
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    fn = rng.uniform(1.0, 10.0, (w_count, 3))
    return po, pts, nrm, fn


def _run(model, po, pts, nrm, fn, device):
    model.step(
        wp.array(po.astype(np.float32), dtype=wp.vec3, device=device),
        wp.array(pts.astype(np.float32), dtype=wp.vec3, device=device),
        wp.array(nrm.astype(np.float32), dtype=wp.vec3, device=device),
        wp.array(fn.astype(np.float32), dtype=wp.float32, device=device),
    )
    return (
        model.grasp_matrix.numpy().astype(np.float64),
        model.f_internal.numpy().astype(np.float64),
        model.f_external.numpy().astype(np.float64),
        model.f_internal_n.numpy().astype(np.float64),
    )


def _f32(*arrays):
    return [a.astype(np.float32).astype(np.float64) for a in arrays]


def test_kernel_matches_numpy_reference(device):
    """Compare G, f_cI, f_cE and n . f_cI with a pinv-based NumPy reference on 64 random worlds."""
    rng = np.random.default_rng(0)
    po, pts, nrm, fn = _f32(*_random_batch(rng))
    model = GraspModel(GraspCfg(), WORLDS, device=device)
    g, fi, fe, fin = _run(model, po, pts, nrm, fn, device)
    g_ref, fi_ref, fin_ref = _ref_grasp(po, pts, nrm, fn)
    fc = fn[:, :, None] * nrm
    np.testing.assert_allclose(g, g_ref, rtol=1e-5, atol=1e-6)
    scale = np.abs(fc).max()
    np.testing.assert_allclose(fi, fi_ref, rtol=1e-5, atol=1e-5 * scale)
    np.testing.assert_allclose(fe, fc - fi_ref, rtol=1e-5, atol=1e-5 * scale)
    np.testing.assert_allclose(fin, fin_ref, rtol=1e-5, atol=1e-5 * scale)
    assert np.all(model.full_rank.numpy() == 1)
    # The internal part really is internal: G f_cI = 0 (forces and moments, per world).
    gfi = np.einsum("wij,wj->wi", g_ref, fi.reshape(WORLDS, 9))
    assert np.abs(gfi[:, :3]).max() < 1e-5 * scale
    assert np.abs(gfi[:, 3:]).max() < 1e-5 * scale * 0.2
    # The external part carries the whole wrench: G f_cE = G f_c.
    gfc = np.einsum("wij,wj->wi", g_ref, fc.reshape(WORLDS, 9))
    gfe = np.einsum("wij,wj->wi", g_ref, fe.reshape(WORLDS, 9))
    np.testing.assert_allclose(gfe, gfc, atol=1e-5 * scale)


def test_case_study_grasp_rank_and_internal_set(device):
    """Check rank 6 for the case-study box grasp and that 5/5/10 N is internal (f_cI = f_c, f_cE = 0)."""
    pts = np.array(CASE_STUDY_CONTACT_POINTS)
    nrm = np.array(CASE_STUDY_CONTACT_NORMALS)
    g = grasp_matrix(pts)
    assert g.shape == (6, 9)
    assert grasp_rank(g) == 6
    f = (np.array([5.0, 5.0, 10.0])[:, None] * nrm).reshape(-1)
    assert np.abs(g @ f).max() < 1e-12
    cfg = GraspCfg()  # validates 5, 5, 10 N as internal
    model = GraspModel(cfg, 2, device=device)
    np.testing.assert_allclose(model.desired_internal_normal.numpy(), [[5, 5, 10]] * 2, atol=1e-6)
    po = np.array([[0.3, -0.1, 0.8], [0.0, 0.0, 0.0]])
    _, fi, fe, fin = _run(model, po, pts[None] + po[:, None], np.stack([nrm] * 2), np.array([[5.0, 5.0, 10.0]] * 2), device)
    np.testing.assert_allclose(fin, [[5, 5, 10]] * 2, atol=2e-5)
    assert np.abs(fe).max() < 2e-5
    assert model.full_rank.numpy().tolist() == [1, 1]
    np.testing.assert_allclose(model.quality.numpy(), 0.4487535, rtol=1e-5)  # det P/(tr P/3)^3 by hand
    # An unbalanced measurement (finger 1 at 6 N): the external part carries the 1 N net force
    # along +x and the moment about z; the internal part is self-balancing (values from the
    # float64 pinv projector: n . f_cI = 5.58772, 4.74561, 10.33333 N).
    one = GraspModel(cfg, 1, device=device)
    _, fi, fe, fin = _run(one, po[:1], pts[None] + po[:1, None], nrm[None], np.array([[6.0, 5.0, 10.0]]), device)
    np.testing.assert_allclose(fe[0].sum(axis=0), [1.0, 0.0, 0.0], atol=2e-5)
    np.testing.assert_allclose(fin[0], [5.5877193, 4.7456140, 10.3333333], atol=2e-5)
    assert np.abs(g @ fi[0].reshape(-1)).max() < 2e-5


def test_collinear_contacts_rank_deficient(device):
    """Check rank <= 5 for collinear contacts, the kernel flag, and G f_cI = 0 in the pseudo-inverse branch."""
    line = np.array([[-0.05, 0.0, 0.0], [0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    assert grasp_rank(grasp_matrix(line)) == 5
    rng = np.random.default_rng(1)
    nrm = rng.normal(size=(1, 3, 3))
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    fn = np.array([[3.0, 4.0, 5.0]])
    model = GraspModel(GraspCfg(), 1, device=device)
    po = np.array([[0.0, 0.02, 0.0]])  # reference point off the line: P still singular
    g, fi, _, fin = _run(model, po, line[None], nrm, fn, device)
    assert model.full_rank.numpy()[0] == 0
    assert model.quality.numpy()[0] < 1e-5
    gfi = g[0] @ fi[0].reshape(-1)
    assert np.abs(gfi).max() < 1e-5 * 5.0
    _, fi_ref, fin_ref = _ref_grasp(po, line[None], nrm, fn)
    np.testing.assert_allclose(fi, fi_ref, atol=5e-5)
    np.testing.assert_allclose(fin, fin_ref, atol=5e-5)
    with pytest.raises(ValueError, match="external_wrench: .* not in the range"):
        # A moment about the contact line cannot be produced by point contacts on it.
        optimize_grasp_forces(line, nrm[0], [0, 0, 0, 0.1, 0, 0], mu=0.5)


def _gfo_reference(points, normals, w_ext, **kw):
    """Solve the same QP by enumerating active sets (independent of the NNLS/LDP solver).

    For ``min 1/2|f|^2, G f = -w, C f <= d`` with 3 null-space dimensions the optimum has at most
    3 independent active rows; each candidate set gives an equality-constrained least-norm problem.
    """
    g = grasp_matrix(points)
    c, d = friction_pyramid(normals, **kw)
    best, best_cost = None, np.inf
    for k in range(0, 4):
        for act in itertools.combinations(range(len(d)), k):
            a = np.vstack([g, c[list(act)]]) if act else g
            b = np.concatenate([-np.asarray(w_ext), d[list(act)]])
            f, *_ = np.linalg.lstsq(a, b, rcond=None)
            if np.abs(a @ f - b).max() > 1e-9 or np.any(c @ f > d + 1e-9):
                continue
            cost = 0.5 * f @ f
            if cost < best_cost - 1e-12:
                best, best_cost = f, cost
    return best.reshape(-1, 3)


@pytest.mark.parametrize(
    "w_ext",
    [
        [0.0, 0.0, -0.3 * 9.81, 0.0, 0.0, 0.0],  # weight of a 0.3 kg object
        [1.0, -0.5, -2.9, 0.02, -0.03, 0.01],  # weight + a push + moments
    ],
)
def test_gfo_balances_wrench_inside_cones(w_ext):
    """Check that the GFO forces balance w_ext, lie in the margin cones and match the enumerated optimum."""
    pts = np.array(CASE_STUDY_CONTACT_POINTS)
    nrm = np.array(CASE_STUDY_CONTACT_NORMALS)
    kw = dict(mu=0.6, facets=8, margin=0.25, min_normal_force=1.0)
    f = optimize_grasp_forces(pts, nrm, w_ext, **kw)
    g = grasp_matrix(pts)
    np.testing.assert_allclose(g @ f.reshape(-1), -np.asarray(w_ext), atol=1e-9)
    fn = np.einsum("ij,ij->i", f, nrm)
    ft = np.linalg.norm(f - fn[:, None] * nrm, axis=1)
    assert np.all(fn >= 1.0 - 1e-9)
    assert np.all(ft <= (1 - 0.25) * 0.6 * fn + 1e-9)  # inside the true cone of (1 - margin) mu
    ref = _gfo_reference(pts, nrm, w_ext, **kw)
    np.testing.assert_allclose(f, ref, atol=1e-7)


def test_gfo_without_load_gives_case_study_set():
    """Check that the least-squeezing internal set with a 5 N minimum is exactly 5, 5, 10 N."""
    cfg = GraspCfg(desired_normal_forces=None, min_normal_force=5.0)
    np.testing.assert_allclose(cfg.resolve_desired_internal_normal(), [5.0, 5.0, 10.0], atol=1e-9)
    f = cfg.resolve_desired_forces()
    np.testing.assert_allclose(f, np.array([5.0, 5.0, 10.0])[:, None] * np.array(CASE_STUDY_CONTACT_NORMALS), atol=1e-9)


def test_gfo_desired_internal_targets_match_projection():
    """Check that with a load the planner targets are the normal parts of (I - G^+ G) f*."""
    w_ext = [0.0, 0.0, -2.943, 0.0, 0.0, 0.0]
    cfg = GraspCfg(desired_normal_forces=None, external_wrench=tuple(w_ext), min_normal_force=2.0)
    f = cfg.resolve_desired_forces()
    g = grasp_matrix(cfg.contact_points)
    fi = f.reshape(-1) - np.linalg.pinv(g) @ (g @ f.reshape(-1))
    nrm = np.array(cfg.contact_normals)
    np.testing.assert_allclose(cfg.resolve_desired_internal_normal(), np.einsum("ij,ij->i", fi.reshape(3, 3), nrm), atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(desired_normal_forces=(5.0, 5.0, 5.0)), r"desired_normal_forces: expected internal forces"),
        (dict(desired_normal_forces=(5.0, 6.0, 11.0)), r"desired_normal_forces: expected internal forces"),
        (dict(desired_normal_forces=(-5.0, -5.0, -10.0)), r"desired_normal_forces\[0\]: expected a finite number >= 0 and <= 100 N, got -5.0"),
        (dict(desired_normal_forces=(0.5, 0.5, 1.0)), r"desired_normal_forces: .*min_normal_force = 1.0"),
        (dict(desired_normal_forces=(5.0, 5.0)), r"desired_normal_forces: expected length 3, got 2"),
        (dict(contact_points=((0, 0, 0), (1, 0, 0))), r"contact_points: expected shape \(3, 3\)"),
        (dict(contact_normals=((2, 0, 0), (1, 0, 0), (-1, 0, 0))), r"contact_normals: expected unit vectors"),
        (dict(friction_coefficient=0.0), r"friction_coefficient: expected a finite number > 0 and <= 5, got 0.0"),
        (dict(cone_facets=2), r"cone_facets: expected an integer >= 3 and <= 64, got 2"),
        (dict(cone_margin=1.0), r"cone_margin: expected a finite number >= 0 and < 1, got 1.0"),
        (dict(min_normal_force=-1.0), r"min_normal_force: expected a finite number >= 0 and <= 100 N, got -1.0"),
        (dict(rank_tolerance=0.0), r"rank_tolerance: expected a finite number > 0 and < 1, got 0.0"),
        (dict(external_wrench=(0.0,) * 5), r"external_wrench: expected length 6, got 5"),
        (  # all fingers push the same way: no squeezing, cannot be balanced in the cones
            dict(desired_normal_forces=None, contact_normals=((1, 0, 0),) * 3),
            r"external_wrench: .* cannot be balanced inside the friction cones",
        ),
    ],
)
def test_cfg_validation(kwargs, match):
    """Reject bad grasp parameters with a ValueError naming the field and what is allowed."""
    with pytest.raises(ValueError, match=match):
        GraspCfg(**kwargs)


def test_set_world_param_validates_each_world(device):
    """Reject a per-world desired set that is not internal, naming the world; accept scaled sets."""
    model = GraspModel(GraspCfg(), 3, device=device)
    vals = np.array([[5.0, 5.0, 10.0], [2.0, 2.0, 4.0], [5.0, 5.0, 9.0]])
    with pytest.raises(ValueError, match=r"desired_normal_forces\[2\]: expected internal"):
        model.set_world_param("desired_normal_forces", vals)
    with pytest.raises(ValueError, match=r"name: expected one of"):
        model.set_world_param("mu", vals)
    vals[2] = [3.0, 3.0, 6.0]
    model.set_world_param("desired_normal_forces", vals)
    np.testing.assert_allclose(model.desired_internal_normal.numpy(), vals)


def test_step_rejects_bad_inputs(device):
    """Reject inputs of the wrong shape or dtype before the launch."""
    model = GraspModel(GraspCfg(), 4, device=device)
    good = dict(
        object_position=wp.zeros(4, dtype=wp.vec3, device=device),
        contact_point=wp.zeros((4, 3), dtype=wp.vec3, device=device),
        contact_normal=wp.zeros((4, 3), dtype=wp.vec3, device=device),
        force_n=wp.zeros((4, 3), dtype=wp.float32, device=device),
    )
    with pytest.raises(ValueError, match=r"force_n: expected shape \(4, 3\), got \(4, 2\)"):
        model.step(**{**good, "force_n": wp.zeros((4, 2), dtype=wp.float32, device=device)})
    with pytest.raises(TypeError, match=r"contact_point: expected dtype vec3"):
        model.step(**{**good, "contact_point": wp.zeros((4, 3), dtype=wp.float32, device=device)})


def test_world_independence(device):
    """Perturb world k's inputs and check that only world k's outputs change."""
    rng = np.random.default_rng(2)
    po, pts, nrm, fn = _f32(*_random_batch(rng, 8))
    model = GraspModel(GraspCfg(), 8, device=device)
    base = [a.copy() for a in _run(model, po, pts, nrm, fn, device)]
    k = 5
    pts2, fn2 = pts.copy(), fn.copy()
    pts2[k, 1] += 0.01
    fn2[k, 2] += 1.0
    new = _run(model, po, pts2, nrm, fn2, device)
    for b, n in zip(base, new):
        others = np.arange(8) != k
        np.testing.assert_array_equal(b[others], n[others])
        assert np.abs(b[k] - n[k]).max() > 1e-4
