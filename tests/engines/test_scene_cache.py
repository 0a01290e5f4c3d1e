"""The start-up cache: the compiled scene and the set-up IK from disk equal the built ones bit for bit."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from wamhand_warp.engines.base import EngineInputs
from wamhand_warp.model.scene import SceneCfg, SimCfg


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WAMHAND_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("WAMHAND_STARTUP_CACHE", "1")
    return tmp_path / "cache" / "startup"


def _mj_fields(model):
    import mujoco  # noqa: F401

    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        try:
            value = getattr(model, name)
        except Exception:  # noqa: BLE001
            continue
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
    return out


def _signals(eng, steps=200):
    from wamhand_warp.devices.servos import JointServos

    ini = eng.init
    servos = JointServos(eng.world_count, ini.hand_q, ini.arm_q, ini.hand_q_ref, torqueswitch=eng.scene_cfg.torqueswitch,
                         device=eng.device)  # fmt: skip
    servos.bind(eng.signals)
    eng.bind(EngineInputs(servo_torque=servos.tau, handle_wrench=eng.inputs.handle_wrench))
    for _ in range(steps):
        servos.step()
        eng.step()
    s = eng.signals
    return [getattr(s, n).numpy().copy() for n in ("arm_q", "hand_q", "object_pose", "wrist_wrench", "contact_force_n")]


def test_cached_scene_equals_the_built_one_bit_for_bit(cache, monkeypatch):
    """Build the scene (miss: written), load it (hit): every array field of the MuJoCo model, the
    layout, the IK and 200 stepped signals of 2 worlds equal those of a build without the cache."""
    from wamhand_warp.engines import scene_cache
    from wamhand_warp.engines.mujoco_c import MujocoBatchEngine

    scene = dataclasses.replace(SceneCfg(), palm_yaw=0.1)  # a scene no other test caches
    sim = SimCfg(world_count=2, solver="mujoco_c")
    monkeypatch.setenv("WAMHAND_STARTUP_CACHE", "0")
    ref = scene_cache.compiled_scene(scene, sim)
    ref_eng = MujocoBatchEngine(scene, sim)
    monkeypatch.setenv("WAMHAND_STARTUP_CACHE", "1")
    assert not cache.exists() or not any(cache.iterdir())
    miss = scene_cache.compiled_scene(scene, sim)
    assert not miss.from_cache and len([p for p in cache.iterdir() if p.name.startswith("scene-")]) == 1
    hit = scene_cache.compiled_scene(scene, sim)
    assert hit.from_cache
    for model in ("mj_model", "seam_model"):  # Newton's model and the one with the seam's sensors
        a, b = _mj_fields(getattr(ref, model)), _mj_fields(getattr(hit, model))
        assert a.keys() == b.keys() and len(a) > 100
        for name in a:
            np.testing.assert_array_equal(a[name], b[name], err_msg=f"{model}.{name}")
    for f in dataclasses.fields(ref):  # the seam's MuJoCo indices
        if f.name not in ("mj_model", "seam_model", "init", "from_cache"):
            np.testing.assert_array_equal(np.asarray(getattr(ref, f.name)), np.asarray(getattr(hit, f.name)), err_msg=f.name)
    assert hit.body_names == ref.body_names
    for f in dataclasses.fields(ref.init):
        np.testing.assert_array_equal(getattr(ref.init, f.name), getattr(hit.init, f.name))
    cached_eng = MujocoBatchEngine(scene, sim)  # from the entry
    for x, y in zip(_signals(ref_eng), _signals(cached_eng)):
        np.testing.assert_array_equal(x, y)


def test_the_key_follows_the_config_that_shapes_the_scene():
    """Another object mass or table tilt is another entry; the same config is the same entry."""
    from wamhand_warp.engines.scene_cache import scene_key

    base = SceneCfg()
    assert scene_key(base) == scene_key(SceneCfg())
    assert scene_key(base) != scene_key(dataclasses.replace(base, object_mass=0.5))
    assert scene_key(base) != scene_key(dataclasses.replace(base, table_tilt=(0.05, 0.0)))


def test_a_cached_run_never_imports_newton(cache, tmp_path):
    """With the entry on disk (filled here), building the C engine in a fresh process imports neither
    Newton nor mujoco_warp."""
    import os

    from wamhand_warp.engines.scene_cache import compiled_scene

    compiled_scene(SceneCfg(), SimCfg(solver="mujoco_c"))  # fills the entry (this process may build it)
    code = ("import sys; from wamhand_warp.model.scene import SceneCfg, SimCfg; "
            "from wamhand_warp.engines.mujoco_c import MujocoBatchEngine; "
            "e = MujocoBatchEngine(SceneCfg(), SimCfg(solver='mujoco_c')); "
            "print('newton' in sys.modules, 'mujoco_warp' in sys.modules, 'trimesh' in sys.modules)")  # fmt: skip
    env = {**os.environ, "WAMHAND_CACHE": str(cache.parent)}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert res.stdout.split()[-3:] == ["False", "False", "False"], res.stderr[-2000:]


def test_the_ik_cache_returns_the_solved_configuration(cache):
    """The set-up IK from disk equals the solved one bit for bit."""
    from wamhand_warp.model import scene as sc

    cfg = dataclasses.replace(SceneCfg(), palm_yaw=0.2)
    solved = sc._solve_initial_configuration(cfg)
    sc._initial_configuration.cache_clear()
    first = sc.initial_configuration(cfg)  # miss: solved and written
    sc._initial_configuration.cache_clear()
    again = sc.initial_configuration(cfg)  # hit: read
    assert any(p.name.startswith("ik-") for p in cache.iterdir())
    for f in dataclasses.fields(solved):
        np.testing.assert_array_equal(getattr(solved, f.name), getattr(first, f.name))
        np.testing.assert_array_equal(getattr(solved, f.name), getattr(again, f.name))


def test_the_mjcf_cache_returns_the_generated_text(cache):
    """The scene MJCF from disk is the generated text, character for character; another config another text."""
    from wamhand_warp.model import scene as sc

    cfg = dataclasses.replace(SceneCfg(), object_mass=0.41)
    made = sc._scene_mjcf(cfg)
    assert sc.scene_mjcf(cfg) == made  # miss: generated and written
    assert any(p.name.startswith("mjcf-") for p in cache.iterdir())
    assert sc.scene_mjcf(cfg) == made  # hit
    assert sc.scene_mjcf(dataclasses.replace(cfg, object_mass=0.42)) != made
