"""The grasped object's own body (the handle aside): a primitive or a mesh file, its mass properties,
its collision parts and its surface.

``SceneCfg.object_shape`` picks the shape; the object frame is the one the set-up puts at the grasp
(x along the hand's x, y the grasp axis from fingers 1/2 toward the thumb, z out of the palm):

- ``box``: edges ``object_size`` (x, y, z), centred at the origin (the paper's object);
- ``cylinder`` / ``capsule``: axis z, diameter ``object_size[0] = object_size[1]``, total length
  ``object_size[2]`` (a capsule's includes its two caps);
- ``sphere``: diameter ``object_size`` (all three equal);
- ``mesh``: ``SceneCfg.object_mesh``, an STL, OBJ or PLY file read with trimesh, its coordinates
  times ``object_mesh_units`` times ``object_mesh_scale``, moved so that its bounding box is centred
  at the origin (the axes are the file's).

Mass properties (:func:`body_mass_properties`) are those of the solid of uniform density: closed
forms for the primitives (trimesh's polygonal primitives are light by their sections: 0.6 % for a
32-section cylinder), trimesh's volume integrals for a mesh. A convex mesh collides as itself (its
hull); a non-convex one as the convex parts CoACD (``coacd``, maintained, deterministic for a seed,
the decomposition ManiSkill and others use) cuts it into, kept in the start-up cache under the file's
content hash (:func:`collision_parts`). :func:`signed_distance` is the surface of those collision
parts, which the set-up uses to put the fingertips on the object.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SHAPES = ("box", "cylinder", "sphere", "capsule", "mesh")
MESH_SUFFIXES = (".stl", ".obj", ".ply")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: CoACD's concavity threshold (its default, 0.05) and its seed (fixed: the same parts every time).
COACD_THRESHOLD = 0.05
COACD_SEED = 0
#: Most convex parts a non-convex mesh is cut into (each one MuJoCo geom).
COACD_MAX_PARTS = 16


class ObjectMeshError(ValueError):
    """A mesh file that cannot be the object (one line: the key, the file, the reason)."""


@dataclass(frozen=True)
class ConvexPart:
    """One convex collision part of a mesh object: hull vertices (V, 3) and triangles (F, 3), object frame."""

    vertices: np.ndarray
    faces: np.ndarray


def file_digest(path: str) -> str:
    """SHA-256 of a file's bytes ('' when it cannot be read: the loader names the reason)."""
    try:
        return hashlib.sha256(Path(path).expanduser().read_bytes()).hexdigest()
    except OSError:
        return ""


def asset_digest(cfg) -> str:
    """What of the object lies outside the config: the mesh file's content hash ('' for a primitive).
    Part of every start-up cache key that depends on the object (a changed file is a new entry)."""
    return file_digest(cfg.object_mesh) if cfg.object_shape == "mesh" else ""


def mesh_factor(cfg) -> float:
    """Metres per file unit of the mesh (units x scale)."""
    return UNITS[cfg.object_mesh_units] * float(cfg.object_mesh_scale)


def _mesh_error(path: str, reason: str) -> ObjectMeshError:
    return ObjectMeshError(f"scene.object_mesh: {path!r}: {reason}")


def load_mesh(cfg):
    """The mesh object as a ``trimesh.Trimesh`` in metres, bounding box centred at the origin.

    Raises:
        ObjectMeshError: a missing file, not a mesh, not watertight, zero volume.
    """
    return _load_mesh(cfg.object_mesh, asset_digest(cfg), mesh_factor(cfg)).copy()


@functools.lru_cache(maxsize=16)
def _load_mesh(path: str, digest: str, factor: float):
    import trimesh

    p = Path(path).expanduser()
    if not p.is_file():
        raise _mesh_error(path, "no such file")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise _mesh_error(path, f"not a mesh file (expected {', '.join(MESH_SUFFIXES)}, got {p.suffix or 'no suffix'!r})")
    try:
        mesh = trimesh.load(str(p), force="mesh", process=True)
    except Exception as exc:  # noqa: BLE001 - whatever the reader says, one line
        raise _mesh_error(path, f"not a mesh ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise _mesh_error(path, "not a mesh (no triangles)")
    mesh.apply_scale(factor)
    if not mesh.is_watertight:
        raise _mesh_error(path, "not watertight (open edges: no solid to take mass properties of)")
    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by the volume it checks here
        vol = float(mesh.volume)
    if not abs(vol) > 1e-12:
        raise _mesh_error(path, f"zero volume ({vol:.3g} m^3 after scaling)")
    if vol < 0:
        mesh.invert()
    lo, hi = mesh.bounds
    mesh.apply_translation(-0.5 * (lo + hi))
    return mesh


def bounds(cfg) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (3,) of the object body's bounding box in the object frame [m]."""
    if cfg.object_shape == "mesh":
        lo, hi = load_mesh(cfg).bounds
        return np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    half = 0.5 * np.asarray(cfg.object_size, dtype=np.float64)
    return -half, half


def extent(cfg) -> np.ndarray:
    """Edge lengths (3,) of the object body's bounding box [m] (``object_size`` for a primitive)."""
    lo, hi = bounds(cfg)
    return hi - lo


def volume(cfg) -> float:
    """Volume of the object body [m^3] (closed form for a primitive, trimesh's integral for a mesh)."""
    x, y, z = (float(s) for s in cfg.object_size)
    r = 0.5 * x
    if cfg.object_shape == "box":
        return x * y * z
    if cfg.object_shape == "cylinder":
        return math.pi * r * r * z
    if cfg.object_shape == "sphere":
        return 4.0 / 3.0 * math.pi * r**3
    if cfg.object_shape == "capsule":
        return math.pi * r * r * (z - 2.0 * r) + 4.0 / 3.0 * math.pi * r**3
    return float(load_mesh(cfg).volume)


def body_mass(cfg) -> float:
    """Mass of the object body [kg]: ``object_mass``, or ``object_density`` x volume where that is > 0."""
    density = float(getattr(cfg, "object_density", 0.0) or 0.0)
    return density * volume(cfg) if density > 0.0 else float(cfg.object_mass)


def body_mass_properties(cfg, mass: float | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass [kg], centre of mass (3,) [m], inertia about it (3, 3) [kg m^2])`` of the object body
    (uniform density), object frame; ``mass`` (default :func:`body_mass`) scales the same density field."""
    m = body_mass(cfg) if mass is None else float(mass)
    com, unit = _unit_mass_properties(cfg.object_shape, tuple(float(s) for s in cfg.object_size),
                                      cfg.object_mesh if cfg.object_shape == "mesh" else "", asset_digest(cfg),
                                      mesh_factor(cfg) if cfg.object_shape == "mesh" else 1.0)  # fmt: skip
    return m, com.copy(), m * unit


@functools.lru_cache(maxsize=64)
def _unit_mass_properties(shape: str, size: tuple, path: str, digest: str, factor: float):
    """Centre of mass and inertia per kg of a shape (the density field is uniform, so both are linear)."""
    x, y, z = size
    r = 0.5 * x
    if shape == "box":
        return np.zeros(3), np.diag([y * y + z * z, x * x + z * z, x * x + y * y]) / 12.0
    if shape == "cylinder":
        return np.zeros(3), np.diag([(3 * r * r + z * z) / 12.0, (3 * r * r + z * z) / 12.0, 0.5 * r * r])
    if shape == "sphere":
        return np.zeros(3), np.eye(3) * 0.4 * r * r
    if shape == "capsule":
        length = z - 2.0 * r  # the cylinder between the caps
        vc, vs = math.pi * r * r * length, 4.0 / 3.0 * math.pi * r**3
        mc, ms = vc / (vc + vs), vs / (vc + vs)
        ixx = mc * (length * length / 12.0 + r * r / 4.0) + ms * (0.4 * r * r + length * length / 4.0 + 3.0 * length * r / 8.0)
        izz = 0.5 * mc * r * r + 0.4 * ms * r * r
        return np.zeros(3), np.diag([ixx, ixx, izz])
    mesh = _load_mesh(path, digest, factor).copy()
    mesh.density = 1.0 / mesh.volume
    props = mesh.mass_properties
    com = np.asarray(props["center_mass"], dtype=np.float64)
    inertia = np.asarray(props["inertia"], dtype=np.float64)
    com = np.where(np.abs(com) < 1e-12 * float(np.max(mesh.extents)), 0.0, com)  # integration round-off of a symmetric mesh
    inertia = 0.5 * (inertia + inertia.T)
    inertia = np.where(np.abs(inertia) < 1e-12 * np.abs(np.diag(inertia)).max(), 0.0, inertia)
    return com, inertia


# ---------------------------------------------------------------------------------------- collision


def is_convex(cfg) -> bool:
    """Whether the mesh object collides as one convex part (trimesh's ``is_convex``)."""
    return bool(load_mesh(cfg).is_convex)


def collision_parts(cfg) -> list[ConvexPart]:
    """Convex collision parts of a mesh object: its hull if it is convex, else CoACD's parts (cached
    on disk under the file's content hash, the scale and CoACD's settings)."""
    return list(_collision_parts(cfg.object_mesh, asset_digest(cfg), mesh_factor(cfg)))


@functools.lru_cache(maxsize=16)
def _collision_parts(path: str, digest: str, factor: float) -> tuple[ConvexPart, ...]:
    mesh = _load_mesh(path, digest, factor)
    if mesh.is_convex:
        hull = mesh.convex_hull
        return (ConvexPart(np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)),)
    from wamhand_warp.model.disk_cache import cached_value

    parts = [digest, repr(factor), f"coacd {COACD_THRESHOLD} {COACD_SEED} {COACD_MAX_PARTS}"]
    return tuple(cached_value("coacd", parts, ("wamhand_warp.model.object_shape",), lambda: _decompose(mesh.copy())))


def _decompose(mesh) -> list[ConvexPart]:
    import coacd
    import trimesh

    coacd.set_log_level("error")
    pieces = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), threshold=COACD_THRESHOLD,
                             max_convex_hull=COACD_MAX_PARTS, seed=COACD_SEED)  # fmt: skip
    out = []
    for v, f in pieces:
        hull = trimesh.Trimesh(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)).convex_hull
        out.append(ConvexPart(np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)))
    return out


def signed_distance(cfg, points, exact_within: float = math.inf) -> np.ndarray:
    """Signed distance [m] of points (..., 3), object frame, to the object body's collision surface
    (< 0 inside): closed forms for the primitives, the convex parts of a mesh (exact: face planes
    inside, closest triangle outside; beyond ``exact_within`` of a part, its largest face-plane
    distance, a lower bound, which is all a contact search needs there)."""
    p = np.asarray(points, dtype=np.float64)
    x, y, z = (0.5 * float(s) for s in cfg.object_size)
    shape = cfg.object_shape
    if shape == "box":
        q = np.abs(p) - np.array([x, y, z])
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    if shape == "cylinder":
        d = np.stack([np.hypot(p[..., 0], p[..., 1]) - x, np.abs(p[..., 2]) - z], axis=-1)
        return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)
    if shape == "sphere":
        return np.linalg.norm(p, axis=-1) - x
    if shape == "capsule":
        axial = np.clip(p[..., 2], -(z - x), z - x)
        return np.linalg.norm(p - np.stack([np.zeros_like(axial), np.zeros_like(axial), axial], axis=-1), axis=-1) - x
    flat = p.reshape(-1, 3)
    best = np.full(flat.shape[0], np.inf)
    for part in collision_parts(cfg):
        best = np.minimum(best, _convex_distance(part, flat, exact_within))
    return best.reshape(p.shape[:-1])


def _convex_distance(part: ConvexPart, points: np.ndarray, exact_within: float) -> np.ndarray:
    import trimesh

    tri = part.vertices[part.faces]  # (F, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    plane = np.einsum("pk,fk->pf", points, normal) - np.einsum("fk,fk->f", tri[:, 0], normal)[None, :]
    inside = plane.max(axis=1)
    out = inside.copy()
    outside = (inside > 0.0) & (inside <= exact_within)
    if np.any(outside):
        pts = points[outside]
        closest = trimesh.triangles.closest_point(np.repeat(tri[None], len(pts), axis=0).reshape(-1, 3, 3),
                                                  np.repeat(pts, len(tri), axis=0))  # fmt: skip
        dist = np.linalg.norm(closest - np.repeat(pts, len(tri), axis=0), axis=1).reshape(len(pts), len(tri))
        out[outside] = dist.min(axis=1)
    return out


__all__ = [
    "COACD_THRESHOLD", "MESH_SUFFIXES", "SHAPES", "UNITS", "ConvexPart", "ObjectMeshError", "asset_digest", "body_mass",
    "body_mass_properties", "bounds", "collision_parts", "extent", "file_digest", "is_convex", "load_mesh",
    "mesh_factor", "signed_distance", "volume",
]  # fmt: skip
