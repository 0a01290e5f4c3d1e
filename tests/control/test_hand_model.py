"""Floating-base hand model (1)-(19) and h_comp against independent NumPy references.

The references below use only robot.py (finger_frames, mass tables) and finite differences of body
poses: no code of the kernels.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.control.hand_model import HandModel, HandModelCfg, compute_hand_model, default_body_inertia

GRAV = 9.81
G_UP = np.array([0.0, 0.0, GRAV])


# --------------------------------------------------------------------------------------------------
# NumPy reference (float64)
# --------------------------------------------------------------------------------------------------


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def vee(m):
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def rot_paper(q):
    """ERRATA item 2, quadratic in Q (|Q|^2 times a rotation off the unit sphere)."""
    eta, eps = q[0], q[1:]
    return (eta * eta - eps @ eps) * np.eye(3) + 2.0 * np.outer(eps, eps) + 2.0 * eta * skew(eps)


def exp_so3(phi):
    th = np.linalg.norm(phi)
    if th < 1e-12:
        return np.eye(3) + skew(phi)
    k = skew(phi / th)
    return np.eye(3) + np.sin(th) * k + (1.0 - np.cos(th)) * k @ k


def quat_from_rot(r):
    """Scalar-first unit quaternion of a rotation matrix (eta >= 0)."""
    eta = 0.5 * np.sqrt(max(1.0 + np.trace(r), 1e-300))
    if eta > 1e-3:
        eps = vee(r - r.T) / (4.0 * eta)  # (r - r^T) = 4 eta S(eps)
        return np.array([eta, *eps])
    w, v = np.linalg.eigh(0.5 * (r + r.T))
    axis = v[:, np.argmax(w)]
    return np.array([0.0, *axis])


REF_BODIES = [(0, 0, robot.PALM_MASS, robot.PALM_COM, robot.PALM_INERTIA)]
REF_BODIES += [(f, 1, robot.KNUCKLE_MASS, robot.KNUCKLE_COM, robot.KNUCKLE_INERTIA) for f in (0, 1)]
REF_BODIES += [(f, 2, robot.INNER_MASS, robot.INNER_COM, robot.INNER_INERTIA) for f in (0, 1, 2)]
REF_BODIES += [(f, 3, robot.OUTER_MASS, robot.OUTER_COM, robot.OUTER_INERTIA) for f in (0, 1, 2)]


def inertia_matrix(six):
    xx, yy, zz, xy, xz, yz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def finger_joint_values(qf, f):
    if f == 0:
        return qf[0], qf[1], qf[2]
    if f == 1:
        return qf[3], qf[4], qf[5]
    return 0.0, qf[6], qf[7]


def bodies_in_w(qf):
    """(R, CoG) of each body in W from robot.finger_frames."""
    out = []
    frames = [robot.finger_frames(f, *finger_joint_values(qf, f)) for f in range(3)]
    for f, level, _m, com, _i in REF_BODIES:
        t = np.eye(4) if level == 0 else frames[f][level - 1]
        out.append((t[:3, :3], t[:3, :3] @ com + t[:3, 3]))
    return out


def body_poses(lam, normalize=True):
    """World (R_b, CoG_b) of every body for lambda = [p, Q (eta, eps), q_f]."""
    p, q = lam[:3], lam[3:7]
    r_h = rot_paper(q / np.linalg.norm(q)) if normalize else rot_paper(q)
    return [(r_h @ rw, p + r_h @ cw) for rw, cw in bodies_in_w(lam[7:])]


def body_jacobians(lam, h=1e-6):
    """(6, 15) Jacobian of [CoG velocity; angular velocity] per body, by central differences."""
    n = lam.size
    jac = np.zeros((len(REF_BODIES), 6, n))
    base = body_poses(lam)
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        plus, minus = body_poses(lam + e), body_poses(lam - e)
        for b in range(len(REF_BODIES)):
            jac[b, :3, k] = (plus[b][1] - minus[b][1]) / (2 * h)
            jac[b, 3:, k] = vee((plus[b][0] - minus[b][0]) / (2 * h) @ base[b][0].T)
    return jac, base


def mass_matrix_ref(lam):
    """B = sum of the bodies' kinetic-energy Hessians: sum_b J_b^T diag(m I, R I R^T) J_b."""
    jac, poses = body_jacobians(lam)
    bmat = np.zeros((lam.size, lam.size))
    for b, (_f, _l, m, _c, six) in enumerate(REF_BODIES):
        rb = poses[b][0]
        mb = np.zeros((6, 6))
        mb[:3, :3] = m * np.eye(3)
        mb[3:, 3:] = rb @ inertia_matrix(six) @ rb.T
        bmat += jac[b].T @ mb @ jac[b]
    return bmat


def potential_ref(lam):
    """(9) with the quadratic R(Q) of ERRATA item 2."""
    poses = body_poses(lam, normalize=False)
    return sum(m * G_UP @ c for (_f, _l, m, _c, _i), (_r, c) in zip(REF_BODIES, poses))


def gravity_ref(lam, h=1e-6):
    g = np.zeros(lam.size)
    for k in range(lam.size):
        e = np.zeros(lam.size)
        e[k] = h
        g[k] = (potential_ref(lam + e) - potential_ref(lam - e)) / (2 * h)
    return g


def coriolis_vector_ref(lam, lamd, h=1e-5):
    """Christoffel C lambda_dot = Bdot lambda_dot - 1/2 d/dlambda (lambda_dot^T B lambda_dot), FD of B_ref."""
    n = lam.size
    db = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        db.append((mass_matrix_ref(lam + e) - mass_matrix_ref(lam - e)) / (2 * h))
    bdot = sum(db[k] * lamd[k] for k in range(n))
    grad = np.array([lamd @ db[i] @ lamd for i in range(n)])
    return bdot @ lamd - 0.5 * grad


class Trajectory:
    """Palm p = p0 + v t + a t^2/2, R = Exp(w t + al t^2/2) R0, q_f quadratic: exact rates at t = 0."""

    def __init__(self, rng, scale=1.0):
        self.p0 = rng.uniform(-0.5, 0.5, 3)
        q0 = rng.normal(size=4)
        self.r0 = rot_paper(q0 / np.linalg.norm(q0))
        self.v = scale * rng.normal(size=3) * 0.5
        self.a = scale * rng.normal(size=3) * 4.0
        self.w = scale * rng.normal(size=3) * 2.0
        self.al = scale * rng.normal(size=3) * 10.0
        lo = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        hi = np.array([np.pi, 2.4, 0.8, np.pi, 2.4, 0.8, 2.4, 0.8])
        self.qf = rng.uniform(lo + 0.1, hi - 0.1)
        self.qfd = scale * rng.normal(size=8) * 1.5
        self.qfdd = scale * rng.normal(size=8) * 10.0

    def palm(self, t):
        rot = exp_so3(self.w * t + 0.5 * self.al * t * t) @ self.r0
        return self.p0 + self.v * t + 0.5 * self.a * t * t, rot

    def fingers(self, t):
        return self.qf + self.qfd * t + 0.5 * self.qfdd * t * t

    def lam(self, t):
        p, r = self.palm(t)
        return np.concatenate([p, quat_from_rot(r), self.fingers(t)])

    def lamd(self, t, h=1e-6):
        """lambda_dot with Qdot of the same quaternion branch (central difference)."""
        a, b = self.lam(t + h), self.lam(t - h)
        return (a - b) / (2 * h)

    def kernel_inputs(self):
        p, r = self.palm(0.0)
        q = quat_from_rot(r)
        return dict(
            palm_pos=p,
            palm_quat_xyzw=np.array([q[1], q[2], q[3], q[0]]),
            palm_twist=np.concatenate([self.v, self.w]),
            palm_accel=np.concatenate([self.a, self.al]),
            hand_q=self.qf,
            hand_qd=self.qfd,
            hand_qdd=self.qfdd,
        )


def newton_euler_wrench(traj, h=1e-4):
    """Wrench of the hand ON THE ARM at p_h, world components.

    -(sum m (a - g), sum (c - p) x m (a - g) + I wd + w x I w), body motion by FD of robot.py FK.
    """
    def poses(t):
        p, r = traj.palm(t)
        return p, [(r @ rw, p + r @ cw) for rw, cw in bodies_in_w(traj.fingers(t))]

    def omegas(t, hh=1e-5):
        _, plus = poses(t + hh)
        _, minus = poses(t - hh)
        _, mid = poses(t)
        return [vee((a[0] - b[0]) / (2 * hh) @ c[0].T) for a, b, c in zip(plus, minus, mid)]

    p0, mid = poses(0.0)
    _, plus = poses(h)
    _, minus = poses(-h)
    om0, om_p, om_m = omegas(0.0), omegas(h), omegas(-h)
    force = np.zeros(3)
    moment = np.zeros(3)
    for b, (_f, _l, m, _c, six) in enumerate(REF_BODIES):
        acc = (plus[b][1] - 2 * mid[b][1] + minus[b][1]) / (h * h)
        omd = (om_p[b] - om_m[b]) / (2 * h)
        iw = mid[b][0] @ inertia_matrix(six) @ mid[b][0].T
        fb = m * (acc + G_UP)
        force += fb
        moment += np.cross(mid[b][1] - p0, fb) + iw @ omd + np.cross(om0[b], iw @ om0[b])
    return -np.concatenate([force, moment])


def run_batch(trajs, device, full=True, contacts=None):
    inputs = [t.kernel_inputs() for t in trajs]
    batched = {k: np.stack([d[k] for d in inputs]) for k in inputs[0]}
    if contacts is not None:
        batched["contact_point"], batched["contact_force"] = contacts
    return compute_hand_model(**batched, full=full, device=device)


# --------------------------------------------------------------------------------------------------
# tests
# --------------------------------------------------------------------------------------------------


def test_mass_matrix_and_gravity_match_reference(device):
    """Compare B and g with kinetic-energy / potential references on 64 random worlds (1e-5 relative)."""
    rng = np.random.default_rng(1)
    trajs = [Trajectory(rng) for _ in range(64)]
    out = run_batch(trajs, device)
    b_err, g_err = 0.0, 0.0
    for i, t in enumerate(trajs):
        lam = t.lam(0.0)
        b_ref = mass_matrix_ref(lam)
        g_ref = gravity_ref(lam)
        b_err = max(b_err, np.abs(out["mass_matrix"][i] - b_ref).max() / np.abs(b_ref).max())
        g_err = max(g_err, np.abs(out["gravity_vector"][i] - g_ref).max() / np.abs(g_ref).max())
    assert b_err < 1e-5, b_err
    assert g_err < 1e-5, g_err


def test_mass_matrix_structure(device):
    """Check B symmetric, B [0; Q; 0] = 0 (ERRATA item 4) and B positive definite on the tangent space."""
    rng = np.random.default_rng(2)
    trajs = [Trajectory(rng) for _ in range(16)]
    out = run_batch(trajs, device)
    for i, t in enumerate(trajs):
        b = out["mass_matrix"][i]
        lam = t.lam(0.0)
        n = np.zeros(15)
        n[3:7] = lam[3:7]
        assert np.abs(b - b.T).max() <= 1e-7 * np.abs(b).max()
        assert np.abs(b @ n).max() < 1e-6 * np.abs(b).max()
        # orthonormal basis of the tangent space {x : n . x = 0}
        basis = np.linalg.svd(np.eye(15) - np.outer(n, n))[0][:, :14]
        eig = np.linalg.eigvalsh(basis.T @ b @ basis)
        eig_ref = np.linalg.eigvalsh(basis.T @ mass_matrix_ref(lam) @ basis)
        assert eig_ref.min() > 0.0
        assert eig.min() > 0.5 * eig_ref.min(), (eig.min(), eig_ref.min())


def test_coriolis_is_christoffel_consistent(device):
    """Check dB/dt - 2C skew and C lambda_dot = Christoffel form (tangent part) along random trajectories."""
    rng = np.random.default_rng(3)
    trajs = [Trajectory(rng) for _ in range(3)]
    out = run_batch(trajs, device)
    for i, t in enumerate(trajs):
        lam, lamd = t.lam(0.0), t.lamd(0.0)
        c = out["coriolis_matrix"][i]
        h = 1e-5
        bdot = (mass_matrix_ref(t.lam(h)) - mass_matrix_ref(t.lam(-h))) / (2 * h)
        n_mat = bdot - 2.0 * c
        assert np.abs(n_mat + n_mat.T).max() < 2e-5 * np.abs(bdot).max(), np.abs(n_mat + n_mat.T).max()
        n = np.zeros(15)
        n[3:7] = lam[3:7]
        proj = np.eye(15) - np.outer(n, n)
        cv = c @ lamd
        cv_ref = proj @ coriolis_vector_ref(lam, lamd)
        assert abs(n @ cv) < 1e-5 * np.abs(cv).max()
        dev = np.abs(proj @ cv - cv_ref).max()
        assert dev < 2e-5 * np.abs(cv_ref).max(), dev
        assert np.abs(bdot).max() > 1e-2  # the trajectory really changes B


def test_full_h_comp_matches_newton_euler(device):
    """Check the full h_comp against Newton-Euler of each body; the static one misses the inertial part."""
    rng = np.random.default_rng(4)
    trajs = [Trajectory(rng) for _ in range(8)]
    full = run_batch(trajs, device, full=True)["h_comp"]
    static = run_batch(trajs, device, full=False)["h_comp"]
    for i, t in enumerate(trajs):
        ref = newton_euler_wrench(t)
        weight = default_body_inertia()[:, 0].sum() * GRAV
        inertial = ref - static[i]  # what the static form leaves out
        # forces to 2e-5 N, moments to 1e-6 N m (float32 kernel, FD reference; measured 3e-6, 1.4e-7)
        assert np.abs(full[i, :3] - ref[:3]).max() < 2e-5, (full[i], ref)
        assert np.abs(full[i, 3:] - ref[3:]).max() < 1e-6, (full[i], ref)
        assert np.linalg.norm(inertial) > 0.3 * weight  # the static form misses several newtons
        assert np.linalg.norm(full[i] - ref) < 1e-5 * np.linalg.norm(inertial)
        # static: the gravity wrench alone, -[W; (c - p) x W]
        poses = body_poses(t.lam(0.0))
        f_g = -np.array([m * G_UP for (_f, _l, m, _c, _i) in REF_BODIES])
        m_g = sum(np.cross(c - t.p0, fg) for (_r, c), fg in zip(poses, f_g))
        np.testing.assert_allclose(static[i], np.concatenate([f_g.sum(0), m_g]), atol=2e-5)


def lbar(q):
    """ERRATA item 1: Lbar(Q) = 2 [-eps, eta I3 + S(eps)]."""
    return 2.0 * np.column_stack([-q[1:], q[0] * np.eye(3) + skew(q[1:])])


def test_h_comp_is_the_paper_formula(device):
    """Check h_comp = -(G h_c + blockdiag(I3, Lbar/4) H_7 (B lambda_dd + C lambda_d + g)) from B, C, g."""
    rng = np.random.default_rng(8)
    trajs = [Trajectory(rng) for _ in range(8)]
    points = rng.normal(size=(8, 3, 3)) * 0.1
    forces = rng.normal(size=(8, 3, 3)) * 3.0
    out = run_batch(trajs, device, contacts=(points, forces))
    for i, t in enumerate(trajs):
        lam = t.lam(0.0)
        q = lam[3:7]
        qd = lbar(q).T @ t.w / 4.0
        qdd = (lbar(q).T @ t.al + lbar(qd).T @ t.w) / 4.0
        lamd = np.concatenate([t.v, qd, t.qfd])
        lamdd = np.concatenate([t.a, qdd, t.qfdd])
        np.testing.assert_allclose(lamd, t.lamd(0.0), atol=1e-6)  # Qdot = Lbar^T omega / 4
        y = (out["mass_matrix"][i] @ lamdd + out["coriolis_matrix"][i] @ lamd + out["gravity_vector"][i])[:7]
        g_hc = np.concatenate([forces[i].sum(0), np.cross(points[i] - t.p0, forces[i]).sum(0)])
        expected = -(g_hc + np.concatenate([y[:3], lbar(q) @ y[3:7] / 4.0]))
        np.testing.assert_allclose(out["h_comp"][i], expected, atol=2e-5)
    # the matrix-free path used when the matrices are skipped gives the same h_comp
    inputs = [t.kernel_inputs() for t in trajs]
    w = len(trajs)
    model = HandModel(None, w, device=device)
    stack = lambda k: np.stack([d[k] for d in inputs]).astype(np.float32)  # noqa: E731
    arr = lambda k, n: wp.array(stack(k).reshape(w, n), device=device)  # noqa: E731
    pose = np.concatenate([stack("palm_pos"), stack("palm_quat_xyzw")], 1)
    kwargs = dict(
        palm_pose=wp.array(pose.astype(np.float32), dtype=wp.transform, device=device),
        palm_twist=arr("palm_twist", 6), palm_accel=arr("palm_accel", 6),
        hand_q=arr("hand_q", 8), hand_qd=arr("hand_qd", 8), hand_qdd=arr("hand_qdd", 8),
    )  # fmt: skip
    a = model.step(**kwargs, with_matrices=False).numpy().copy()
    b = model.step(**kwargs, with_matrices=True).numpy().copy()
    np.testing.assert_allclose(a, b, atol=1e-6)
    np.testing.assert_allclose(a, run_batch(trajs, device)["h_comp"], atol=1e-6)


def test_hand_at_rest_reads_its_weight(device):
    """Check h_comp = -(weight) for a still, upright hand: F = (0, 0, -m g), moment = -(c x m g)."""
    z = np.zeros(8)
    out = compute_hand_model(np.zeros(3), [0, 0, 0, 1], np.zeros(6), np.zeros(6), z, z, z, device=device)
    mass = default_body_inertia()[:, 0].sum()
    np.testing.assert_allclose(out["h_comp"][:3], [0.0, 0.0, -mass * GRAV], rtol=1e-6)
    poses = body_poses(np.concatenate([np.zeros(3), [1, 0, 0, 0], z]))
    com = sum(m * c for (_f, _l, m, _c, _i), (_r, c) in zip(REF_BODIES, poses)) / mass
    np.testing.assert_allclose(out["h_comp"][3:], np.cross(com, [0.0, 0.0, -mass * GRAV]), atol=1e-6)


def test_contact_term(device):
    """Check the G_h h_c term: h_comp shifts by -[sum f; sum (r - p_h) x f], zero contacts allowed."""
    rng = np.random.default_rng(5)
    trajs = [Trajectory(rng) for _ in range(4)]
    points = rng.normal(size=(4, 3, 3)) * 0.1
    forces = rng.normal(size=(4, 3, 3)) * 5.0
    base = run_batch(trajs, device)["h_comp"]
    with_c = run_batch(trajs, device, contacts=(points, forces))["h_comp"]
    for i, t in enumerate(trajs):
        shift = -np.concatenate([forces[i].sum(0), np.cross(points[i] - t.p0, forces[i]).sum(0)])
        np.testing.assert_allclose(with_c[i] - base[i], shift, atol=2e-5)


def test_palm_state_from_arm(device):
    """Check W's pose, twist and acceleration from arm joints (rotated base) against NumPy FK and FD."""
    rng = np.random.default_rng(6)
    w = 16
    q = rng.uniform(robot.WAM_JOINT_LOWER, robot.WAM_JOINT_UPPER, (w, 7))
    qd = rng.normal(size=(w, 7))
    qdd = rng.normal(size=(w, 7)) * 3.0
    model = HandModel(None, w, device=device)
    arr = lambda x: wp.array(x.astype(np.float32), device=device)  # noqa: E731
    r_base = exp_so3(np.array([0.2, -0.1, 0.7]))
    qb = quat_from_rot(r_base)
    base = np.tile([0.1, -0.2, 0.3, qb[1], qb[2], qb[3], qb[0]], (w, 1))
    base_pose = wp.array(base.astype(np.float32), dtype=wp.transform, device=device)
    model.palm_state_from_arm(arr(q), arr(qd), arr(qdd), base_pose=base_pose)

    def w_pose(qq):
        t = robot.wam_forward_kinematics(qq)[6] @ robot.hand_base_in_tool_plate()
        return r_base @ t[:3, :3], r_base @ t[:3, 3] + base[0, :3]

    pose = model.palm_pose.numpy()
    twist = model.palm_twist.numpy()
    accel = model.palm_accel.numpy()
    h = 1e-4
    err_pose, err_twist, err_acc = 0.0, 0.0, 0.0
    for i in range(w):
        traj = lambda s: q[i] + qd[i] * s + 0.5 * qdd[i] * s * s  # noqa: E731

        def omega(s, hh=1e-5):
            (rp, _), (rm, _), (r0, _) = w_pose(traj(s + hh)), w_pose(traj(s - hh)), w_pose(traj(s))
            return vee((rp - rm) / (2 * hh) @ r0.T)

        (r0, p0), (_, pp), (_, pm) = w_pose(traj(0.0)), w_pose(traj(h)), w_pose(traj(-h))
        err_pose = max(err_pose, np.abs(pose[i, :3] - p0).max())
        err_pose = max(err_pose, np.abs(rot_paper(np.array([pose[i, 6], *pose[i, 3:6]])) - r0).max())
        fd_twist = np.concatenate([(pp - pm) / (2 * h), omega(0.0)])
        fd_acc = np.concatenate([(pp - 2 * p0 + pm) / h**2, (omega(h) - omega(-h)) / (2 * h)])
        err_twist = max(err_twist, np.abs(twist[i] - fd_twist).max())
        err_acc = max(err_acc, np.abs(accel[i] - fd_acc).max() / max(1.0, np.abs(fd_acc).max()))
    assert err_pose < 1e-5, err_pose
    assert err_twist < 1e-5, err_twist
    assert err_acc < 1e-4, err_acc


def test_world_independence(device):
    """Perturb world k's input: only world k's outputs change."""
    rng = np.random.default_rng(7)
    trajs = [Trajectory(rng) for _ in range(6)]
    inputs = [t.kernel_inputs() for t in trajs]
    batched = {k: np.stack([d[k] for d in inputs]) for k in inputs[0]}
    a = compute_hand_model(**batched, device=device)
    batched["hand_qd"] = batched["hand_qd"].copy()
    batched["hand_qd"][3, 4] += 1.0
    batched["palm_accel"] = batched["palm_accel"].copy()
    batched["palm_accel"][3, 0] += 2.0
    b = compute_hand_model(**batched, device=device)
    for key in ("h_comp", "coriolis_matrix"):
        diff = np.abs(a[key] - b[key]).reshape(6, -1).max(axis=1)
        assert diff[3] > 1e-3
        assert np.all(np.delete(diff, 3) == 0.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gravity": -1.0}, "gravity: expected a finite number >= 0 and <= 100 m/s\\^2, got -1.0"),
        ({"compensation": "dynamic"}, "compensation: expected one of 'full', 'static', got 'dynamic'"),
        ({"body_inertia": ((1.0,) * 10,) * 8}, r"body_inertia: expected shape \(9, 10\)"),
        ({"body_inertia": ((-1.0,) + (1.0,) * 9,) * 9}, "body_inertia: masses must be > 0"),
    ],
)
def test_config_validation(kwargs, match):
    """Reject bad config values with a ValueError naming the field."""
    with pytest.raises(ValueError, match=match):
        HandModelCfg(**kwargs)


def test_step_validation(device):
    """Reject wrong-shaped inputs with a ValueError naming the array and the expected shape."""
    model = HandModel(None, 2, device=device)
    good = wp.zeros((2, 8), dtype=wp.float32, device=device)
    bad = wp.zeros((2, 7), dtype=wp.float32, device=device)
    with pytest.raises(ValueError, match=r"hand_qd: expected shape \(2, 8\), got \(2, 7\)"):
        model.step(hand_q=good, hand_qd=bad, hand_qdd=good)
    with pytest.raises(ValueError, match=r"full: expected a bool or shape \(2,\)"):
        model.set_compensation(np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="world_count: expected an int >= 1"):
        HandModel(None, 0, device=device)
