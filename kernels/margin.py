"""Grasp-margin kernels: the friction wrench capacity of a 3-pad soft-finger grasp and the share in use.

Launched by :class:`wamhand_warp.control.margin.GraspMargin`; one thread per world (or per (row, world)
for recorded blocks). Everything is computed in float64 from float32 sensor-side inputs.

Model (see :mod:`wamhand_warp.control.margin` for the derivation): at the measured normal forces
``f_n,i`` each pad transmits a tangential force ``t_i`` and a torsion ``tau_i`` about its normal inside
the elliptic cone of MuJoCo's condim-4 contact, ``|t_i|^2 / mu^2 + tau_i^2 / mu_t^2 <= f_n,i^2``. With the
scaled variables ``y_i`` (unit ball) the friction wrench on the object is ``A y = sum_i A_i y_i`` and
``K_i = A_i A_i^T = (mu f_n,i)^2 J_i (I - n_i n_i^T) J_i^T + (mu_t f_n,i)^2 [n_i; 0][n_i; 0]^T`` with
``J_i = [S(r_i); I3]`` (wrench order [moment; force], grasp-frame components, about the grasp centre).

The force along the grasp axis ``a1`` is not friction's (the normals are nearly parallel to it): the
normal forces carry it, and they can unload. Its load is the pads' total force along ``a1`` on the object,
``T = sum_i f_n,i (n_i . a1) + (friction along a1)``, its capacity ``C = sum_i f_n,i |n_i . a1|`` (the
squeeze: one side of the grasp unloads when ``|T|`` reaches it), and its share ``|T| / C`` joins the
friction gauge's: ``u = max(u_friction, |T| / C)``.

Normals of the load: the sensed pad normals (from the pressure distribution) are tilted by a few degrees
the same way on every pad, and ``f_n n`` of the tilted normals (in ``h_comp``) moves about sin(tilt)
of the squeeze into the friction load. With ``opposed`` the load and the contact blocks use the grasp's
opposed-faces normal ``u = normalize(f_1 n_1 + f_2 n_2 - f_3 n_3)`` (fingers ``+u``, thumb ``-u``),
in which a common tilt cancels: the load is corrected by ``sum_i [(r_i - c) x d_i; d_i]`` with
``d_i = F_i - f_n,i n_i'`` (``F_i`` the normal force vector ``h_comp`` used, ``n_i'`` the opposed normal).

The share of the capacity a wrench ``w`` uses is the gauge ``u(w) = min max_i |y_i|`` over ``A y = w``.
By Lagrange duality (minimax over the simplex, exact):

    u(w)^2 = max_{theta in simplex} phi(theta),   phi(theta) = w^T (sum_i K_i / theta_i)^-1 w,

``phi`` concave; it is maximised by a nested golden-section search (the partial maximum over the
second coordinate is concave in the first). The capacity about / along a grasp axis ``e`` is
``1 / u(e)``; the breakaway from a preload ``w0`` along ``e`` is ``min_theta t+(theta)``, ``t+`` the
largest root of ``(w0 + t e)^T M(theta)^-1 (w0 + t e) = 1`` (a quasi-convex function of theta).
"""

import warp as wp

__all__: list[str] = []

vec6d = wp.types.vector(length=6, dtype=wp.float64)
mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)

#: Golden-section ratio (1 - 1/phi).
_GOLD = 0.3819660112501051
#: A contact whose scaled weight theta_i is below this is treated as dropped (the dual's boundary).
_THETA_MIN = 1.0e-7
#: Relative Tikhonov regularisation of M's diagonal (keeps the Cholesky defined when rank A < 6).
_REG = 1.0e-9
#: Index of the force along the grasp axis: the pads' normals are (nearly) parallel to it, so friction
#: cannot carry it; the normal forces do (their own share, ``|T| / C``, see the module docstring).
FREE_AXIS = wp.constant(3)
#: Regularisation of the free axis relative to M's largest diagonal (its constraint is dropped).
_FREE_REG = 1.0e12
#: Largest share of capacity reported (a wrench the contacts cannot produce at all).
USAGE_CAP = 1.0e6


@wp.func
def _regularization(ksum: mat66d) -> vec6d:
    """Diagonal added to M: relative Tikhonov, and a large one on the force along the grasp axis
    (index :data:`FREE_AXIS`), which the normal forces carry, not friction (its row is dropped)."""
    reg = vec6d()
    big = wp.float64(0.0)
    for i in range(6):
        reg[i] = wp.float64(_REG) * ksum[i, i] + wp.float64(1.0e-30)
        big = wp.max(big, ksum[i, i])
    reg[FREE_AXIS] = wp.float64(_FREE_REG) * big + wp.float64(1.0)
    return reg


@wp.func
def _skew_d(r: wp.vec3d) -> wp.mat33d:
    z = wp.float64(0.0)
    return wp.mat33d(z, -r[2], r[1], r[2], z, -r[0], -r[1], r[0], z)


@wp.func
def contact_block(r: wp.vec3d, n: wp.vec3d, fn: wp.float64, mu: wp.float64, mu_t: wp.float64) -> mat66d:
    """``K_i`` of one pad (grasp-frame ``r`` from the centre, unit normal ``n``), order [moment; force]."""
    s = _skew_d(r)
    p = wp.identity(n=3, dtype=wp.float64) - wp.outer(n, n)
    a = mu * fn
    b = mu_t * fn
    mm = a * a * (s * p * wp.transpose(s)) + b * b * wp.outer(n, n)
    mf = a * a * (s * p)
    ff = a * a * p
    k = mat66d()
    for i in range(3):
        for j in range(3):
            k[i, j] = mm[i, j]
            k[i, 3 + j] = mf[i, j]
            k[3 + j, i] = mf[i, j]
            k[3 + i, 3 + j] = ff[i, j]
    return k


@wp.func
def _cholesky66(m: mat66d, reg: vec6d) -> mat66d:
    """Cholesky factor of ``m = A + diag(reg)``, ``A`` PSD: each pivot is floored at ``reg_j`` (its exact
    lower bound), which keeps round-off from making it negative when some 1/theta_i is large."""
    lo = mat66d()
    for j in range(6):
        s = m[j, j]
        for k in range(j):
            s -= lo[j, k] * lo[j, k]
        d = wp.sqrt(wp.max(s, reg[j]))
        lo[j, j] = d
        for i in range(j + 1, 6):
            t = m[i, j]
            for k in range(j):
                t -= lo[i, k] * lo[j, k]
            lo[i, j] = t / d
    return lo


@wp.func
def _half_solve(lo: mat66d, b: vec6d) -> vec6d:
    """``L^-1 b`` (so that ``b^T M^-1 c = (L^-1 b) . (L^-1 c)``)."""
    x = vec6d()
    for i in range(6):
        s = b[i]
        for k in range(i):
            s -= lo[i, k] * x[k]
        x[i] = s / lo[i, i]
    return x


@wp.func
def _metric(k1: mat66d, k2: mat66d, k3: mat66d, reg: vec6d, th0: wp.float64, th1: wp.float64, th2: wp.float64) -> mat66d:
    m = k1 / wp.max(th0, wp.float64(_THETA_MIN)) + k2 / wp.max(th1, wp.float64(_THETA_MIN)) + k3 / wp.max(th2, wp.float64(_THETA_MIN))
    for i in range(6):
        m[i, i] = m[i, i] + reg[i]
    return m


@wp.func
def _objective(k1: mat66d, k2: mat66d, k3: mat66d, reg: vec6d, t0: wp.float64, s: wp.float64,
               w0: vec6d, e: vec6d, mode: int) -> wp.float64:
    """Value to maximise at ``theta = (t0, (1 - t0) s, (1 - t0)(1 - s))``: mode 0 ``phi(w0)``, mode 1 ``-t+``."""
    one = wp.float64(1.0)
    lo = _cholesky66(_metric(k1, k2, k3, reg, t0, (one - t0) * s, (one - t0) * (one - s)), reg)
    x = _half_solve(lo, w0)
    c = wp.dot(x, x)
    if mode == 0:
        return c
    y = _half_solve(lo, e)
    a = wp.dot(y, y)
    b = wp.dot(x, y)
    disc = b * b - a * (c - one)
    root = -b / a
    if disc > wp.float64(0.0):
        root = (-b + wp.sqrt(disc)) / a
    return -root


@wp.func
def _inner_max(k1: mat66d, k2: mat66d, k3: mat66d, reg: vec6d, t0: wp.float64, w0: vec6d, e: vec6d,
               mode: int, iterations: int) -> wp.float64:
    lo = wp.float64(0.0)
    hi = wp.float64(1.0)
    g = wp.float64(_GOLD)
    x1 = lo + g * (hi - lo)
    x2 = hi - g * (hi - lo)
    f1 = _objective(k1, k2, k3, reg, t0, x1, w0, e, mode)
    f2 = _objective(k1, k2, k3, reg, t0, x2, w0, e, mode)
    for _ in range(iterations):
        if f1 < f2:
            lo = x1
            x1 = x2
            f1 = f2
            x2 = hi - g * (hi - lo)
            f2 = _objective(k1, k2, k3, reg, t0, x2, w0, e, mode)
        else:
            hi = x2
            x2 = x1
            f2 = f1
            x1 = lo + g * (hi - lo)
            f1 = _objective(k1, k2, k3, reg, t0, x1, w0, e, mode)
    # the ends of the segment (a dropped contact) are candidates too
    best = wp.max(f1, f2)
    best = wp.max(best, _objective(k1, k2, k3, reg, t0, wp.float64(0.0), w0, e, mode))
    best = wp.max(best, _objective(k1, k2, k3, reg, t0, wp.float64(1.0), w0, e, mode))
    return best


@wp.func
def simplex_max(k1: mat66d, k2: mat66d, k3: mat66d, reg: vec6d, w0: vec6d, e: vec6d, mode: int,
                iterations: int) -> wp.float64:
    """Max over the 2-simplex of :func:`_objective` (nested golden sections, ``iterations`` each)."""
    lo = wp.float64(0.0)
    hi = wp.float64(1.0)
    g = wp.float64(_GOLD)
    x1 = lo + g * (hi - lo)
    x2 = hi - g * (hi - lo)
    f1 = _inner_max(k1, k2, k3, reg, x1, w0, e, mode, iterations)
    f2 = _inner_max(k1, k2, k3, reg, x2, w0, e, mode, iterations)
    for _ in range(iterations):
        if f1 < f2:
            lo = x1
            x1 = x2
            f1 = f2
            x2 = hi - g * (hi - lo)
            f2 = _inner_max(k1, k2, k3, reg, x2, w0, e, mode, iterations)
        else:
            hi = x2
            x2 = x1
            f2 = f1
            x1 = lo + g * (hi - lo)
            f1 = _inner_max(k1, k2, k3, reg, x1, w0, e, mode, iterations)
    best = wp.max(f1, f2)
    best = wp.max(best, _inner_max(k1, k2, k3, reg, wp.float64(0.0), w0, e, mode, iterations))
    best = wp.max(best, _inner_max(k1, k2, k3, reg, wp.float64(1.0), w0, e, mode, iterations))
    return best


@wp.func
def _gauge(k1: mat66d, k2: mat66d, k3: mat66d, reg: vec6d, w: vec6d, iterations: int) -> wp.float64:
    u = wp.sqrt(wp.max(simplex_max(k1, k2, k3, reg, w, w, 0, iterations), wp.float64(0.0)))
    return wp.min(u, wp.float64(USAGE_CAP))


@wp.func
def _axis(i: int) -> vec6d:
    e = vec6d()
    e[i] = wp.float64(1.0)
    return e


@wp.func
def grasp_frame(p0: wp.vec3d, p1: wp.vec3d, p2: wp.vec3d) -> wp.mat33d:
    """Columns: grasp axis (thumb - midpoint of fingers 1/2), finger-separation axis (1 -> 2, made
    orthogonal), their normal."""
    a1 = wp.normalize(p2 - wp.float64(0.5) * (p0 + p1))
    d = p1 - p0
    a2 = wp.normalize(d - wp.dot(d, a1) * a1)
    a3 = wp.cross(a1, a2)
    return wp.mat33d(a1[0], a2[0], a3[0], a1[1], a2[1], a3[1], a1[2], a2[2], a3[2])


@wp.func
def _vec3d(v: wp.vec3) -> wp.vec3d:
    return wp.vec3d(wp.float64(v[0]), wp.float64(v[1]), wp.float64(v[2]))


@wp.func
def opposed_normals(n0: wp.vec3d, n1: wp.vec3d, n2: wp.vec3d, f0: wp.float64, f1: wp.float64, f2: wp.float64,
                    a1: wp.vec3d) -> wp.vec3d:
    """The grasp's opposed-faces normal ``normalize(f0 n0 + f1 n1 - f2 n2)`` (the grasp axis ``a1``
    where the forces vanish)."""
    u = f0 * n0 + f1 * n1 - f2 * n2
    if wp.length(u) < wp.float64(1.0e-9):
        return a1
    return wp.normalize(u)


@wp.func
def axis_share(t: wp.float64, cap: wp.float64) -> wp.float64:
    """``|T| / C`` of the grasp axis (capped like the gauge; no squeeze: the cap)."""
    if cap <= wp.float64(0.0):
        return wp.float64(USAGE_CAP)
    return wp.min(wp.abs(t) / cap, wp.float64(USAGE_CAP))


@wp.kernel
def grasp_margin_kernel(
    contact_point: wp.array2d[wp.vec3],  # (world_count, 3) [m] world, from the encoders' FK + tactile
    contact_normal: wp.array2d[wp.vec3],  # (world_count, 3) unit, finger into the object, world
    force_n: wp.array2d[wp.float32],  # (world_count, 3) [N] tactile normal forces
    contact_force: wp.array2d[wp.vec3],  # (world_count, 3) [N] the normal force vectors h_comp used, world
    h_h: wp.array2d[wp.float32],  # (world_count, 6) [N, N m] F/T in world (tared by wrench_offset)
    wrench_offset: wp.array2d[wp.float32],  # (world_count, 6) the tare subtracted from h_h
    h_comp: wp.array2d[wp.float32],  # (world_count, 6) hand-dynamics compensation (with f_n n)
    palm_pose: wp.array[wp.transform],  # (world_count,) W in the world (FK of the measured arm joints)
    mu: wp.array[wp.float32],  # (world_count,) sliding coefficient pad/object
    mu_t: wp.array[wp.float32],  # (world_count,) torsional coefficient [m]
    min_force: float,  # [N] total normal force below which there is no grasp (outputs NaN)
    iterations: int,  # golden-section steps per level
    with_capacity: int,  # 1: recompute the six capacities; 0: keep the last ones (for the worst axis)
    opposed: int,  # 1: the load and the contact blocks use the opposed-faces normal; 0: the sensed normals
    # outputs
    frame: wp.array[wp.mat33],  # (world_count,) grasp axes (columns) in the world
    load: wp.array2d[wp.float32],  # (world_count, 6) friction wrench on the object, grasp frame [m; f] (a1: T)
    capacity: wp.array2d[wp.float32],  # (world_count, 6) pure capacity about / along each axis (in/out)
    usage: wp.array[wp.float32],  # (world_count,) u(load): share of the capacity in use
    margin: wp.array[wp.float32],  # (world_count,) 1 - u
    worst_axis: wp.array[wp.int32],  # (world_count,) argmax_a |load_a| / capacity_a (-1: no grasp)
):
    w = wp.tid()
    p0 = _vec3d(contact_point[w, 0])
    p1 = _vec3d(contact_point[w, 1])
    p2 = _vec3d(contact_point[w, 2])
    c = (p0 + p1 + p2) / wp.float64(3.0)
    r = grasp_frame(p0, p1, p2)
    rt = wp.transpose(r)
    a1 = wp.vec3d(r[0, 0], r[1, 0], r[2, 0])
    m_ = wp.float64(mu[w])
    mt = wp.float64(mu_t[w])
    f0 = wp.float64(wp.max(force_n[w, 0], 0.0))
    f1 = wp.float64(wp.max(force_n[w, 1], 0.0))
    f2 = wp.float64(wp.max(force_n[w, 2], 0.0))
    n0 = _vec3d(contact_normal[w, 0])
    n1 = _vec3d(contact_normal[w, 1])
    n2 = _vec3d(contact_normal[w, 2])
    # friction wrench on the object = -(untared F/T - h_comp), moved from W's origin to the centre
    pw = _vec3d(wp.transform_get_translation(palm_pose[w]))
    f = wp.vec3d()
    mo = wp.vec3d()
    for i in range(3):
        f[i] = -(wp.float64(h_h[w, i]) + wp.float64(wrench_offset[w, i]) - wp.float64(h_comp[w, i]))
        mo[i] = -(wp.float64(h_h[w, 3 + i]) + wp.float64(wrench_offset[w, 3 + i]) - wp.float64(h_comp[w, 3 + i]))
    mc = mo + wp.cross(pw - c, f)
    if opposed != 0:
        nu = opposed_normals(n0, n1, n2, f0, f1, f2, a1)
        n0 = nu
        n1 = nu
        n2 = -nu
        # h_comp took F_i as the normal force: the part of it off the opposed normal is friction's
        d0 = _vec3d(contact_force[w, 0]) - f0 * n0
        d1 = _vec3d(contact_force[w, 1]) - f1 * n1
        d2 = _vec3d(contact_force[w, 2]) - f2 * n2
        f = f + d0 + d1 + d2
        mc = mc + wp.cross(p0 - c, d0) + wp.cross(p1 - c, d1) + wp.cross(p2 - c, d2)
    k1 = contact_block(rt * (p0 - c), rt * n0, f0, m_, mt)
    k2 = contact_block(rt * (p1 - c), rt * n1, f1, m_, mt)
    k3 = contact_block(rt * (p2 - c), rt * n2, f2, m_, mt)
    reg = _regularization(k1 + k2 + k3)
    fg = rt * f
    mg = rt * mc
    # along the grasp axis: the pads' total force (normal + friction) against the squeeze
    t_axis = fg[0] + f0 * wp.dot(n0, a1) + f1 * wp.dot(n1, a1) + f2 * wp.dot(n2, a1)
    c_axis = f0 * wp.abs(wp.dot(n0, a1)) + f1 * wp.abs(wp.dot(n1, a1)) + f2 * wp.abs(wp.dot(n2, a1))
    ld = vec6d(mg[0], mg[1], mg[2], t_axis, fg[1], fg[2])
    frame[w] = wp.mat33(wp.float32(r[0, 0]), wp.float32(r[0, 1]), wp.float32(r[0, 2]),
                        wp.float32(r[1, 0]), wp.float32(r[1, 1]), wp.float32(r[1, 2]),
                        wp.float32(r[2, 0]), wp.float32(r[2, 1]), wp.float32(r[2, 2]))  # fmt: skip
    for i in range(6):
        load[w, i] = wp.float32(ld[i])
    total = f0 + f1 + f2
    if total < wp.float64(min_force):
        for i in range(6):
            capacity[w, i] = 0.0
        usage[w] = wp.nan
        margin[w] = wp.nan
        worst_axis[w] = -1
        return
    worst = int(0)
    worst_share = float(-1.0)
    for i in range(6):
        cap = wp.float64(capacity[w, i])
        if i == FREE_AXIS:
            cap = c_axis
            capacity[w, i] = wp.float32(cap)
        elif with_capacity != 0 or not (cap > wp.float64(0.0)):
            cap = wp.float64(1.0) / wp.max(_gauge(k1, k2, k3, reg, _axis(i), iterations), wp.float64(1.0e-30))
            capacity[w, i] = wp.float32(cap)
        share = float(wp.abs(ld[i]) / wp.max(cap, wp.float64(1.0e-30)))
        if share > worst_share:
            worst_share = share
            worst = i
    u = wp.max(_gauge(k1, k2, k3, reg, ld, iterations), axis_share(t_axis, c_axis))
    usage[w] = wp.float32(u)
    margin[w] = wp.float32(wp.float64(1.0) - u)
    worst_axis[w] = worst


@wp.kernel
def grasp_breakaway_kernel(
    contact_point: wp.array2d[wp.vec3],  # (world_count, 3) [m] world
    contact_normal: wp.array2d[wp.vec3],  # (world_count, 3) unit, world
    force_n: wp.array2d[wp.float32],  # (world_count, 3) [N]
    preload: wp.array2d[wp.float32],  # (world_count, 6) friction wrench already carried, grasp frame [m; f]
    mu: wp.array[wp.float32],
    mu_t: wp.array[wp.float32],
    iterations: int,
    # outputs
    breakaway: wp.array2d[wp.float32],  # (world_count, 12) largest t with preload + t (+-e_a) inside, a = 0..5
):
    """Breakaway along +e_a (column 2a) and -e_a (column 2a+1) from the preload: ``min_theta t+(theta)``."""
    w = wp.tid()
    p0 = _vec3d(contact_point[w, 0])
    p1 = _vec3d(contact_point[w, 1])
    p2 = _vec3d(contact_point[w, 2])
    c = (p0 + p1 + p2) / wp.float64(3.0)
    r = grasp_frame(p0, p1, p2)
    rt = wp.transpose(r)
    m_ = wp.float64(mu[w])
    mt = wp.float64(mu_t[w])
    k1 = contact_block(rt * (p0 - c), rt * _vec3d(contact_normal[w, 0]), wp.float64(wp.max(force_n[w, 0], 0.0)), m_, mt)
    k2 = contact_block(rt * (p1 - c), rt * _vec3d(contact_normal[w, 1]), wp.float64(wp.max(force_n[w, 1], 0.0)), m_, mt)
    k3 = contact_block(rt * (p2 - c), rt * _vec3d(contact_normal[w, 2]), wp.float64(wp.max(force_n[w, 2], 0.0)), m_, mt)
    reg = _regularization(k1 + k2 + k3)
    w0 = vec6d()
    for i in range(6):
        w0[i] = wp.float64(preload[w, i])
    for a in range(6):
        if a == FREE_AXIS:
            breakaway[w, 2 * a] = wp.inf
            breakaway[w, 2 * a + 1] = wp.inf
            continue
        for sgn in range(2):
            e = _axis(a)
            if sgn == 1:
                e = -e
            breakaway[w, 2 * a + sgn] = wp.float32(-simplex_max(k1, k2, k3, reg, w0, e, 1, iterations))


@wp.kernel
def grasp_capacity_kernel(
    point_g: wp.array2d[wp.vec3],  # (world_count, 3) [m] contact points, grasp frame, from the centre
    normal_g: wp.array2d[wp.vec3],  # (world_count, 3) unit normals, grasp frame
    force_n: wp.array2d[wp.float32],  # (world_count, 3) [N]
    wrench: wp.array2d[wp.float32],  # (world_count, 6) friction wrench, grasp frame [m; f]
    mu: wp.array[wp.float32],
    mu_t: wp.array[wp.float32],
    iterations: int,
    # outputs
    capacity: wp.array2d[wp.float32],  # (world_count, 6) 1 / u(e_a)
    usage: wp.array[wp.float32],  # (world_count,) u(wrench)
):
    """The capacity and gauge on contacts given directly in the grasp frame (tests, analytic cases)."""
    w = wp.tid()
    m_ = wp.float64(mu[w])
    mt = wp.float64(mu_t[w])
    k1 = contact_block(_vec3d(point_g[w, 0]), _vec3d(normal_g[w, 0]), wp.float64(force_n[w, 0]), m_, mt)
    k2 = contact_block(_vec3d(point_g[w, 1]), _vec3d(normal_g[w, 1]), wp.float64(force_n[w, 1]), m_, mt)
    k3 = contact_block(_vec3d(point_g[w, 2]), _vec3d(normal_g[w, 2]), wp.float64(force_n[w, 2]), m_, mt)
    reg = _regularization(k1 + k2 + k3)
    for i in range(6):
        if i == FREE_AXIS:
            capacity[w, i] = wp.inf
        else:
            capacity[w, i] = wp.float32(wp.float64(1.0) / wp.max(_gauge(k1, k2, k3, reg, _axis(i), iterations), wp.float64(1.0e-30)))
    ld = vec6d()
    for i in range(6):
        ld[i] = wp.float64(wrench[w, i])
    usage[w] = wp.float32(_gauge(k1, k2, k3, reg, ld, iterations))


@wp.kernel
def grasp_torque_breakaway_kernel(
    contact_point: wp.array2d[wp.vec3],  # (world_count, 3) [m] pad points, world
    contact_normal: wp.array2d[wp.vec3],  # (world_count, 3) unit pad normals, world
    force_n: wp.array2d[wp.float32],  # (world_count, 3) [N] pad normal forces
    torque_axis: wp.array[wp.vec3],  # (world_count,) unit torque direction on the object, world
    preload: wp.array2d[wp.float32],  # (world_count, 6) friction wrench already carried, grasp frame [m; f]
    mu: wp.array[wp.float32],
    mu_t: wp.array[wp.float32],
    iterations: int,
    opposed: int,  # 1: the contact blocks use the opposed-faces normal (as grasp_margin_kernel's)
    # outputs
    capacity: wp.array[wp.float32],  # (world_count,) [N m] pure torque capacity about the axis, 1 / u(e)
    breakaway: wp.array[wp.float32],  # (world_count,) [N m] largest t with preload + t e inside (NaN: overloaded)
):
    """Capacity and breakaway of a pure torque about any axis (``e = [R^T axis; 0]`` in the grasp frame)."""
    w = wp.tid()
    p0 = _vec3d(contact_point[w, 0])
    p1 = _vec3d(contact_point[w, 1])
    p2 = _vec3d(contact_point[w, 2])
    c = (p0 + p1 + p2) / wp.float64(3.0)
    r = grasp_frame(p0, p1, p2)
    rt = wp.transpose(r)
    f0 = wp.float64(wp.max(force_n[w, 0], 0.0))
    f1 = wp.float64(wp.max(force_n[w, 1], 0.0))
    f2 = wp.float64(wp.max(force_n[w, 2], 0.0))
    n0 = _vec3d(contact_normal[w, 0])
    n1 = _vec3d(contact_normal[w, 1])
    n2 = _vec3d(contact_normal[w, 2])
    if opposed != 0:
        nu = opposed_normals(n0, n1, n2, f0, f1, f2, wp.vec3d(r[0, 0], r[1, 0], r[2, 0]))
        n0 = nu
        n1 = nu
        n2 = -nu
    m_ = wp.float64(mu[w])
    mt = wp.float64(mu_t[w])
    k1 = contact_block(rt * (p0 - c), rt * n0, f0, m_, mt)
    k2 = contact_block(rt * (p1 - c), rt * n1, f1, m_, mt)
    k3 = contact_block(rt * (p2 - c), rt * n2, f2, m_, mt)
    reg = _regularization(k1 + k2 + k3)
    a = rt * wp.normalize(_vec3d(torque_axis[w]))
    e = vec6d(a[0], a[1], a[2], wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    capacity[w] = wp.float32(wp.float64(1.0) / wp.max(_gauge(k1, k2, k3, reg, e, iterations), wp.float64(1.0e-30)))
    w0 = vec6d()
    for i in range(6):
        w0[i] = wp.float64(preload[w, i])
    if _gauge(k1, k2, k3, reg, w0, iterations) >= wp.float64(1.0):
        breakaway[w] = wp.nan
    else:
        breakaway[w] = wp.float32(-simplex_max(k1, k2, k3, reg, w0, e, 1, iterations))
