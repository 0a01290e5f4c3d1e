"""The grasped object (its body and the handle) as MJCF geoms, mass properties and trimesh meshes.

The body is :mod:`wamhand_warp.model.object_shape` (a primitive or a mesh file). The handle, where
``SceneCfg.handle`` is on, sits on the body's +x side: a bar (capsule, radius 10 mm, ``handle_length``
along y) at ``handle_offset`` beyond the body's largest x, held by two posts (capsules, radius 8 mm) at
the bar's ends that run along x from the body: from the box's +x face, from the centre plane x = 0 for
the other shapes (so they meet any convex side; the part inside the body is hidden in it). The handle
carries ``SceneCfg.handle_mass`` (0 kg by default: the paper's object is the box), split over its
capsules by volume.

:func:`mass_properties` sums the body's mass properties and the handle capsules' trimesh ones (volume
integrals of each closed mesh, then the parallel-axis theorem about the joint centre of mass). The
capsules are meshed with enough sections (32 x 32) that their volume is within 0.7 % of the analytic
one (the handle's mass is exact: its density is set from the mesh volume). Where a post enters the
body or the bar, both count the overlap (a few mm^3 on the box; more for the posts of the other
shapes, which start at the centre: documented, not hidden).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POST_RADIUS = 0.008
BAR_RADIUS = 0.01
#: Capsule mesh sections (latitude, longitude).
CAPSULE_COUNT = (32, 32)


@dataclass(frozen=True)
class Part:
    """One geom of the object, as the MJCF gives it (object frame)."""

    name: str
    kind: str  # "box" | "cylinder" | "sphere" | "capsule" (a body primitive or a handle capsule) | "hull"
    size: tuple[float, ...]  # box: half extents; cylinder / capsule: (radius, half length); sphere: (radius,)
    fromto: tuple[float, ...] = ()  # handle capsule: segment end points (x0, y0, z0, x1, y1, z1) [m]
    handle: bool = False  # a part of the handle (else of the body)
    hull: int = -1  # "hull": index into object_shape.collision_parts


def body_parts(cfg) -> list[Part]:
    """The geoms of the object body: the primitive, or one ``hull`` per convex part of a mesh."""
    from wamhand_warp.model import object_shape

    x, y, z = (0.5 * float(s) for s in cfg.object_size)
    shape = cfg.object_shape
    if shape == "box":
        return [Part("object_box", "box", (x, y, z))]
    if shape in ("cylinder", "capsule"):
        return [Part("object_body", shape, (x, z if shape == "cylinder" else z - x))]
    if shape == "sphere":
        return [Part("object_body", "sphere", (x,))]
    return [Part(f"object_hull{i}", "hull", (), hull=i) for i in range(len(object_shape.collision_parts(cfg)))]


def handle_geometry(cfg) -> tuple[float, float, float]:
    """``(x where the posts start, x of the bar, half length of the bar)`` [m], object frame."""
    from wamhand_warp.model import object_shape

    x_max = float(object_shape.bounds(cfg)[1][0])
    start = x_max if cfg.object_shape == "box" else 0.0
    return start, x_max + cfg.handle_offset, 0.5 * cfg.handle_length


def handle_parts(cfg) -> list[Part]:
    """The handle's capsules (none where ``cfg.handle`` is off)."""
    if not getattr(cfg, "handle", True):
        return []
    x0, post_x, hl = handle_geometry(cfg)
    return [
        Part("handle_post_a", "capsule", (POST_RADIUS,), (x0, -hl, 0.0, post_x, -hl, 0.0), handle=True),
        Part("handle_post_b", "capsule", (POST_RADIUS,), (x0, hl, 0.0, post_x, hl, 0.0), handle=True),
        Part("handle_bar", "capsule", (BAR_RADIUS,), (post_x, -hl, 0.0, post_x, hl, 0.0), handle=True),
    ]


def object_parts(cfg) -> list[Part]:
    """Every geom of the object: the body's, then the handle's."""
    return body_parts(cfg) + handle_parts(cfg)


def geom_names(cfg) -> tuple[str, ...]:
    """MJCF names of the object's geoms."""
    return tuple(p.name for p in object_parts(cfg))


def _segment_transform(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """4x4 taking trimesh's capsule (axis z, centred at the origin) onto the segment p0 -> p1."""
    axis = p1 - p0
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, :3] = np.stack([x, y, z], axis=1)
    t[:3, 3] = 0.5 * (p0 + p1)
    return t


def part_mesh(part: Part, cfg=None):
    """The closed trimesh mesh of one part, in the object frame (a body part needs ``cfg``)."""
    import trimesh

    if part.kind == "box":
        return trimesh.creation.box(extents=[2.0 * s for s in part.size])
    if part.kind == "hull":
        from wamhand_warp.model import object_shape

        hull = object_shape.collision_parts(cfg)[part.hull]
        return trimesh.Trimesh(hull.vertices, hull.faces)
    if part.kind == "cylinder":
        return trimesh.creation.cylinder(radius=part.size[0], height=2.0 * part.size[1], sections=64)
    if part.kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=4, radius=part.size[0])
    if not part.fromto:  # the body capsule, axis z
        return trimesh.creation.capsule(height=2.0 * part.size[1], radius=part.size[0], count=CAPSULE_COUNT)
    p0, p1 = np.asarray(part.fromto[:3]), np.asarray(part.fromto[3:])
    return trimesh.creation.capsule(height=float(np.linalg.norm(p1 - p0)), radius=part.size[0], count=CAPSULE_COUNT,
                                    transform=_segment_transform(p0, p1))  # fmt: skip


def object_mesh(cfg):
    """The whole object as one trimesh (body + handle), e.g. to draw it or export it (a mesh body is
    drawn as its file, not its collision parts)."""
    import trimesh

    from wamhand_warp.model import object_shape

    body = [object_shape.load_mesh(cfg)] if cfg.object_shape == "mesh" else [part_mesh(p, cfg) for p in body_parts(cfg)]
    return trimesh.util.concatenate(body + [part_mesh(p) for p in handle_parts(cfg)])


def mass_properties(cfg, object_mass: float | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass [kg], centre of mass (3,) [m], inertia about it (3, 3) [kg m^2])`` of the object, in the
    object frame: the body (``object_shape.body_mass_properties``, at ``object_mass`` where given: the
    same density field scaled) and the handle at ``handle_mass``."""
    from wamhand_warp.model import object_shape

    masses, coms, inertias = [], [], []
    m_body, c_body, i_body = object_shape.body_mass_properties(cfg, object_mass)
    masses.append(m_body)
    coms.append(c_body)
    inertias.append(i_body)
    for mass, com, inertia in _handle_mass_properties(cfg):
        masses.append(mass)
        coms.append(com)
        inertias.append(inertia)
    total = float(sum(masses))
    com = sum(mi * ci for mi, ci in zip(masses, coms)) / total
    inertia = np.zeros((3, 3))
    for mi, ci, ii in zip(masses, coms, inertias):
        d = ci - com
        inertia += ii + mi * (np.dot(d, d) * np.eye(3) - np.outer(d, d))  # parallel-axis theorem
    # below 1e-12 of the scale is integration round-off (the box is symmetric): exact zeros in the MJCF
    scale = float(np.max(np.abs(np.concatenate(object_shape.bounds(cfg)))))
    com = np.where(np.abs(com) < 1e-12 * scale, 0.0, com)
    inertia = 0.5 * (inertia + inertia.T)
    inertia = np.where(np.abs(inertia) < 1e-12 * np.abs(np.diag(inertia)).max(), 0.0, inertia)
    return total, com, inertia


def _handle_mass_properties(cfg) -> list[tuple[float, np.ndarray, np.ndarray]]:
    handle_mass = float(getattr(cfg, "handle_mass", 0.0))
    parts = handle_parts(cfg)
    if handle_mass <= 0.0 or not parts:
        return []
    meshes = [part_mesh(p) for p in parts]
    handle_volume = sum(m.volume for m in meshes)
    out = []
    for m in meshes:
        m.density = handle_mass * m.volume / handle_volume / m.volume
        props = m.mass_properties
        out.append((float(props["mass"]), np.asarray(props["center_mass"], dtype=np.float64),
                    np.asarray(props["inertia"], dtype=np.float64)))  # fmt: skip
    return out


#: How far [m] a grab point may lie from the object's surface (ESTIMATE: half a hand's grip, the
#: handle bar's 10 mm radius and a margin).
GRAB_TOLERANCE = 0.02


def surface_distance(cfg, points) -> np.ndarray:
    """Signed distance [m] of points (..., 3), object frame, to the whole object (body and handle)."""
    from wamhand_warp.model import object_shape

    p = np.asarray(points, dtype=np.float64)
    d = object_shape.signed_distance(cfg, p)
    for part in handle_parts(cfg):
        a, b = np.asarray(part.fromto[:3]), np.asarray(part.fromto[3:])
        u = np.clip(np.einsum("...i,i->...", p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        d = np.minimum(d, np.linalg.norm(p - (a + u[..., None] * (b - a)), axis=-1) - part.size[0])
    return d


def summary(cfg) -> dict:
    """The object that ran, for summary.json: ``shape``, ``mesh`` (path and sha256, or None),
    ``mass_kg``, ``com_m`` (object frame), ``inertia_kg_m2`` (3 x 3, about the COM, object frame),
    ``body_mass_kg``, ``handle``, ``collision_parts`` (geoms of the body)."""
    from wamhand_warp.model import object_shape

    mass, com, inertia = mass_properties(cfg)
    mesh = {"path": cfg.object_mesh, "sha256": object_shape.asset_digest(cfg), "convex": object_shape.is_convex(cfg)} \
        if cfg.object_shape == "mesh" else None  # fmt: skip
    return {"shape": cfg.object_shape, "mesh": mesh, "mass_kg": float(mass), "com_m": [float(c) for c in com],
            "inertia_kg_m2": [[float(v) for v in row] for row in inertia], "body_mass_kg": object_shape.body_mass(cfg),
            "handle": bool(cfg.handle), "collision_parts": len(body_parts(cfg))}  # fmt: skip


def mjcf_inertial(cfg, fmt) -> str:
    """The ``<inertial>`` element of the object body (``fmt`` formats a vector as MJCF numbers)."""
    mass, com, inertia = mass_properties(cfg)
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    return f'<inertial pos="{fmt(com)}" mass="{mass:.10g}" fullinertia="{fmt(full)}"/>'


def mjcf_assets(cfg) -> str:
    """The ``<mesh>`` assets of a mesh body's convex parts (vertices inline, so the MJCF text, and
    every cache key made from it, holds the geometry itself); '' for a primitive."""
    if cfg.object_shape != "mesh":
        return ""
    from wamhand_warp.model import object_shape

    lines = []
    for i, hull in enumerate(object_shape.collision_parts(cfg)):
        vert = " ".join(f"{v:.9g}" for v in hull.vertices.reshape(-1))
        face = " ".join(str(int(f)) for f in hull.faces.reshape(-1))
        lines.append(f'<mesh name="object_hull_{i}" vertex="{vert}" face="{face}" maxhullvert="{len(hull.vertices)}"/>')
    return "\n    ".join(lines)


def mjcf_geoms(cfg, attrs: str, fmt) -> str:
    """The object's ``<geom>`` elements (``attrs``: contact and collision attributes of every geom)."""
    out = []
    for p in object_parts(cfg):
        rgba = "0.9 0.6 0.1 1" if p.handle else "0.2 0.45 0.8 1"
        if p.kind == "hull":
            geo = f'type="mesh" mesh="object_hull_{p.hull}"'
        elif p.kind == "box":
            geo = f'type="box" size="{fmt(p.size)}"'
        elif p.fromto:
            geo = f'type="capsule" fromto="{fmt(p.fromto)}" size="{p.size[0]:g}"'
        else:
            geo = f'type="{p.kind}" size="{fmt(p.size)}"'
        mass = "" if p.kind == "box" else ' mass="0"'  # the body's <inertial> holds the mass properties
        out.append(f'<geom name="{p.name}" {geo}{mass} {attrs} rgba="{rgba}"/>')
    return "\n      ".join(out)


__all__ = ["GRAB_TOLERANCE", "Part", "body_parts", "geom_names", "handle_geometry", "handle_parts", "mass_properties", "mjcf_assets",
           "mjcf_geoms", "mjcf_inertial", "object_mesh", "object_parts", "part_mesh", "summary", "surface_distance"]  # fmt: skip
