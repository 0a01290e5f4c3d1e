"""The three friction keys: what each sets, and the same numbers whether built or set per world."""

import numpy as np
import pytest

from wamhand_warp.model import contact_model as cm
from wamhand_warp.model.scene import SceneCfg, SimCfg

KEYS = {"friction": 0.5, "link_friction": 0.65, "table_friction": 1.15}


def _model_fields(m) -> dict:
    """Every numeric array of a MuJoCo model (the compiled physics), by name."""
    out = {}
    for name in dir(m):
        if name.startswith("_"):
            continue
        try:
            v = getattr(m, name)
        except Exception:  # noqa: BLE001 - properties that need arguments
            continue
        if isinstance(v, np.ndarray) and v.dtype.kind in "fiub":
            out[name] = v.copy()
    return out


def test_friction_values_pads_carry_torsion_others_sliding_only():
    """Give the pads (mu, mu_t(mu), 0) and the links / table (mu, 0, 0), rounded as the MJCF writes them."""
    mu, mu_t, roll = cm.friction_values("friction", 0.5)
    assert (mu, roll) == (0.5, 0.0)
    assert mu_t == pytest.approx(cm.torsional_coefficient(0.5), rel=5e-6)
    assert mu_t == pytest.approx(0.5 / 0.8 * cm.torsional_coefficient(0.8), rel=5e-6)  # mu_t is proportional to mu
    assert cm.friction_values("link_friction", 0.65) == (0.65, 0.0, 0.0)
    assert cm.friction_values("table_friction", 1.0 / 3.0) == (0.333333, 0.0, 0.0)
    with pytest.raises(ValueError, match="friction key"):
        cm.friction_values("object_friction", 0.5)
    with pytest.raises(ValueError, match="table_friction: expected a finite value > 0"):
        cm.friction_values("table_friction", 0.0)


def test_scene_mjcf_pairs_take_each_keys_value():
    """Compile the scene MJCF: each object pair's friction (MuJoCo's max rule) is its own key's."""
    import mujoco

    from wamhand_warp.model.scene import _scene_mjcf

    m = mujoco.MjModel.from_xml_string(_scene_mjcf(SceneCfg(**KEYS)))
    fr = lambda n: m.geom(n).friction  # noqa: E731
    obj = fr("object_box")
    for pad in cm.PAD_GEOMS:
        np.testing.assert_allclose(np.maximum(fr(pad), obj), cm.friction_values("friction", 0.5))
        assert m.geom(pad).condim[0] == cm.PAD_CONDIM
    for link in cm.HAND_LINK_GEOMS:
        np.testing.assert_allclose(np.maximum(fr(link), obj), [0.65, 0.0, 0.0])
    for env in cm.ENV_GEOMS:
        np.testing.assert_allclose(np.maximum(fr(env), obj), [1.15, 0.0, 0.0])
    np.testing.assert_allclose(obj, cm.OBJECT_FRICTION)


@pytest.mark.parametrize("solver", ["mujoco_c"])
def test_built_and_per_world_friction_give_the_same_model_and_steps(solver):
    """Build at the three keys, and build at the defaults then set them per world: every field of the
    compiled MuJoCo model is equal, and 300 steps give the same signals bit for bit."""
    from tests.engines.test_engine import _engine

    built = _engine(SceneCfg(**KEYS), solver=solver)
    per_world = _engine(SceneCfg(), solver=solver)
    for name, v in KEYS.items():
        per_world.set_world_param(name, [v])
        np.testing.assert_allclose(per_world.get_world_param(name), [v], rtol=1e-7)
    a, b = _model_fields(built.engine.models[0]), _model_fields(per_world.engine.models[0])
    differ = [k for k in a if not np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")]
    assert differ == []
    for _ in range(300):
        built.step()
        per_world.step()
    for field in ("object_pose", "hand_q", "contact_force_n", "wrist_wrench"):
        np.testing.assert_array_equal(getattr(built.signals, field).numpy(), getattr(per_world.signals, field).numpy())


def test_newton_per_world_friction_writes_pads_torsion():
    """Newton's per-world path: pad shapes get sliding and torsion, link and environment shapes their
    own sliding; the values equal those of a scene built at the keys."""
    from wamhand_warp.engines.newton import NewtonEngine

    sim = SimCfg(solver="mujoco_cpu")
    e = NewtonEngine(SceneCfg(), sim)
    for name, v in KEYS.items():
        e.set_world_param(name, [v])
    ref = NewtonEngine(SceneCfg(**KEYS), sim)
    for arr in ("shape_material_mu", "shape_material_mu_torsional", "shape_material_mu_rolling"):
        np.testing.assert_array_equal(getattr(e.model, arr).numpy(), getattr(ref.model, arr).numpy())
    pads = np.isin(e._shape_role, (0, 1, 2))
    assert pads.sum() == 3
    np.testing.assert_allclose(e.model.shape_material_mu_torsional.numpy()[pads], cm.friction_values("friction", 0.5)[1], rtol=1e-6)
    for name, v in KEYS.items():
        np.testing.assert_allclose(e.get_world_param(name), [v], rtol=1e-6)
