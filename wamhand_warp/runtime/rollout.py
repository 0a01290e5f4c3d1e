"""The one run loop: engine -> sensors -> controller -> servos, with timed events and recorders.

Every run (the bare scene, each task's batch of worlds, each chunk of a sweep) is a :class:`Rollout`.
One physics step of every world:

1. input stages write what the scenario prescribes for this step (:meth:`InputStage.before_step`:
   the desired wrist trajectory, the person's push), from arrays precomputed per block of steps;
2. the joint servos turn the current references into torques (one recorded launch);
3. the engine steps every world (one call) and refreshes the seam signals;
4. the sensors sample what is due (recorded launches);
5. events due at this step fire (tare, compliance switch, ...);
6. the controller runs the loops whose period has elapsed (recorded launches) and writes the
   references the servos read at the next step;
7. at record steps the recorders copy their fields, and the health check flags diverged worlds.

Divergence (non-finite or exploded object state, or a world the engine froze) is decided here and
only here; a diverged world is frozen by the C engine and masked from the metrics, the others go on.

Interruption is a result, never a silent truncation. A caller that passes ``should_stop`` handles
interruption itself: when ``should_stop()`` turns True, or a ``KeyboardInterrupt`` (Ctrl-C, or SIGTERM
turned into one) arrives, the loop stops, keeps what was recorded and returns ``interrupted: True``.
A caller that does not (a sweep chunk, a benchmark) gets the ``KeyboardInterrupt`` back as
:class:`RolloutInterrupted` after the loop's state is made consistent, so a run cut short can never be
mistaken for a finished one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
import warp as wp

#: Steps per block of precomputed inputs (the input stages size their block arrays by it).
BLOCK_LEN = 500
#: A world whose object is farther than this from the origin has exploded [m].
EXPLODED_DISTANCE_M = 10.0


class RolloutInterrupted(KeyboardInterrupt):
    """A :class:`Rollout` stopped by ``KeyboardInterrupt`` whose caller gave no ``should_stop`` (so
    cannot take a partial result): ``steps_done`` of ``steps`` were simulated."""

    def __init__(self, steps_done: int, steps: int):
        super().__init__(steps_done, steps)  # args kept as given: picklable (a pool worker sends it back)
        self.steps_done = steps_done
        self.steps = steps

    def __str__(self) -> str:
        return f"interrupted after {self.steps_done} of {self.steps} steps"


class InputStage(Protocol):
    """Writes per-step inputs of the scenario (host glue precomputed per block)."""

    def begin_block(self, k0: int, times: np.ndarray) -> None: ...

    def before_step(self, k: int, row: int) -> None: ...


@dataclass
class Event:
    """``action()`` runs once, after the sensors of the first step whose end time is >= ``time``."""

    time: float
    action: Callable[[], None]
    name: str = ""


class BlockRecorder:
    """Copies named fields every ``every`` steps into block buffers; ``derive`` turns each full block
    into the stored arrays (host, float64 where derived), so raw per-step data never piles up.

    Args:
        fields: name -> ``wp.array`` (copied as is) or a callable returning a NumPy array (host state,
            e.g. the scenario's desired pose of this step).
        every: record period in steps (>= 1).
        block_rows: rows per block.
        derive: ``derive(block: dict[str, np.ndarray]) -> dict[str, np.ndarray]``; default: identity.
        sink: optional ``sink(derived_block)`` called per block (e.g. a streaming writer); the blocks
            are also kept in memory unless ``keep=False``.
    """

    def __init__(self, fields: dict, every: int, *, block_rows: int = 256, derive=None, sink=None, keep: bool = True,
                 before_capture=None):  # fmt: skip
        if every < 1:
            raise ValueError(f"every: expected >= 1 step, got {every!r}")
        self.every = int(every)
        self.block_rows = int(block_rows)
        self.derive = derive
        self.sink = sink
        self.keep = keep
        self.before_capture = before_capture
        self._sources = {}
        self._buffers = {}
        host = []
        for name, src in fields.items():
            if isinstance(src, wp.array):
                if src.device.is_cpu:
                    view = src.numpy()  # zero-copy on the CPU
                    self._sources[name] = ("view", view)
                    host.append(view)
                    shape, dtype = view.shape, view.dtype
                else:
                    self._sources[name] = ("device", src)
                    shape, dtype = src.numpy().shape, src.numpy().dtype
            elif isinstance(src, np.ndarray):
                self._sources[name] = ("view", src)  # a host array updated in place by its owner
                host.append(src)
                shape, dtype = src.shape, src.dtype
            else:
                sample = np.asarray(src())
                self._sources[name] = ("call", src)
                shape, dtype = sample.shape, sample.dtype
            self._buffers[name] = np.empty((self.block_rows, *shape), dtype=dtype)
        self._gather = None
        if len(host) == len(self._sources) and all(v.flags.c_contiguous for v in host):
            self._setup_gather(host)
        self._row = 0
        self._blocks: list[dict] = []
        self.times: list[float] = []

    def _setup_gather(self, views: list) -> None:
        """All fields are stable host memory: one native call copies a whole record row into a flat
        byte buffer whose slices are the fields' block buffers."""
        import ctypes

        try:
            from wamhand_warp.engines.mujoco_c import native_library

            lib = native_library()
        except Exception:  # no compiler: per-field NumPy copies
            return
        sizes = [v.nbytes for v in views]
        row_bytes = int(sum(sizes))
        flat = np.empty((self.block_rows, row_bytes), dtype=np.uint8)
        off = 0
        for (name, buf), size in zip(list(self._buffers.items()), sizes):
            self._buffers[name] = _field_view(flat, off, buf.shape[1:], buf.dtype)
            off += size
        self._flat = flat
        self._ptrs = (ctypes.c_void_p * len(views))(*[v.ctypes.data for v in views])
        self._sizes = (ctypes.c_size_t * len(views))(*sizes)
        self._views_keepalive = views
        n, ptrs, szs, base, stride = len(views), self._ptrs, self._sizes, flat.ctypes.data, row_bytes
        fn = lib.wh_gather
        self._gather = lambda r: fn(n, ptrs, szs, base + r * stride)

    def capture(self, t: float) -> None:
        if self.before_capture is not None:
            self.before_capture()
        r = self._row
        if self._gather is not None:
            self._gather(r)
        else:
            for name, (kind, src) in self._sources.items():
                buf = self._buffers[name]
                if kind == "view":
                    buf[r] = src
                elif kind == "call":
                    buf[r] = src()
                else:
                    buf[r] = src.numpy()
        self.times.append(t)
        self._row = r + 1
        if self._row == self.block_rows:
            self.flush()

    def flush(self) -> None:
        if self._row == 0:
            return
        block = {k: v[: self._row].copy() for k, v in self._buffers.items()}
        block["time"] = np.asarray(self.times[len(self.times) - self._row :], dtype=np.float64)
        out = self.derive(block) if self.derive is not None else block
        if self.sink is not None:
            self.sink(out)
        if self.keep:
            self._blocks.append(out)
        self._row = 0

    def result(self) -> dict[str, np.ndarray]:
        """All recorded (derived) blocks, concatenated along time."""
        self.flush()
        if not self._blocks:
            return {}
        keys = self._blocks[0].keys()
        return {k: np.concatenate([b[k] for b in self._blocks], axis=0) for k in keys}


def _field_view(flat: np.ndarray, offset: int, shape: tuple, dtype) -> np.ndarray:
    """The (rows, *shape) ``dtype`` field at byte ``offset`` of each row of ``flat`` (rows, row_bytes)."""
    dtype = np.dtype(dtype)
    inner = np.empty(shape, dtype=dtype).strides if shape else ()
    return np.ndarray(shape=(flat.shape[0], *shape), dtype=dtype, buffer=flat, offset=offset, strides=(flat.strides[0], *inner))


class Rollout:
    """engine -> sensors -> controller -> servos for ``steps`` physics steps of every world.

    Args:
        engine: a seam engine (``MujocoBatchEngine`` or ``NewtonEngine``).
        sensors: :class:`~wamhand_warp.devices.sensors.Sensors`.
        servos: :class:`~wamhand_warp.devices.servos.JointServos`, bound to the references it should track.
        controller: optional :class:`~wamhand_warp.control.controller.ArmHandController` (``None``: the servos
            hold their references).
        desired: the controller's :class:`~wamhand_warp.control.controller.DesiredWrist`.
        inputs: :class:`InputStage` objects, in order.
        events: :class:`Event` objects.
        recorders: :class:`BlockRecorder` objects.
        block_len: steps per block of precomputed inputs.
    """

    def __init__(self, engine, sensors, servos, controller=None, *, desired=None, inputs=(), events=(),
                 recorders=(), after_control=(), block_len: int = BLOCK_LEN):  # fmt: skip
        self.engine = engine
        self.sensors = sensors
        self.servos = servos
        self.controller = controller
        self.desired = desired
        self.inputs = list(inputs)
        self.events = sorted(events, key=lambda e: e.time)
        self.recorders = list(recorders)
        #: Callables ``hook(k, t)`` run after the controller at every step (e.g. the closing phase).
        self.after_control = list(after_control)
        self.block_len = int(block_len)
        w = engine.world_count
        self.diverged = np.zeros(w, dtype=bool)
        self.diverged_at = np.full(w, np.nan)
        self.steps_done = 0
        self.interrupted = False
        self._obj_view = engine.signals.object_pose.numpy() if engine.device.is_cpu else None
        self._status = getattr(engine, "status", None)
        self._status_view = self._status.numpy() if self._status is not None else None
        if controller is not None:
            controller.bind(engine.signals.time)

    def check_health(self, t: float) -> None:
        """Flag worlds whose object state is non-finite or exploded, or that the engine froze."""
        obj = self._obj_view if self._obj_view is not None else self.engine.signals.object_pose.numpy()
        bad = ~np.isfinite(obj).all(axis=1) | (np.abs(obj[:, :3]) > EXPLODED_DISTANCE_M).any(axis=1)
        if self._status_view is not None:
            bad |= self._status_view != 0
        new = bad & ~self.diverged
        if new.any():
            self.diverged |= new
            self.diverged_at[new] = t

    def _event_steps(self, dt: float) -> dict[int, list[Event]]:
        """Step index -> events that fire after it (the first step whose end time is >= the event's)."""
        out: dict[int, list[Event]] = {}
        for ev in self.events:
            k = int(math.ceil(ev.time / dt - 1e-6)) - 1
            out.setdefault(max(k, 0), []).append(ev)
        return out

    def run(self, steps: int, *, progress=None, progress_every: int = 100, should_stop=None, profile: bool = False) -> dict:
        """Step ``steps`` times; returns ``{"wall_time_s", "steps", "interrupted", "diverged"}``.

        ``progress(done, steps, wall_s, diverged_count)`` is called every ``progress_every`` steps;
        ``should_stop()`` (optional) ends the loop early when it returns True. With ``should_stop`` a
        ``KeyboardInterrupt`` also ends the loop with ``interrupted: True`` (the caller takes the partial
        result); without it, the interrupt is re-raised as :class:`RolloutInterrupted`. ``profile=True`` times
        each stage (``result["stage_s"]``: inputs, servos, engine, sensors, controller with its
        after-control hooks, record; events and the health check are not attributed).
        """
        eng, sens, ctl, servos, des = self.engine, self.sensors, self.controller, self.servos, self.desired
        signals = eng.signals
        inputs, recorders, after = self.inputs, self.recorders, self.after_control
        stage_s = None
        if profile:  # the same loop, its stages behind timing proxies
            stage_s = dict.fromkeys(("inputs", "servos", "engine", "sensors", "controller", "record"), 0.0)
            servos, eng, sens = _Timed(servos, "servos", stage_s), _Timed(eng, "engine", stage_s), _Timed(sens, "sensors", stage_s)
            ctl = _Timed(ctl, "controller", stage_s) if ctl is not None else None
            inputs = [_Timed(x, "inputs", stage_s) for x in inputs]
            recorders = [_Timed(x, "record", stage_s) for x in recorders]
            after = [_Timed(x, "controller", stage_s) for x in after]
        dt = eng.dt
        times = (np.arange(steps) + 1) * dt
        block_len = self.block_len
        event_steps = self._event_steps(dt)
        health_every = max(1, int(round(0.01 / dt)))  # every 10 ms (the C engine freezes a diverged world at once)
        t_start = time.perf_counter()
        done = 0
        try:
            for k in range(steps):
                row = k % block_len
                if row == 0:
                    for stage in inputs:
                        stage.begin_block(k, times[k : k + block_len])
                for stage in inputs:
                    stage.before_step(k, row)
                servos.step()
                eng.step()
                t = float(times[k])
                sens.step(signals, t)
                evs = event_steps.get(k)
                if evs is not None:
                    for ev in evs:
                        ev.action()
                if ctl is not None:
                    ctl.step(sens, t, des)
                for hook in after:
                    hook(k, t)
                n = done = k + 1
                for r in recorders:
                    if n % r.every == 0 or n == steps:
                        r.capture(t)
                if n % health_every == 0 or n == steps:
                    self.check_health(t)
                if n % progress_every == 0:
                    if progress is not None:
                        progress(n, steps, time.perf_counter() - t_start, int(self.diverged.sum()))
                    if should_stop is not None and should_stop():
                        self.interrupted = True
                        break
        except KeyboardInterrupt:
            self.interrupted = True
            if should_stop is None:  # the caller cannot take a partial result: tell it
                self.steps_done = done
                raise RolloutInterrupted(done, steps) from None
        self.steps_done = done
        self.check_health(float(self.steps_done * dt))
        wall = time.perf_counter() - t_start
        if progress is not None and not self.interrupted:
            progress(steps, steps, wall, int(self.diverged.sum()))
        out = {"wall_time_s": wall, "steps": self.steps_done, "interrupted": self.interrupted, "diverged": self.diverged.copy()}
        if stage_s is not None:
            out["stage_s"] = stage_s
        return out


class _Timed:
    """Timing proxy for :meth:`Rollout.run` with ``profile=True``: calls of the target's methods (or
    of the target itself) add their wall time to ``acc[key]``; other attributes pass through."""

    def __init__(self, target, key: str, acc: dict) -> None:
        self._target, self._key, self._acc = target, key, acc

    def _timed(self, fn):
        def call(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self._acc[self._key] += time.perf_counter() - t0

        return call

    def __call__(self, *args, **kwargs):
        return self._timed(self._target)(*args, **kwargs)

    def __getattr__(self, name):  # first access only: the wrapper is kept on the proxy
        attr = getattr(self._target, name)
        out = self._timed(attr) if callable(attr) else attr
        setattr(self, name, out)
        return out
