"""The grasped object (a box with a handle) as trimesh meshes: one list of parts for the MJCF geoms,
the mass properties of the MJCF inertial, and the mesh a viewer draws.

Parts, in the object frame (box centred at the origin, handle on the +x face):

- ``object_box``: the box, ``SceneCfg.object_size``; its mass is ``object_mass``, uniform density;
- ``handle_post_a`` / ``handle_post_b`` / ``handle_bar``: capsules (radius 8 / 8 / 10 mm); together they
  carry ``SceneCfg.handle_mass`` (0 kg by default: the paper's object is the box), split by volume.

:func:`mass_properties` sums the parts' trimesh mass properties (volume integrals of each closed
mesh, then the parallel-axis theorem about the joint centre of mass). The capsules are meshed with
enough sections (32 x 32) that their volume is within 0.7 % of the analytic one (the handle's mass is
exact: its density is set from the mesh volume); the box is exact. Where a post
enters the box or the bar, both parts count the overlap (a few mm^3; documented, not hidden).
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
    """One primitive of the object, as an MJCF geom would give it."""

    name: str
    kind: str  # "box" or "capsule"
    size: tuple[float, ...]  # box: half extents; capsule: (radius,)
    fromto: tuple[float, ...] = ()  # capsule: segment end points (x0, y0, z0, x1, y1, z1) [m]


def object_parts(cfg) -> list[Part]:
    """The object's primitives from a SceneCfg (the MJCF geoms and the meshes are made from these)."""
    hx, hy, hz = (0.5 * s for s in cfg.object_size)
    post_x = hx + cfg.handle_offset
    hl = 0.5 * cfg.handle_length
    return [
        Part("object_box", "box", (hx, hy, hz)),
        Part("handle_post_a", "capsule", (POST_RADIUS,), (hx, -hl, 0.0, post_x, -hl, 0.0)),
        Part("handle_post_b", "capsule", (POST_RADIUS,), (hx, hl, 0.0, post_x, hl, 0.0)),
        Part("handle_bar", "capsule", (BAR_RADIUS,), (post_x, -hl, 0.0, post_x, hl, 0.0)),
    ]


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


def part_mesh(part: Part):
    """The closed trimesh mesh of one part, in the object frame."""
    import trimesh

    if part.kind == "box":
        return trimesh.creation.box(extents=[2.0 * s for s in part.size])
    p0, p1 = np.asarray(part.fromto[:3]), np.asarray(part.fromto[3:])
    return trimesh.creation.capsule(height=float(np.linalg.norm(p1 - p0)), radius=part.size[0], count=CAPSULE_COUNT,
                                    transform=_segment_transform(p0, p1))  # fmt: skip


def object_mesh(cfg):
    """The whole object as one trimesh (box + handle), e.g. to draw it or export it."""
    import trimesh

    return trimesh.util.concatenate([part_mesh(p) for p in object_parts(cfg)])


def mass_properties(cfg) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass [kg], centre of mass (3,) [m], inertia about it (3, 3) [kg m^2])`` of the object, in the
    object frame, from the parts' meshes: the box at ``object_mass``, the handle at ``handle_mass``."""
    parts = object_parts(cfg)
    meshes = [part_mesh(p) for p in parts]
    handle_volume = sum(m.volume for p, m in zip(parts, meshes) if p.kind == "capsule")
    handle_mass = float(getattr(cfg, "handle_mass", 0.0))
    masses, coms, inertias = [], [], []
    for p, m in zip(parts, meshes):
        mass = cfg.object_mass if p.kind == "box" else handle_mass * m.volume / handle_volume
        if mass <= 0.0:
            continue
        m.density = mass / m.volume
        props = m.mass_properties
        masses.append(float(props["mass"]))
        coms.append(np.asarray(props["center_mass"], dtype=np.float64))
        inertias.append(np.asarray(props["inertia"], dtype=np.float64))
    total = float(sum(masses))
    com = sum(mi * ci for mi, ci in zip(masses, coms)) / total
    inertia = np.zeros((3, 3))
    for mi, ci, ii in zip(masses, coms, inertias):
        d = ci - com
        inertia += ii + mi * (np.dot(d, d) * np.eye(3) - np.outer(d, d))  # parallel-axis theorem
    # below 1e-12 of the scale is integration round-off (the box is symmetric): exact zeros in the MJCF
    com = np.where(np.abs(com) < 1e-12 * max(cfg.object_size), 0.0, com)
    inertia = 0.5 * (inertia + inertia.T)
    inertia = np.where(np.abs(inertia) < 1e-12 * np.abs(np.diag(inertia)).max(), 0.0, inertia)
    return total, com, inertia


def mjcf_inertial(cfg, fmt) -> str:
    """The ``<inertial>`` element of the object body (``fmt`` formats a vector as MJCF numbers)."""
    mass, com, inertia = mass_properties(cfg)
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    return f'<inertial pos="{fmt(com)}" mass="{mass:.10g}" fullinertia="{fmt(full)}"/>'


__all__ = ["Part", "mass_properties", "mjcf_inertial", "object_mesh", "object_parts"]
