"""A per-world object mass gives each world the inertial of the same object built alone with that mass."""

import dataclasses

import numpy as np
import pytest

from wamhand_warp.model.scene import SceneCfg, SimCfg

#: Fields MuJoCo derives from the inertial (mj_setConst): they must follow the new mass too.
DERIVED = ("body_subtreemass", "body_invweight0", "dof_invweight0", "dof_M0")


def _cylinder_mesh(path):
    import trimesh

    trimesh.creation.cylinder(radius=0.04, height=0.1).export(path)
    return str(path)


def _scenes(tmp_path):
    return {
        "box_with_handle": SceneCfg(handle_mass=0.2),
        "cylinder": SceneCfg(object_shape="cylinder", object_size=(0.08, 0.08, 0.1)),
        "mesh": SceneCfg(object_shape="mesh", object_mesh=_cylinder_mesh(tmp_path / "cyl.stl"), handle_mass=0.05),
    }


def _full_inertia(m, b) -> np.ndarray:
    """The body's inertia about its COM in the body frame, R diag R^T (the principal frame MuJoCo stores
    is not unique: equal or near-equal moments leave its axes free)."""
    import mujoco

    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[b])
    r = rot.reshape(3, 3)
    return r @ np.diag(m.body_inertia[b]) @ r.T


def _body(m, b):
    return {"mass": m.body_mass[b], "ipos": m.body_ipos[b].copy(), "inertia": _full_inertia(m, b),
            **{k: getattr(m, k).copy() for k in DERIVED}}


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["box_with_handle", "cylinder", "mesh"])
def test_each_worlds_object_equals_the_object_built_alone(shape, tmp_path):
    """Set three worlds' object masses (mujoco_c): each world's compiled body (mass, COM, inertia, inertial
    frame) and MuJoCo's derived constants equal a fresh build of that scene with that object_mass."""
    from wamhand_warp.engines.mujoco_c import MujocoBatchEngine
    from wamhand_warp.engines.scene_cache import compiled_scene

    scene = _scenes(tmp_path)[shape]
    masses = [scene.object_mass, 0.45, 0.8]
    eng = MujocoBatchEngine(scene, SimCfg(world_count=3))
    try:
        eng.set_world_param("object_mass", masses)
        b = eng._layout["obj"]
        np.testing.assert_array_equal(eng.get_world_param("object_mass"), np.float32(masses).astype(np.float64))
        for k, mass in enumerate(masses):
            alone = compiled_scene(dataclasses.replace(scene, object_mass=mass), SimCfg()).mj_model
            got, want = _body(eng.models[k], b), _body(alone, b)
            for key in want:
                np.testing.assert_allclose(got[key], want[key], rtol=1e-6, atol=1e-12, err_msg=f"{shape} world {k} {key}")
        # the handle's mass stays where it is: with a handle, the centre moves toward it as the body gets lighter
        if scene.handle_mass > 0:
            x = [eng.models[k].body_ipos[b, 0] for k in range(3)]
            assert x[0] > x[1] > x[2] > 0.0
            assert eng.models[1].body_mass[b] == pytest.approx(0.45 + scene.handle_mass, rel=1e-6)
    finally:
        eng.close()


@pytest.mark.slow
def test_newton_engine_writes_the_same_inertial():
    """Set the object mass on the Newton engine (MuJoCo C path): its compiled MuJoCo body equals the
    object built alone with that mass (box with a 0.2 kg handle)."""
    from wamhand_warp.engines.newton import NewtonEngine
    from wamhand_warp.engines.scene_cache import compiled_scene

    scene = SceneCfg(handle_mass=0.2)
    eng = NewtonEngine(scene, SimCfg(solver="mujoco_cpu"))
    eng.set_world_param("object_mass", [0.6])
    alone = compiled_scene(dataclasses.replace(scene, object_mass=0.6), SimCfg()).mj_model
    b = eng.compiled_scene().obj_body
    m = eng.solver.mj_model
    assert m.body_mass[b] == pytest.approx(alone.body_mass[b], rel=1e-7)
    np.testing.assert_allclose(m.body_ipos[b], alone.body_ipos[b], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(_full_inertia(m, b), _full_inertia(alone, b), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(eng.get_world_param("object_mass"), [0.6], rtol=1e-7)


def test_object_inertial_is_the_objects_own_scaled_and_rounded():
    """Take the inertial a per-world mass writes: float32 of the object's mass properties at that body
    mass (a mesh's, handle kept); its principal form is the one MuJoCo stores (R diag R^T = the matrix)."""
    import mujoco

    from wamhand_warp.engines.base import object_inertial, principal_inertia
    from wamhand_warp.model import object_mesh

    scene = SceneCfg(handle_mass=0.2)
    mass, com, inertia = object_inertial(scene, 0.45)
    m_ref, c_ref, i_ref = object_mesh.mass_properties(dataclasses.replace(scene, object_mass=0.45))
    assert mass == float(np.float32(m_ref)) and mass == pytest.approx(0.65, rel=1e-7)
    np.testing.assert_array_equal(com, np.float32(c_ref).astype(np.float64))
    np.testing.assert_array_equal(inertia, np.float32(i_ref).astype(np.float64))
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 3))
    full = a @ a.T + 0.1 * np.eye(3)
    diag, quat = principal_inertia(full)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    r = rot.reshape(3, 3)
    np.testing.assert_allclose(r @ np.diag(diag) @ r.T, full, rtol=1e-12, atol=1e-12)
    d, q = principal_inertia(np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(d, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(q, [1.0, 0.0, 0.0, 0.0])
