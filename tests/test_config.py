"""Config files: TOML round trip, hash, the error messages of unknown keys, types and overrides; the
declared ranges and choices of every field (one validator); derived keys (one owner per key); what
config show lists; the checks before the build (preflight)."""

import dataclasses
import json
import math
import types
import typing

import pytest

from wamhand_warp import config, config_migration
from wamhand_warp.control.controller import ControllerCfg
from wamhand_warp.control.grasp import GraspCfg
from wamhand_warp.model.scene import SceneCfg, SimCfg
from wamhand_warp.tasks.bare_scene import RunCfg
from wamhand_warp.tasks.case_study import preflight
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg, case_study_controller
from wamhand_warp.tasks.case_study.scenario import (
    GraspPhaseCfg,
    MotionCfg,
    PersonCfg,
    PushCfg,
    PushPulse,
    ScenarioCfg,
    TableCfg,
    scene_for_scenario,
)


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
    assert d["motion"]["displacement"] == [0.3, 0.0, -0.5]  # tuple -> list
    assert "height" not in d["table"] and "pulses" not in d["push"]  # None with a None default: omitted
    # None where the default is not None is kept as "none" and read back as None
    g = GraspCfg(desired_normal_forces=None)
    assert config.to_dict(g)["desired_normal_forces"] == "none"
    assert config.loads_toml(GraspCfg, config.dumps_toml(g)).desired_normal_forces is None


def test_nested_dataclass_lists_round_trip():
    pulses = (PushPulse(start=25.0, duration=1.0, peak_force=8.0, direction=(0.0, 1.0, 0.0)),
              PushPulse(start=27.0, duration=1.5, peak_force=12.0, direction=(-1.0, 0.0, 0.0)))  # fmt: skip
    cfg = ScenarioCfg(push=PushCfg(pulses=pulses), table=TableCfg(height=0.2), person=PersonCfg(model="force"))
    text = config.dumps_toml(cfg)
    assert "[[push.pulses]]" in text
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
    with pytest.raises(ValueError, match=r"^scene\.object_size: expected length 3, got 2"):
        config.from_dict(RunCfg, {"scene": {"object_size": [0.1, 0.1]}})
    with pytest.raises(ValueError, match=r"^scene\.object_mass: expected a finite number > 0 and <= 10 kg, got -1\.0$"):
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
    with pytest.raises(ValueError, match=r"^scene\.object_size: expected length 3, got 2"):
        config.apply_overrides(RunCfg(), ["scene.object_size=[0.1,0.12]"])
    with pytest.raises(ValueError, match=r"config key 'duration' is not a table"):
        config.apply_overrides(RunCfg(), ["duration.x=1"])
    with pytest.raises(ValueError, match=r"cannot parse"):
        config.apply_overrides(RunCfg(), ["scene.object_size=[0.1,"])


# ------------------------------------------------------------------ declared ranges (one validator)



def _config_classes(cls=ExperimentCfg, seen=None):
    """Every dataclass of the run config trees (ExperimentCfg's, RunCfg's) and PushPulse."""
    seen = {} if seen is None else seen
    if cls in seen:
        return seen
    seen[cls] = None
    hints = config._hints(cls)
    for f in dataclasses.fields(cls):
        h = hints[f.name]
        if isinstance(h, type) and dataclasses.is_dataclass(h):
            _config_classes(h, seen)
    return seen


CLASSES = list(_config_classes()) + [c for c in _config_classes(RunCfg) if c not in _config_classes()] + [PushPulse]
_PULSE = PushPulse(start=25.0, duration=1.0, peak_force=5.0, direction=(1.0, 0.0, 0.0))


def _default(cls):
    return _PULSE if cls is PushPulse else cls()


def _numeric(hint) -> bool:
    if hint in (int, float, tuple):
        return True
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_numeric(a) for a in args if a is not type(None))
    if origin is tuple:
        return all(_numeric(a) for a in args if a is not Ellipsis)
    return False


def test_every_numeric_field_declares_its_range_and_every_string_its_choices():
    """Each number of every config field has declared Bounds; each string is a Literal or a Pattern."""
    missing = []
    for cls in CLASSES:
        hints, bounds = config._hints(cls), config.field_bounds(cls)
        for f in dataclasses.fields(cls):
            h = hints[f.name]
            if h is bool or (isinstance(h, type) and dataclasses.is_dataclass(h)) or f.name in ("pulses", "segments"):
                continue
            if h is str or (typing.get_origin(h) is not None and str in typing.get_args(h)):
                if config.field_meta(cls, config.Pattern).get(f.name) is None:
                    missing.append(f"{cls.__name__}.{f.name} (str)")
                continue
            if config.literal_choices(h) is not None:
                continue
            if _numeric(h) and f.name not in bounds:
                missing.append(f"{cls.__name__}.{f.name}")
    assert not missing, missing
    assert len(CLASSES) >= 12


def _outside(b: config.Bounds, integer: bool):
    """Values just outside each declared end, and NaN for finite fields."""
    out = []
    step = (lambda v: 1) if integer else (lambda v: max(abs(v), 1.0) * 1e-6)
    if b.gt is not None:
        out.append(b.gt)
    if b.ge is not None:
        out.append(b.ge - step(b.ge))
    if b.lt is not None:
        out.append(b.lt)
    if b.le is not None:
        out.append(b.le + step(b.le))
    if b.finite and not integer:
        out.append(float("nan"))
    return out


def _with_first(default, bad):
    if isinstance(default, tuple):
        if default and isinstance(default[0], tuple):
            return (_with_first(default[0], bad),) + default[1:]
        return (bad,) + default[1:]
    return bad


def test_every_declared_bound_is_enforced_with_one_line_naming_field_value_and_range():
    """Just outside every declared end (and NaN) is refused by the generic validator, naming the field
    (with its element index), the value and the allowed range; the default is accepted."""
    checked = 0
    for cls in CLASSES:
        base = _default(cls)
        hints = config._hints(cls)
        for name, b in config.field_bounds(cls).items():
            integer = config._is_int_hint(hints[name])
            default = getattr(base, name)
            for bad in _outside(b, integer):
                value = _with_first(default if default is not None else 0.0, bad)
                with pytest.raises(ValueError) as exc:
                    dataclasses.replace(base, **{name: value})
                msg = str(exc.value)
                assert "\n" not in msg and msg.startswith(name), (cls.__name__, name, bad, msg)
                assert repr(bad) in msg and b.allowed() in msg, (cls.__name__, name, bad, msg)
                checked += 1
    assert checked > 300


def test_literal_fields_refuse_other_values_and_config_show_lists_the_choices():
    """A closed set is a Literal: another value is refused naming the choices (also from Python), and
    config show's "allowed" lists them."""
    with pytest.raises(ValueError, match=r"^contact_normals: expected one of 'tactile', 'nominal', got 'tactle'$"):
        ControllerCfg(contact_normals="tactle")
    with pytest.raises(ValueError, match=r"^shape: expected one of 'raised_cosine', 'min_jerk', got 'square'$"):
        PushCfg(shape="square")
    with pytest.raises(ValueError, match=r"^device: expected cpu \| cuda \| cuda:N, got 'gpu0'$"):
        SimCfg(device="gpu0")
    rows = {r["key"]: r for r in config.describe(ExperimentCfg)}
    for key, choices in [("controller.contact_normals", "tactile | nominal"), ("scenario.push.shape", "raised_cosine | min_jerk"),
                         ("scene.torqueswitch", "servo | equality"), ("sim.solver", "auto | mujoco_c | mujoco_rollout | mujoco_warp | mujoco_cpu"),
                         ("controller.h_comp_mode", "off | static | full"), ("sim.device", "cpu | cuda | cuda:N"),
                         ("scenario.grasp.closing", "true | false")]:  # fmt: skip
        assert rows[key]["allowed"] == choices, key
    assert rows["scene.object_mass"]["allowed"] == "> 0 and <= 10" and rows["scene.object_mass"]["unit"] == "kg"
    assert rows["sim.seed"]["allowed"] == ">= 0 and < 2**31"
    assert [k for k, r in rows.items() if not r["allowed"]] == ["scenario.motion.segments", "scenario.push.pulses"]  # table arrays


# ----------------------------------------------------------------------------- one owner per key


DERIVED = config.derived_keys(ExperimentCfg)


def _nested(dotted: str, value):
    d = value
    for part in reversed(dotted.split(".")):
        d = {part: d}
    return d


def test_the_case_study_derived_keys_are_declared():
    assert set(DERIVED) == {
        "scene.palm_yaw", "scene.table_height", "scene.table_tilt", "scene.table", "scene.closing_gap",
        "controller.grasp.desired_normal_forces", "controller.impedance.selection", "controller.clik.spread",
        "controller.hand_model.compensation", "controller.hand_model.with_matrices",
    }  # fmt: skip


@pytest.mark.parametrize("key", sorted(DERIVED))
def test_setting_a_derived_key_is_refused_with_the_key_to_set_instead(key):
    """TOML, --set and Python construction all refuse a derived key with one line naming its source;
    it is neither written to config.toml nor listed by config show."""
    value = config.get_path(ExperimentCfg(), key)
    line = DERIVED[key]
    assert line.startswith(key + " is ") and "\n" not in line
    with pytest.raises(ValueError) as exc:
        config.from_dict(ExperimentCfg, _nested(key, config._plain(value)))
    assert str(exc.value) == line
    with pytest.raises(ValueError) as exc:
        config.apply_overrides(ExperimentCfg(), [f"{key}={json.dumps(config._plain(value))}"])
    assert str(exc.value) == line
    flat = _flat(config.to_dict(ExperimentCfg()))
    assert key not in flat
    assert key not in {r["key"] for r in config.describe(ExperimentCfg)}


def test_messages_name_the_source_key():
    assert DERIVED["controller.grasp.desired_normal_forces"] == (
        "controller.grasp.desired_normal_forces is set by the case study from scenario.grasp.desired_normal_forces; "
        "set that instead")
    assert DERIVED["controller.hand_model.compensation"].endswith("from controller.h_comp_mode; set that instead")
    assert "not a configuration key" in DERIVED["controller.hand_model.with_matrices"]


def test_a_derived_key_set_from_python_is_refused_too():
    with pytest.raises(ValueError, match=r"^scene\.palm_yaw is set by the case study from scenario\.motion\.initial_yaw"):
        ExperimentCfg(scene=SceneCfg(palm_yaw=0.1))
    with pytest.raises(ValueError, match=r"^hand_model\.compensation is set by the controller from h_comp_mode"):
        ControllerCfg(hand_model=ControllerCfg().hand_model.__class__(compensation="static", with_matrices=False))
    # the bare scene (RunCfg) owns its palm yaw: there it is a user key
    assert config.apply_overrides(RunCfg(), ["scene.palm_yaw=0.1"]).scene.palm_yaw == 0.1


def test_the_derived_values_follow_their_sources():
    """What the case study runs: each derived key takes its source's value (the scene's from
    scene_for_scenario, the controller's from case_study_controller)."""
    sc = ScenarioCfg(motion=MotionCfg(initial_yaw=0.2, wrist_selection=(1.0, 1.0, 0.0, 0.0, 0.0, 1.0)),
                     table=TableCfg(height=0.41, tilt=(0.1, -0.05)),
                     grasp=GraspPhaseCfg(closing_gap=0.3, desired_normal_forces=(4.0, 4.0, 8.0), spread=0.1))  # fmt: skip
    cfg = ExperimentCfg(scenario=sc)
    scene = scene_for_scenario(cfg.scenario, cfg.scene)
    assert (scene.palm_yaw, scene.table_height, scene.table_tilt, scene.closing_gap) == (0.2, 0.41, (0.1, -0.05), 0.3)
    assert scene_for_scenario(dataclasses.replace(sc, grasp=GraspPhaseCfg(closing=False)), cfg.scene).closing_gap == 0.0
    ctl = case_study_controller(cfg)
    assert ctl.grasp.desired_normal_forces == (4.0, 4.0, 8.0)
    assert ctl.impedance.selection == (1.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    assert ctl.clik.spread == 0.1
    assert ctl.impedance.stiffness_p == cfg.controller.impedance.stiffness_p  # user keys untouched


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_config_show_defaults_are_the_default_runs_values():
    """The listed default of every key is ExperimentCfg()'s (a nested table's default is its parent's:
    the case study's wrist gains [40, 400, 40], not WristImpedanceCfg's [400, 400, 400])."""
    rows = {r["key"]: r for r in config.describe(ExperimentCfg)}
    flat = _flat(config.to_dict(ExperimentCfg()))
    assert set(flat) <= set(rows)
    for key, row in rows.items():
        if "[]." in key:  # a key of each entry of a table array: its own default, or (required)
            continue
        if key in flat:
            assert json.loads(row["default"]) == flat[key], key
        else:  # keys whose default None is not written
            assert row["default"] == "none", key
    assert json.loads(rows["controller.impedance.stiffness_p"]["default"]) == [30.0, 400.0, 30.0]


def test_a_partial_nested_table_keeps_the_parents_defaults():
    cfg = config.loads_toml(ExperimentCfg, "[controller.impedance]\nmass = [2.0, 2.0, 2.0, 0.1, 0.1, 0.1]\n")
    assert cfg.controller.impedance.mass == (2.0, 2.0, 2.0, 0.1, 0.1, 0.1)
    assert cfg.controller.impedance.stiffness_p == ExperimentCfg().controller.impedance.stiffness_p == (30.0, 400.0, 30.0)
    assert cfg.controller.hand_model == ExperimentCfg().controller.hand_model


# ------------------------------------------------------------------------ checks before the work


@pytest.mark.parametrize(
    ("override", "line"),
    [
        ("scene.object_mass=1e30", "scene.object_mass: expected a finite number > 0 and <= 10 kg, got 1e+30"),
        ("scene.object_size=[1e-6, 0.1, 0.1]", "scene.object_size[0]: expected a finite number >= 0.01 and <= 0.5 m, got 1e-06"),
        ("duration=1e-9", "duration: expected at least one physics step, sim.dt = 0.001 s, got 1e-09"),
        (f"sim.seed={2**70}", f"sim.seed: expected an integer >= 0 and < 2**31, got {2**70}"),
        ("sim.seed=2147483648", "sim.seed: expected an integer >= 0 and < 2**31, got 2147483648"),
        ("scene.palm_position=[1.5, 0.0, 1.0]", ("scene.palm_position: expected within the arm's reach (wrist centre <= "
                                                "0.855 m from base_position (0.0, 0.0, 0.8)), got (1.5, 0.0, 1.0) (1.525 m)")),
        ("sim.device=\"cuda:x\"", "sim.device: expected cpu | cuda | cuda:N, got 'cuda:x'"),
        ("scenario.push.seed=-1", "scenario.push.seed: expected an integer >= 0 and < 2**63, got -1"),
    ],
)
def test_physical_ranges_are_refused_when_the_config_is_built(override, line):
    """Refused while the config is built (before any model): one line, field, value, what is allowed."""
    with pytest.raises(ValueError) as exc:
        config.apply_overrides(ExperimentCfg(), [override])
    assert str(exc.value) == line


def test_the_largest_seed_the_noise_takes_is_accepted():
    assert config.apply_overrides(ExperimentCfg(), [f"sim.seed={2**31 - 1}"]).sim.seed == 2**31 - 1
    assert config.apply_overrides(ExperimentCfg(), ["duration=0.001"]).run_duration == 0.001


def test_arm_reach_is_the_extended_arm():
    """ARM_REACH = |(a3, d3)| + |(a4, d5)| of the WAM's DH table; the default palm is inside it."""
    from wamhand_warp.model import scene as scene_mod

    assert scene_mod.ARM_REACH == pytest.approx(math.hypot(0.045, 0.55) + math.hypot(0.045, 0.30), abs=1e-12)
    assert scene_mod.wrist_centre_distance(SceneCfg()) < scene_mod.ARM_REACH


def test_device_check_without_and_with_gpus(monkeypatch):
    preflight.check_device("cpu")
    monkeypatch.setattr(preflight, "cuda_device_count", lambda: 0)
    for dev in ("cuda", "cuda:0"):
        with pytest.raises(ValueError, match=rf"^sim\.device: '{dev}' needs a CUDA GPU and this machine has none"):
            preflight.check_device(dev)
    monkeypatch.setattr(preflight, "cuda_device_count", lambda: 2)
    preflight.check_device("cuda:1")
    with pytest.raises(ValueError, match=r"^sim\.device: expected one of cpu, cuda, cuda:0, cuda:1 on this machine, got 'cuda:2'$"):
        preflight.check_device("cuda:2")


@pytest.mark.slow
def test_setup_check_refuses_a_pose_inside_the_sphere_the_joint_stops_forbid():
    """The set-up IK (before the build) refuses a palm pose within the reach sphere that the joint stops
    forbid (the IK gives up after its restarts: ~20 s)."""
    cfg = config.apply_overrides(ExperimentCfg(), ["scene.palm_position=[0.0, 0.0, 1.5]"])  # within the sphere
    with pytest.raises(ValueError, match=r"^scene\.palm_position: \(0\.0, 0\.0, 1\.5\) m .* not reachable within the arm's joint stops"):
        preflight.check_setup(cfg)


def test_setup_check_names_the_scenario_key_of_a_derived_scene_value():
    cfg = config.apply_overrides(ExperimentCfg(), ["scenario.table.height=2.5"])  # over the base + 1 m
    with pytest.raises(ValueError, match=r"^scenario\.table_height: expected 0 < height < 1\.8 m, got 2\.5$"):
        preflight.check_setup(cfg)


def test_setup_check_refuses_an_object_the_fingers_cannot_close_on():
    cfg = config.apply_overrides(ExperimentCfg(), ["scene.object_size=[0.1, 0.3, 0.1]"])
    with pytest.raises(ValueError, match=r"^scene\.object_size: the fingers cannot close on a 0\.3 m wide object"):
        preflight.check_setup(cfg)


# --------------------------------------------------------------- config show tells the truth


def _shown():
    from typer.testing import CliRunner
    from wamhand_warp.cli import app

    res = CliRunner().invoke(app, ["config", "show", "--json"])
    assert res.exit_code == 0, res.output
    return {r["key"]: (None if r["default"] == "none" else json.loads(r["default"]))
            for r in map(json.loads, res.output.splitlines()) if "[]." not in r["key"]}  # fmt: skip


@pytest.mark.slow
def test_config_show_agrees_with_a_default_run(tmp_path, monkeypatch):
    """`wamhand run --duration 0.004` (one build, ~25 s of CPU): every key `wamhand config show` lists
    has the value of the run's config.toml (its --duration aside), config.toml holds no other key, and
    the scene and controller the run actually built use the listed values (a key the case study
    replaced would differ: those are declared derived, and hold their source's value)."""
    import tomllib

    from typer.testing import CliRunner
    from wamhand_warp.cli import app

    from wamhand_warp.tasks.case_study import study

    built = []

    class Recording(study.CaseStudy):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            built.append(self)

    monkeypatch.setattr(study, "CaseStudy", Recording)
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", "--duration", "0.004", "--no-rerun", "--out", str(out)])
    assert res.exit_code == 0, res.output
    written = _flat(tomllib.loads((out / "config.toml").read_text(encoding="utf-8")))
    assert written.pop("duration") == 0.004  # the resolved config: the option given is in it
    assert written.pop("schema_version") == config_migration.SCHEMA_VERSION  # the file's version, not a key
    shown = _shown()
    assert set(written) <= set(shown), set(written) - set(shown)
    for key, value in shown.items():
        if key != "duration":
            assert written.get(key) == value, (key, written.get(key), value)
    assert shown["controller.impedance.stiffness_p"] == [30.0, 400.0, 30.0]

    (case,) = built
    used = {"scene": case.scene_cfg, "controller": case.controller.cfg, "sim": case.cfg.sim,
            "sensors": case.sensors.cfg, "scenario": case.cfg.scenario}  # fmt: skip
    checked = 0
    for key, value in shown.items():
        head, _, rest = key.partition(".")
        if head in used:
            parent, _, leaf = rest.rpartition(".")
            owner = config.get_path(used[head], parent) if parent else used[head]
            got = getattr(owner, leaf)
            assert (None if got is None else config._plain(got, config._hints(type(owner))[leaf])) == value, key
            checked += 1
    assert checked == len(shown) - 3  # all but duration, record_rate_hz, record_scene
    assert case.scene_cfg.palm_yaw == case.cfg.scenario.motion.initial_yaw
    assert case.scene_cfg.table_tilt == case.cfg.scenario.table.tilt
    assert case.scene_cfg.closing_gap == case.cfg.scenario.grasp.closing_gap
    assert case.controller.cfg.grasp.desired_normal_forces == case.cfg.scenario.grasp.desired_normal_forces
    assert case.controller.cfg.impedance.selection == case.cfg.scenario.motion.wrist_selection
    assert case.controller.cfg.clik.spread == case.cfg.scenario.grasp.spread


def test_a_written_case_study_config_reads_back_equal():
    """config.toml of a run (derived keys left out) reads back into the same ExperimentCfg, so
    `wamhand run --config RUN/config.toml` reruns it."""
    cfg = config.apply_overrides(ExperimentCfg(), ["scenario.motion.initial_yaw=0.2", "scenario.table.height=0.45",
                                                   "controller.h_comp_mode=full", "scene.object_mass=0.5"])  # fmt: skip
    text = config.dumps_toml(cfg)
    assert "palm_yaw" not in text and "with_matrices" not in text and "compensation" not in text
    assert config.loads_toml(ExperimentCfg, text) == cfg
