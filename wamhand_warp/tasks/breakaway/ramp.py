"""The breakaway task's physics: the held grasp, the torque ramp, the turn that ends it, the report."""

from __future__ import annotations



import numpy as np

from wamhand_warp.tasks.breakaway.cfg import BreakawayCfg

__all__ = ["BreakawayRun", "TorqueRamp", "breakaway_torque", "run_breakaway", "summary", "turn_angle_deg"]

#: Samples of the margin's prediction over ``predict_window_s`` (the last one when the ramp starts).
PREDICT_SAMPLES = 10
#: Columns of the sensed grasp frame (GraspMargin.frame) per named axis.
_FRAME_COLUMN = {"grasp": 0, "separation": 1, "normal": 2}


class TorqueRamp:
    """Input stage: a pure torque ``rate_k (t - t0) axis_k`` [N m] on world ``k``'s object from ``t0`` on
    (written into the engine's handle wrench, which nothing else drives in this task)."""

    def __init__(self, push, dt: float, t0: float):
        self.push = push
        self.view = push.numpy()  # host memory on the CPU
        self.dt, self.t0 = float(dt), float(t0)
        self.rate = np.zeros(push.shape[0])
        self.axis = np.zeros((push.shape[0], 3))

    def torque(self, t) -> np.ndarray:
        """(..., world_count) applied torque magnitude [N m] at times ``t`` (...,)."""
        return np.clip(np.asarray(t, dtype=np.float64)[..., None] - self.t0, 0.0, None) * self.rate

    def begin_block(self, k0, times) -> None:
        pass

    def before_step(self, k: int, row: int) -> None:
        t = (k + 1) * self.dt
        if t <= self.t0:
            return
        self.view[:, 3:6] = (self.torque(t)[:, None] * self.axis).astype(np.float32)
        if not self.push.device.is_cpu:
            self.push.assign(self.view)


def turn_angle_deg(palm_pose: np.ndarray, object_pose: np.ndarray, k0: int) -> np.ndarray:
    """(T, W) rotation angle [deg] of the object in the palm relative to sample ``k0`` (engine poses
    (T, W, 7) [p, q xyzw])."""
    from wamhand_warp.spatial import rotation_angle
    from wamhand_warp.tasks.bare_scene import object_in_palm

    _, rot = object_in_palm(palm_pose, object_pose)
    rel = np.einsum("twji,wjk->twik", rot, rot[k0])  # R(t)^T R(t0): palm-frame turn since t0
    return np.degrees(rotation_angle(rel))


def breakaway_torque(time: np.ndarray, angle_deg: np.ndarray, torque: np.ndarray, turn_deg: float) -> tuple:
    """Per world, the applied torque [N m] and the time [s] of the first sample at which the turn
    reaches ``turn_deg`` (linearly interpolated between samples; NaN if it never does)."""
    w = angle_deg.shape[1]
    tau, when = np.full(w, np.nan), np.full(w, np.nan)
    for k in range(w):
        hit = np.nonzero(angle_deg[:, k] >= turn_deg)[0]
        if hit.size == 0:
            continue
        j = int(hit[0])
        if j == 0:
            tau[k], when[k] = torque[0, k], time[0]
            continue
        a0, a1 = angle_deg[j - 1, k], angle_deg[j, k]
        s = (turn_deg - a0) / (a1 - a0) if a1 > a0 else 1.0
        tau[k] = torque[j - 1, k] + s * (torque[j, k] - torque[j - 1, k])
        when[k] = time[j - 1] + s * (time[j] - time[j - 1])
    return tau, when


def _task_axis(cfg: BreakawayCfg, frame: np.ndarray, object_quat: np.ndarray) -> np.ndarray:
    """(W, 3) unit torque axes in the world when the ramp starts."""
    from wamhand_warp.spatial import quat_to_matrix

    if cfg.axis == "object":
        a = np.asarray(cfg.object_axis, dtype=np.float64)
        axis = np.einsum("wij,j->wi", quat_to_matrix(object_quat.astype(np.float64)), a / np.linalg.norm(a))
    else:
        axis = frame[:, :, _FRAME_COLUMN[cfg.axis]].astype(np.float64)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return -axis if cfg.reverse else axis


class BreakawayRun:
    """The built breakaway task (``cfg.sim.world_count`` worlds): :meth:`run` simulates it.

    The task's :class:`~wamhand_warp.tasks.descriptor.TaskRun`: ``set_world_param`` (the engine's
    per-world parameters, ``engines.base.WORLD_PARAMS``; the margins follow the pad friction),
    ``run(progress=, should_stop=, sink=, keep=)`` -> ``{"record", "summary", "phases"}``."""

    def __init__(self, cfg: BreakawayCfg, world_params: dict | None = None, noise_keys=None):
        from wamhand_warp.control.controller import ArmHandController, DesiredWrist
        from wamhand_warp.control.margin import GraspMargin
        from wamhand_warp.control.true_margin import TrueGraspMargin
        from wamhand_warp.tasks.bare_scene import RunCfg, Simulation

        self.cfg = cfg
        self.world_count = w = cfg.sim.world_count
        self.sim = Simulation(RunCfg(scene=cfg.scene, sim=cfg.sim, sensors=cfg.sensors, duration=cfg.run_duration))
        self.engine, self.scene_cfg = self.sim.engine, cfg.scene
        if noise_keys is not None:
            self.sim.sensors.set_noise_keys(np.asarray(noise_keys, dtype=np.int64))
        ini, dev = self.engine.init, cfg.sim.device
        self.controller = ArmHandController(cfg.controller, w, device=dev, initial_arm_q=ini.arm_q,
                                            initial_hand_q=ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)  # fmt: skip
        self.controller.set_world_param("impedance.selection", np.zeros((w, 6)))  # the wrist holds its pose
        self.desired = DesiredWrist.hold(w, ini.palm_pose, dev)
        self.sim.servos.bind(self.engine.signals, self.controller.arm_q_ref, self.controller.arm_qd_ref,
                             self.controller.hand_q_ref)  # fmt: skip
        self.engine.inputs.handle_wrench.zero_()
        self.margin = GraspMargin(w, mu=cfg.scene.friction, device=dev)
        self.truth = TrueGraspMargin(w, mu=cfg.scene.friction, device=dev)
        for name, values in (world_params or {}).items():
            self.set_world_param(name, values)

    def set_world_param(self, name: str, values) -> None:
        """An engine per-world parameter (the margins' contact model follows the pads' friction)."""
        self.engine.set_world_param(name, values)
        if name == "friction":
            self.margin.set_friction(values)
            self.truth.set_friction(values)

    def phases(self) -> dict[str, float]:
        """The phase times drawn in the figures."""
        return {"ramp start": float(self.cfg.settle_s)}

    def body_names(self):
        """No scene is recorded."""
        return None

    def simulate(self, progress=None, should_stop=None, sink=None) -> tuple[dict, dict]:
        """The loop: ``(arrays, loop result)``; ``arrays`` as :func:`run_breakaway` returns."""
        from wamhand_warp.runtime.rollout import BlockRecorder, Event, Rollout

        cfg, eng, ctl, margin, truth = self.cfg, self.engine, self.controller, self.margin, self.truth
        ramp = TorqueRamp(eng.inputs.handle_wrench, eng.dt, cfg.settle_s)
        out: dict = {}
        samples: list[dict] = []

        def predict() -> None:  # the margins about this instant's axis, at the sensed and the engine contacts
            margin.step(ctl)
            truth.step(eng.signals, ctl)
            axis = _task_axis(cfg, margin.frame.numpy(), eng.signals.object_pose.numpy()[:, 3:7])
            pure, cap = margin.torque_breakaway(ctl.contact_point, ctl.contact_normal, ctl._force_n, axis)
            tpure, tcap = truth.torque_breakaway(axis)
            samples.append({"capacity": cap, "pure_capacity": pure, "true_capacity": tcap,
                            "true_pure_capacity": tpure, "margin": margin.margin.numpy().astype(np.float64),
                            "axis": axis})  # fmt: skip

        def start_ramp() -> None:
            predict()
            for key in ("capacity", "pure_capacity", "true_capacity", "true_pure_capacity", "margin"):
                out[key] = np.mean([x[key] for x in samples], axis=0)  # over the prediction window
            out["axis"] = axis = samples[-1]["axis"]
            ramp.axis[:] = axis
            cap, pure = out["capacity"], out["pure_capacity"]
            ramp.rate[:] = cfg.ramp_rate * np.where(np.isfinite(cap) & (cap > 0), cap, pure)

        n = PREDICT_SAMPLES if cfg.predict_window_s > 0 else 1
        events = [Event(cfg.settle_s - cfg.predict_window_s * (n - 1 - i) / max(n - 1, 1), predict, "predict")
                  for i in range(n - 1)] + [Event(cfg.settle_s, start_ramp, "ramp")]  # fmt: skip
        s = eng.signals
        every = max(1, int(round(1.0 / (cfg.record_rate_hz * eng.dt))))
        k0 = int(round(cfg.settle_s / (every * eng.dt)))  # the sample at the ramp start
        ref: dict = {}

        def derive(b: dict) -> dict:  # the task's series, block by block (streamed to timeseries.h5)
            t = np.asarray(b["time"], dtype=np.float64)
            rows = np.arange(ref.get("n", 0), ref.get("n", 0) + t.size)
            ref["n"] = int(rows[-1]) + 1 if t.size else ref.get("n", 0)
            from wamhand_warp.tasks.bare_scene import object_in_palm

            _, rot = object_in_palm(b["palm_pose"], b["object_pose"])
            if "rot0" not in ref and np.any(rows >= k0):
                ref["rot0"] = rot[int(np.argmax(rows >= k0))]
            if "rot0" in ref:
                from wamhand_warp.spatial import rotation_angle

                ang = np.degrees(rotation_angle(np.einsum("twji,wjk->twik", rot, ref["rot0"])))
                ang[rows < k0] = 0.0
            else:
                ang = np.zeros(t.shape + (self.world_count,))
            return {"time": t, "turn_deg": ang, "applied_torque": ramp.torque(t)}

        rec = BlockRecorder({"object_pose": s.object_pose, "palm_pose": s.palm_pose}, every, derive=derive, sink=sink)
        loop = Rollout(eng, self.sim.sensors, self.sim.servos, ctl, desired=self.desired, inputs=[ramp],
                       events=events, recorders=[rec])  # fmt: skip
        res = loop.run(int(round(cfg.run_duration / eng.dt)), progress=progress, should_stop=should_stop)
        r = rec.result()
        t = np.asarray(r.get("time", np.zeros(0)), dtype=np.float64)
        angle = r.get("turn_deg", np.zeros((0, self.world_count)))
        torque = r.get("applied_torque", np.zeros((0, self.world_count)))
        for key in ("capacity", "pure_capacity", "true_capacity", "true_pure_capacity", "margin"):
            out.setdefault(key, np.full(self.world_count, np.nan))
        out.setdefault("axis", np.full((self.world_count, 3), np.nan))
        tau, when = breakaway_torque(t, angle, torque, cfg.turn_deg)
        with np.errstate(invalid="ignore", divide="ignore"):
            out.update(ratio=tau / out["capacity"], true_ratio=tau / out["true_capacity"])
        out.update(breakaway_torque=tau, breakaway_time_s=when, time=t, angle_deg=angle, torque=torque)
        return out, {**res, "record": r}

    def run(self, progress=None, should_stop=None, sink=None, keep=None) -> dict:
        """Simulate; ``{"record", "summary", "phases"}`` (the record: time, turn_deg, applied_torque)."""
        return self.result(*self.simulate(progress=progress, should_stop=should_stop, sink=sink))

    def result(self, arrays: dict, res: dict) -> dict:
        """``{"record", "summary", "phases"}`` of :meth:`simulate`'s ``(arrays, loop result)``."""
        record = {k: res["record"][k] for k in ("time", "turn_deg", "applied_torque") if k in res["record"]}
        s = summary(self.cfg, arrays)
        wall = float(res.get("wall_time_s", 0.0))
        done = float(res.get("steps", 0)) * self.engine.dt
        s.update(world_count=self.world_count, duration_s=done, wall_time_s=wall,
                 real_time_factor=done / wall if wall > 0 else None, solver=self.cfg.sim.resolved_solver(),
                 interrupted=bool(res.get("interrupted")),
                 aggregate={"diverged_count": int(np.sum(np.asarray(res.get("diverged", 0)))), "held_fraction": None})  # fmt: skip
        return {"record": record, "summary": s, "phases": self.phases()}


def run_breakaway(cfg: BreakawayCfg, world_params: dict | None = None) -> dict:
    """Run the breakaway task on ``cfg.sim.world_count`` worlds (``world_params``: per-world engine
    parameters, ``engines.base.WORLD_PARAMS``; the margins follow the pad friction).

    Returns a dict of (world_count,) float64 arrays: ``breakaway_torque`` [N m] (NaN: no turn within
    ``max_ramp_s``), ``breakaway_time_s``; the margin at the sensed contacts before the ramp (averaged
    over ``predict_window_s``): ``capacity`` [N m] (the torque about the axis the grasp carries on top of
    the load it carries then, the weight included: the breakaway it predicts), ``pure_capacity`` [N m]
    (without that load, ``1 / u(e)``), ``ratio`` (breakaway torque / capacity), ``margin``; the same at
    the engine's contacts (ground truth): ``true_capacity``, ``true_pure_capacity``, ``true_ratio``;
    ``axis`` (W, 3) world; ``time`` (T,), ``angle_deg`` (T, W), ``torque`` (T, W) of the ramp.
    """
    return BreakawayRun(cfg, world_params).simulate()[0]


def verdict(cfg: BreakawayCfg, w0: dict) -> str:
    """The summary's verdict line, of world 0's numbers ``w0`` (a summary's world)."""
    if w0["breakaway_torque"] is None:
        return f"no {cfg.turn_deg:g} deg turn within the ramp (world 0)"
    cap = "?" if w0["capacity"] is None else f"{w0['capacity']:.3f}"
    ratio = "?" if w0["ratio"] is None else f"{w0['ratio']:.3f}"
    return (f"world 0: breakaway {w0['breakaway_torque']:.3f} N m about the {cfg.axis} axis = {ratio} x the "
            f"margin's capacity {cap} N m at the sensed contacts")  # fmt: skip


def summary(cfg: BreakawayCfg, result: dict) -> dict:
    """The task's summary.json-like dict: the config's axis and, per world, the reported numbers."""
    keys = ("breakaway_torque", "capacity", "ratio", "pure_capacity", "true_capacity", "true_ratio",
            "true_pure_capacity", "margin", "breakaway_time_s")  # fmt: skip
    worlds = [{"world": k, **{key: (None if not np.isfinite(result[key][k]) else float(result[key][k])) for key in keys}}
              for k in range(len(result["breakaway_torque"]))]  # fmt: skip
    w0 = worlds[0]
    return {"task": "breakaway", "axis": cfg.axis, "turn_deg": cfg.turn_deg, "verdict": verdict(cfg, w0), "worlds": worlds,
            **({k: v for k, v in w0.items() if k != "world"} if len(worlds) == 1 else {})}



