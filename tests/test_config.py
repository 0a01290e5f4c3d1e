"""Config files: TOML round trip, hash, and the error messages of unknown keys, types and overrides."""

import dataclasses

import pytest

from wamhand_warp import config
from wamhand_warp.control.grasp import GraspCfg
from wamhand_warp.tasks.case_study.scenario import PushPulse, ScenarioCfg
from wamhand_warp.model.scene import SceneCfg, SimCfg
from wamhand_warp.tasks.bare_scene import RunCfg


def _custom_run():
    return RunCfg(
        scene=SceneCfg(object_mass=0.5, object_size=(0.1, 0.12, 0.1)),
        sim=SimCfg(world_count=4, device="cuda:0", seed=7),
        duration=40.0,
    )


def test_round_trip_gives_an_equal_dataclass(tmp_path):
    cfg = _custom_run()
    path = config.dump_toml(cfg, tmp_path / "run.toml")
    back = config.load_toml(RunCfg, path)
    assert back == cfg
    assert isinstance(back.scene.object_size, tuple) and back.scene.object_size == (0.1, 0.12, 0.1)
    assert back.sim.world_count == 4 and isinstance(back.sim.world_count, int)


def test_to_dict_is_plain_and_omits_none():
    d = config.to_dict(ScenarioCfg())
    assert d["displacement"] == [0.3, 0.0, -0.5]  # tuple -> list
    assert "table_height" not in d and "pushes" not in d  # None with a None default: omitted
    # None where the default is not None is kept as "none" and read back as None
    g = GraspCfg(desired_normal_forces=None)
    assert config.to_dict(g)["desired_normal_forces"] == "none"
    assert config.loads_toml(GraspCfg, config.dumps_toml(g)).desired_normal_forces is None


def test_nested_dataclass_lists_round_trip():
    pulses = (PushPulse(start=25.0, duration=1.0, peak_force=8.0, direction=(0.0, 1.0, 0.0)),
              PushPulse(start=27.0, duration=1.5, peak_force=12.0, direction=(-1.0, 0.0, 0.0)))  # fmt: skip
    cfg = ScenarioCfg(pushes=pulses, table_height=0.2)
    text = config.dumps_toml(cfg)
    assert "[[pushes]]" in text
    assert config.loads_toml(ScenarioCfg, text) == cfg


def test_hash_is_stable_and_sensitive():
    a, b = _custom_run(), _custom_run()
    assert config.config_hash(a) == config.config_hash(b)
    assert len(config.config_hash(a)) == 64
    # an int given where a float is expected hashes like the float
    assert config.config_hash(RunCfg(duration=40)) == config.config_hash(RunCfg(duration=40.0))
    assert config.config_hash(config.loads_toml(RunCfg, config.dumps_toml(a))) == config.config_hash(a)
    c = dataclasses.replace(a, scene=dataclasses.replace(a.scene, object_mass=0.5000001))
    assert config.config_hash(c) != config.config_hash(a)


def test_unknown_key_names_the_dotted_key_and_the_allowed_ones():
    with pytest.raises(ValueError, match=r"unknown config key 'scene\.objct_mass'.*allowed: .*object_mass"):
        config.from_dict(RunCfg, {"scene": {"objct_mass": 0.5}})
    with pytest.raises(ValueError, match=r"unknown config key 'durration'.*allowed: scene, sim, sensors, duration"):
        config.loads_toml(RunCfg, "durration = 3.0")


def test_wrong_types_name_key_value_and_type():
    with pytest.raises(ValueError, match=r"'sim\.world_count': expected int, got 2\.5"):
        config.from_dict(RunCfg, {"sim": {"world_count": 2.5}})
    with pytest.raises(ValueError, match=r"'scene\.object_mass': expected float, got True"):
        config.from_dict(RunCfg, {"scene": {"object_mass": True}})  # bool is not a number
    with pytest.raises(ValueError, match=r"'sim\.world_count': expected int, got True"):
        config.from_dict(RunCfg, {"sim": {"world_count": True}})
    with pytest.raises(ValueError, match=r"'scene\.object_size\[1\]': expected float, got 'a'"):
        config.from_dict(RunCfg, {"scene": {"object_size": [0.1, "a", 0.1]}})
    with pytest.raises(ValueError, match=r"'scene': expected a table"):
        config.from_dict(RunCfg, {"scene": 3})
    # int where float is expected is fine (stored as float)
    cfg = config.from_dict(RunCfg, {"scene": {"object_mass": 1}})
    assert cfg.scene.object_mass == 1.0 and isinstance(cfg.scene.object_mass, float)


def test_post_init_errors_get_the_dotted_prefix():
    with pytest.raises(ValueError, match=r"^scene\.object_size: expected 3 finite numbers"):
        config.from_dict(RunCfg, {"scene": {"object_size": [0.1, 0.1]}})
    with pytest.raises(ValueError, match=r"^scene\.object_mass: expected a finite number > 0"):
        config.from_dict(RunCfg, {"scene": {"object_mass": -1.0}})


def test_overrides():
    cfg = config.apply_overrides(
        RunCfg(), ["scene.object_mass=0.5", "sim.world_count=4", "scene.object_size=[0.1,0.12,0.1]", "sim.device=cuda:0"]
    )
    assert cfg.scene.object_mass == 0.5
    assert cfg.sim.world_count == 4
    assert cfg.scene.object_size == (0.1, 0.12, 0.1)
    assert cfg.sim.device == "cuda:0"
    assert cfg.scene.friction == SceneCfg().friction  # untouched fields keep their values
    assert RunCfg().scene.object_mass == 0.3  # the input is not modified


def test_bad_overrides():
    with pytest.raises(ValueError, match=r"unknown config key 'scene\.objct_mass' \(did you mean 'object_mass'\?\)"):
        config.apply_overrides(RunCfg(), ["scene.objct_mass=0.5"])
    with pytest.raises(ValueError, match=r"expected dotted\.key=value"):
        config.apply_overrides(RunCfg(), ["scene.object_mass"])
    with pytest.raises(ValueError, match=r"'sim\.world_count': expected int, got 4\.0"):
        config.apply_overrides(RunCfg(), ["sim.world_count=4.0"])
    with pytest.raises(ValueError, match=r"^scene\.object_size: expected 3 finite numbers"):
        config.apply_overrides(RunCfg(), ["scene.object_size=[0.1,0.12]"])
    with pytest.raises(ValueError, match=r"config key 'duration' is not a table"):
        config.apply_overrides(RunCfg(), ["duration.x=1"])
    with pytest.raises(ValueError, match=r"cannot parse"):
        config.apply_overrides(RunCfg(), ["scene.object_size=[0.1,"])
