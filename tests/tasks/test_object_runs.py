"""A cylinder as a primitive and as a mesh: the same verdict and twist in the whole case study."""

import pytest


@pytest.mark.slow
def test_cylinder_primitive_and_mesh_give_the_same_outcome(tmp_path):
    """Run the 40 s case study with a cylinder (r 4 cm, h 10 cm) as a primitive and as a fine trimesh
    mesh (128 sections): both held, twist within 10 %, and the mesh's summary mass properties equal
    trimesh's for that mesh (1 %). Measured: 1.168 vs 1.179 deg (trimesh's default 32 sections:
    2.39 deg, the thumb on an edge of the prism)."""
    import numpy as np
    import trimesh

    import wamhand_warp as wh

    mesh = trimesh.creation.cylinder(radius=0.04, height=0.1, sections=128)
    mesh.export(tmp_path / "cyl.stl")
    prim = wh.simulate(wh.make_config("case_study", {"scene.object_shape": "cylinder",
                                                     "scene.object_size": (0.08, 0.08, 0.1)})).summary  # fmt: skip
    fine = wh.simulate(wh.make_config("case_study", {"scene.object_shape": "mesh",
                                                     "scene.object_mesh": str(tmp_path / "cyl.stl")})).summary  # fmt: skip
    assert prim["held"] is True and fine["held"] is True
    assert fine["object_twist_deg_max"] == pytest.approx(prim["object_twist_deg_max"], rel=0.10)
    ref = trimesh.load(tmp_path / "cyl.stl", force="mesh")
    ref.density = 0.3 / ref.volume
    np.testing.assert_allclose(fine["object"]["inertia_kg_m2"], ref.moment_inertia, rtol=0.01, atol=1e-12)
    np.testing.assert_allclose(fine["object"]["com_m"], ref.center_mass, atol=1e-9)
    assert fine["object"]["mass_kg"] == pytest.approx(0.3, rel=0.01)
