"""Soft-finger pad contact: the torsion bound of the model, its MuJoCo realisation, and Newton's import."""

import math

import mujoco
import numpy as np
import pytest

from wamhand_warp.model import contact_model as cm
from wamhand_warp.model import robot


def test_torsional_coefficient_is_hertz_soft_finger_at_nominal_force():
    """Make mu_t f_n equal (3 pi / 16) mu a f_n at the nominal force, with a from Hertz (hand-computed)."""
    e_star = robot.PAD_YOUNG_MODULUS / (1 - robot.PAD_POISSON**2)
    f = robot.PAD_NOMINAL_FORCE
    a = (3 * f * robot.PAD_RADIUS / (4 * e_star)) ** (1 / 3)
    assert a == pytest.approx(2.4662e-3, rel=1e-4)  # 2 MPa skin, R = 8 mm, 6.67 N
    for mu in (0.4, 0.8, 1.2):
        assert cm.torsional_coefficient(mu) * f == pytest.approx(3 * math.pi / 16 * mu * a * f, rel=1e-12)


@pytest.mark.parametrize("normal_force", [3.0, robot.PAD_NOMINAL_FORCE, 10.0])
def test_single_pad_transmits_the_soft_contact_bound(normal_force):
    """Ramp a twist on a box pressed by one pad: the largest torque about the normal is mu_t f_n within 2 %."""
    r = cm.measure_torsion_limit(normal_force)
    assert r["contacts"] == 1
    assert r["normal_force"] == pytest.approx(normal_force, rel=0.02)
    assert r["max_torque"] == pytest.approx(r["bound"], rel=0.02)
    # Hertz grows as f^(4/3), MuJoCo's cone as f: equal at the nominal force, (f / f_nom)^(1/3) apart elsewhere.
    ratio = (r["normal_force"] / robot.PAD_NOMINAL_FORCE) ** (1 / 3)
    assert r["soft_finger_bound"] / r["bound"] == pytest.approx(ratio, rel=0.01)
    # On this fixture (hinge through the contact point: the tangential block is nearly singular and noslip
    # does nothing) MuJoCo's regularized torsion row turns faster than 0.01 rad/s under 10 % of the bound.
    # The free held object does not creep below its bound (tests/tools/test_checks_grasp.py).
    assert r["slip_torque"] < 0.1 * r["bound"]


def test_engine_impratio_is_the_contact_models():
    """SimCfg's default impratio is the one the contact model documents (and the fixture uses)."""
    from wamhand_warp.model.scene import SimCfg

    assert SimCfg().impratio == cm.IMPRATIO


def test_high_impratio_makes_the_pad_stick():
    """At impratio 1000 the box stays put (< 0.01 rad/s) to 40 % of the bound; the bound itself is unchanged."""
    r = cm.measure_torsion_limit(impratio=cm.STICKY_IMPRATIO)
    assert r["max_torque"] == pytest.approx(r["bound"], rel=0.02)
    assert r["slip_torque"] >= 0.4 * r["bound"]


def test_pad_indentation_is_of_hertz_order():
    """The pad's MuJoCo indentation at the nominal force lies within a factor 2 of Hertz's a^2 / R."""
    r = cm.measure_torsion_limit(ramp_s=0.01)
    assert 0.5 < r["penetration"] / r["hertz_indentation"] < 2.0


def test_committed_mjcf_pads_are_condim4():
    """Compile the committed robot MJCF: pads condim 4 with (mu, mu_t, 0), the other robot geoms condim 3."""
    from wamhand_warp.model import mjcf

    m = mujoco.MjModel.from_xml_path(str(mjcf.asset_path()))
    for k in (1, 2, 3):
        g = m.geom(f"f{k}_pad_col")
        assert g.condim[0] == 4
        np.testing.assert_allclose(g.friction, [0.8, cm.torsional_coefficient(), 0.0], rtol=1e-5)
        np.testing.assert_allclose(g.solimp, robot.PAD_SOLIMP, rtol=1e-6)
        assert g.solmix[0] == cm.PAD_SOLMIX
    assert m.geom("f1_inner_col").condim[0] == 3
    assert m.geom("f1_inner_col").friction[1] == 0.0


def test_newton_keeps_contact_fields_and_apply_contact_model_writes_them():
    """Build the engine: Newton's compiled mj_model carries condim, friction (the pads': sliding 0.6 and
    its torsion; the object's none), solimp, solmix; apply_contact_model rewrites mu."""
    from wamhand_warp.engines.newton import NewtonEngine
    from wamhand_warp.model.scene import SceneCfg, SimCfg

    e = NewtonEngine(SceneCfg(friction=0.6), SimCfg())
    m = e.solver.mj_model
    ids = cm.geom_leaf_ids(m)
    assert m.opt.impratio == pytest.approx(cm.IMPRATIO)
    for name in cm.PAD_GEOMS:
        (i,) = ids[name]
        assert m.geom_condim[i] == 4
        np.testing.assert_allclose(m.geom_friction[i], [0.6, cm.torsional_coefficient(0.6), 0.0], rtol=1e-5)
        np.testing.assert_allclose(m.geom_solimp[i], robot.PAD_SOLIMP, rtol=1e-6)
        assert m.geom_solmix[i] == pytest.approx(cm.PAD_SOLMIX)
    (b,) = ids["object_box"]
    assert m.geom_condim[b] == 3
    np.testing.assert_allclose(m.geom_friction[b], cm.OBJECT_FRICTION, rtol=1e-6)
    cm.apply_contact_model(m, mu=1.1)
    np.testing.assert_allclose(m.geom_friction[b], cm.OBJECT_FRICTION, rtol=1e-6)
    np.testing.assert_allclose(m.geom_friction[ids["f2_pad_col"][0]], [1.1, cm.torsional_coefficient(1.1), 0.0], rtol=1e-6)
    with pytest.raises(ValueError, match="friction: expected a finite value > 0"):
        cm.apply_contact_model(m, mu=-1.0)
    with pytest.raises(ValueError, match="not in the model"):
        cm.apply_contact_model(m, pad_geoms=("no_such_pad",))
