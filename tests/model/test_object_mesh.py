"""The object's trimesh meshes and the MJCF inertial computed from them."""

import dataclasses
import math

import numpy as np
import pytest

from wamhand_warp.model import object_mesh
from wamhand_warp.model.scene import SceneCfg, environment_mjcf, object_inertia


def test_box_alone_gives_the_analytic_inertia():
    """Integrate the box mesh: mass, centre and inertia equal the solid-box formulas."""
    cfg = SceneCfg(object_size=(0.1, 0.12, 0.08), object_mass=0.4)
    mass, com, inertia = object_mesh.mass_properties(cfg)
    assert mass == pytest.approx(0.4, rel=1e-12)
    np.testing.assert_array_equal(com, 0.0)
    np.testing.assert_allclose(inertia, np.diag(object_inertia(0.4, cfg.object_size)), rtol=1e-12, atol=0)


def test_handle_mass_moves_the_centre_of_mass_as_the_parts_predict():
    """Give the handle 50 g: the centre moves along +x by the mass-weighted part centres (analytic capsule
    volumes, 1 %), stays on the y and z symmetry planes, and the inertia grows about y and z."""
    cfg = SceneCfg(handle_mass=0.05)
    mass, com, inertia = object_mesh.mass_properties(cfg)
    assert mass == pytest.approx(0.35, rel=1e-12)
    hx = 0.5 * cfg.object_size[0]
    post_x = hx + cfg.handle_offset
    vol = lambda r, length: math.pi * r * r * length + 4.0 / 3.0 * math.pi * r**3  # noqa: E731
    v_post, v_bar = vol(object_mesh.POST_RADIUS, cfg.handle_offset), vol(object_mesh.BAR_RADIUS, cfg.handle_length)
    x_handle = (2 * v_post * 0.5 * (hx + post_x) + v_bar * post_x) / (2 * v_post + v_bar)
    assert com[0] == pytest.approx(0.05 * x_handle / 0.35, rel=1e-2)
    assert com[1] == 0.0 and com[2] == 0.0
    box = np.diag(object_inertia(0.3, cfg.object_size))
    assert inertia[1, 1] > box[1, 1] and inertia[2, 2] > box[2, 2]
    assert inertia[0, 1] == inertia[0, 2] == inertia[1, 2] == 0.0
    assert np.all(np.linalg.eigvalsh(inertia) > 0)


def test_the_mesh_is_closed_and_covers_box_and_handle():
    """Build one closed mesh per part; the whole object spans the box and the handle."""
    cfg = SceneCfg()
    for part in object_mesh.object_parts(cfg):
        assert object_mesh.part_mesh(part).is_watertight, part.name
    lo, hi = object_mesh.object_mesh(cfg).bounds
    assert lo[0] == pytest.approx(-0.05) and hi[0] == pytest.approx(0.05 + cfg.handle_offset + object_mesh.BAR_RADIUS)


def test_mjcf_inertial_is_the_mesh_one():
    """Compile the environment MJCF with MuJoCo: the object's mass and centre are trimesh's."""
    import mujoco

    cfg = SceneCfg(handle_mass=0.05)
    model = mujoco.MjModel.from_xml_string(environment_mjcf(cfg))
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    mass, com, inertia = object_mesh.mass_properties(cfg)
    assert model.body_mass[body] == pytest.approx(mass, rel=1e-9)
    np.testing.assert_allclose(model.body_ipos[body], com, atol=1e-9)
    np.testing.assert_allclose(np.sort(model.body_inertia[body]), np.sort(np.linalg.eigvalsh(inertia)), rtol=1e-6)
    plain = mujoco.MjModel.from_xml_string(environment_mjcf(SceneCfg()))
    np.testing.assert_array_equal(plain.body_inertia[body], object_inertia(0.3, (0.1, 0.1, 0.1)))


def test_handle_mass_is_validated():
    """Reject a negative or non-finite handle mass, naming the field."""
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="handle_mass: expected a finite number >= 0"):
            dataclasses.replace(SceneCfg(), handle_mass=bad)
