"""The mujoco_c engine's per-world layout at N worlds, native stepping only, one thread, no Warp.

Usage:
    python benchmarks/bench_world_layout.py prepare DIR          # the grasp state (imports Warp once)
    python benchmarks/bench_world_layout.py step DIR N STEPS MODE  # MODE: perworld_own | shared_own | shared_scratch

``prepare`` writes the bench's grasp state (:func:`wamhand_warp.tools.bench._grasp_state`: Newton's
compiled model after 300 steps of the closed loop, its state and servo torques, the seam's layout) to
DIR. ``step`` loads it with mujoco and the native library only (so that it runs under valgrind in
seconds), makes N worlds and steps them STEPS times on one thread in one of three layouts:

* ``perworld_own``: one model copy per world, every world stepped in its own MjData (the layout
  before models were shared);
* ``shared_own``: one model for the N equal worlds, each stepped in its own MjData;
* ``shared_scratch``: one model, each world stepped on the thread's working data (the default).

It prints env-steps/s and world 0's first qpos (the same in every mode: the layouts are
bit-identical). Cache misses: run ``step`` under ``valgrind --tool=cachegrind --cache-sim=yes
--LL=1048576,16,64`` (a 1 MiB last level: the core's L2) at two STEPS and subtract.
"""

import copy
import ctypes
import json
import sys
import time
from pathlib import Path

import numpy as np


def prepare(out: Path) -> None:
    import mujoco

    from wamhand_warp.tools.bench import _grasp_state

    out.mkdir(parents=True, exist_ok=True)
    eng, m, d0, tau = _grasp_state()
    mujoco.mj_saveModel(m, str(out / "grasp.mjb"), None)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    st = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d0, st, spec)
    np.save(out / "state.npy", st)
    np.save(out / "tau.npy", tau)
    c = eng.compiled
    lay = {k: np.asarray(getattr(c, k)).tolist() for k in ("arm_qpos", "arm_dof", "hand_qpos", "hand_dof", "pad_bodies", "bodies", "geom_role")}
    lay.update({k: int(getattr(c, k)) for k in ("obj_qpos", "obj_dof", "palm_body", "obj_body")})
    (out / "layout.json").write_text(json.dumps(lay))
    eng.close()


def step(src: Path, n: int, steps: int, mode: str) -> None:
    import mujoco

    from wamhand_warp.engines import mjbatch as mb

    lib = mb.native_library()
    base = mujoco.MjModel.from_binary_path(str(src / "grasp.mjb"))
    st, tau = np.load(src / "state.npy"), np.load(src / "tau.npy")
    lay = json.loads((src / "layout.json").read_text())
    models = [copy.copy(base) for _ in range(n)] if mode == "perworld_own" else [base] * n
    datas = [mujoco.MjData(base) for _ in range(n)]
    for d in datas:
        mujoco.mj_setState(base, d, st, mujoco.mjtState.mjSTATE_INTEGRATION)
    cap, keep = 32, []

    def arr(shape, dtype=np.float32):
        a = np.zeros(shape, dtype=dtype)
        keep.append(a)
        return a.ctypes.data

    io = mb.IO()
    io.arm_qpos[:], io.arm_dof[:] = lay["arm_qpos"], lay["arm_dof"]
    io.hand_qpos[:], io.hand_dof[:] = lay["hand_qpos"], lay["hand_dof"]
    io.obj_qpos, io.obj_dof, io.palm_body, io.obj_body = lay["obj_qpos"], lay["obj_dof"], lay["palm_body"], lay["obj_body"]
    io.pad_body[:] = lay["pad_bodies"]
    bodies, roles = np.asarray(lay["bodies"], dtype=np.int32), np.asarray(lay["geom_role"], dtype=np.int32)
    io.body_count, io.bodies, io.geom_role, io.max_contacts = bodies.size, bodies.ctypes.data, roles.ctypes.data, cap
    t = np.tile(tau.astype(np.float32), (n, 1))
    io.tau, io.push = t.ctypes.data, arr((n, 6))
    io.time, io.arm_q, io.arm_qd, io.hand_q, io.hand_qd = arr(n), arr((n, 7)), arr((n, 7)), arr((n, 8)), arr((n, 8))
    io.contact_count, io.contact_pad = arr(n, np.int32), arr((n, cap), np.int32)
    io.contact_point, io.contact_normal, io.contact_force_n, io.contact_force_t = arr((n, cap, 3)), arr((n, cap, 3)), arr((n, cap)), arr((n, cap, 3))
    io.pad_pose, io.wrist_wrench, io.sensor_pose, io.palm_pose = arr((n, 4, 7)), arr((n, 6)), arr((n, 7)), arr((n, 7))
    io.object_pose, io.object_twist, io.env_force = arr((n, 7)), arr((n, 6)), arr(n)
    io.body_pose, io.status = arr((n, bodies.size, 7)), arr(n, np.int32)
    mp = (ctypes.c_void_p * n)(*[m._address for m in models])
    dp = (ctypes.c_void_p * n)(*[d._address for d in datas])
    err = ctypes.c_int(0)
    h = lib.wh_create(n, mp, dp, 1, ctypes.byref(err))
    lib.wh_set_io(h, ctypes.byref(io))
    lib.wh_set_scratch(h, int(mode == "shared_scratch"))
    for _ in range(3):
        lib.wh_step(h, 1)
    t0 = time.perf_counter()
    for _ in range(steps):
        lib.wh_step(h, 1)
    wall = time.perf_counter() - t0
    print(f"{mode} N={n}: {n * steps / wall:,.0f} env-steps/s; world 0 qpos[:3] {datas[0].qpos[:3].tolist()}")
    lib.wh_destroy(h)


if __name__ == "__main__":
    if sys.argv[1] == "prepare":
        prepare(Path(sys.argv[2]))
    else:
        step(Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
