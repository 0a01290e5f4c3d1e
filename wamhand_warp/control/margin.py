"""The grasp's margin: its friction wrench capacity and the share of it the carried load uses.

Owns :class:`GraspMargin` (the batched block, kernels in :mod:`wamhand_warp.kernels.margin`) and its
NumPy float64 reference (:func:`gauge_reference`, :func:`breakaway_reference`, :func:`margin_reference`),
which solves the same problems by an independent method (a primal interior-point method on the
second-order cones instead of the kernel's dual golden-section search).

Inputs are what the controller senses (see :mod:`wamhand_warp.control.controller`): the pad contact
points and normals (FK of the measured joints + tactile centre of pressure), the tactile normal forces
``f_n,i``, the F/T reading ``h_h`` (with its tare ``wrench_offset`` added back) and the hand-dynamics
compensation ``h_comp``; plus the contact model's ``mu`` and ``mu_t`` (:mod:`wamhand_warp.model.contact_model`).

Grasp frame: ``a1`` the grasp axis (thumb contact minus the midpoint of fingers 1 and 2), ``a2`` the
finger-separation axis (finger 1 -> finger 2, orthogonal to ``a1``), ``a3 = a1 x a2``; centre ``c`` the
mean of the three contact points. Wrenches are ``[moment about c; force]`` in these axes, so the six
"axes" of :data:`AXIS_NAMES` are the torques about ``a1, a2, a3`` and the forces along them.

Load: with the sign conventions of ERRATA item 7 (``h_h`` and ``h_comp`` are wrenches of the hand on the
arm, ``h_comp`` contains the normal contact forces ``f_n n`` and the hand's own weight),
``h_h_raw - h_comp`` is the wrench the object exerts on the hand through friction; the friction wrench
the pads apply to the object is its negative, moved from W's origin to ``c``. It includes the object's
weight (the untared reading is used) and whatever the table or the person adds. With ``normals="opposed"``
(the default) the normal-force part is taken along the grasp's opposed-faces normal instead of the sensed
normals, whose common tilt of a few degrees otherwise moves ~sin(tilt) of the squeeze into the load
(kernels/margin.py).

Capacity: each pad's friction (tangential ``t_i``, torsion ``tau_i`` about its normal) lies in
MuJoCo's condim-4 elliptic cone ``|t_i|^2/mu^2 + tau_i^2/mu_t^2 <= f_n,i^2`` at the measured normal
force (the force controller holds ``f_n``; the normal-force part of the contact wrench is internal).
The share in use of a wrench ``w`` is the gauge ``u(w) = min { max_i |y_i| : A y = w }`` of the set of
friction wrenches (``y_i`` the cone variables scaled to the unit ball); ``margin = 1 - u(load)``
(<= 0: the load exceeds what friction can carry at these normal forces). The capacity about/along axis
``a`` is ``1 / u(e_a)`` (pure wrench); the breakaway from a preload ``w0`` along ``e`` is
``max { t : u(w0 + t e) <= 1 }`` (what a slow torque ramp on the held object measures, gravity included).
The worst axis is the one with the largest ``|load_a| / capacity_a``. The force along the grasp axis is
the normal forces' (friction cannot carry it): its load is the pads' total force along ``a1``, its
capacity the squeeze ``sum_i f_n,i |n_i . a1|`` (a side unloads when the load reaches it), and the
margin is ``1 - max(u(load), |T| / C)``.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from wamhand_warp.kernels import margin as k
from wamhand_warp.model.names import GRASP_AXIS_NAMES

__all__ = [
    "AXIS_NAMES",
    "GraspMargin",
    "breakaway_reference",
    "capacity_reference",
    "axis_capacity_reference",
    "friction_matrix",
    "gauge_reference",
    "grasp_frame_reference",
    "load_reference",
    "margin_reference",
    "opposed_normals_reference",
    "usage_reference",
]

#: The six grasp-frame directions, in the order of ``load`` / ``capacity`` columns.
AXIS_NAMES = GRASP_AXIS_NAMES
#: Golden-section steps per level of the kernel's dual search (0.618^n of the simplex: 24 -> 1e-5).
DEFAULT_ITERATIONS = 24
#: Normals of the load and the contact blocks: "opposed" (the grasp's opposed-faces normal, robust to a
#: common tilt of the sensed normals; kernels/margin.py) or "sensed" (the controller's, as they are).
NORMALS = ("opposed", "sensed")
#: Total tactile normal force below which there is no grasp to measure [N].
MIN_GRASP_FORCE = 0.5


# --------------------------------------------------------------------------------------------------
# NumPy float64 reference (primal interior point on the second-order cones)
# --------------------------------------------------------------------------------------------------


def grasp_frame_reference(points: np.ndarray) -> np.ndarray:
    """(3, 3) columns a1, a2, a3 of the grasp frame from the (3, 3) contact points (fingers 1, 2, thumb)."""
    p = np.asarray(points, dtype=np.float64)
    a1 = p[2] - 0.5 * (p[0] + p[1])
    a1 /= np.linalg.norm(a1)
    d = p[1] - p[0]
    a2 = d - (d @ a1) * a1
    a2 /= np.linalg.norm(a2)
    return np.stack([a1, a2, np.cross(a1, a2)], axis=1)


def friction_matrix(points_g, normals_g, force_n, mu: float, mu_t: float) -> np.ndarray:
    """(6, 9) map from the scaled cone variables (per pad: two tangential, one torsion; unit ball) to
    the friction wrench ``[moment about the origin; force]``, grasp-frame components."""
    a = np.zeros((6, 9))
    for i, (r, n, f) in enumerate(zip(np.asarray(points_g, float), np.asarray(normals_g, float), np.asarray(force_n, float))):
        n = n / np.linalg.norm(n)
        e = np.eye(3)[int(np.argmin(np.abs(n)))]
        u = np.cross(n, e)
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        f = max(float(f), 0.0)
        for j, t in enumerate((u, v)):
            a[:3, 3 * i + j] = mu * f * np.cross(r, t)
            a[3:, 3 * i + j] = mu * f * t
        a[:3, 3 * i + 2] = mu_t * f * n
    return a


def _socp_min(c, b, bm, d, g, x0, tol=1e-10, max_outer=40):
    """min c.x s.t. |b_i + B_i x| <= d.x + g_i (all i), from the strictly feasible ``x0``: log-barrier
    path following with damped Newton steps (float64). Returns x."""
    x = np.array(x0, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)  # (m, 3)
    bm = np.asarray(bm, dtype=np.float64)  # (m, 3, n)
    g = np.asarray(g, dtype=np.float64)  # (m,)
    m = b.shape[0]
    dd = np.outer(d, d)
    btb = np.einsum("mki,mkj->mij", bm, bm)

    def value(x, t):
        y = b + bm @ x
        s = d @ x + g
        q = s * s - np.einsum("mk,mk->m", y, y)
        if np.any(q <= 0) or np.any(s <= 0):
            return math.inf
        return t * (c @ x) - np.sum(np.log(q))

    t = 10.0 * m / abs(c @ x) if abs(c @ x) > 1e-9 else 10.0 * m
    for _ in range(max_outer):
        for _ in range(50):
            y = b + bm @ x
            s = d @ x + g
            q = s * s - np.einsum("mk,mk->m", y, y)
            gq = 2 * s[:, None] * d[None] - 2 * np.einsum("mki,mk->mi", bm, y)
            grad = t * c - (gq / q[:, None]).sum(axis=0)
            hess = np.einsum("mi,mj->ij", gq / q[:, None], gq / q[:, None]) - ((2 * dd[None] - 2 * btb) / q[:, None, None]).sum(axis=0)
            hess = hess + 1e-14 * np.eye(len(x)) * max(1.0, np.abs(hess).max())
            step = -np.linalg.solve(hess, grad)
            dec = -grad @ step
            if dec < 1e-12:
                break
            a, f0 = 1.0, value(x, t)
            while a > 1e-12:
                xn = x + a * step
                if value(xn, t) <= f0 - 0.25 * a * dec:
                    break
                a *= 0.5
            if a <= 1e-12:
                break
            x = xn
        if m / t < tol * max(abs(c @ x), 1e-300):
            break
        t *= 20.0
    return x


def _split(a, w):
    """Particular solution and null space of ``A y = w``; ``None`` if ``w`` is not in range(A)."""
    u, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > 1e-12 * max(s[0], 1e-300)))
    yp = np.linalg.pinv(a, rcond=1e-12) @ w
    if np.linalg.norm(a @ yp - w) > 1e-9 * max(np.linalg.norm(w), 1e-300):
        return None
    return yp, vt[rank:].T


#: Rows of the friction wrench that friction must supply: all but the force along the grasp axis
#: (:data:`wamhand_warp.kernels.margin.FREE_AXIS`), which the normal forces carry.
KEPT_ROWS = tuple(i for i in range(6) if i != 3)


def gauge_reference(a: np.ndarray, w: np.ndarray) -> float:
    """``min max_i |y_i| s.t. A y = w`` (the share of capacity ``w`` uses; the free axis's row dropped);
    ``inf`` if ``A y = w`` has no solution."""
    w = np.asarray(w, dtype=np.float64)[list(KEPT_ROWS)]
    a = np.asarray(a, dtype=np.float64)[list(KEPT_ROWS)]
    sp = _split(a, w)
    if sp is None:
        return math.inf
    yp, null = sp
    k_ = null.shape[1]
    b = [yp[3 * i : 3 * i + 3] for i in range(3)]
    bm = [np.hstack([null[3 * i : 3 * i + 3], np.zeros((3, 1))]) for i in range(3)]
    dvec = np.zeros(k_ + 1)
    dvec[-1] = 1.0
    s0 = max(np.linalg.norm(bi) for bi in b) * 1.5 + 1e-9 * max(1.0, np.linalg.norm(yp))
    x0 = np.zeros(k_ + 1)
    x0[-1] = s0
    x = _socp_min(dvec, b, bm, dvec, [0.0, 0.0, 0.0], x0)
    return float(max(np.linalg.norm(b[i] + bm[i] @ x) for i in range(3)))


def breakaway_reference(a: np.ndarray, w0: np.ndarray, e: np.ndarray) -> float:
    """``max t s.t. u(w0 + t e) <= 1`` (``nan`` when ``u(w0) >= 1``)."""
    if gauge_reference(a, w0) >= 1.0:
        return math.nan
    rows = list(KEPT_ROWS)
    w0 = np.asarray(w0, dtype=np.float64)[rows]
    e = np.asarray(e, dtype=np.float64)[rows]
    a = np.asarray(a, dtype=np.float64)[rows]
    u, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > 1e-12 * s[0]))
    null = vt[rank:].T
    pinv = np.linalg.pinv(a, rcond=1e-12)
    y0, ye = pinv @ w0, pinv @ e
    k_ = null.shape[1]
    # a strictly feasible start: the gauge's minimiser for w0 (its share < 1), t = 0
    b = [y0[3 * i : 3 * i + 3] for i in range(3)]
    bm_g = [np.hstack([null[3 * i : 3 * i + 3], np.zeros((3, 1))]) for i in range(3)]
    dvec = np.zeros(k_ + 1)
    dvec[-1] = 1.0
    s0 = max(np.linalg.norm(bi) for bi in b) * 1.5 + 1e-9
    xg = _socp_min(dvec, b, bm_g, dvec, [0.0] * 3, np.r_[np.zeros(k_), s0])
    x0 = np.r_[xg[:k_], 0.0]
    bm = [np.hstack([null[3 * i : 3 * i + 3], ye[3 * i : 3 * i + 3, None]]) for i in range(3)]
    cvec = np.zeros(k_ + 1)
    cvec[-1] = -1.0
    x = _socp_min(cvec, b, bm, np.zeros(k_ + 1), [1.0] * 3, x0)
    return float(x[-1])


def capacity_reference(points_g, normals_g, force_n, mu: float, mu_t: float) -> np.ndarray:
    """(6,) pure capacity ``1 / u(e_a)`` about / along each grasp axis (:data:`AXIS_NAMES`)."""
    a = friction_matrix(points_g, normals_g, force_n, mu, mu_t)
    return np.array([math.inf if i not in KEPT_ROWS else 1.0 / gauge_reference(a, np.eye(6)[i]) for i in range(6)])


def opposed_normals_reference(normals, force_n, a1) -> np.ndarray:
    """(3, 3) opposed-faces normals: ``u = normalize(f1 n1 + f2 n2 - f3 n3)`` for the fingers, ``-u`` for
    the thumb (``a1`` where the forces vanish)."""
    n = np.asarray(normals, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    u = f[0] * n[0] + f[1] * n[1] - f[2] * n[2]
    u = np.asarray(a1, dtype=np.float64) if np.linalg.norm(u) < 1e-9 else u / np.linalg.norm(u)
    return np.stack([u, u, -u])


def axis_capacity_reference(normals_g, force_n) -> float:
    """Capacity ``C = sum_i f_n,i |n_i . a1|`` of the grasp axis (grasp-frame normals)."""
    n = np.asarray(normals_g, dtype=np.float64)
    return float(np.sum(np.maximum(np.asarray(force_n, float), 0.0) * np.abs(n[:, 0])))


def load_reference(contact_point, contact_normal, force_n, h_h, wrench_offset, h_comp, palm_position,
                   contact_force=None, opposed: bool = False) -> dict:
    """The load of :class:`GraspMargin` in float64: ``frame`` (3, 3), ``load`` (6,; its grasp-axis entry
    the pads' total force along it), and the grasp-frame ``points`` / ``normals`` (3, 3) and ``force_n``
    (3,) the capacity uses. ``opposed``: the normal-force part along :func:`opposed_normals_reference`
    (``contact_force``, the normal force vectors ``h_comp`` used, then required)."""
    p = np.asarray(contact_point, dtype=np.float64)
    c = p.mean(axis=0)
    r = grasp_frame_reference(p)
    fn = np.maximum(np.asarray(force_n, float), 0.0)
    nrm_w = np.asarray(contact_normal, float)
    raw = np.asarray(h_h, float) + np.asarray(wrench_offset, float) - np.asarray(h_comp, float)
    f, m_w = -raw[:3], -raw[3:]
    m_c = m_w + np.cross(np.asarray(palm_position, float) - c, f)
    if opposed:
        nrm_w = opposed_normals_reference(nrm_w, fn, r[:, 0])
        d = np.asarray(contact_force, float) - fn[:, None] * nrm_w
        f = f + d.sum(axis=0)
        m_c = m_c + np.cross(p - c, d).sum(axis=0)
    load = np.r_[r.T @ m_c, r.T @ f]
    nrm = nrm_w @ r
    load[3] = load[3] + float(np.sum(fn * nrm[:, 0]))
    return {"frame": r, "load": load, "points": (p - c) @ r, "normals": nrm, "force_n": fn}


def usage_reference(points_g, normals_g, force_n, load, mu: float, mu_t: float) -> float:
    """``max(u_friction(load), |T| / C)`` (capped at the kernel's ``USAGE_CAP``)."""
    a = friction_matrix(points_g, normals_g, force_n, mu, mu_t)
    cap = axis_capacity_reference(normals_g, force_n)
    u_axis = min(abs(load[3]) / cap, k.USAGE_CAP) if cap > 0 else k.USAGE_CAP
    return min(max(gauge_reference(a, load), u_axis), k.USAGE_CAP)


def margin_reference(contact_point, contact_normal, force_n, h_h, wrench_offset, h_comp, palm_position,
                     mu: float, mu_t: float, contact_force=None, opposed: bool = False) -> dict:
    """One world of :class:`GraspMargin` in float64 (inputs as the kernel's rows, world components; see
    :func:`load_reference`). Returns ``frame`` (3, 3), ``load`` (6,), ``capacity`` (6,), ``usage``,
    ``margin``, ``worst_axis``."""
    g = load_reference(contact_point, contact_normal, force_n, h_h, wrench_offset, h_comp, palm_position,
                       contact_force, opposed)  # fmt: skip
    out = {"frame": g["frame"], "load": g["load"]}
    if g["force_n"].sum() < MIN_GRASP_FORCE:
        out.update(capacity=np.zeros(6), usage=math.nan, margin=math.nan, worst_axis=-1)
        return out
    cap = capacity_reference(g["points"], g["normals"], g["force_n"], mu, mu_t)
    cap[3] = axis_capacity_reference(g["normals"], g["force_n"])
    u = usage_reference(g["points"], g["normals"], g["force_n"], g["load"], mu, mu_t)
    out.update(capacity=cap, usage=u, margin=1.0 - u, worst_axis=int(np.argmax(np.abs(g["load"]) / cap)))
    return out


# --------------------------------------------------------------------------------------------------
# the batched block
# --------------------------------------------------------------------------------------------------


class GraspMargin:
    """Batched grasp margin of every world from the controller's sensed contacts and wrenches.

    Args:
        world_count: number of worlds.
        mu: sliding coefficient pad/object, scalar or (world_count,) (the contact model's).
        device: Warp device.
        iterations: golden-section steps per level of the dual search.
        normals: :data:`NORMALS` ("opposed": the load free of a common tilt of the sensed normals).

    Outputs (overwritten by :meth:`step`): ``frame`` (world_count,) mat33 grasp axes (columns, world);
    ``load`` (world_count, 6) friction wrench on the object, grasp frame [N m x3, N x3];
    ``capacity`` (world_count, 6) pure capacity about / along each axis; ``usage``, ``margin``
    (world_count,) (NaN without a grasp); ``worst_axis`` (world_count,) int32 (-1 without a grasp).
    """

    def __init__(self, world_count: int, *, mu=0.8, device=None, iterations: int = DEFAULT_ITERATIONS,
                 normals: str = "opposed") -> None:
        if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
        if normals not in NORMALS:
            raise ValueError(f"normals: expected one of {', '.join(NORMALS)}, got {normals!r}")
        self.normals = normals
        if isinstance(iterations, bool) or not isinstance(iterations, int) or not 4 <= iterations <= 60:
            raise ValueError(f"iterations: expected an integer 4..60, got {iterations!r}")
        self.world_count = w = world_count
        self.device = d = wp.get_device(device)
        self.iterations = iterations
        self.mu = wp.zeros(w, dtype=wp.float32, device=d)
        self.mu_t = wp.zeros(w, dtype=wp.float32, device=d)
        self.set_friction(mu)
        self.frame = wp.zeros(w, dtype=wp.mat33, device=d)
        self.load = wp.zeros((w, 6), dtype=wp.float32, device=d)
        self.capacity = wp.zeros((w, 6), dtype=wp.float32, device=d)
        self.usage = wp.full(w, math.nan, dtype=wp.float32, device=d)  # NaN until the first step
        self.margin = wp.full(w, math.nan, dtype=wp.float32, device=d)
        self.worst_axis = wp.full(w, -1, dtype=wp.int32, device=d)
        self.breakaway = wp.zeros((w, 12), dtype=wp.float32, device=d)

    def set_friction(self, mu) -> None:
        """Per-world sliding coefficient (scalar or (world_count,)); ``mu_t`` follows the contact model."""
        from wamhand_warp.model.contact_model import torsional_coefficient

        a = np.broadcast_to(np.asarray(mu, dtype=np.float64), (self.world_count,))
        if not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise ValueError(f"mu: expected finite values > 0, got {a.tolist()}")
        self.mu.assign(a.astype(np.float32))
        self.mu_t.assign(np.array([torsional_coefficient(float(x)) for x in a], dtype=np.float32))

    def step_arrays(self, contact_point, contact_normal, force_n, contact_force, h_h, wrench_offset, h_comp,
                    palm_pose, with_capacity: bool = True) -> None:
        """One launch over all worlds from explicit arrays (shapes as in the kernel). ``with_capacity=False``
        updates the load, the share in use and the margin only (1 of the 6 searches), and rates the worst
        axis against the last capacities (recomputed anyway where there are none yet)."""
        wp.launch(
            k.grasp_margin_kernel, dim=self.world_count,
            inputs=[contact_point, contact_normal, force_n, contact_force, h_h, wrench_offset, h_comp, palm_pose,
                    self.mu, self.mu_t, float(MIN_GRASP_FORCE), int(self.iterations), int(bool(with_capacity)),
                    int(self.normals == "opposed")],
            outputs=[self.frame, self.load, self.capacity, self.usage, self.margin, self.worst_axis],
            device=self.device,
        )  # fmt: skip

    def step(self, controller, with_capacity: bool = True) -> None:
        """From an :class:`~wamhand_warp.control.controller.ArmHandController`'s sensed state."""
        self.step_arrays(controller.contact_point, controller.contact_normal, controller._force_n,
                         controller._contact_force, controller.h_h, controller.wrench_offset, controller.h_comp,
                         controller.hand_model.palm_pose, with_capacity)  # fmt: skip

    def step_breakaway(self, controller, preload=None) -> wp.array:
        """Breakaway along +-each axis from ``preload`` (default the current ``load``): (world_count, 12),
        column ``2a`` along ``+e_a``, ``2a + 1`` along ``-e_a``."""
        wp.launch(
            k.grasp_breakaway_kernel, dim=self.world_count,
            inputs=[controller.contact_point, controller.contact_normal, controller._force_n,
                    self.load if preload is None else preload, self.mu, self.mu_t, int(self.iterations)],
            outputs=[self.breakaway], device=self.device,
        )  # fmt: skip
        return self.breakaway

    def torque_breakaway(self, contact_point, contact_normal, force_n, torque_axis, preload=None) -> tuple:
        """Pure torque capacity ``1 / u(e)`` and breakaway from ``preload`` (default the current
        ``load``) about a world torque axis per world (``torque_axis`` (world_count, 3)), at the given pad
        points / normals / forces (the controller's, or :class:`~wamhand_warp.control.true_margin.TrueGraspMargin`'s
        engine pads); the normals as this block's ``normals``. Returns two (world_count,) float64 arrays [N m]."""
        axis = np.asarray(torque_axis, dtype=np.float32).reshape(self.world_count, 3)
        cap = wp.zeros(self.world_count, dtype=wp.float32, device=self.device)
        brk = wp.zeros(self.world_count, dtype=wp.float32, device=self.device)
        wp.launch(
            k.grasp_torque_breakaway_kernel, dim=self.world_count,
            inputs=[contact_point, contact_normal, force_n, wp.array(axis, dtype=wp.vec3, device=self.device),
                    self.load if preload is None else preload, self.mu, self.mu_t, int(self.iterations),
                    int(self.normals == "opposed")],
            outputs=[cap, brk], device=self.device,
        )  # fmt: skip
        return cap.numpy().astype(np.float64), brk.numpy().astype(np.float64)
