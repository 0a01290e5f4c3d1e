"""The environment as settings: the table on or off, the person arm | force | none, pushes in the
person model's own unit, the grab point on the object."""

import dataclasses

import numpy as np
import pytest

from wamhand_warp import config
from wamhand_warp.tasks.case_study import scenario as sc
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.preflight import check_handle_point
from wamhand_warp.tasks.case_study.scenario import PersonCfg, PushCfg, PushPulse, ScenarioCfg


def test_table_off_keeps_the_geom_without_collisions():
    """Turn the table off: the scene keeps the table geom (same indices) with contype = conaffinity = 0
    and invisible; on, it collides with the object (the object's bits)."""
    import mujoco

    from wamhand_warp.model.mjcf import OBJECT_BITS
    from wamhand_warp.model.scene import environment_mjcf

    cfg = config.apply_overrides(ExperimentCfg(), ["scenario.table.enabled=false"])
    scene = sc.scene_for_scenario(cfg.scenario, cfg.scene)
    assert scene.table is False
    on, off = (mujoco.MjModel.from_xml_string(environment_mjcf(dataclasses.replace(scene, table=v))) for v in (True, False))
    g = mujoco.mj_name2id(on, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert on.ngeom == off.ngeom and mujoco.mj_name2id(off, mujoco.mjtObj.mjOBJ_GEOM, "table") == g
    assert off.geom_contype[g] == 0 and off.geom_conaffinity[g] == 0 and off.geom_rgba[g, 3] == 0.0
    assert (on.geom_contype[g] & OBJECT_BITS[1]) and (on.geom_conaffinity[g] & OBJECT_BITS[0])


def test_pushes_take_the_person_models_unit():
    """Give explicit pulses: a force with the force model, an excursion with the arm model (a factor on
    person.excursion in the arm's unit profile); the other unit is refused in one line."""
    force = PushPulse(start=25.0, duration=1.0, peak_force=6.0, direction=(0.0, 0.0, 1.0))
    reach = PushPulse(start=25.0, duration=1.0, peak_excursion=0.03, direction=(0.0, 0.0, 1.0))
    f_cfg = ScenarioCfg(person=PersonCfg(model="force"), push=PushCfg(pulses=(force,)))
    np.testing.assert_allclose(sc.push_force(sc.push_profile(f_cfg), 25.5), [0.0, 0.0, 6.0], atol=1e-12)
    a_cfg = ScenarioCfg(person=PersonCfg(model="arm", excursion=0.02), push=PushCfg(pulses=(reach,)))
    prof = sc.push_profile(a_cfg, unit=True)
    assert prof.peak_force[0] * a_cfg.person.excursion == pytest.approx(0.03, rel=1e-12)
    with pytest.raises(ValueError, match=r"^push\.pulses\[0\]\.peak_force: a force \[N\], but person\.model = 'arm'"):
        ScenarioCfg(person=PersonCfg(model="arm"), push=PushCfg(pulses=(force,)))
    with pytest.raises(ValueError, match=r"^push\.pulses\[0\]\.peak_excursion: an excursion \[m\], but person\.model = 'force'"):
        ScenarioCfg(person=PersonCfg(model="force"), push=PushCfg(pulses=(reach,)))
    with pytest.raises(ValueError, match="expected one of peak_force"):
        PushPulse(start=25.0, duration=1.0, direction=(1.0, 0.0, 0.0))
    # the same refusal from TOML
    toml = """[scenario.person]\nmodel = "arm"\n[[scenario.push.pulses]]\nstart = 25.0\nduration = 1.0
peak_force = 5.0\ndirection = [1.0, 0.0, 0.0]\n"""
    with pytest.raises(ValueError, match=r"^scenario\.push\.pulses\[0\]\.peak_force: a force"):
        config.loads_toml(ExperimentCfg, toml)


def test_person_none_is_nobody():
    """Set the person to none: a valid key value listed by config show, and no grab point is checked."""
    cfg = config.apply_overrides(ExperimentCfg(), ["scenario.person.model=none", "scenario.person.handle_point=[0,0,0]"])
    check_handle_point(cfg)  # nobody grabs it
    rows = {r["key"]: r for r in config.describe(ExperimentCfg)}
    assert rows["scenario.person.model"]["allowed"] == "arm | force | none"


@pytest.mark.parametrize(
    "overrides, ok",
    [
        ([], True),
        (["scene.handle=false"], False),  # the default grab point is on the missing bar
        (["scene.handle=false", "scenario.person.handle_point=[0.05,0,0]"], True),  # the box's +x face
        (["scenario.person.handle_point=[0,0,0]"], False),  # the box's centre, 5 cm deep
        (["scene.object_shape=sphere", "scene.object_size=[0.08,0.08,0.08]", "scene.handle=false",
          "scenario.person.handle_point=[0.04,0,0]"], True),
    ],
)
def test_the_grab_point_must_lie_on_the_object(overrides, ok):
    """Check the person's grab point against the object's surface (body and handle, 2 cm)."""
    cfg = config.apply_overrides(ExperimentCfg(), overrides)
    if ok:
        check_handle_point(cfg)
    else:
        with pytest.raises(ValueError, match=r"^scenario\.person\.handle_point: .* the object's surface"):
            check_handle_point(cfg)


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["scenario.push.force_range=[2.0,5.0]"], r"^scenario\.push\.force_range: forces \[N\] of generated pulses, not used by person\.model = 'arm'"),
        (["scenario.person.model=force", "scenario.person.excursion=0.03"], r"^scenario\.person\.excursion: a parameter of the person's arm"),
        (["scenario.person.model=force", "scenario.person.stiffness=500"], r"^scenario\.person\.stiffness: a parameter of the person's arm"),
    ],
)
def test_a_key_the_person_model_does_not_use_is_refused(overrides, match):
    """Refuse, in one line, a non-default value of a key the chosen person model would ignore."""
    with pytest.raises(ValueError, match=match):
        config.apply_overrides(ExperimentCfg(), overrides)
    config.apply_overrides(ExperimentCfg(), ["scenario.person.model=force", "scenario.push.force_range=[2.0,5.0]"])
