"""The scene of a Rerun recording: the MJCF's geometry as Rerun archetypes, and the bodies' poses.

- :func:`model_from_mjcf_cached`: the scene's MuJoCo model and its forward kinematics, compiled once
  (an output worker compiles it while the run simulates).
- :func:`body_geoms`: the Rerun archetypes of one body's geoms in the body frame (boxes, capsules,
  cylinders, ellipsoids, meshes; planes as a large thin box; height fields are not drawn).
- :func:`scene_plan` (the static part: geometry, welded bodies' poses, frames, logged once) and
  :func:`log_scene_rows` (the animated bodies' transforms, block by block) for
  :class:`~wamhand_warp.io.recording.RecordingWriter`.
"""

from __future__ import annotations

import numpy as np

from wamhand_warp.io.figures import record_get
from wamhand_warp.spatial import quat_to_matrix, wxyz_to_xyzw

TIMELINE = "sim_time"
_PLANE_HALF_EXTENT = 3.0  # [m], for an infinite MuJoCo plane (size 0)
_PLANE_THICKNESS = 0.002  # [m]

# MuJoCo geom types (mjtGeom).
_PLANE, _HFIELD, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX, _MESH = 0, 1, 2, 3, 4, 5, 6, 7


def _quat_wxyz_to_xyzw(q) -> np.ndarray:
    return wxyz_to_xyzw(np.asarray(q, dtype=np.float64))


def _quat_to_mat(q_wxyz) -> np.ndarray:
    return quat_to_matrix(wxyz_to_xyzw(np.asarray(q_wxyz, dtype=np.float64)))


def _rgba_u8(rgba) -> np.ndarray:
    return np.clip(np.round(np.asarray(rgba, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)


def entity_part(name: str) -> str:
    import rerun as rr

    return rr.escape_entity_path_part(name)


# --------------------------------------------------------------------------------------------- geometry


def _model_from_mjcf(mjcf_text: str):
    import mujoco

    model = mujoco.MjModel.from_xml_string(mjcf_text)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


_MODEL_CACHE: dict[str, tuple] = {}


def model_from_mjcf_cached(mjcf_text: str):
    """:func:`_model_from_mjcf` of the last MJCF text seen, compiled once (an output worker compiles the
    scene while the run simulates; the recording only reads the model and its forward kinematics)."""
    if mjcf_text not in _MODEL_CACHE:
        _MODEL_CACHE.clear()
        _MODEL_CACHE[mjcf_text] = _model_from_mjcf(mjcf_text)
    return _MODEL_CACHE[mjcf_text]


def body_geoms(model, body: int) -> list:
    """Rerun archetypes of the geoms of one body, in the body frame."""
    import rerun as rr

    boxes: dict[str, list] = {"half_sizes": [], "centers": [], "quaternions": [], "colors": []}
    caps: dict[str, list] = {"lengths": [], "radii": [], "translations": [], "quaternions": [], "colors": []}
    cyls: dict[str, list] = {"lengths": [], "radii": [], "centers": [], "quaternions": [], "colors": []}
    ells: dict[str, list] = {"half_sizes": [], "centers": [], "quaternions": [], "colors": []}
    meshes = []
    start, count = int(model.body_geomadr[body]), int(model.body_geomnum[body])
    for g in range(start, start + count) if start >= 0 else ():
        gtype = int(model.geom_type[g])
        size = np.asarray(model.geom_size[g], dtype=np.float64)
        pos = np.asarray(model.geom_pos[g], dtype=np.float64)
        quat = np.asarray(model.geom_quat[g], dtype=np.float64)  # w, x, y, z
        rgba = np.asarray(model.geom_rgba[g], dtype=np.float64)
        matid = int(model.geom_matid[g])
        if matid >= 0:
            rgba = np.asarray(model.mat_rgba[matid], dtype=np.float64)
        if rgba[3] <= 0.0:
            continue
        color = _rgba_u8(rgba)
        q_xyzw = _quat_wxyz_to_xyzw(quat)
        if gtype == _BOX:
            boxes["half_sizes"].append(size)
            boxes["centers"].append(pos)
            boxes["quaternions"].append(q_xyzw)
            boxes["colors"].append(color)
        elif gtype == _PLANE:
            hx = size[0] if size[0] > 0 else _PLANE_HALF_EXTENT
            hy = size[1] if size[1] > 0 else _PLANE_HALF_EXTENT
            down = _quat_to_mat(quat) @ np.array([0.0, 0.0, -0.5 * _PLANE_THICKNESS])
            boxes["half_sizes"].append([hx, hy, 0.5 * _PLANE_THICKNESS])
            boxes["centers"].append(pos + down)
            boxes["quaternions"].append(q_xyzw)
            boxes["colors"].append(color)
        elif gtype == _CAPSULE:
            # MuJoCo: centred, along local z, radius size[0], half-length size[1];
            # Rerun: from (0,0,0) to (0,0,length) before the instance pose is applied.
            axis = _quat_to_mat(quat)[:, 2]
            caps["lengths"].append(2.0 * size[1])
            caps["radii"].append(size[0])
            caps["translations"].append(pos - size[1] * axis)
            caps["quaternions"].append(q_xyzw)
            caps["colors"].append(color)
        elif gtype == _CYLINDER:
            cyls["lengths"].append(2.0 * size[1])
            cyls["radii"].append(size[0])
            cyls["centers"].append(pos)
            cyls["quaternions"].append(q_xyzw)
            cyls["colors"].append(color)
        elif gtype in (_SPHERE, _ELLIPSOID):
            ells["half_sizes"].append(np.full(3, size[0]) if gtype == _SPHERE else size)
            ells["centers"].append(pos)
            ells["quaternions"].append(q_xyzw)
            ells["colors"].append(color)
        elif gtype == _MESH and int(model.geom_dataid[g]) >= 0:
            mid = int(model.geom_dataid[g])
            va, vn = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
            fa, fn = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
            verts = np.asarray(model.mesh_vert[va : va + vn], dtype=np.float64)
            faces = np.asarray(model.mesh_face[fa : fa + fn], dtype=np.int64)
            verts = verts @ _quat_to_mat(quat).T + pos
            meshes.append(rr.Mesh3D(vertex_positions=verts, triangle_indices=faces, albedo_factor=color))
        # height fields are not drawn
    out = []
    if boxes["centers"]:
        out.append(("boxes", rr.Boxes3D(**boxes, fill_mode="solid")))
    if caps["lengths"]:
        out.append(("capsules", rr.Capsules3D(**caps, fill_mode="solid")))
    if cyls["lengths"]:
        out.append(("cylinders", rr.Cylinders3D(**cyls, fill_mode="solid")))
    if ells["centers"]:
        out.append(("ellipsoids", rr.Ellipsoids3D(**ells, fill_mode="solid")))
    for i, m in enumerate(meshes):
        out.append((f"mesh_{i}", m))
    return out


def scene_plan(rec, block, model, data, world: int, body_names, notes: list[str]) -> tuple[list[tuple[str, int]], set[str]]:
    """Log the scene's static part (geometry, welded bodies' poses, frames) once; returns the bodies
    animated from ``body_q`` (``(entity, column of body_q)``) and the names of the bodies placed."""
    import rerun as rr

    body_q = record_get(block, "body_q")
    cols: dict[str, int] = {}
    if body_q is not None and body_names is not None:
        shape = np.shape(body_q)
        if len(shape) == 4 and shape[-1] == 7 and 0 <= world < shape[1]:
            for b, name in enumerate(list(body_names)[: shape[2]]):
                cols[str(name)] = b
        else:
            notes.append(f"body_q: unexpected shape {shape}, bodies not animated")
    placed: set[str] = set()
    animated: list[tuple[str, int]] = []
    nbody = model.nbody if model is not None else 0
    names = [model.body(b).name for b in range(nbody)]
    # Bodies named in the record but unknown to the MJCF still get a frame (no geometry).
    for name in list(cols):
        if name not in names:
            names.append(name)
            notes.append(f"body {name!r}: not in the MJCF, frame only")
    for b, name in enumerate(names):
        ent = "world" if (b == 0 and model is not None) else f"world/bodies/{entity_part(name)}"
        if ent != "world":
            if name in cols:
                animated.append((ent, cols[name]))
            elif model is not None and b < nbody and int(model.body_weldid[b]) == 0:
                rec.log(
                    ent,
                    rr.Transform3D(translation=data.xpos[b], quaternion=_quat_wxyz_to_xyzw(data.xquat[b])),
                    static=True,
                )
            else:
                notes.append(f"body {name!r}: no pose in the record, not drawn")
                continue
            if hasattr(rr, "TransformAxes3D"):
                rec.log(ent, rr.TransformAxes3D(axis_length=0.03), static=True)
        placed.add(name)
        if model is not None and b < nbody:
            prefix = "world/static_geoms" if ent == "world" else f"{ent}/geoms"
            for sub, arch in body_geoms(model, b):
                rec.log(f"{prefix}/{sub}", arch, static=True)
    return animated, placed


def log_scene_rows(rec, block, animated, world: int, idx: np.ndarray, times: np.ndarray) -> None:
    """The animated bodies' transforms at rows ``idx`` of ``block``."""
    import rerun as rr

    if not animated or idx.size == 0:
        return
    body_q = np.asarray(record_get(block, "body_q"))
    tindex = [rr.TimeColumn(TIMELINE, duration=times)]
    for ent, col in animated:
        q = np.asarray(body_q[idx, world, col, :], dtype=np.float64)
        rec.send_columns(ent, indexes=tindex, columns=rr.Transform3D.columns(translation=q[:, 0:3], quaternion=q[:, 3:7]))


__all__ = ["TIMELINE", "body_geoms", "entity_part", "log_scene_rows", "model_from_mjcf_cached", "scene_plan"]
