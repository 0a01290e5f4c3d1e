"""The native library as a checked build product, and the choice of its C-free fallback ``mujoco_rollout``.

* the io struct: ``sizeof`` and every field offset of the C struct equal the ctypes mirror, and a
  mirror that differs is refused naming the field;
* failures are error codes, not hangs: a pool thread that cannot start shrinks the pool (same
  results), a pool that does not finish a step makes that step raise within the timeout, bad
  arguments give NULL + errno;
* (the fallback's band against ``mujoco_c``: ``tests/engines/test_rollout.py``);
* a missing native library makes "auto" select the fallback with one warning line, and an explicit
  "mujoco_c" fail with one line naming the fallback.
"""

import ctypes
import errno
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wamhand_warp.engines import mjbatch
from wamhand_warp.model.scene import SceneCfg, SimCfg

sys.path.insert(0, str(Path(__file__).parent))
from test_engine import _engine, _run  # noqa: E402

native = pytest.mark.skipif(not mjbatch.native_available(), reason=f"native library: {mjbatch.native_unavailable_reason()}")


@native
def test_io_layout_of_the_library_equals_the_ctypes_mirror(monkeypatch):
    """sizeof(wh_io) and the 35 field offsets agree; a mirror with a field of the wrong type is
    refused naming the first field whose offset differs, one lacking a field naming the counts."""
    lib = mjbatch.native_library()
    mjbatch.check_io_layout(lib)
    buf = (ctypes.c_longlong * 64)()
    n = lib.wh_io_layout(buf, 64)
    assert n == 1 + len(mjbatch.IO._fields_) == 36
    assert buf[0] == ctypes.sizeof(mjbatch.IO)
    fields = list(mjbatch.IO._fields_)
    i = [f[0] for f in fields].index("obj_qpos")
    wrong_type = fields[:i] + [("obj_qpos", ctypes.c_double)] + fields[i + 1 :]  # an int in C
    monkeypatch.setattr(mjbatch, "IO", type("BadIO", (ctypes.Structure,), {"_fields_": wrong_type}))
    with pytest.raises(mjbatch.NativeBuildError, match="differs from its ctypes mirror at obj_dof: offset 124 in C, 128 in ctypes"):
        mjbatch.check_io_layout(lib)
    short = fields[:-1]  # status missing
    monkeypatch.setattr(mjbatch, "IO", type("ShortIO", (ctypes.Structure,), {"_fields_": short}))
    with pytest.raises(mjbatch.NativeBuildError, match=r"35 fields, sizeof \d+ in C; 34 fields, sizeof \d+ in ctypes"):
        mjbatch.check_io_layout(lib)


@native
def test_bad_arguments_give_null_and_errno():
    lib = mjbatch.native_library()
    err = ctypes.c_int(0)
    assert not lib.wh_create(0, None, None, 1, ctypes.byref(err))
    assert err.value == errno.EINVAL
    assert lib.wh_step(None, 0) == -1  # no batch / no io: an error code, not a crash


@native
def test_thread_start_failure_shrinks_the_pool_and_a_stalled_pool_times_out(monkeypatch):
    """pthread_create failing (test hook) leaves a one-thread pool with the same signals; a pool
    thread that stalls makes the step raise after the timeout (0.3 s here) instead of waiting forever,
    and every later step raises too."""
    lib = mjbatch.native_library()
    ref = _run(_engine(world_count=2, threads=1), 50)
    eng = _engine(world_count=2, threads=2)
    assert eng.engine.thread_count == 2
    eng.engine._stop_backend()
    lib.wh_test_fault(1)
    try:
        with pytest.warns(RuntimeWarning, match="started 1 of 2 physics threads"):
            eng.engine._start_backend()
    finally:
        lib.wh_test_fault(0)
    eng.engine._bind_backend()
    eng.reset()
    assert eng.engine.thread_count == 1
    for x, y in zip(ref, _run(eng, 50)):
        np.testing.assert_array_equal(x, y)
    eng.engine._stop_backend()
    eng.engine.thread_count = 2
    monkeypatch.setenv("WAMHAND_STEP_TIMEOUT", "0.3")
    eng.engine._start_backend()
    eng.engine._bind_backend()
    assert eng.engine.thread_count == 2
    eng.step()
    lib.wh_test_fault(2)
    try:
        t0 = time.monotonic()
        with pytest.raises(RuntimeError, match="did not finish the step within the timeout"):
            eng.step()
        assert time.monotonic() - t0 < 10.0
    finally:
        lib.wh_test_fault(0)
    with pytest.raises(RuntimeError, match="an earlier step timed out"):
        eng.step()
    eng.engine.close()  # the stalled thread resumed: joined, not leaked


def test_missing_native_library_selects_the_fallback_with_one_warning(monkeypatch, capfd):
    """With the library unavailable (WAMHAND_NATIVE=off, as without extension and compiler), "auto"
    resolves to mujoco_rollout and make_engine warns once, in one line, naming the reason; an explicit
    "mujoco_c" is refused in one line naming the fallback."""
    from wamhand_warp.engines import factory

    monkeypatch.setenv("WAMHAND_NATIVE", "off")
    monkeypatch.setattr(mjbatch, "_LIB", None)
    monkeypatch.setattr(mjbatch, "_LIB_ERROR", None)
    monkeypatch.setattr(factory, "_FALLBACK_WARNED", False)
    assert SimCfg().resolved_solver() == "mujoco_rollout"
    capfd.readouterr()
    eng = factory.make_engine(SceneCfg(), SimCfg())
    eng2 = factory.make_engine(SceneCfg(), SimCfg(world_count=2))
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if "mujoco_c unavailable" in ln]
    assert lines == ["warning: native engine mujoco_c unavailable (disabled by WAMHAND_NATIVE=off); "
                     "running the C-free fallback mujoco_rollout (mujoco.rollout, slower)"]  # fmt: skip
    assert type(eng).__name__ == type(eng2).__name__ == "MujocoRolloutEngine" and eng.solver_name == "mujoco_rollout"
    with pytest.raises(ValueError, match=r"solver: 'mujoco_c' needs its native library \(disabled by WAMHAND_NATIVE=off\); use 'auto' or 'mujoco_rollout'"):
        factory.make_engine(SceneCfg(), SimCfg(solver="mujoco_c"))
