"""Per-world parameters of the ``mujoco_c`` engine: worlds with equal parameters share one model,
and the results are bit-identical to one model copy per world (each edited in place, derived
constants recomputed after every change), with mixed parameters in one batch.
"""

import copy
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from wamhand_warp.engines.base import WORLD_PARAMS

sys.path.insert(0, str(Path(__file__).parent))
from test_engine import _engine, _run  # noqa: E402

pytestmark = pytest.mark.skipif("not __import__('wamhand_warp.engines.mjbatch', fromlist=['x']).native_available()",
                                reason="mujoco_c's native library is not available")  # fmt: skip

# base values: object_mass 0.3, friction 0.8, table_height 0.55 (SceneCfg defaults)
CALLS = [
    ("object_mass", [0.3, 0.5, 0.5, 0.3, 0.7, 0.5]),
    ("friction", [0.8, 0.6, 0.8, 0.6, 0.6, 0.6]),
    ("table_height", [0.55, 0.55, 0.55, 0.56, 0.55, 0.55]),
]


def _per_world_models(eng, calls):
    """One model copy per world, edited as the engine's per-world layout did before models were shared:
    a value different from the copy's is written and ``mj_setConst`` runs after each call."""
    base = eng._base_model
    models = [copy.copy(base) for _ in range(eng.world_count)]
    for name, values in calls:
        col = WORLD_PARAMS.index(name)
        stored = eng.stored_values(name, np.asarray(values, dtype=np.float64))
        for k, m in enumerate(models):
            v = stored[k]
            if eng._record_of(m)[col] == v:
                continue
            eng._write_param(m, name, v)
            mujoco.mj_setConst(m, mujoco.MjData(m))
    return models


def _model_arrays(m):
    out = {}
    for name in dir(m):
        if name.startswith("_"):
            continue
        try:
            v = getattr(m, name)
        except Exception:
            continue
        if isinstance(v, np.ndarray):
            out[name] = v.copy()
    for group in ("opt", "stat"):
        g = getattr(m, group)
        for name in dir(g):
            if not name.startswith("_") and isinstance(getattr(g, name), (float, int, np.ndarray)):
                out[f"{group}.{name}"] = np.array(getattr(g, name))
    return out


def test_shared_models_equal_per_world_models_bit_for_bit():
    """6 worlds, mass x friction x table height mixed (5 distinct records): every world's model equals
    its per-world copy array by array, and 200 steps give bit-identical signals."""
    shared = _engine(world_count=6)
    for name, values in CALLS:
        shared.set_world_param(name, values)
    eng = shared.engine
    # records: (0.3, 0.8, t0), (0.5, 0.6, t0) x2 ... -> worlds 1 and 5 share, world 0 is on the base model
    assert eng.model_count == 5
    assert eng.models[1] is eng.models[5] and eng.models[0] is eng._base_model
    ref_models = _per_world_models(eng, CALLS)
    for k in range(6):
        a, b = _model_arrays(eng.models[k]), _model_arrays(ref_models[k])
        assert a.keys() == b.keys()
        for name in a:
            np.testing.assert_array_equal(a[name], b[name], err_msg=f"world {k}: {name}")
    np.testing.assert_array_equal(eng.get_world_param("object_mass"), np.float32(CALLS[0][1]).astype(np.float64))
    np.testing.assert_allclose(eng.get_world_param("table_height"), CALLS[2][1], atol=1e-7)

    per_world = _engine(world_count=6)
    pw = per_world.engine
    pw.models = ref_models
    pw._set_backend_models()
    pw._refresh()
    got, ref = _run(shared, 200), _run(per_world, 200)
    for x, y in zip(got, ref):
        np.testing.assert_array_equal(x, y)
    # the parameters act: world 1 (0.5 kg, mu 0.6) differs from world 0 (base)
    assert not np.array_equal(got[2][0], got[2][1])


def test_changing_a_parameter_back_returns_to_the_shared_model():
    """Set world 1's mass away and back: it steps the base model again and only one model is kept."""
    eng = _engine(world_count=2).engine
    eng.set_world_param("object_mass", [0.3, 0.9])
    assert eng.model_count == 2 and eng.models[1] is not eng.models[0]
    edited = eng.models[1]
    eng.set_world_param("object_mass", [0.3, 0.3])
    assert eng.model_count == 1 and eng.models[1] is eng.models[0] is eng._base_model
    assert edited.body_mass[eng._layout["obj"]] == np.float64(np.float32(0.9))  # never edited in place


def test_working_data_equals_each_world_in_its_own_data_bit_for_bit():
    """6 worlds with mixed parameters on 2 threads, 300 steps: stepping on the threads' working data
    (the state copied in and out) gives the same signals and the same per-world MjData state, bit
    for bit, as stepping every world in its own MjData."""
    engines = []
    for on in (True, False):
        eng = _engine(world_count=6, threads=2)
        for name, values in CALLS:
            eng.set_world_param(name, values)
        assert eng.engine.set_working_data(on) is on
        engines.append(eng)
    got, ref = _run(engines[0], 300), _run(engines[1], 300)
    for x, y in zip(got, ref):
        np.testing.assert_array_equal(x, y)
    for a, b in zip(engines[0].datas, engines[1].datas):
        for field in ("qpos", "qvel", "qacc", "qacc_warmstart", "xpos", "xquat", "qfrc_applied", "xfrc_applied"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
        assert a.time == b.time
    np.testing.assert_array_equal(engines[0].body_poses(), engines[1].body_poses())
