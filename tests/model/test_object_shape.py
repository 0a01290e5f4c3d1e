"""Objects as assets: primitive and mesh bodies, their mass properties, collision parts, set-up and refusals."""

import dataclasses
import math

import numpy as np
import pytest

from wamhand_warp.model import grasp_geometry, object_mesh, object_shape
from wamhand_warp.model.scene import SceneCfg, check_object, initial_configuration


def _export(mesh, path) -> str:
    mesh.export(str(path))
    return str(path)


@pytest.fixture
def cyl_stl(tmp_path):
    import trimesh

    return _export(trimesh.creation.cylinder(radius=0.04, height=0.1), tmp_path / "cyl.stl")


@pytest.mark.parametrize(
    "shape, size, fine",
    [
        ("cylinder", (0.08, 0.08, 0.1), lambda t: t.creation.cylinder(radius=0.04, height=0.1, sections=512)),
        ("sphere", (0.08, 0.08, 0.08), lambda t: t.creation.icosphere(subdivisions=6, radius=0.04)),
    ],
)
def test_primitive_mass_properties_equal_a_fine_mesh(shape, size, fine):
    """Compare each primitive's closed-form volume and inertia with trimesh's integral of a fine mesh (0.1 %)."""
    import trimesh

    cfg = SceneCfg(object_shape=shape, object_size=size, object_mass=0.4)
    mass, com, inertia = object_shape.body_mass_properties(cfg)
    mesh = fine(trimesh)
    assert object_shape.volume(cfg) == pytest.approx(mesh.volume, rel=1e-3)
    mesh.density = 0.4 / mesh.volume
    assert mass == 0.4
    np.testing.assert_array_equal(com, 0.0)
    np.testing.assert_allclose(inertia, mesh.moment_inertia, rtol=1e-3, atol=1e-12)


def test_capsule_mass_properties_equal_a_grid_integral():
    """Integrate the capsule (r 3 cm, length 12 cm) on a 2 mm-spaced voxel grid (trimesh's capsule mesh
    is 0.1 mm short): volume and inertia equal the closed forms within 0.5 %."""
    cfg = SceneCfg(object_shape="capsule", object_size=(0.06, 0.06, 0.12), object_mass=0.4)
    mass, _, inertia = object_shape.body_mass_properties(cfg)
    h = 0.0005
    x = np.arange(-0.03 + h / 2, 0.03, h)
    z = np.arange(-0.06 + h / 2, 0.06, h)
    px, py, pz = np.meshgrid(x, x, z, indexing="ij")
    inside = px**2 + py**2 + (pz - np.clip(pz, -0.03, 0.03)) ** 2 <= 0.03**2
    assert object_shape.volume(cfg) == pytest.approx(inside.sum() * h**3, rel=5e-3)
    rho = mass / (inside.sum() * h**3)
    ixx = rho * ((py**2 + pz**2) * inside).sum() * h**3
    izz = rho * ((px**2 + py**2) * inside).sum() * h**3
    np.testing.assert_allclose(np.diag(inertia), [ixx, ixx, izz], rtol=5e-3)


def test_mesh_mass_properties_are_trimesh_s(cyl_stl):
    """Read a trimesh cylinder from an STL: mass, COM and full inertia equal trimesh's for that mesh; the
    density key gives density x volume; units scale the coordinates."""
    import trimesh

    ref = trimesh.load(cyl_stl, force="mesh")
    ref.density = 0.3 / ref.volume
    cfg = SceneCfg(object_shape="mesh", object_mesh=cyl_stl)
    mass, com, inertia = object_mesh.mass_properties(cfg)
    assert mass == pytest.approx(0.3, rel=1e-12)
    np.testing.assert_allclose(com, ref.center_mass, atol=1e-12)
    np.testing.assert_allclose(inertia, ref.moment_inertia, rtol=1e-9, atol=1e-15)
    dense = SceneCfg(object_shape="mesh", object_mesh=cyl_stl, object_density=1000.0)
    assert object_shape.body_mass(dense) == pytest.approx(1000.0 * ref.volume, rel=1e-12)
    cm = SceneCfg(object_shape="mesh", object_mesh=cyl_stl, object_mesh_units="cm", object_mesh_scale=100.0)
    np.testing.assert_allclose(object_shape.extent(cm), [0.08, 0.08, 0.1], rtol=1e-3)


def test_convex_mesh_collides_as_its_hull_and_a_ring_is_decomposed(cyl_stl, tmp_path):
    """Give a convex mesh one collision part (its hull); cut a ring (non-convex) into several convex parts
    that leave its hole empty and its wall solid."""
    import trimesh

    assert len(object_shape.collision_parts(SceneCfg(object_shape="mesh", object_mesh=cyl_stl))) == 1
    ring = _export(trimesh.creation.annulus(r_min=0.025, r_max=0.045, height=0.08), tmp_path / "ring.stl")
    cfg = SceneCfg(object_shape="mesh", object_mesh=ring)
    parts = object_shape.collision_parts(cfg)
    assert len(parts) >= 3
    d = object_shape.signed_distance(cfg, np.array([[0.0, 0.0, 0.0], [0.035, 0.0, 0.0], [0.0, 0.035, 0.0]]))
    assert d[0] > 0.01  # the hole (CoACD's hulls may bulge a few mm into it)
    assert d[1] < 0.0 and d[2] < 0.0  # inside the wall
    assert len(object_mesh.geom_names(cfg)) == len(parts) + 3


def test_signed_distance_of_primitives_is_analytic():
    """Sample points around each primitive: the signed distance equals the hand-derived one."""
    cyl = SceneCfg(object_shape="cylinder", object_size=(0.08, 0.08, 0.1))
    np.testing.assert_allclose(object_shape.signed_distance(cyl, [[0.1, 0, 0], [0, 0, 0], [0, 0, 0.08], [0.07, 0, 0.09]]),
                               [0.06, -0.04, 0.03, math.hypot(0.03, 0.04)], atol=1e-12)  # fmt: skip
    cap = SceneCfg(object_shape="capsule", object_size=(0.06, 0.06, 0.12))
    np.testing.assert_allclose(object_shape.signed_distance(cap, [[0, 0, 0.1], [0.05, 0, 0.01]]), [0.04, 0.02], atol=1e-12)


def test_pads_touch_a_cylinder_and_its_mesh_alike(cyl_stl):
    """Solve the set-up for a cylinder primitive and for the same cylinder as a mesh: every pad's capsule
    touches the surface (gap under 1e-6 m) and the contact angles agree within 5 mrad."""
    prim = SceneCfg(object_shape="cylinder", object_size=(0.08, 0.08, 0.1))
    mesh = SceneCfg(object_shape="mesh", object_mesh=cyl_stl)
    a, b = initial_configuration(prim), initial_configuration(mesh)
    np.testing.assert_allclose(a.contact_inner, b.contact_inner, atol=5e-3)
    for cfg, ini in ((prim, a), (mesh, b)):
        z = (np.linalg.inv(ini.palm_pose) @ ini.object_pose)[2, 3]
        for f in range(3):
            p, q = grasp_geometry.pad_capsule_segment(f, ini.contact_inner[f])
            pts = p[None] + np.linspace(0, 1, 201)[:, None] * (q - p)[None]
            gap = object_shape.signed_distance(cfg, pts - [0, 0, z]).min() - grasp_geometry.PAD_CAPSULE_RADIUS
            assert abs(gap) < 1e-6, (cfg.object_shape, f, gap)
    # the thumb faces the cylinder's side at x = 0; fingers 1 and 2 at x = +-25 mm meet it further in
    assert a.contact_inner[0] > a.contact_inner[2]


@pytest.mark.parametrize(
    "make, reason",
    [
        (lambda t, p: str(p / "missing.stl"), "no such file"),
        (lambda t, p: (p / "text.stl").write_text("solid nothing\nendsolid\n") and str(p / "text.stl"), "not a mesh"),
        (lambda t, p: _export(t.Trimesh(t.creation.box().vertices * 0.1, t.creation.box().faces[:-2]), p / "open.stl"),
         "not watertight"),
        (lambda t, p: _export(t.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2], [0, 2, 1]], process=False),
                              p / "flat.ply"), "zero volume"),
        (lambda t, p: _export(t.creation.box(extents=[0.1, 0.6, 0.1]), p / "long.obj"), "too big for the open hand"),
        (lambda t, p: _export(t.creation.box(extents=[0.005, 0.02, 0.02]), p / "tiny.stl"), "too small for the pads"),
        (lambda t, p: _export(t.creation.box(extents=[0.1, 0.3, 0.1]), p / "wide.stl"), "too big for the open hand"),
    ],
)
def test_bad_meshes_are_refused_in_one_line_naming_the_file(make, reason, tmp_path):
    """Refuse a missing file, a file that is not a mesh, an open mesh, a mesh without volume, and one
    too big or too small for the hand: one line with the key, the file and the reason."""
    import trimesh

    path = make(trimesh, tmp_path)
    with pytest.raises(ValueError) as err:
        check_object(SceneCfg(object_shape="mesh", object_mesh=path))
    text = str(err.value)
    assert text.startswith(f"scene.object_mesh: {path!r}: ") and reason in text and "\n" not in text


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"object_shape": "mesh"}, "object_mesh: expected the path"),
        ({"object_shape": "mesh", "object_mesh": "a.step"}, "object_mesh: expected '' | the path of an .stl"),
        ({"object_mesh": "a.stl"}, "object_mesh: a file needs object_shape = 'mesh'"),
        ({"object_shape": "mesh", "object_mesh": "a.stl", "object_size": (0.1, 0.1, 0.2)}, "object_size: not used"),
        ({"object_shape": "cylinder", "object_size": (0.08, 0.1, 0.1)}, "one diameter"),
        ({"object_shape": "sphere", "object_size": (0.08, 0.08, 0.1)}, "one diameter"),
        ({"object_shape": "capsule", "object_size": (0.08, 0.08, 0.06)}, "includes its caps"),
        ({"object_density": 500.0, "object_mass": 0.5}, "object_mass: not used with object_density"),
        ({"object_shape": "cone"}, "object_shape"),
    ],
)
def test_object_keys_are_validated(kwargs, match):
    """Reject inconsistent object keys with one line naming the key."""
    with pytest.raises(ValueError, match=match):
        SceneCfg(**kwargs)


def test_a_changed_mesh_file_is_a_new_scene(cyl_stl):
    """Rewrite the mesh file in place: the start-up cache keys of the IK and the compiled scene change."""
    import trimesh

    from wamhand_warp.engines.scene_cache import scene_key

    cfg = SceneCfg(object_shape="mesh", object_mesh=cyl_stl)
    before, digest = scene_key(cfg), object_shape.asset_digest(cfg)
    trimesh.creation.cylinder(radius=0.035, height=0.1).export(cyl_stl)
    object_shape._load_mesh.cache_clear()
    object_shape._collision_parts.cache_clear()
    assert object_shape.asset_digest(cfg) != digest
    assert scene_key(cfg) != before
    assert object_shape.extent(cfg)[0] == pytest.approx(0.07, rel=1e-6)
    assert scene_key(dataclasses.replace(cfg)) == scene_key(cfg)
