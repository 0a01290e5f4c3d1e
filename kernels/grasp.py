"""Grasp-model kernel, paper eqs. (20)-(21): grasp matrix and internal/external contact forces.

Launched by :class:`wamhand_warp.control.grasp.GraspModel`. One thread per world (``dim=world_count``).
"""

import warp as wp

from wamhand_warp.kernels.spatial import det_normalized_sym33, skew

__all__: list[str] = []

#: Fingertip contacts per world (finger 1, finger 2, thumb).
CONTACT_COUNT = 3


@wp.kernel
def project_contact_forces_kernel(
    object_position: wp.array[wp.vec3],  # (world_count,) [m] object reference point, world
    contact_point: wp.array2d[wp.vec3],  # (world_count, 3) [m] fingertip contact points, world
    contact_normal: wp.array2d[wp.vec3],  # (world_count, 3) unit, from the finger into the object
    force_n: wp.array2d[wp.float32],  # (world_count, 3) [N] measured normal force of finger on object
    rank_tol: float,  # full rank when det(P)/(tr(P)/3)^3 > rank_tol
    pinv_cutoff: float,  # rank-deficient branch: eigenvalues of P below pinv_cutoff*tr(P)/3 are dropped
    # outputs
    grasp_matrix: wp.array3d[wp.float32],  # (world_count, 6, 9) G(r_o) of eq. (21)
    f_internal: wp.array2d[wp.vec3],  # (world_count, 3) [N] f_cI = (I - G^+ G) f_c, per contact
    f_external: wp.array2d[wp.vec3],  # (world_count, 3) [N] f_cE = G^+ G f_c, per contact
    f_internal_n: wp.array2d[wp.float32],  # (world_count, 3) [N] n_i . f_cI,i
    quality: wp.array[wp.float32],  # (world_count,) det(P)/(tr(P)/3)^3 in [0, 1]
    full_rank: wp.array[wp.int32],  # (world_count,) 1 when rank G = 6
):
    """Build ``G(r_o) = [G_1 G_2 G_3]``, ``G_i = [I3; S(r_oi)]`` (eq. 21) and split ``f_c = f_cE + f_cI``.

    ``f_c,i = force_n_i * n_i`` (hard-finger contacts, only normal forces are measured).
    ``f_cE = G^T (G G^T)^+ G f_c`` is the projection on ``range(G^T)``, ``f_cI = f_c - f_cE`` the
    null-space part, so ``G f_cI = 0``. The projection does not depend on the moment reference point
    (moving it multiplies ``G`` by an invertible 6x6 matrix), so it is computed about the contact
    centroid ``c``, where ``G G^T = blockdiag(3 I3, P)`` with ``P = sum_i (|d_i|^2 I3 - d_i d_i^T)``,
    ``d_i = r_i - c``: then ``f_cE,i = u/3 + b x d_i``, ``u = sum f_i``, ``P b = sum d_i x f_i``.
    ``rank G = 3 + rank P``; ``P`` is singular exactly when the contacts are collinear. When
    ``quality <= rank_tol`` the 3x3 inverse would amplify float32 noise, so the pseudo-inverse of
    ``P`` comes from its eigendecomposition with small eigenvalues dropped.
    """
    w = wp.tid()
    po = object_position[w]

    c = wp.vec3(0.0)
    for i in range(CONTACT_COUNT):
        c += contact_point[w, i] - po
    c = c / float(CONTACT_COUNT)

    p = wp.mat33(0.0)
    u = wp.vec3(0.0)
    v = wp.vec3(0.0)
    ident = wp.identity(n=3, dtype=float)
    for i in range(CONTACT_COUNT):
        r = contact_point[w, i] - po
        d = r - c
        f = force_n[w, i] * contact_normal[w, i]
        p += wp.dot(d, d) * ident - wp.outer(d, d)
        u += f
        v += wp.cross(d, f)
        s = skew(r)
        for a in range(3):
            for b in range(3):
                val = float(0.0)
                if a == b:
                    val = 1.0
                grasp_matrix[w, a, 3 * i + b] = val
                grasp_matrix[w, 3 + a, 3 * i + b] = s[a, b]

    q = det_normalized_sym33(p)
    quality[w] = q
    bvec = wp.vec3(0.0)
    if q > rank_tol:
        full_rank[w] = 1
        bvec = wp.inverse(p) * v
    else:
        full_rank[w] = 0
        evecs, evals = wp.eig3(p)
        cut = pinv_cutoff * (p[0, 0] + p[1, 1] + p[2, 2]) / 3.0
        for k in range(3):
            if evals[k] > cut:
                e = wp.vec3(evecs[0, k], evecs[1, k], evecs[2, k])
                bvec += (wp.dot(e, v) / evals[k]) * e

    a0 = u / float(CONTACT_COUNT)
    for i in range(CONTACT_COUNT):
        d = contact_point[w, i] - po - c
        n = contact_normal[w, i]
        f = force_n[w, i] * n
        fe = a0 + wp.cross(bvec, d)
        fi = f - fe
        f_external[w, i] = fe
        f_internal[w, i] = fi
        f_internal_n[w, i] = wp.dot(n, fi)
