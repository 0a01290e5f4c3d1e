"""Grasp model, paper eqs. (20)-(21): grasp matrix, internal forces, desired internal forces.

Sign conventions (``paper/ERRATA.md`` item 7): ``f_c,i`` is the force of finger ``i`` on the object,
world components; contact normals point from the finger into the object, so a pressing finger has
``f_c,i . n_i > 0``. The object obeys (20), ``B_o v_o_dot + C v_o + g_o = G f_c - h_e``. The *external
wrench* ``w_ext`` of this module is everything but the fingers acting on the object, ``w_ext = -g_o -
h_e`` (gravity, environment), as ``[force; moment about the object reference point]``; a static grasp
balances it: ``G f_c + w_ext = 0``, i.e. ``G f_c = -w_ext``.

Set-up (NumPy, plan time): :func:`grasp_matrix`, :func:`grasp_rank`, :func:`internal_projector`,
:func:`friction_pyramid`, :func:`optimize_grasp_forces`. Per step (Warp, all worlds in one launch):
:class:`GraspModel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from wamhand_warp.config import Bounds, check_fields

__all__ = [
    "CASE_STUDY_CONTACT_NORMALS",
    "CASE_STUDY_CONTACT_POINTS",
    "GraspCfg",
    "GraspModel",
    "friction_pyramid",
    "grasp_matrix",
    "grasp_rank",
    "internal_projector",
    "optimize_grasp_forces",
]

CONTACT_COUNT = 3
_BOX_HALF = 0.05  # the case study's object: a 0.1 m box
_FINGER_HALF_GAP = 0.025  # fingers 1 and 2 side by side, symmetric about the thumb's line

#: Case-study grasp in the object frame [m]: fingers 1 and 2 on the -x face, the thumb opposite on
#: the +x face, symmetric about the object centre (the reference point).
CASE_STUDY_CONTACT_POINTS = (
    (-_BOX_HALF, _FINGER_HALF_GAP, 0.0),
    (-_BOX_HALF, -_FINGER_HALF_GAP, 0.0),
    (_BOX_HALF, 0.0, 0.0),
)
#: Contact normals of the case-study grasp, unit, from the finger into the object.
CASE_STUDY_CONTACT_NORMALS = ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0))


# --------------------------------------------------------------------------------------------------
# NumPy set-up helpers
# --------------------------------------------------------------------------------------------------


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def grasp_matrix(points: np.ndarray) -> np.ndarray:
    """Return ``G(r_o) = [G_1 ... G_nc]``, ``G_i = [I3; S(r_oi)]`` of eq. (21).

    Args:
        points: contact points relative to the object reference point [m], shape (n_c, 3).

    Returns:
        The (6, 3 n_c) grasp matrix (float64); ``G f`` is the wrench ``[force; moment]`` of the contact
        forces ``f`` (stacked, shape (3 n_c,)) about the reference point.
    """
    r = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    g = np.zeros((6, 3 * len(r)))
    for i, ri in enumerate(r):
        g[:3, 3 * i : 3 * i + 3] = np.eye(3)
        g[3:, 3 * i : 3 * i + 3] = _skew(ri)
    return g


def grasp_rank(g: np.ndarray, rtol: float = 1e-9) -> int:
    """Return the numerical rank of ``g``: singular values above ``rtol`` times the largest (SVD)."""
    s = np.linalg.svd(np.asarray(g, dtype=np.float64), compute_uv=False)
    return int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0


def internal_projector(g: np.ndarray) -> np.ndarray:
    """Return ``I - G^+ G``, the projector on the internal forces (null space of ``G``)."""
    g = np.asarray(g, dtype=np.float64)
    return np.eye(g.shape[1]) - np.linalg.pinv(g) @ g


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def friction_pyramid(
    normals: np.ndarray, *, mu: float, facets: int, margin: float, min_normal_force: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(C, d)`` with ``C f <= d`` the linearized friction cones with margin, ``f`` stacked.

    Each contact gets ``facets`` half-spaces ``t_j . f <= mu_eff cos(pi/facets) (n . f)``,
    ``t_j = cos(2 pi j/facets) t_1 + sin(2 pi j/facets) t_2``, with ``mu_eff = (1 - margin) mu``: the
    pyramid is inscribed in the cone of friction ``mu_eff``, itself inside the true cone ``mu``. One
    more row keeps the contact: ``n . f >= min_normal_force``.
    """
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    nc = len(nrm)
    c_eff = (1.0 - margin) * mu * math.cos(math.pi / facets)
    rows, rhs = [], []
    for i, n in enumerate(nrm):
        n = n / np.linalg.norm(n)
        t1, t2 = _tangent_basis(n)
        for j in range(facets):
            th = 2.0 * math.pi * j / facets
            row = np.zeros(3 * nc)
            row[3 * i : 3 * i + 3] = math.cos(th) * t1 + math.sin(th) * t2 - c_eff * n
            rows.append(row)
            rhs.append(0.0)
        row = np.zeros(3 * nc)
        row[3 * i : 3 * i + 3] = -n
        rows.append(row)
        rhs.append(-min_normal_force)
    return np.array(rows), np.array(rhs)


def _nnls(a: np.ndarray, b: np.ndarray, tol: float = 1e-12, max_iter: int = 500) -> np.ndarray:
    """Solve ``min |a x - b|, x >= 0`` by the Lawson-Hanson active-set method (finite termination)."""
    m, n = a.shape
    x = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    scale = max(1.0, float(np.abs(a).max()) * float(np.abs(b).max()))
    for _ in range(max_iter):
        wgrad = a.T @ (b - a @ x)
        free = ~passive
        if not free.any() or wgrad[free].max() <= tol * scale:
            return x
        j = int(np.argmax(np.where(free, wgrad, -np.inf)))
        passive[j] = True
        for _ in range(max_iter):
            z = np.zeros(n)
            z[passive] = np.linalg.lstsq(a[:, passive], b, rcond=None)[0]
            if np.all(z[passive] > tol):
                x = z
                break
            neg = passive & (z <= tol)
            alpha = float(np.min(x[neg] / (x[neg] - z[neg])))
            x = x + alpha * (z - x)
            passive &= x > tol
            x[~passive] = 0.0
        else:  # pragma: no cover - Lawson-Hanson terminates in finitely many steps
            break
    raise RuntimeError("nnls: no convergence")


def optimize_grasp_forces(
    points: np.ndarray,
    normals: np.ndarray,
    external_wrench: np.ndarray,
    *,
    mu: float,
    facets: int = 8,
    margin: float = 0.2,
    min_normal_force: float = 1.0,
) -> np.ndarray:
    """Grasp-force optimization: the least-squeezing contact forces that balance ``w_ext`` in the cones.

    Solves ``min 1/2 |f|^2  s.t.  G f = -w_ext,  C f <= d`` (:func:`friction_pyramid`). With
    ``f = f_0 + N z``, ``f_0 = -G^+ w_ext`` and ``N`` an orthonormal basis of ``null(G)``, the cost is
    ``1/2 |f_0|^2 + 1/2 |z|^2`` (``f_0`` is orthogonal to ``null(G)``), so the problem is the least-
    distance program ``min |z|  s.t.  C N z <= d - C f_0``, solved exactly by Lawson and Hanson's LDP
    algorithm (*Solving Least Squares Problems*, 1974, ch. 23) through one non-negative least-squares
    problem (active set, finite termination). Plan-time NumPy, no SciPy.

    Args:
        points: contact points relative to the object reference point [m], shape (n_c, 3).
        normals: unit contact normals, from the finger into the object, shape (n_c, 3).
        external_wrench: ``w_ext`` on the object, ``[force N; moment N m about the reference point]``,
            shape (6,), same frame as ``points``.
        mu: Coulomb friction coefficient, > 0.
        facets: sides of each linearized (inscribed) friction pyramid, >= 3.
        margin: fraction in [0, 1) taken off ``mu`` to stay away from slipping.
        min_normal_force: least normal force per contact [N], >= 0.

    Returns:
        Contact forces of the fingers on the object [N], shape (n_c, 3).

    Raises:
        ValueError: if ``w_ext`` is outside the range of ``G`` or cannot be balanced inside the cones.
    """
    g = grasp_matrix(points)
    w = np.asarray(external_wrench, dtype=np.float64).reshape(6)
    f0 = -np.linalg.pinv(g) @ w
    if np.linalg.norm(g @ f0 + w) > 1e-9 * max(1.0, np.linalg.norm(w)):
        raise ValueError(
            f"external_wrench: {w.tolist()} is not in the range of the grasp matrix (rank "
            f"{grasp_rank(g)}): no contact forces balance it"
        )
    _, s, vt = np.linalg.svd(g)
    rank = int(np.sum(s > 1e-9 * s[0]))
    nul = vt[rank:].T  # (3 n_c, 3 n_c - rank), orthonormal
    c, d = friction_pyramid(normals, mu=mu, facets=facets, margin=margin, min_normal_force=min_normal_force)
    if nul.shape[1] == 0:
        f = f0
    else:
        # LDP: min |z| s.t. E z >= h with E = -C N, h = C f0 - d.
        e = -c @ nul
        h = c @ f0 - d
        scale = max(1.0, float(np.abs(h).max()))
        a = np.vstack([e.T, h[None, :] / scale])
        b = np.zeros(a.shape[0])
        b[-1] = 1.0
        uvec = _nnls(a, b)
        res = a @ uvec - b
        if np.linalg.norm(res) < 1e-10 or abs(res[-1]) < 1e-12:
            raise ValueError(
                f"external_wrench: {w.tolist()} cannot be balanced inside the friction cones "
                f"(mu={mu}, margin={margin}, min_normal_force={min_normal_force})"
            )
        z = -res[:-1] / res[-1] * scale
        f = f0 + nul @ z
    if np.any(c @ f > d + 1e-7 * max(1.0, np.abs(f).max())):
        raise ValueError(
            f"external_wrench: {w.tolist()} cannot be balanced inside the friction cones "
            f"(mu={mu}, margin={margin}, min_normal_force={min_normal_force})"
        )
    return f.reshape(-1, 3)


# --------------------------------------------------------------------------------------------------
# Config
# --------------------------------------------------------------------------------------------------


def _as_matrix(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers of shape {shape}, got {value!r}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, got {value!r}")
    return arr


@dataclass(kw_only=True, frozen=True)
class GraspCfg:
    """Nominal grasp (object frame) and how the desired internal forces are chosen.

    Either ``desired_normal_forces`` is given (the case study: 5, 5, 10 N), and must be internal for
    the nominal grasp (``|G f| <= internal_tolerance |f|``) and inside the friction cones, or it is
    ``None`` and :func:`optimize_grasp_forces` computes the forces balancing ``external_wrench``; the
    planner's targets are then the normal components of their internal part.
    """

    contact_points: Annotated[tuple[tuple[float, float, float], ...], Bounds(ge=-1.0, le=1.0, unit="m")] = CASE_STUDY_CONTACT_POINTS
    """Contact points relative to the object reference point, object frame [m], shape (3, 3): rows
    finger 1, finger 2, thumb. Default: the case study on a 0.1 m box."""
    contact_normals: Annotated[tuple[tuple[float, float, float], ...], Bounds(unit="-")] = CASE_STUDY_CONTACT_NORMALS
    """Unit contact normals from the finger into the object, object frame, shape (3, 3)."""
    desired_normal_forces: Annotated[tuple[float, float, float] | None, Bounds(ge=0.0, le=100.0, unit="N")] = (5.0, 5.0, 10.0)
    """Desired normal force of each finger on the object [N], length 3; ``None``: use the GFO."""
    external_wrench: Annotated[tuple[float, float, float, float, float, float], Bounds(ge=-1e3, le=1e3)] = (0.0,) * 6
    """GFO only: ``w_ext`` on the object (gravity, environment) [N, N m], object frame, about the
    reference point, length 6; the forces satisfy ``G f = -w_ext``."""
    friction_coefficient: Annotated[float, Bounds(gt=0.0, le=5.0, unit="-")] = 0.5
    """Coulomb friction coefficient fingertip/object ``mu``, > 0."""
    cone_facets: Annotated[int, Bounds(ge=3, le=64)] = 8
    """Sides of each linearized (inscribed) friction pyramid, >= 3."""
    cone_margin: Annotated[float, Bounds(ge=0.0, lt=1.0, unit="-")] = 0.2
    """Fraction of ``mu`` kept as margin, in [0, 1): forces stay in the cone of ``(1 - margin) mu``."""
    min_normal_force: Annotated[float, Bounds(ge=0.0, le=100.0, unit="N")] = 1.0
    """Least normal force per contact [N], >= 0 (part of the cone constraint: keeps the contact)."""
    internal_tolerance: Annotated[float, Bounds(gt=0.0, lt=1.0, unit="-")] = 1e-6
    """Relative tolerance of the internality check ``|G f| <= tol |f|``, > 0."""
    rank_tolerance: Annotated[float, Bounds(gt=0.0, lt=1.0, unit="-")] = 1e-3
    """In-kernel full-rank threshold on ``det(P)/(tr(P)/3)^3`` (1 isotropic, 0 collinear), in (0, 1)."""
    pinv_cutoff: Annotated[float, Bounds(gt=0.0, lt=1.0, unit="-")] = 1e-4
    """Rank-deficient grasps: eigenvalues of ``P`` below this times ``tr(P)/3`` are dropped, in (0, 1)."""

    def __post_init__(self) -> None:
        check_fields(self)
        pts = _as_matrix("contact_points", self.contact_points, (CONTACT_COUNT, 3))
        nrm = _as_matrix("contact_normals", self.contact_normals, (CONTACT_COUNT, 3))
        lengths = np.linalg.norm(nrm, axis=1)
        if np.any(np.abs(lengths - 1.0) > 1e-6):
            raise ValueError(f"contact_normals: expected unit vectors, got lengths {lengths.tolist()}")
        if self.desired_normal_forces is not None:
            fn = _as_matrix("desired_normal_forces", self.desired_normal_forces, (CONTACT_COUNT,))
            self.check_desired_normal_forces(fn, pts=pts, nrm=nrm)
        else:
            self.resolve_desired_forces()  # raises ValueError when the GFO is infeasible

    def check_desired_normal_forces(
        self, fn, *, pts=None, nrm=None, name: str = "desired_normal_forces"
    ) -> None:
        """Raise ``ValueError`` unless normal forces ``fn`` (length 3) are internal and inside the cones."""
        pts = np.asarray(self.contact_points, dtype=np.float64) if pts is None else pts
        nrm = np.asarray(self.contact_normals, dtype=np.float64) if nrm is None else nrm
        fn = np.asarray(fn, dtype=np.float64)
        f = (fn[:, None] * nrm).reshape(-1)
        gf = grasp_matrix(pts) @ f
        # The moment row scales with the grasp size: compare |G f| with |G| |f|.
        scale = max(1.0, float(np.abs(pts).max())) * max(float(np.linalg.norm(f)), 1e-12)
        if np.linalg.norm(gf) > self.internal_tolerance * scale:
            raise ValueError(
                f"{name}: expected internal forces (G f = 0, self-balancing) for the grasp "
                f"contact_points, got {fn.tolist()} N with net wrench G f = {np.round(gf, 9).tolist()}"
            )
        if np.any(fn < self.min_normal_force):
            raise ValueError(
                f"{name}: expected forces inside the friction cones, i.e. normal forces >= "
                f"min_normal_force = {self.min_normal_force} N, got {fn.tolist()} N"
            )

    def resolve_desired_forces(self) -> np.ndarray:
        """Return the desired contact forces of the fingers on the object (object frame) [N], (3, 3)."""
        nrm = np.asarray(self.contact_normals, dtype=np.float64)
        if self.desired_normal_forces is not None:
            return np.asarray(self.desired_normal_forces, dtype=np.float64)[:, None] * nrm
        return optimize_grasp_forces(
            np.asarray(self.contact_points, dtype=np.float64),
            nrm,
            np.asarray(self.external_wrench, dtype=np.float64),
            mu=self.friction_coefficient,
            facets=self.cone_facets,
            margin=self.cone_margin,
            min_normal_force=self.min_normal_force,
        )

    def resolve_desired_internal_normal(self) -> np.ndarray:
        """Return the planner's targets ``n_i . [(I - G^+ G) f_d]_i`` [N], length 3."""
        f = self.resolve_desired_forces()
        nrm = np.asarray(self.contact_normals, dtype=np.float64)
        fi = (internal_projector(grasp_matrix(self.contact_points)) @ f.reshape(-1)).reshape(-1, 3)
        return np.einsum("ij,ij->i", fi, nrm)


# --------------------------------------------------------------------------------------------------
# Runtime
# --------------------------------------------------------------------------------------------------


def _check_input(name: str, arr, world_count: int, inner: tuple[int, ...], dtype, device) -> None:
    import warp as wp

    if not isinstance(arr, wp.array):
        raise TypeError(f"{name}: expected a wp.array, got {type(arr).__name__}")
    if arr.dtype != dtype:
        got = getattr(arr.dtype, "__name__", arr.dtype)
        raise TypeError(f"{name}: expected dtype {dtype.__name__}, got {got}")
    shape = (world_count, *inner)
    if tuple(arr.shape) != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {tuple(arr.shape)}")
    if arr.device != device:
        raise ValueError(f"{name}: expected device {device}, got {arr.device}")


class GraspModel:
    """Per-world grasp matrix (21) and the internal/external split of the measured contact forces.

    Per world ``w`` and contact ``i`` (finger 1, finger 2, thumb), with ``r_oi = p_i - p_o``:
    ``G = [G_1 G_2 G_3]``, ``G_i = [I3; S(r_oi)]``; ``f_c,i = f_n,i n_i``; ``f_cE = G^+ G f_c``,
    ``f_cI = (I - G^+ G) f_c``; the planner's input is ``n_i . f_cI,i``. Contact forces are those of
    the fingers on the object, world components, normals from the finger into the object.

    Attributes (``wp.array``, bind once; overwritten by :meth:`step`):
        grasp_matrix: (world_count, 6, 9) float32, ``G(r_o)``, moments about the object point.
        f_internal: (world_count, 3) vec3 [N], internal part of each contact force.
        f_external: (world_count, 3) vec3 [N], external part.
        f_internal_n: (world_count, 3) float32 [N], normal component of ``f_internal``.
        quality: (world_count,) float32, ``det(P)/(tr(P)/3)^3`` in [0, 1] (0: collinear contacts).
        full_rank: (world_count,) int32, 1 when ``rank G = 6`` (``quality > rank_tolerance``).
        desired_internal_normal: (world_count, 3) float32 [N], per-world planner targets ``f_Id``
            (a parameter: set with :meth:`set_world_param`).
        desired_forces: (3, 3) NumPy [N], the nominal desired contact forces (object frame).
    """

    PARAMS = ("desired_normal_forces",)

    def __init__(self, cfg: GraspCfg, world_count: int, *, device=None) -> None:
        import warp as wp

        if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
        self.cfg = cfg
        self.world_count = world_count
        self.device = wp.get_device(device)
        self.desired_forces = cfg.resolve_desired_forces()
        target = np.tile(cfg.resolve_desired_internal_normal().astype(np.float32), (world_count, 1))
        w, dev = world_count, self.device
        self.desired_internal_normal = wp.array(target, dtype=wp.float32, device=dev)
        self.grasp_matrix = wp.zeros((w, 6, 3 * CONTACT_COUNT), dtype=wp.float32, device=dev)
        self.f_internal = wp.zeros((w, CONTACT_COUNT), dtype=wp.vec3, device=dev)
        self.f_external = wp.zeros((w, CONTACT_COUNT), dtype=wp.vec3, device=dev)
        self.f_internal_n = wp.zeros((w, CONTACT_COUNT), dtype=wp.float32, device=dev)
        self.quality = wp.zeros(w, dtype=wp.float32, device=dev)
        self.full_rank = wp.zeros(w, dtype=wp.int32, device=dev)

    def step(self, object_position, contact_point, contact_normal, force_n) -> None:
        """Compute ``G`` and split the measured forces for all worlds (one launch, no host sync).

        Args:
            object_position: (world_count,) vec3 [m], object reference point (CoG), world.
            contact_point: (world_count, 3) vec3 [m], contact points of finger 1, finger 2, thumb.
            contact_normal: (world_count, 3) vec3, unit, from the finger into the object.
            force_n: (world_count, 3) float32 [N], measured normal force of each finger on the object.
        """
        import warp as wp

        from wamhand_warp.kernels import grasp as k

        w, dev = self.world_count, self.device
        _check_input("object_position", object_position, w, (), wp.vec3, dev)
        _check_input("contact_point", contact_point, w, (CONTACT_COUNT,), wp.vec3, dev)
        _check_input("contact_normal", contact_normal, w, (CONTACT_COUNT,), wp.vec3, dev)
        _check_input("force_n", force_n, w, (CONTACT_COUNT,), wp.float32, dev)
        wp.launch(
            k.project_contact_forces_kernel,
            dim=w,
            inputs=[
                object_position,
                contact_point,
                contact_normal,
                force_n,
                float(self.cfg.rank_tolerance),
                float(self.cfg.pinv_cutoff),
            ],
            outputs=[
                self.grasp_matrix,
                self.f_internal,
                self.f_external,
                self.f_internal_n,
                self.quality,
                self.full_rank,
            ],
            device=dev,
        )

    def set_world_param(self, name: str, values) -> None:
        """Set a per-world parameter.

        Args:
            name: ``"desired_normal_forces"``: per-world desired normal forces [N], shape
                (world_count, 3); each row must be internal for the nominal grasp and inside the cones.
            values: array-like of that shape.
        """
        if name not in self.PARAMS:
            raise ValueError(f"name: expected one of {self.PARAMS}, got {name!r}")
        arr = _as_matrix(name, values, (self.world_count, CONTACT_COUNT))
        for w, row in enumerate(arr):
            self.cfg.check_desired_normal_forces(row, name=f"{name}[{w}]")
        self.desired_internal_normal.assign(arr.astype(np.float32))

    def reset(self) -> None:
        """Zero the outputs (the model has no state; per-world parameters are kept)."""
        for a in (self.grasp_matrix, self.f_internal, self.f_external, self.f_internal_n):
            a.zero_()
        for a in (self.quality, self.full_rank):
            a.zero_()
