"""Pure ``@wp.func`` helpers shared by the controller kernels (no kernels here).

Conventions (``paper/ERRATA.md``):

- Quaternions are stored as Warp ``wp.quat`` in ``(x, y, z, w)`` order; the paper writes
  ``Q = {eta, eps}`` with ``eta = q[3]`` and ``eps = (q[0], q[1], q[2])``. Products are Hamilton
  products, ``Q_a * Q_b = {eta_a eta_b - eps_a . eps_b, eta_a eps_b + eta_b eps_a + eps_a x eps_b}``.
- ``R(Q) = (eta^2 - eps^T eps) I3 + 2 eps eps^T + 2 eta S(eps)`` (ERRATA item 2, the corrected form of
  the matrix printed below the paper's eq. (9)); it maps frame components to world components.
- ``S(v)`` is the skew-symmetric matrix with ``S(v) u = v x u``.
- Angular velocities are in world components: ``Qdot = 1/2 {0, omega} * Q`` (ERRATA item 1).
"""

import warp as wp

__all__: list[str] = []


@wp.func
def skew(v: wp.vec3) -> wp.mat33:
    """Return ``S(v)``, the skew-symmetric matrix with ``S(v) u = v x u``."""
    return wp.mat33(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)


@wp.func
def quat_eta(q: wp.quat) -> float:
    """Return the scalar part ``eta`` of ``q`` (Warp stores it last)."""
    return q[3]


@wp.func
def quat_eps(q: wp.quat) -> wp.vec3:
    """Return the vector part ``eps`` of ``q``."""
    return wp.vec3(q[0], q[1], q[2])


@wp.func
def quat_from_parts(eta: float, eps: wp.vec3) -> wp.quat:
    """Build the Warp quaternion ``(x, y, z, w)`` from the paper's ``{eta, eps}``."""
    return wp.quat(eps[0], eps[1], eps[2], eta)


@wp.func
def quat_mul(a: wp.quat, b: wp.quat) -> wp.quat:
    """Return the Hamilton product ``a * b``, written out in ``{eta, eps}`` form."""
    ea = quat_eta(a)
    eb = quat_eta(b)
    va = quat_eps(a)
    vb = quat_eps(b)
    return quat_from_parts(ea * eb - wp.dot(va, vb), ea * vb + eb * va + wp.cross(va, vb))


@wp.func
def quat_conj(q: wp.quat) -> wp.quat:
    """Return ``Q^-1 = {eta, -eps}`` (the inverse of a unit quaternion)."""
    return wp.quat(-q[0], -q[1], -q[2], q[3])


@wp.func
def quat_to_matrix(q: wp.quat) -> wp.mat33:
    """Return ``R(Q) = (eta^2 - eps^T eps) I3 + 2 eps eps^T + 2 eta S(eps)`` (ERRATA item 2)."""
    eta = quat_eta(q)
    eps = quat_eps(q)
    ident = wp.identity(n=3, dtype=float)
    return (eta * eta - wp.dot(eps, eps)) * ident + 2.0 * wp.outer(eps, eps) + 2.0 * eta * skew(eps)


@wp.func
def quat_error_vec(qa: wp.quat, qb: wp.quat) -> wp.vec3:
    """Return the vector part of ``Q_a * Q_b^-1`` (world components when both map frame to world).

    Written out: ``eta_b eps_a - eta_a eps_b - S(eps_a) eps_b`` (Siciliano et al., eq. 3.91 form).
    """
    ea = quat_eta(qa)
    eb = quat_eta(qb)
    va = quat_eps(qa)
    vb = quat_eps(qb)
    return eb * va - ea * vb - wp.cross(va, vb)


@wp.func
def quat_normalize(q: wp.quat) -> wp.quat:
    """Return ``q / |q|``; the identity when ``|q|`` underflows (never divide by ~0)."""
    n = wp.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if n < 1.0e-20:
        return wp.quat(0.0, 0.0, 0.0, 1.0)
    inv = 1.0 / n
    return wp.quat(q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv)


@wp.func
def quat_exp_world(omega: wp.vec3, dt: float) -> wp.quat:
    """Return the unit quaternion of a rotation by ``omega * dt`` (world-components rotation vector).

    ``{cos(|omega| dt / 2), sin(|omega| dt / 2) omega / |omega|}``. Below an angle of 1e-4 rad the
    series ``sin(a/2)/a = 1/2 - a^2/48`` replaces the quotient, which is 0/0 at rest. The result is
    renormalized so that repeated products keep ``|Q| = 1`` in float32.
    """
    th = omega * dt
    a = wp.length(th)
    half = 0.5 * a
    k = float(0.5)
    if a < 1.0e-4:
        k = 0.5 - a * a / 48.0
    else:
        k = wp.sin(half) / a
    return quat_normalize(wp.quat(k * th[0], k * th[1], k * th[2], wp.cos(half)))


@wp.func
def quat_stiffness_moment(q_err: wp.quat, k_o: wp.mat33) -> wp.vec3:
    """Return the elastic moment ``K'_o eps = 2 E(eta, eps)^T K_o eps`` of an orientation error.

    ``E(eta, eps) = eta I3 - S(eps)`` maps the relative angular velocity to ``eps_dot = 1/2 E w``, so
    the moment derives from the potential ``V = 2 eps^T K_o eps`` (Siciliano et al., *Robotics*,
    ch. 9; Caccavale, Natale, Siciliano, Villani 1999). About one axis it is ``k sin(theta)``: a
    small moment ``mu`` gives the rotation ``K_o^-1 mu``, not ``2 K_o^-1 mu`` as ``K_o eps`` would.
    """
    eta = quat_eta(q_err)
    eps = quat_eps(q_err)
    ke = k_o * eps
    return 2.0 * (eta * ke + wp.cross(eps, ke))


@wp.func
def mat33_from_row(a: wp.array2d[wp.float32], w: int, start: int) -> wp.mat33:
    """Read a row-major 3x3 block stored flat at ``a[w, start:start+9]``."""
    return wp.mat33(
        a[w, start + 0], a[w, start + 1], a[w, start + 2],
        a[w, start + 3], a[w, start + 4], a[w, start + 5],
        a[w, start + 6], a[w, start + 7], a[w, start + 8],
    )  # fmt: skip


@wp.func
def vec3_from_row(a: wp.array2d[wp.float32], w: int, start: int) -> wp.vec3:
    """Read ``a[w, start:start+3]`` as a vec3 (e.g. the force or moment half of a (W, 6) wrench)."""
    return wp.vec3(a[w, start], a[w, start + 1], a[w, start + 2])


@wp.func
def det_normalized_sym33(p: wp.mat33) -> float:
    """Return ``det(P) / (tr(P)/3)^3`` of a symmetric PSD matrix: 1 for isotropic, 0 when singular.

    By the AM-GM inequality on the eigenvalues it lies in [0, 1], scale-free, so one tolerance
    serves any grasp size. Returns 0 when the trace underflows.
    """
    t = (p[0, 0] + p[1, 1] + p[2, 2]) / 3.0
    if t < 1.0e-30:
        return 0.0
    return wp.determinant(p) / (t * t * t)
