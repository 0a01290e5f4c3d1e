"""The paper's case study (section IV) as a batched run: scene + sensors + controller + timeline.

One physics step (``sim.dt``, 1 ms) of every world:

1. the scenario gives the desired object pose at ``t`` (quintic motion 24-40 s) and the person's
   push on the handle; the desired wrist trajectory is the desired object pose composed with the
   grasp's object-in-palm transform, fixed at t = 0;
2. the engine steps (servos track the current joint references) and the sensors sample;
3. the controller (:class:`~wamhand_warp.controller.ArmHandController`) runs its 500 Hz arm loop and
   100 Hz hand loop on the sensor outputs only, and writes new joint references.

Everything is ``(world_count, ...)``; per-world variants (object mass, friction, pushes, gains ...)
are arrays set once. A world that diverges (NaN or exploded state) is flagged and frozen out of
the metrics from then on; the others continue.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wamhand_warp.controller import ControllerCfg
from wamhand_warp.scenario import ScenarioCfg
from wamhand_warp.scene import SceneCfg, SimCfg, contact_hand_q
from wamhand_warp.sensors import SensorCfg
from wamhand_warp.signals import pad_force_sums
from wamhand_warp.simulation import object_in_palm
from wamhand_warp.spatial import pose7 as _pose7
from wamhand_warp.spatial import quat_error_vector as _quat_error_vec
from wamhand_warp.spatial import quat_to_matrix as _quat_to_matrix

FINGERS = ("finger1", "finger2", "thumb")
#: Held: object displacement relative to the palm under 1 cm and rotation under 5 degrees.
HELD_DISPLACEMENT_M = 0.01
HELD_ROTATION_DEG = 5.0
#: Windows of the force metrics [s] (the paper's Fig. 3: regulated by ~19 s; motion 24-40 s).
GRASP_WINDOW = (19.0, 24.0)
#: The person stops pushing when the object is this far from its place in the grasp [m] (it has been
#: dropped or knocked out of the hand; a hand does not keep pushing a falling handle).
PUSH_RELEASE_DISTANCE = 0.03
#: Time of the first tare of the interaction wrench [s] (grasp established); tared again at motion start.
TARE_TIME = 2.0


@dataclass(kw_only=True, frozen=True)
class ExperimentCfg:
    """Everything one run of the case study needs (``config.toml`` of a run is this, resolved)."""

    scene: SceneCfg = field(default_factory=SceneCfg)
    sim: SimCfg = field(default_factory=SimCfg)
    sensors: SensorCfg = field(default_factory=SensorCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    scenario: ScenarioCfg = field(default_factory=ScenarioCfg)
    duration: float | None = None
    """Simulated time [s]; None: the scenario's duration (40 s)."""
    record_rate_hz: float = 500.0
    """Rate of the time series [Hz] (default: the arm loop's), > 0."""
    record_scene: bool = True
    """Also record body poses, contacts and tactile pressures (for the rerun recording); only for
    world counts <= 4."""

    def __post_init__(self) -> None:
        if self.duration is not None and not (
            isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0
        ):
            raise ValueError(f"duration: expected a finite number > 0 s or None, got {self.duration!r}")
        if not (isinstance(self.record_rate_hz, (int, float)) and 0 < self.record_rate_hz <= 1.0 / self.sim.dt):
            raise ValueError(f"record_rate_hz: expected 0 < rate <= 1/dt = {1.0 / self.sim.dt:g} Hz, got {self.record_rate_hz!r}")

    @property
    def run_duration(self) -> float:
        return float(self.scenario.duration if self.duration is None else self.duration)


class CaseStudy:
    """Builds the worlds of an :class:`ExperimentCfg` and runs the case study."""

    def __init__(self, cfg: ExperimentCfg, world_params: dict[str, np.ndarray] | None = None, noise_keys=None):
        import warp as wp

        from wamhand_warp import scenario as sc
        from wamhand_warp.controller import ArmHandController, DesiredWrist
        from wamhand_warp.engine import make_engine
        from wamhand_warp.sensors import Sensors
        from wamhand_warp.servos import JointServos

        self.cfg = cfg
        w = cfg.sim.world_count
        self.world_count = w
        scene = sc.scene_for_scenario(cfg.scenario, cfg.scene)
        self.scene_cfg = scene
        self.engine = make_engine(scene, cfg.sim)
        self.sensors = Sensors(cfg.sensors, w, device=cfg.sim.device, seed=cfg.sim.seed)
        if noise_keys is not None:  # before the first sample: a world's noise never depends on its index
            self.sensors.set_noise_keys(np.asarray(noise_keys, dtype=np.int64))
        ini = self.engine.init
        rnd = sc.world_randomization(cfg.scenario, w, cfg.sim.seed)
        arm_q0 = np.tile(ini.arm_q, (w, 1))
        object0 = np.tile(ini.object_pose, (w, 1, 1))
        if np.any(rnd["initial_object_yaw"] != scene.palm_yaw):
            # randomized start yaw per world: its own set-up IK, same grasp
            from wamhand_warp.scene import initial_configuration

            for k in range(w):
                ini_k = initial_configuration(dataclasses.replace(scene, palm_yaw=float(rnd["initial_object_yaw"][k])))
                arm_q0[k], object0[k] = ini_k.arm_q, ini_k.object_pose
            self.engine.reset(arm_q=arm_q0, object_pose=object0)
        ctl_cfg = dataclasses.replace(
            cfg.controller,
            grasp=dataclasses.replace(cfg.controller.grasp, desired_normal_forces=tuple(cfg.scenario.desired_normal_forces)),
            impedance=dataclasses.replace(cfg.controller.impedance, selection=tuple(cfg.scenario.wrist_selection)),
        )
        base = np.array([*scene.base_position, 0.0, 0.0, 0.0, 1.0])
        closing = cfg.scenario.closing
        self.controller = ArmHandController(
            ctl_cfg, w, cfg.sim.device, arm_q0, contact_hand_q(ini) if closing else ini.hand_q,
            initial_hand_q_ref=None if closing else ini.hand_q_ref, base_pose=base,
        )  # fmt: skip
        if closing:  # the hand starts open; the controller closes it (scenario.closing)
            self.controller.start_closing(cfg.scenario.closing_start, ini.hand_q, rate=cfg.scenario.closing_rate)
        self._object_mass = np.full(w, scene.object_mass)
        # Low-level joint servos: a stage of their own, tracking the controller's references.
        self.servos = JointServos(w, ini.hand_q, arm_q0, ini.hand_q_ref, torqueswitch=scene.torqueswitch,
                                  device=cfg.sim.device)
        self.servos.bind(self.engine.signals, self.controller.arm_q_ref, self.controller.arm_qd_ref,
                         self.controller.hand_q_ref)  # fmt: skip
        self.push_wrench = wp.zeros((w, 6), dtype=wp.float32, device=self.engine.device)
        self.engine.bind_inputs(self.servos.tau, self.push_wrench)
        palm0 = np.stack([o @ np.linalg.inv(np.linalg.inv(ini.palm_pose) @ ini.object_pose) for o in object0])
        self.desired = DesiredWrist.hold(w, np.stack([_pose7(p) for p in palm0]), cfg.sim.device)
        # object-in-palm transform of the grasp (fixed): desired wrist = desired object * inv(this)
        self._palm_in_object = np.linalg.inv(np.linalg.inv(ini.palm_pose) @ ini.object_pose)
        self._object_in_palm = (np.linalg.inv(ini.palm_pose) @ ini.object_pose)[:3, 3]
        self._object_start = np.stack([_pose7(o) for o in object0])
        self.pushes = sc.world_push_profiles(cfg.scenario, w, cfg.sim.seed)
        self._wp = wp
        self.world_params: dict[str, np.ndarray] = {}
        if cfg.scenario.randomize:
            self.set_world_param("object_mass", scene.object_mass * rnd["object_mass_scale"])
            self.set_world_param("friction", scene.friction * rnd["friction_scale"])
        for name, values in (world_params or {}).items():
            self.set_world_param(name, values)
        #: Desired normal forces per world (world_count, 3) [N] (recorded; the controller has its own copy).
        self.desired_forces = np.tile(np.asarray(cfg.scenario.desired_normal_forces, dtype=np.float32), (w, 1))
        self.sensors.step(self.engine.signals)

    # ------------------------------------------------------------------------------------------
    def set_world_param(self, name: str, values) -> None:
        """Per-world parameter: an engine parameter (object_mass, friction, table_height), a sensor
        field (``sensors.<field>``) or a controller parameter (``controller.<block>.<param>``)."""
        values = np.asarray(values)
        if name in ("object_mass", "friction", "table_height"):
            self.engine.set_world_param(name, values)
            if name == "object_mass":
                self._object_mass = np.asarray(values, dtype=np.float64).reshape(self.world_count)
        elif name.startswith("sensors."):
            self.sensors.set_world_param(name.split(".", 1)[1], values)
        elif name.startswith("controller."):
            self.controller.set_world_param(name.split(".", 1)[1], values)
            if name == "controller.grasp.desired_normal_forces":
                self.desired_forces = np.asarray(values, dtype=np.float32).reshape(self.world_count, 3)
        else:
            raise ValueError(
                f"world parameter: expected object_mass, friction, table_height, sensors.<field> or "
                f"controller.<block>.<param>, got {name!r}"
            )
        self.world_params[name] = values

    def _desired_block(self, t: np.ndarray):
        """Desired object and wrist trajectories at times ``t`` (T,), all worlds: arrays (T, W, ...)."""
        from wamhand_warp import scenario as sc

        d = sc.object_desired_pose(self.cfg.scenario, t[:, None], self._object_start)
        r_o = _quat_to_matrix(d.quaternion)  # (T, W, 3, 3)
        t_po = self._palm_in_object
        r = np.einsum("twij,j->twi", r_o, t_po[:3, 3])  # object origin -> palm origin, world
        w_, a_ = d.angular_velocity, d.angular_acceleration
        return {
            "object_p": d.position,
            "object_q": d.quaternion,
            "p": (d.position + r).astype(np.float32),
            "q": sc.matrix_to_quat(r_o @ t_po[:3, :3]).astype(np.float32),
            "v": np.concatenate([d.linear_velocity + np.cross(w_, r), w_], -1).astype(np.float32),
            "a": np.concatenate([d.linear_acceleration + np.cross(a_, r) + np.cross(w_, np.cross(w_, r)), a_], -1).astype(np.float32),
        }

    # ------------------------------------------------------------------------------------------
    def events(self) -> list:
        """The timed events of the case study: tare of the interaction wrench once the grasp is
        established, and at the start of the motion the second tare and the switch of the wrist to the
        scenario's compliant axes (during the grasp phase the wrist holds its pose: impedance input
        gated off). The tactile pads see normal forces only, so the object's weight carried by friction
        reads as interaction until tared."""
        from wamhand_warp.rollout import Event

        cfg, ctl, w = self.cfg, self.controller, self.world_count
        selection = np.tile(np.asarray(cfg.scenario.wrist_selection, dtype=np.float64), (w, 1))
        ctl.set_world_param("impedance.selection", np.zeros_like(selection))

        def compliant():
            ctl.tare()
            ctl.set_world_param("impedance.selection", selection)

        tare_time = min(TARE_TIME, cfg.scenario.trajectory_start)
        if cfg.scenario.closing:  # tare once the person has let go of the object
            tare_time = min(cfg.scenario.handover_release[1] + 1.0, cfg.scenario.trajectory_start)
        return [Event(tare_time, ctl.tare, "tare"), Event(cfg.scenario.trajectory_start, compliant, "compliance on")]

    def recorder(self, every: int, scene: bool, sink=None):
        """The time series of the case study (see README "Outputs"), derived per block; ``sink(block)``
        gets each derived block as it is made (e.g. :meth:`~wamhand_warp.timeseries.TimeseriesWriter.append_block`)."""
        from wamhand_warp.rollout import BlockRecorder

        s, sens, ctl, eng = self.engine.signals, self.sensors, self.controller, self.engine
        fields = {
            "contact_pad": s.contact_pad, "contact_force_n": s.contact_force_n,
            "tactile_force": sens.tactile_force, "h_h": ctl.h_h, "h_comp": ctl.h_comp, "ft_wrench": sens.ft_wrench,
            "clik_error": ctl.clik.task_error, "object_pose": s.object_pose, "palm_pose": s.palm_pose,
            "push_wrench": self.push_wrench, "env_force": s.env_force, "arm_q": s.arm_q, "hand_q": s.hand_q,
            "object_p_d": self._trajectory().object_p, "object_q_d": self._trajectory().object_q,
        }  # fmt: skip
        before = None
        if scene:
            body_pose = getattr(eng, "body_pose", None)
            if body_pose is not None:  # the C engine exports body poses into this array on request
                before = eng.export_body_poses
                fields["body_q"] = body_pose
            else:
                fields["body_q"] = lambda: eng.body_poses()
            fields.update({
                "contact_point": s.contact_point, "contact_normal": s.contact_normal,
                "contact_force_t": s.contact_force_t, "contact_count": s.contact_count,
                "tactile_pressure": sens.tactile_pressure,
            })  # fmt: skip
        desired_force = self.desired_forces

        def derive(b: dict) -> dict:
            obj = b["object_pose"].astype(np.float64)
            out = {
                "time": b["time"],
                "true_force": pad_force_sums(b["contact_pad"], b["contact_force_n"]),
                "tactile_force": b["tactile_force"],
                "desired_force": np.broadcast_to(desired_force, (len(b["time"]), *desired_force.shape)).copy(),
                "interaction_wrench": b["h_h"].astype(np.float64) - b["h_comp"],
                "ft_wrench": b["ft_wrench"],
                "clik_error": b["clik_error"],
                "object_pose_error": np.concatenate(
                    [b["object_p_d"] - obj[..., :3], _quat_error_vec(b["object_q_d"], obj[..., 3:])], -1),
                "object_pose": obj,
                "palm_pose": b["palm_pose"].astype(np.float64),
                "push_wrench": b["push_wrench"].astype(np.float64),
                "env_force": b["env_force"],
                "arm_q": b["arm_q"],
                "hand_q": b["hand_q"],
            }
            if scene:
                out["body_q"] = b["body_q"].reshape(b["body_q"].shape[0], b["body_q"].shape[1], -1, 7)
                out["contact_point"] = b["contact_point"]
                out["contact_force"] = b["contact_force_n"][..., None] * b["contact_normal"] + b["contact_force_t"]
                out["contact_count"] = b["contact_count"]
                out["tactile_pressure"] = b["tactile_pressure"]
            return out

        return BlockRecorder(fields, every, block_rows=256, derive=derive, before_capture=before, sink=sink)

    def _trajectory(self) -> "_DesiredTrajectory":
        """The desired-trajectory stage (one per case: the recorder reads its current desired pose)."""
        if not hasattr(self, "_traj"):
            self._traj = _DesiredTrajectory(self)
        return self._traj

    def input_stages(self) -> list:
        """The scenario's per-step inputs: desired trajectory, the person's pushes, and (closing phase)
        the person's support of the object until the hand has it."""
        cfg = self.cfg
        stages = [self._trajectory()]
        push = _PersonPush(self) if cfg.scenario.push_enabled else None
        if push is not None:
            stages.append(push)
        if cfg.scenario.closing:
            stages.append(_Handover(self, push))
        return stages

    def after_control_hooks(self) -> list:
        """Closing phase (``scenario.closing``): after the controller, the closing references; at hand
        ticks, once every pad detects the object (or the person starts letting go), force regulation."""
        if not self.cfg.scenario.closing:
            return []
        ctl, sens, release = self.controller, self.sensors, self.cfg.scenario.handover_release[0]

        def closing(k: int, t: float) -> None:
            if ctl.closing:
                ctl.closing_step(sens, t)
                if k % 10 == 9 and (ctl.closing_done() or t >= release):
                    ctl.begin_regulation(sens, t)

        return [closing]

    def make_rollout(self, recorders: list):
        """The case study's loop: its input stages, timed events and closing hooks, these recorders."""
        from wamhand_warp.rollout import Rollout

        return Rollout(self.engine, self.sensors, self.servos, self.controller, desired=self.desired,
                       inputs=self.input_stages(), events=self.events(), recorders=recorders,
                       after_control=self.after_control_hooks())  # fmt: skip

    def run(self, progress=None, should_stop=None, sink=None, keep: str | None = None) -> dict:
        """Run the case study; return ``{"record", "summary", "phases"}`` (``summary["interrupted"]``
        is True when Ctrl-C or ``should_stop`` ended it early: what was simulated is kept). ``sink``:
        called with every recorded block as it is made (streaming the time series to disk).

        ``keep``: what of the record stays in memory: "all" (every world), "first" (world 0 only, for
        the figures and the recording) or "none"; the summary is then accumulated block by block
        (:class:`SummaryAccumulator`), so memory does not grow with the run length times the world
        count. Default: "first" when a ``sink`` streams the record and there are several worlds, else
        "all"."""
        cfg = self.cfg
        dt = cfg.sim.dt
        w = self.world_count
        steps = int(round(cfg.run_duration / dt))
        every = max(1, int(round(1.0 / (cfg.record_rate_hz * dt))))
        scene_rec = cfg.record_scene and w <= 4
        if keep is None:
            keep = "first" if (sink is not None and w > 1) else "all"
        if keep not in ("all", "first", "none"):
            raise ValueError(f"keep: expected 'all', 'first' or 'none', got {keep!r}")
        # The summary is always accumulated block by block (the same numbers whatever is kept).
        acc = SummaryAccumulator(cfg, w)
        first_blocks: list[dict] = []
        user_sink = sink

        def sink(block, acc=acc, user_sink=user_sink):
            acc(block)
            if user_sink is not None:
                user_sink(block)
            if keep == "first":
                first_blocks.append({k: (v if k == "time" else v[:, :1].copy()) for k, v in block.items()})  # a copy: a view would keep the whole block alive

        recorder = self.recorder(every, scene_rec, sink=sink)
        recorder.keep = keep == "all"
        loop = self.make_rollout([recorder])
        self.rollout = loop
        out = loop.run(steps, progress=progress, should_stop=should_stop)
        record = recorder.result()
        if first_blocks:
            record = {k: np.concatenate([b[k] for b in first_blocks], axis=0) for k in first_blocks[0]}
        if not record:
            record = {"time": np.zeros(0)}
        if scene_rec:
            record["body_names"] = np.asarray(self.engine.body_names)
        phases = self.phases(float(acc.contact_t[0]) if acc.w and np.isfinite(acc.contact_t[0]) else None)
        summary = summarize(record, cfg, loop.diverged, out["wall_time_s"], phases, acc=acc)
        summary["interrupted"] = bool(out["interrupted"])
        summary["steps"] = int(out["steps"])
        summary["env_steps_per_s"] = w * out["steps"] / out["wall_time_s"] if out["wall_time_s"] > 0 else None
        return {"record": record, "summary": summary, "phases": phases}

    def phases(self, table_contact: float | None = None) -> dict[str, float]:
        """Times of the phases drawn in the figures; ``table_contact``: world 0's first recorded table
        force > 0.5 N (from the summary accumulator), if any."""
        sc = self.cfg.scenario
        out = {"motion start": float(sc.trajectory_start), "motion end": float(sc.trajectory_end)}
        if table_contact is not None:
            out["table contact"] = float(table_contact)
        return out


class _DesiredTrajectory:
    """Input stage: the desired object pose and the desired wrist trajectory at each step, computed
    per block of steps and written into the controller's :class:`DesiredWrist` (zero-copy views on
    the CPU); blocks in which the trajectory does not change (the grasp phase) write it once."""

    def __init__(self, case: "CaseStudy") -> None:
        self.case = case
        des = case.desired
        self._arrays = {k: getattr(des, f"{k}_d") for k in ("p", "q", "v", "a")}
        cpu = case.engine.device.is_cpu
        self._views = {k: a.numpy() for k, a in self._arrays.items()} if cpu else None
        #: Desired object position / quaternion of the current step (host arrays updated in place).
        self.object_p = case._object_start[:, :3].copy()
        self.object_q = case._object_start[:, 3:].copy()
        self._block = None
        self._constant = False
        self._written = False

    def begin_block(self, k0: int, times: np.ndarray) -> None:
        if times[-1] < self.case.cfg.scenario.trajectory_start:
            # the grasp phase: the trajectory holds its start pose (one row is enough)
            if self._block is not None and self._constant:
                self._written = False
                return
            self._block = self.case._desired_block(times[:1])
            self._constant = True
            self._written = False
            return
        blk = self.case._desired_block(times)
        self._block = blk
        self._constant = all(np.ptp(blk[key], axis=0).max() == 0.0 for key in ("p", "q", "v", "a", "object_p", "object_q"))
        self._written = False

    def before_step(self, k: int, row: int) -> None:
        if self._constant:
            if self._written:
                return
            row = 0
        blk = self._block
        if self._views is not None:
            for key, view in self._views.items():
                view[...] = blk[key][row]
        else:
            for key, arr in self._arrays.items():
                arr.assign(blk[key][row])
        self.object_p[...] = blk["object_p"][row]
        self.object_q[...] = blk["object_q"][row]
        self._written = True


class _PersonPush:
    """Input stage: the person's pushes on the handle (forces precomputed per block; the torque about
    the object origin and the release of a dropped object computed per step in one kernel)."""

    def __init__(self, case: "CaseStudy", block_len: int | None = None) -> None:
        import warp as wp

        from wamhand_warp.kernels import engine_io
        from wamhand_warp.launch import Recorded
        from wamhand_warp.rollout import BLOCK_LEN

        block_len = BLOCK_LEN if block_len is None else block_len
        self.case = case
        eng = case.engine
        w = case.world_count
        self._n = block_len
        self._forces = wp.zeros((block_len, w, 3), dtype=wp.float32, device=eng.device)
        self._active = np.zeros(block_len, dtype=bool)
        self._row = wp.zeros(1, dtype=wp.int32, device=eng.device)
        self._row_view = self._row.numpy() if eng.device.is_cpu else None
        s = eng.signals
        handle = wp.vec3(*np.asarray(case.cfg.scenario.handle_point, dtype=np.float32).tolist())
        offset = wp.vec3(*np.asarray(case._object_in_palm, dtype=np.float32).tolist())
        self._cmd = Recorded(
            engine_io._person_push_kernel, w,
            [self._forces, self._row, s.object_pose, s.palm_pose, offset, handle, float(PUSH_RELEASE_DISTANCE)],
            [case.push_wrench], device=eng.device,
        )  # fmt: skip
        self._was_active = False

    def begin_block(self, k0: int, times: np.ndarray) -> None:
        from wamhand_warp import scenario as sc

        f = np.zeros((self._n, self.case.world_count, 3), dtype=np.float32)
        f[: len(times)] = sc.push_force(self.case.pushes, times[:, None])
        self._active[:] = np.any(f != 0.0, axis=(1, 2))
        self._forces.assign(f)

    def before_step(self, k: int, row: int) -> None:
        active = bool(self._active[row])
        if active or self._was_active:
            if self._row_view is not None:
                self._row_view[0] = row
            else:
                self._row.fill_(row)
            self._cmd()
            self.case.engine._push_active = active
        self._was_active = active


class _Handover:
    """Input stage (closing phase): the person holds the object until the hand has it and lets go over
    ``scenario.handover_release``: one kernel per step (:func:`wamhand_warp.scenario.handover_wrench`
    is its NumPy reference); a push at the same time adds."""

    def __init__(self, case: "CaseStudy", push: "_PersonPush | None") -> None:
        import warp as wp

        from wamhand_warp.kernels import engine_io
        from wamhand_warp.launch import Recorded

        self.case = case
        self.push = push
        sc_cfg = case.cfg.scenario
        self.end = float(sc_cfg.handover_release[1])
        self.dt = case.cfg.sim.dt
        eng = case.engine
        d = eng.device
        s = eng.signals
        self._share = wp.zeros(1, dtype=wp.float32, device=d)
        self._share_view = self._share.numpy() if d.is_cpu else None
        self._start = wp.array(case._object_start.astype(np.float32), dtype=wp.transform, device=d)
        self._mass = wp.array(np.asarray(case._object_mass, dtype=np.float32), dtype=wp.float32, device=d)
        kp, kr = (float(x) for x in sc_cfg.handover_stiffness)
        self._cmds = [
            Recorded(engine_io._handover_wrench_kernel, case.world_count,
                     [self._share, s.object_pose, s.object_twist, self._start, self._mass, kp, kr, 9.81, add],
                     [case.push_wrench], device=d)  # fmt: skip
            for add in (0, 1)
        ]
        self._shares = np.zeros(0)
        self._k0 = 0
        self._done = False

    def begin_block(self, k0: int, times: np.ndarray) -> None:
        from wamhand_warp import scenario as sc

        if self._done:
            return
        self._mass.assign(np.asarray(self.case._object_mass, dtype=np.float32))  # per-world masses may change
        self._k0 = k0
        self._shares = np.asarray(sc.handover_weight(self.case.cfg.scenario, times), dtype=np.float64).reshape(-1)

    def before_step(self, k: int, row: int) -> None:
        if self._done:
            return
        case, eng = self.case, self.case.engine
        t = (k + 1) * self.dt
        pushing = self.push is not None and self.push._was_active
        if t > self.end + self.dt:
            self._done = True
            eng._push_active = pushing
            if not pushing:
                case.push_wrench.zero_()
            return
        share = float(self._shares[row])
        if self._share_view is not None:
            self._share_view[0] = share
        else:
            self._share.fill_(share)
        self._cmds[1 if pushing else 0]()
        eng._push_active = True


def _window(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t <= hi)


def _nanmax(values) -> float | None:
    arr = np.asarray([np.nan if v is None else v for v in values], dtype=np.float64)
    return float(np.nanmax(arr)) if np.isfinite(arr).any() else None


def _rms(x: np.ndarray) -> float | None:
    """RMS, or None (JSON null) for an empty window: a metric whose window the run did not reach."""
    return float(np.sqrt(np.mean(x**2))) if x.size else None


#: After the table contact, the orientation error is "steady" from this long after it [s].
STEADY_AFTER_CONTACT_S = 2.0


def _issue9_metrics(record: dict, t: np.ndarray, w: int, carry: np.ndarray, hit: np.ndarray) -> dict:
    """Object twist in the grasp (max, deg), minimum true normal force per finger during the motion [N],
    and the steady orientation error after the table contact (mean angle over t >= contact + 2 s, deg)."""
    from wamhand_warp.figures import rotation_vector

    rel_p, rel_r = object_in_palm(record["palm_pose"][:, w : w + 1], record["object_pose"][:, w : w + 1])
    rel = np.einsum("ji,tjk->tik", rel_r[0, 0], rel_r[:, 0])
    twist = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    fn = record["true_force"][:, w, :3]
    angle = np.degrees(np.linalg.norm(rotation_vector(record["object_pose_error"][:, w, 3:6]), axis=1))
    steady = (t >= t[hit[0]] + STEADY_AFTER_CONTACT_S) if hit.size else np.zeros_like(t, dtype=bool)
    return {
        "object_twist_deg_max": float(np.nanmax(twist)),
        "min_normal_force_motion_n": {f: float(np.min(fn[carry, i])) if carry.any() else None for i, f in enumerate(FINGERS)},
        "steady_orientation_error_deg": float(np.mean(angle[steady])) if steady.any() else None,
    }


def summarize(record: dict | None, cfg: ExperimentCfg, diverged: np.ndarray, wall: float, phases: dict,
              acc: "SummaryAccumulator | None" = None) -> dict:  # fmt: skip
    """Per-world metrics of the case study and their aggregate (the contract of summary.json), from
    the whole record or, memory-flat, from a :class:`SummaryAccumulator` fed during the run."""
    if acc is not None:
        return _summary(acc.worlds(diverged), acc.t_end, acc.n["grasp"] > 0, acc.n["carry"] > 0, cfg, wall, phases)
    t = record["time"]
    palm = record["palm_pose"]
    obj = record["object_pose"]
    rel_p, rel_r = object_in_palm(palm, obj)
    slip = np.linalg.norm(rel_p - rel_p[:1], axis=2)
    rel = np.einsum("wji,twjk->twik", rel_r[0], rel_r)
    rot = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=2, axis2=3) - 1) / 2, -1, 1)))
    sc = cfg.scenario
    grasp = _window(t, *GRASP_WINDOW)
    carry = _window(t, sc.trajectory_start, sc.trajectory_end)
    settled = t >= min(1.0, 0.5 * float(t[-1])) if t.size else t >= 0  # skip the first tactile samples
    err = record["true_force"][..., :3] - record["desired_force"]
    tact = record["tactile_force"][..., :3] - record["true_force"][..., :3]
    worlds = []
    for w in range(t.size and obj.shape[1]):
        ok = not bool(diverged[w]) and bool(np.isfinite(slip[:, w]).all())
        env = record["env_force"][:, w]
        hit = np.nonzero(env > 0.5)[0]
        worlds.append(
            {
                "world": w,
                "held": bool(ok and np.nanmax(slip[:, w]) < HELD_DISPLACEMENT_M and np.nanmax(rot[:, w]) < HELD_ROTATION_DEG),
                "diverged": not ok,
                "grasp_force_rms_error_n": {f: _rms(err[grasp, w, i]) for i, f in enumerate(FINGERS)},
                "carry_force_rms_error_n": {f: _rms(err[carry, w, i]) for i, f in enumerate(FINGERS)},
                "tactile_estimate_rms_error_n": {f: _rms(tact[settled, w, i]) for i, f in enumerate(FINGERS)},
                "object_slip_m": float(np.nanmax(slip[:, w])),
                "object_rotation_deg": float(np.nanmax(rot[:, w])),
                "y_error_max_m": float(np.nanmax(np.abs(record["object_pose_error"][carry, w, 1]))) if carry.any() else None,
                "x_error_max_m": float(np.nanmax(np.abs(record["object_pose_error"][carry, w, 0]))) if carry.any() else None,
                "z_error_max_m": float(np.nanmax(np.abs(record["object_pose_error"][carry, w, 2]))) if carry.any() else None,
                "table_contact_time_s": float(t[hit[0]]) if hit.size else None,
                "table_press_force_n": float(np.mean(env[t >= t[-1] - 1.0])) if hit.size else 0.0,
                **_issue9_metrics(record, t, w, carry, hit),
            }
        )
    return _summary(worlds, float(t[-1]) if t.size else 0.0, bool(grasp.any()), bool(carry.any()), cfg, wall, phases)


def _summary(worlds: list, sim_time: float, grasp_reached: bool, carry_reached: bool, cfg: ExperimentCfg,
             wall: float, phases: dict) -> dict:  # fmt: skip
    sc = cfg.scenario
    out = {
        "world_count": len(worlds),
        "duration_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else None,
        "solver": cfg.sim.resolved_solver(),
        "phases": phases,
    }
    # why a metric is null: its window was not reached (summary.json stays strict JSON, never NaN)
    reasons = {}
    if not grasp_reached:
        reasons["grasp_force_rms_error_n"] = f"grasp window {GRASP_WINDOW[0]:g}-{GRASP_WINDOW[1]:g} s not reached (run ended at {sim_time:g} s)"
    if not carry_reached:
        why = f"motion window {sc.trajectory_start:g}-{sc.trajectory_end:g} s not reached (run ended at {sim_time:g} s)"
        reasons.update({k: why for k in ("carry_force_rms_error_n", "x_error_max_m", "y_error_max_m", "z_error_max_m",
                                         "min_normal_force_motion_n")})
    if any(w.get("steady_orientation_error_deg") is None for w in worlds):
        reasons["steady_orientation_error_deg"] = (f"no table contact {STEADY_AFTER_CONTACT_S:g} s before the end of "
                                                   f"the run ({sim_time:g} s) in some world(s)")  # fmt: skip
    if reasons:
        out["null_reasons"] = reasons
    if len(worlds) == 1:
        out.update({k: v for k, v in worlds[0].items() if k != "world"})
    out["worlds"] = worlds
    out["aggregate"] = {
        "held_fraction": float(np.mean([x["held"] for x in worlds])) if worlds else None,
        "diverged_count": int(sum(x["diverged"] for x in worlds)),
        "object_slip_m_max": _nanmax([x["object_slip_m"] for x in worlds]),
        "y_error_max_m": _nanmax([x["y_error_max_m"] for x in worlds]),
    }
    return out


#: Samples per time series in the figures (40 s at 100 Hz).
FIGURE_POINTS = 4000


def _thin(record: dict, max_points: int) -> dict:
    """The record with every time series (first axis = time) taken every k-th sample, k the smallest
    stride that leaves <= ``max_points`` samples."""
    t = np.asarray(record.get("time", np.zeros(0)))
    n = t.shape[0]
    k = max(1, -(-n // max_points))
    if k == 1:
        return record
    return {key: (v[::k] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n else v) for key, v in record.items()}


def _figures_child(record: dict, out: Path, phases: dict) -> None:
    from wamhand_warp.figures import write_figures

    write_figures(record, out, world=0, phases=phases)


def _json_safe(x):
    """A copy with non-finite floats (a diverged world's NaN slip) as None: summary.json is strict JSON."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_outputs(out: Path, cfg: ExperimentCfg, result: dict, *, rerun: bool = True, mjcf_text: str | None = None,
                  timeseries_written: bool = False) -> list[Path]:  # fmt: skip
    """config.toml, manifest.json, summary.json, timeseries.h5 (unless ``timeseries_written``: streamed
    during the run), figures/*.png, recording.rrd."""
    from wamhand_warp.config import config_hash, dump_toml
    from wamhand_warp.figures import write_figures
    from wamhand_warp.manifest import write_manifest

    out.mkdir(parents=True, exist_ok=True)
    dump_toml(cfg, out / "config.toml")
    summary = _json_safe(result["summary"])
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    record = result["record"]
    # The figures (matplotlib, the slowest output) are drawn in a forked process from a copy of the
    # record thinned to <= FIGURE_POINTS samples (more than a figure's pixels), while this process
    # writes the time series and the recording.
    fig_record = _thin(record, FIGURE_POINTS)
    child = None
    if hasattr(os, "fork"):
        import multiprocessing

        child = multiprocessing.get_context("fork").Process(
            target=_figures_child, args=(fig_record, out, result["phases"]), daemon=True)
        child.start()
    else:
        write_figures(fig_record, out, world=0, phases=result["phases"])
    if not timeseries_written:
        from wamhand_warp.timeseries import write_record

        write_record(out / "timeseries.h5", record, attrs={"cfg_hash": config_hash(cfg), "record_rate_hz": cfg.record_rate_hz})
    paths = []
    if rerun and "body_q" in record:
        from wamhand_warp.recording import write_recording

        paths.append(write_recording(record, out / "recording.rrd", mjcf_text, world=0, phases=result["phases"]))
    if child is not None:
        child.join()
        if child.exitcode != 0:
            raise RuntimeError(f"figures: drawing failed (exit code {child.exitcode})")
    paths = sorted((out / "figures").glob("*.png")) + paths
    write_manifest(out, cfg_hash=config_hash(cfg), seed=cfg.sim.seed, device=cfg.sim.device, wall_time_s=summary["wall_time_s"],
                   extra={"solver": summary["solver"], "world_count": summary["world_count"]})  # fmt: skip
    return paths




# ------------------------------------------------------------------------------------------------
# batches of variants (sweeps): one world per variant
# ------------------------------------------------------------------------------------------------

#: Config paths that may differ between the variants of one batch, and how each becomes a per-world
#: parameter of :meth:`CaseStudy.set_world_param` (everything else must be equal across the batch).
PER_WORLD_PATHS = {
    "scene.object_mass": "object_mass",
    "scene.friction": "friction",
    "sensors.tactile_rate_hz": "sensors.tactile_rate_hz",
    "sensors.tactile_noise_sigma_n_cm2": "sensors.tactile_noise_sigma_n_cm2",
    "sensors.ft_bias": "sensors.ft_bias",
    "sensors.ft_noise_sigma": "sensors.ft_noise_sigma",
    "controller.impedance.stiffness_p": "controller.impedance.stiffness_p",
    "controller.impedance.stiffness_o": "controller.impedance.stiffness_o",
    "controller.impedance.damping": "controller.impedance.damping",
    "controller.planner.force_gain": "controller.planner.force_gain",
    "controller.planner.integral_gain": "controller.planner.integral_gain",
    "scenario.desired_normal_forces": "controller.grasp.desired_normal_forces",
}
#: Scenario paths that change the per-world push profiles.
PUSH_PATHS = ("scenario.push_amplitude_scale", "scenario.push_yaw", "scenario.push_seed")


def batch_of_variants(base: ExperimentCfg, variant_cfgs: list[ExperimentCfg], keys: list[int] | None = None) -> CaseStudy:
    """A :class:`CaseStudy` with one world per variant config (all built from ``base``).

    Variants may differ only in :data:`PER_WORLD_PATHS` and :data:`PUSH_PATHS`; world k then gets
    variant k's values as per-world arrays (no rebuild, no recompile). ``keys`` (e.g. variant ids)
    set each world's sensor-noise stream, so a variant draws the same noise alone or in any batch.

    Raises:
        ValueError: a variant differs from ``base`` in a field that cannot vary per world.
    """
    from wamhand_warp import config as cfgmod
    from wamhand_warp import scenario as sc

    n = len(variant_cfgs)
    if n < 1:
        raise ValueError("variants: expected at least one variant, got 0")
    allowed = set(PER_WORLD_PATHS) | set(PUSH_PATHS)
    flat_base = cfgmod.to_dict(base)
    for i, v in enumerate(variant_cfgs):
        diff = _diff_paths(flat_base, cfgmod.to_dict(v))
        bad = sorted(p for p in diff if p not in allowed and not p.startswith("sim."))
        if bad:
            raise ValueError(f"variant {i}: {', '.join(bad)} cannot vary per world; allowed: {', '.join(sorted(allowed))}")
    cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, world_count=n))
    case = CaseStudy(cfg, noise_keys=keys)
    for path, target in PER_WORLD_PATHS.items():
        values = [cfgmod.get_path(v, path) for v in variant_cfgs]
        if all(np.array_equal(np.asarray(x), np.asarray(cfgmod.get_path(base, path))) for x in values):
            continue
        case.set_world_param(target, np.asarray(values, dtype=np.float64))
    profiles = [
        sc.push_profile(v.scenario, v.scenario.push_seed, amplitude_scale=v.scenario.push_amplitude_scale, yaw=v.scenario.push_yaw)
        for v in variant_cfgs
    ]
    case.pushes = sc.stack_profiles(profiles)
    case.desired_forces = np.asarray([v.scenario.desired_normal_forces for v in variant_cfgs], dtype=np.float32)
    return case


def _diff_paths(a: dict, b: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key in set(a) | set(b):
        path = f"{prefix}{key}"
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out |= _diff_paths(va, vb, path + ".")
        elif va != vb:
            out.add(path)
    return out


def run_variants(base: ExperimentCfg, chunk: list[dict]) -> list[dict]:
    """Run a chunk of sweep variants (``{"id", "seed", "params"}``) as one batch; metrics per variant.

    Each variant is one world; its sensor noise stream is keyed by its seed (the row's ``seed``
    column), so the noise of a variant does not depend on the chunk it falls in, and replicates with
    other seeds draw other noise. ``success`` = held and not diverged.
    """
    from wamhand_warp import sweep as sw

    run_base = dataclasses.replace(base, record_scene=False, record_rate_hz=min(base.record_rate_hz, 100.0))
    cfgs = [sw.apply_variant(run_base, v["params"])[0] for v in chunk]
    case = batch_of_variants(run_base, cfgs, keys=[int(v["seed"]) for v in chunk])
    result = case.run(keep="none")
    out = []
    for world in result["summary"]["worlds"]:
        metrics = {k: v for k, v in world.items() if k != "world"}
        metrics["success"] = bool(world["held"] and not world["diverged"])
        out.append(metrics)
    return out


# ------------------------------------------------------------------------------------------------
# the summary without the record: metrics accumulated block by block (memory flat in run length)
# ------------------------------------------------------------------------------------------------


class SummaryAccumulator:
    """Accumulates, block by block of the recorder, everything :func:`summarize` needs (maxima, sums
    of squares in the metric windows, the table contact, the last second of table force), so that a
    run's summary needs no record in memory. :meth:`record` returns a small stand-in record that
    :func:`summarize` turns into the same metrics.

    ``settle_from`` [s]: start of the tactile-error window (``summarize`` uses ``min(1, t_end / 2)``).
    """

    def __init__(self, cfg: ExperimentCfg, world_count: int):
        self.cfg = cfg
        self.w = world_count
        sc = cfg.scenario
        self.carry = (sc.trajectory_start, sc.trajectory_end)
        self.settle_from = min(1.0, 0.5 * cfg.run_duration)
        w = world_count
        self.first = None  # (rel_p0, rel_r0) (W, 3), (W, 3, 3)
        self.slip_max = np.full(w, -np.inf)
        self.rot_max = np.full(w, -np.inf)
        self.finite = np.ones(w, dtype=bool)
        self.sq = {k: np.zeros((w, 3)) for k in ("grasp", "carry", "tactile")}
        self.n = dict.fromkeys(("grasp", "carry", "tactile"), 0)
        self.err_max = np.full((w, 3), -np.inf)
        self.fn_min = np.full((w, 3), np.inf)
        self.contact_t = np.full(w, np.nan)
        self.steady_sum = np.zeros(w)
        self.steady_n = np.zeros(w, dtype=np.int64)
        self.tail_t: list[np.ndarray] = []
        self.tail_env: list[np.ndarray] = []
        self.t_end = 0.0
        self.rows = 0

    def __call__(self, b: dict) -> None:
        """Consume one derived block (the recorder's ``sink``)."""
        from wamhand_warp.figures import rotation_vector

        t = np.asarray(b["time"], dtype=np.float64)
        if t.size == 0:
            return
        rel_p, rel_r = object_in_palm(b["palm_pose"], b["object_pose"])
        if self.first is None:
            self.first = (rel_p[0].copy(), rel_r[0].copy())
        p0, r0 = self.first
        slip = np.linalg.norm(rel_p - p0[None], axis=2)
        rel = np.einsum("wji,twjk->twik", r0, rel_r)
        rot = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=2, axis2=3) - 1) / 2, -1, 1)))
        self.finite &= np.isfinite(slip).all(axis=0)
        self.slip_max = np.fmax(self.slip_max, np.nanmax(np.where(np.isfinite(slip), slip, -np.inf), axis=0))
        self.rot_max = np.fmax(self.rot_max, np.nanmax(np.where(np.isfinite(rot), rot, -np.inf), axis=0))
        err = b["true_force"][..., :3] - b["desired_force"]
        tact = b["tactile_force"][..., :3] - b["true_force"][..., :3]
        for key, mask, x in (("grasp", _window(t, *GRASP_WINDOW), err), ("carry", _window(t, *self.carry), err),
                             ("tactile", t >= self.settle_from, tact)):  # fmt: skip
            self.sq[key] += (np.asarray(x[mask], dtype=np.float64) ** 2).sum(axis=0)
            self.n[key] += int(mask.sum())
        carry = _window(t, *self.carry)
        if carry.any():
            self.err_max = np.fmax(self.err_max, np.nanmax(np.abs(b["object_pose_error"][carry][..., :3]), axis=0))
            self.fn_min = np.fmin(self.fn_min, np.min(b["true_force"][carry][..., :3], axis=0))
        env = np.asarray(b["env_force"], dtype=np.float64)
        hit = env > 0.5
        new = np.isnan(self.contact_t) & hit.any(axis=0)
        if new.any():
            self.contact_t[new] = t[np.argmax(hit[:, new], axis=0)]
        angle = np.degrees(np.linalg.norm(rotation_vector(b["object_pose_error"][..., 3:6]), axis=2))
        steady = t[:, None] >= (self.contact_t + STEADY_AFTER_CONTACT_S)[None, :]
        self.steady_sum += np.where(steady, angle, 0.0).sum(axis=0)
        self.steady_n += steady.sum(axis=0)
        # the last second of table force (the press metric), kept as a short tail
        self.tail_t.append(t)
        self.tail_env.append(env)
        self.t_end = float(t[-1])
        keep_from = self.t_end - 1.0 - 1e-9
        while len(self.tail_t) > 1 and self.tail_t[1][0] < keep_from:
            self.tail_t.pop(0)
            self.tail_env.pop(0)
        self.rows += t.size

    def worlds(self, diverged: np.ndarray) -> list[dict]:
        """Per-world metrics, as :func:`summarize` computes them from a whole record."""
        tail_t = np.concatenate(self.tail_t) if self.tail_t else np.zeros(0)
        tail_env = np.concatenate(self.tail_env) if self.tail_env else np.zeros((0, self.w))
        press = tail_t >= tail_t[-1] - 1.0 if tail_t.size else tail_t.astype(bool)
        rms = lambda key, w, i: float(np.sqrt(self.sq[key][w, i] / self.n[key])) if self.n[key] else None  # noqa: E731
        out = []
        for w in range(self.w if self.rows else 0):
            ok = not bool(diverged[w]) and bool(self.finite[w])
            slip = float(self.slip_max[w]) if np.isfinite(self.slip_max[w]) else float("nan")
            rot = float(self.rot_max[w]) if np.isfinite(self.rot_max[w]) else float("nan")
            hit = np.isfinite(self.contact_t[w])
            carry = self.n["carry"] > 0
            out.append({
                "world": w,
                "held": bool(ok and slip < HELD_DISPLACEMENT_M and rot < HELD_ROTATION_DEG),
                "diverged": not ok,
                "grasp_force_rms_error_n": {f: rms("grasp", w, i) for i, f in enumerate(FINGERS)},
                "carry_force_rms_error_n": {f: rms("carry", w, i) for i, f in enumerate(FINGERS)},
                "tactile_estimate_rms_error_n": {f: rms("tactile", w, i) for i, f in enumerate(FINGERS)},
                "object_slip_m": slip,
                "object_rotation_deg": rot,
                "y_error_max_m": float(self.err_max[w, 1]) if carry else None,
                "x_error_max_m": float(self.err_max[w, 0]) if carry else None,
                "z_error_max_m": float(self.err_max[w, 2]) if carry else None,
                "table_contact_time_s": float(self.contact_t[w]) if hit else None,
                "table_press_force_n": float(np.mean(tail_env[press, w])) if hit else 0.0,
                "object_twist_deg_max": rot,
                "min_normal_force_motion_n": {f: float(self.fn_min[w, i]) if carry else None for i, f in enumerate(FINGERS)},
                "steady_orientation_error_deg": float(self.steady_sum[w] / self.steady_n[w]) if self.steady_n[w] else None,
            })  # fmt: skip
        return out
