"""MuJoCo C engine for any world count on the CPU: Newton's compiled model, one copy per world,
stepped in parallel over the cores by a small native library (``native/mjbatch.c``).

Newton builds the scene (``ModelBuilder`` from the generated MJCF) and compiles it into one MuJoCo
model (``SolverMuJoCo``: same MJCF conversion, solver options, solref, no-slip as the Newton path).
This engine takes that single-world ``mj_model``; the per-world physical parameters (object mass,
the three friction keys, table height) are a small record per world, and worlds with equal records step one shared
model (a copy made, and its derived constants recomputed with ``mj_setConst``, once per distinct
record; at 256 equal worlds one model instead of 256 keeps its hot data in cache). It keeps one ``mj_data`` per world for the whole run (solver warm start included), and
steps all worlds with one native call per physics step over a persistent thread pool; each thread
steps on one working ``mj_data`` of its own, a world's state copied in and out (qpos, qvel, warm
start, applied forces; qacc and the body poses out), so the large per-step arrays stay in the core's
cache at any world count (:meth:`MujocoBatchEngine.set_working_data`). The native
step writes the engine seam (:class:`~wamhand_warp.engines.signals.EngineSignals`) straight into the
float32 Warp arrays; nothing loops over worlds or contacts in Python.

A world's trajectory depends only on its own model and inputs: it is the same alone, at any place
in any batch, and with any thread count, bit for bit (``tests/engines/test_engine.py``).

The joint servos (:class:`~wamhand_warp.devices.servos.JointServos`) are a stage of the loop; this engine
reads their torque array ``(world_count, 15)`` (arm 7, hand 8) and the handle wrench ``(world_count,
6)``, always applied, through pointers bound once (:meth:`MujocoBatchEngine.bind`,
:class:`~wamhand_warp.engines.base.EngineInputs`). Of Newton it reads only the public
:class:`~wamhand_warp.engines.base.CompiledScene`.

The library is loaded and checked by :mod:`wamhand_warp.engines.mjbatch` (the extension built at
install time, else a first-use compile in a source tree). Without it,
:func:`wamhand_warp.engines.factory.make_engine` selects the C-free fallback
:mod:`wamhand_warp.engines.mujoco_rollout` with one warning line.
"""

from __future__ import annotations

import copy
import ctypes
import os

import numpy as np
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.model.scene import InitialConfiguration, SceneCfg, SimCfg
from wamhand_warp.engines.base import (
    FRICTION_PARAMS, WORLD_PARAMS, CompiledScene, EngineInputs, apply_solver_options, check_world_param, object_inertial,
    principal_inertia,
)
from wamhand_warp.engines.signals import MAX_CONTACTS, EngineSignals

_FLAG_PUSH = 1  # the handle wrench is applied (always: a stage that does not push leaves it at zero)
#: Longest wait for the pool in one physics step [s] ($WAMHAND_STEP_TIMEOUT); a step takes milliseconds.
STEP_TIMEOUT_S = 300.0
from wamhand_warp.engines.mjbatch import STEP_ERRORS as _STEP_ERRORS  # noqa: E402
from wamhand_warp.engines.mjbatch import IO as _IO  # noqa: E402
from wamhand_warp.engines.mjbatch import NativeBuildError, native_available, native_library  # noqa: E402,F401


def default_thread_count() -> int:
    """Threads for the physics: ``$WAMHAND_THREADS`` or the cores this process may use."""
    env = os.environ.get("WAMHAND_THREADS")
    if env:
        return max(1, int(env))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# ----------------------------------------------------------------------------------------------
# engine
# ----------------------------------------------------------------------------------------------


class MujocoBatchEngine:
    """N worlds of WAM + BH8-280 + object + table on Newton's compiled MuJoCo model (one model per
distinct per-world parameter record, shared by the worlds that have it).

    Args:
        scene: the scene.
        sim: world count, dt, device (must be "cpu"), ``threads`` (0: all cores).
    """

    solver_name = "mujoco_c"

    def __init__(self, scene: SceneCfg, sim: SimCfg):
        import mujoco

        if wp.get_device(sim.device).is_cuda:
            raise ValueError(f"solver: 'mujoco_c' runs on the CPU, got device={sim.device!r} (use mujoco_warp)")
        self.scene_cfg = scene
        self.sim_cfg = sim
        self.world_count = w = int(sim.world_count)
        self.device = wp.get_device("cpu")
        self.dt = float(sim.dt)
        # Newton builds and compiles one world (CompiledScene: the MuJoCo model and the seam's indices,
        # public fields only), cached on disk keyed by the scene: a later run loads it without Newton.
        from wamhand_warp.engines.scene_cache import compiled_scene

        #: The compiled one-world scene this engine steps copies of.
        self.compiled: CompiledScene = compiled_scene(scene, sim)
        self.init: InitialConfiguration = self.compiled.init
        self.body_names = self.compiled.body_names
        base = self._world_model()
        base.opt.timestep = self.dt
        apply_solver_options(base.opt, sim)
        base.opt.iterations = int(sim.iterations)
        base.opt.ls_iterations = int(sim.ls_iterations)
        base.opt.impratio = float(sim.impratio)
        self._base_model = base
        layout = _layout(self.compiled)
        self._layout = layout
        self._mj = mujoco
        # per-world parameters: one record per world; worlds with equal records share one model
        self._base_record = self._record_of(base)
        self._records = np.tile(np.array(self._base_record, dtype=np.float64), (w, 1))
        self._variants = {self._base_record: base}
        self.models = [base] * w  # the model each world steps (shared between equal records)
        self.datas = [mujoco.MjData(base) for _ in range(w)]
        threads = int(getattr(sim, "threads", 0) or 0) or default_thread_count()
        self.thread_count = max(1, min(threads, w))

        self.signals = EngineSignals.allocate(w, self.device)
        self.inputs = EngineInputs(wp.zeros((w, 15), dtype=wp.float32, device=self.device),
                                   wp.zeros((w, 6), dtype=wp.float32, device=self.device))
        self.status = wp.zeros(w, dtype=wp.int32, device=self.device)
        self.body_pose = wp.zeros((w, len(self.body_names)), dtype=wp.transform, device=self.device)
        self.steps = 0
        self._qpos0 = np.tile(self.datas[0].qpos.copy(), (w, 1))
        self._bodies = np.ascontiguousarray(layout["bodies"], dtype=np.int32)
        self._roles = np.ascontiguousarray(layout["geom_role"], dtype=np.int32)
        self._start_backend()
        self.bind(self.inputs)
        self.reset()

    def _world_model(self):
        """The one-world MuJoCo model each world steps a copy of (the rollout engine's has sensors)."""
        return self.compiled.mj_model

    # ------------------------------------------------------------------------------------------
    # backend: the native pool (the fallback engine overrides these six)
    def _start_backend(self) -> None:
        w = self.world_count
        self._lib = native_library()
        self._model_ptrs = (ctypes.c_void_p * w)(*[m._address for m in self.models])
        self._data_ptrs = (ctypes.c_void_p * w)(*[d._address for d in self.datas])
        err = ctypes.c_int(0)
        self._handle = self._lib.wh_create(w, self._model_ptrs, self._data_ptrs, self.thread_count, ctypes.byref(err))
        if not self._handle:
            raise MemoryError(f"mujoco_c: cannot create the batch of {w} worlds: {os.strerror(err.value)}")
        started = self._lib.wh_thread_count(self._handle)
        if started < self.thread_count:
            import warnings

            warnings.warn(f"mujoco_c: started {started} of {self.thread_count} physics threads "
                          f"({os.strerror(err.value)}); the results do not depend on it", RuntimeWarning, stacklevel=2)  # fmt: skip
            self.thread_count = started
        timeout = float(os.environ.get("WAMHAND_STEP_TIMEOUT", STEP_TIMEOUT_S))
        self._lib.wh_set_timeout(self._handle, timeout)

    def set_working_data(self, on: bool) -> bool:
        """Step every world on its thread's working data, its state copied in and out (True, the
        default: the large per-step arrays stay in the core's cache at any world count), or in the
        world's own ``MjData`` (False); the same results bit for bit. Returns the mode in effect."""
        return bool(self._lib.wh_set_scratch(self._handle, int(bool(on))))

    def _set_backend_models(self) -> None:
        self._model_ptrs = (ctypes.c_void_p * self.world_count)(*[m._address for m in self.models])
        self._lib.wh_set_models(self._handle, self._model_ptrs)

    def _bind_backend(self) -> None:
        self._io = self._make_io()
        self._lib.wh_set_io(self._handle, ctypes.byref(self._io))

    def _refresh(self) -> None:
        self._lib.wh_refresh(self._handle)

    def _export_bodies(self) -> None:
        self._lib.wh_export_bodies(self._handle)

    def _step_backend(self, flags: int) -> int:
        bad = self._lib.wh_step(self._handle, flags)
        if bad < 0:
            raise RuntimeError(f"mujoco_c: step {self.steps} failed: {_STEP_ERRORS.get(bad, f'error {bad}')}")
        return bad

    def _stop_backend(self) -> None:
        if getattr(self, "_handle", None):
            self._lib.wh_destroy(self._handle)
            self._handle = None

    # ------------------------------------------------------------------------------------------
    def bind(self, inputs: EngineInputs) -> None:
        """Read the servo torques (world_count, 15) [arm 7, hand 8] and the handle wrench (world_count, 6)
        from these arrays at every step (float32, CPU, contiguous; kept alive here)."""
        for name, arr, cols in (("servo_torque", inputs.servo_torque, 15), ("handle_wrench", inputs.handle_wrench, 6)):
            if arr.device != self.device or arr.dtype != wp.float32 or arr.shape != (self.world_count, cols):
                raise ValueError(f"{name}: expected a float32 cpu array ({self.world_count}, {cols}), got {arr.dtype} {arr.shape} on {arr.device}")
            if not arr.is_contiguous:
                raise ValueError(f"{name}: expected a contiguous array")
        self.inputs = inputs
        self._bind_backend()

    def _make_io(self) -> _IO:
        lay, s = self._layout, self.signals
        io = _IO()
        io.arm_qpos[:] = lay["arm_qpos"].tolist()
        io.arm_dof[:] = lay["arm_dof"].tolist()
        io.hand_qpos[:] = lay["hand_qpos"].tolist()
        io.hand_dof[:] = lay["hand_dof"].tolist()
        io.obj_qpos, io.obj_dof = lay["obj_qpos"], lay["obj_dof"]
        io.palm_body, io.obj_body = lay["palm"], lay["obj"]
        io.pad_body[:] = lay["pads"].tolist()
        io.body_count = self._bodies.size
        io.bodies = self._bodies.ctypes.data
        io.geom_role = self._roles.ctypes.data
        io.max_contacts = MAX_CONTACTS
        io.tau, io.push = self.inputs.servo_torque.ptr, self.inputs.handle_wrench.ptr
        for name in ("time", "arm_q", "arm_qd", "hand_q", "hand_qd", "contact_count", "contact_pad", "contact_point",
                     "contact_normal", "contact_force_n", "contact_force_t", "pad_pose", "wrist_wrench", "sensor_pose",
                     "palm_pose", "object_pose", "object_twist", "env_force"):  # fmt: skip
            setattr(io, name, getattr(s, name).ptr)
        io.body_pose = self.body_pose.ptr
        io.status = self.status.ptr
        return io

    def close(self) -> None:
        """Stop the thread pool (also on garbage collection)."""
        self._stop_backend()

    def __del__(self):  # pragma: no cover - interpreter shutdown order
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------------------------------
    def reset(self, arm_q: np.ndarray | None = None, object_pose: np.ndarray | None = None) -> None:
        """Every world back at t = 0; optionally per-world arm joints ``arm_q`` (world_count, 7) and object
        poses ``object_pose`` (world_count, 4, 4) (the hand keeps its initial joints)."""
        from wamhand_warp.spatial import matrix_to_quat

        w, lay = self.world_count, self._layout
        if arm_q is not None:
            arm_q = np.asarray(arm_q, dtype=np.float64)
            if arm_q.shape != (w, robot.ARM_DOF_COUNT):
                raise ValueError(f"arm_q: expected shape ({w}, 7), got {arm_q.shape}")
        if object_pose is not None:
            object_pose = np.asarray(object_pose, dtype=np.float64)
            if object_pose.shape != (w, 4, 4):
                raise ValueError(f"object_pose: expected shape ({w}, 4, 4), got {object_pose.shape}")
        ini = self.init
        for k, d in enumerate(self.datas):
            self._mj.mj_resetData(self.models[k], d)
            q = self._qpos0[k].copy()
            q[lay["arm_qpos"]] = ini.arm_q if arm_q is None else arm_q[k]
            q[lay["hand_qpos"]] = ini.hand_q
            o = ini.object_pose if object_pose is None else object_pose[k]
            x, y, z, qw = matrix_to_quat(o[:3, :3])
            q[lay["obj_qpos"] : lay["obj_qpos"] + 7] = [*o[:3, 3], qw, x, y, z]
            d.qpos[:] = q
        self.status.zero_()
        self.inputs.servo_torque.zero_()
        self.inputs.handle_wrench.zero_()
        self.steps = 0
        self._refresh()

    def step_qacc(self) -> np.ndarray:
        """(world_count, nv) MuJoCo's joint accelerations of the last step (float64 copy)."""
        return np.array([d.qacc for d in self.datas])

    def export_body_poses(self) -> None:
        """Write the current body poses of every world into :attr:`body_pose` (world_count, B) transforms."""
        self._export_bodies()

    def body_poses(self) -> np.ndarray:
        """World poses (world_count, B, 7) [p, q xyzw] of the bodies in :attr:`body_names` (host copy)."""
        self._export_bodies()
        return self.body_pose.numpy().reshape(self.world_count, -1, 7).copy()

    # ------------------------------------------------------------------------------------------
    def set_world_param(self, name: str, values) -> None:
        """Set a per-world physical parameter (one value per world).

        A world's parameters are a record (:data:`WORLD_PARAMS`); worlds with equal records step one
        shared model (a model is made, and its derived constants computed, once per distinct record;
        a model is never edited once a world steps it, so changing world k changes only world k).

        Raises:
            ValueError: unknown name, wrong length, or a value out of range.
        """
        values = self.stored_values(name, check_world_param(name, values, self.world_count))
        self._records[:, WORLD_PARAMS.index(name)] = values
        self._assign_models()
        self._refresh()

    def stored_values(self, name: str, values: np.ndarray) -> np.ndarray:
        """The values of a parameter as the model stores them. Newton compiles its float32 model: the
        values are rounded the same way, so a value equal to the compiled one leaves that world on the
        compiled model (bit for bit); the table height is stored as its geom's centre height."""
        if name == "table_height":
            values = values - 0.5 * self.scene_cfg.table_size[2]
        return np.asarray(values, dtype=np.float64).astype(np.float32).astype(np.float64)

    def _assign_models(self) -> None:
        """Point every world at the model of its record (made on first use); drop unused ones."""
        keys = [tuple(r) for r in self._records.tolist()]
        cache = {k: self._variants[k] for k in set(keys) if k in self._variants}
        for k in set(keys) - set(cache):
            cache[k] = self._variant_model(k)
        self._variants = cache
        self.models = [cache[k] for k in keys]
        self._set_backend_models()

    def _variant_model(self, record: tuple) -> object:
        """A copy of the base model with the parameters of ``record`` written, derived constants
        recomputed (the base model itself for the base record)."""
        base = self._base_record
        if record == base:
            return self._base_model
        m = copy.copy(self._base_model)
        for name, value, value0 in zip(WORLD_PARAMS, record, base):
            if value != value0:
                self._write_param(m, name, value)
        # derived constants (subtree masses, inverse weights, statistics) of the new model; mj_setConst
        # overwrites the state of the data it is given, so it works on a scratch copy
        self._mj.mj_setConst(m, self._mj.MjData(m))
        return m

    def _write_param(self, m, name: str, value: float) -> None:
        """Write one parameter's value (as stored in the record) into model ``m``."""
        lay = self._layout
        if name == "object_mass":
            # the object's own mass properties at that body mass (handle kept), as a fresh build gives them
            b = lay["obj"]
            mass, com, inertia = object_inertial(self.scene_cfg, value)
            m.body_mass[b] = mass
            m.body_ipos[b] = com
            m.body_inertia[b], m.body_iquat[b] = principal_inertia(inertia)
            _refit_bvh(self._mj, m, self._base_model, b)
        elif name in FRICTION_PARAMS:
            # the key's geoms (by seam role) get the triplet the MJCF build writes (pads: + torsion)
            from wamhand_warp.model.contact_model import friction_values

            f = np.asarray(friction_values(name, value), dtype=np.float32).astype(np.float64)
            m.geom_friction[self._friction_geoms(name)] = f
        else:  # table_height, stored as the table geom's centre height
            m.geom_pos[lay["table_geom"], 2] = value

    def _friction_geoms(self, name: str) -> np.ndarray:
        """The geoms friction key ``name`` sets (by their seam role)."""
        from wamhand_warp.model.contact_model import FRICTION_KEYS

        return np.nonzero(np.isin(self._layout["geom_role"], FRICTION_KEYS[name]))[0]

    def _record_of(self, m) -> tuple:
        """The parameter record (:data:`WORLD_PARAMS`: object mass, the friction keys' sliding
        coefficients, table geom centre z) a model carries."""
        lay = self._layout
        from wamhand_warp.model.object_shape import body_mass

        out = []
        for name in WORLD_PARAMS:
            if name == "object_mass":  # the body's mass (SceneCfg.object_mass), without the handle
                out.append(float(np.float32(body_mass(self.scene_cfg))))
            elif name in FRICTION_PARAMS:
                out.append(float(m.geom_friction[self._friction_geoms(name)[0], 0]))
            else:
                out.append(float(m.geom_pos[lay["table_geom"], 2]))
        return tuple(out)

    def get_world_param(self, name: str) -> np.ndarray:
        """(world_count,) current values of a per-world physical parameter."""
        if name not in WORLD_PARAMS:
            raise ValueError(f"world parameter: expected one of {', '.join(WORLD_PARAMS)}, got {name!r}")
        values = self._records[:, WORLD_PARAMS.index(name)].copy()
        return values + 0.5 * self.scene_cfg.table_size[2] if name == "table_height" else values

    @property
    def model_count(self) -> int:
        """Distinct models the worlds step (one per distinct parameter record)."""
        return len(self._variants)

    # ------------------------------------------------------------------------------------------
    def step(self) -> int:
        """Advance every world by ``dt`` (servo torques and handle wrench read from the bound arrays);
        returns the number of worlds flagged diverged (their state is frozen, object pose NaN)."""
        self.steps += 1
        return self._step_backend(_FLAG_PUSH)


def _refit_bvh(mj, m, base, body: int) -> None:
    """Re-express ``body``'s midphase boxes in its new inertial frame (MuJoCo's ``mj_collideTree`` takes
    them in that frame; the compiler made them for ``base``'s), as Newton's SolverMuJoCo does."""
    num = int(m.body_bvhnum[body])
    if num == 0:
        return
    inv, dq, rot, off = np.empty(4), np.empty(4), np.empty(9), np.empty(3)
    mj.mju_negQuat(inv, m.body_iquat[body])
    mj.mju_mulQuat(dq, inv, base.body_iquat[body])
    mj.mju_quat2Mat(rot, dq)
    mj.mju_rotVecQuat(off, base.body_ipos[body] - m.body_ipos[body], inv)
    r = rot.reshape(3, 3)
    adr = int(m.body_bvhadr[body])
    aabb = base.bvh_aabb[adr : adr + num]
    m.bvh_aabb[adr : adr + num] = np.hstack((aabb[:, :3] @ r.T + off, aabb[:, 3:] @ np.abs(r).T))


def _layout(c: CompiledScene) -> dict:
    """The MuJoCo indices of the seam as the native library's io block takes them."""
    return {
        "arm_qpos": c.arm_qpos, "arm_dof": c.arm_dof, "hand_qpos": c.hand_qpos, "hand_dof": c.hand_dof,
        "obj_qpos": c.obj_qpos, "obj_dof": c.obj_dof, "palm": c.palm_body, "obj": c.obj_body,
        "pads": c.pad_bodies, "bodies": c.bodies, "geom_role": c.geom_role,
        "object_geoms": c.object_geoms, "env_geoms": c.env_geoms, "table_geom": c.table_geom,
    }  # fmt: skip
