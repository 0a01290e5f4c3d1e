"""The paper's case study (section IV) as a batched run: scene + sensors + controller + timeline.

One physics step (``sim.dt``, 1 ms) of every world:

1. the scenario gives the desired object pose at ``t`` (quintic motion 24-40 s) and the person's
   push on the handle; the desired wrist trajectory is the desired object pose composed with the
   grasp's object-in-palm transform, fixed at t = 0;
2. the engine steps (servos track the current joint references) and the sensors sample;
3. the controller (:class:`~wamhand_warp.control.controller.ArmHandController`) runs its 500 Hz arm loop and
   100 Hz hand loop on the sensor outputs only, and writes new joint references.

Everything is ``(world_count, ...)``; per-world variants (object mass, friction, pushes, gains ...)
are arrays set once. A world that diverges (NaN or exploded state) is flagged and frozen out of
the metrics from then on; the others continue.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from wamhand_warp.engines.base import WORLD_PARAMS, EngineInputs
from wamhand_warp.engines.signals import pad_force_sums
from wamhand_warp.model.scene import contact_hand_q
from wamhand_warp.spatial import pose7 as _pose7
from wamhand_warp.spatial import quat_error_vector as _quat_error_vec
from wamhand_warp.spatial import quat_to_matrix as _quat_to_matrix
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg, Keep, case_study_controller
from wamhand_warp.tasks.case_study.metrics import SummaryAccumulator
from wamhand_warp.tasks.case_study.stages import DesiredTrajectory, Handover, PersonArm, PersonPush

#: Per-world parameters of the person's arm (``set_world_param("person.<name>")``) and their config fields.
PERSON_PARAMS = {"stiffness": "scenario.person.stiffness", "damping": "scenario.person.damping",
                 "excursion": "scenario.person.excursion"}


#: Rate of the grasp-margin block [Hz] (recorded at the record rate, held between its updates).
MARGIN_RATE_HZ = 5.0
#: The six pure capacities (5 more searches) are refreshed at every this-many margin updates (1 Hz).
CAPACITY_EVERY = 5
#: Golden-section steps of the case study's margin block (12: the share in use within ~1e-5, the
#: capacities within ~5e-4 of the 24-step search; a third of its cost). Measured cost, 64 worlds, on the
#: loaded 2-core machine: 24 ms (share only) / 172 ms (with the capacities) per update.
MARGIN_ITERATIONS = 12


class CaseStudy:
    """Builds the worlds of an :class:`ExperimentCfg` and runs the case study."""

    def __init__(self, cfg: ExperimentCfg, world_params: dict[str, np.ndarray] | None = None, noise_keys=None):
        import warp as wp

        from wamhand_warp.control.controller import ArmHandController, DesiredWrist
        from wamhand_warp.devices.sensors import Sensors
        from wamhand_warp.devices.servos import JointServos
        from wamhand_warp.engines.factory import make_engine
        from wamhand_warp.tasks.case_study import scenario as sc

        self.cfg = cfg
        w = cfg.sim.world_count
        self.world_count = w
        scene = sc.scene_for_scenario(cfg.scenario, cfg.scene)
        self.scene_cfg = scene
        self.engine = make_engine(scene, cfg.sim)
        from wamhand_warp import phases

        phases.enter("IK")  # the set-up configuration per world, the controller and the devices
        self.sensors = Sensors(cfg.sensors, w, device=cfg.sim.device, seed=cfg.sim.seed)
        if noise_keys is not None:  # before the first sample: a world's noise never depends on its index
            self.sensors.set_noise_keys(np.asarray(noise_keys, dtype=np.int64))
        ini = self.engine.init
        rnd = sc.world_randomization(cfg.scenario, w, cfg.sim.seed)
        arm_q0 = np.tile(ini.arm_q, (w, 1))
        object0 = np.tile(ini.object_pose, (w, 1, 1))
        if np.any(rnd["initial_object_yaw"] != scene.palm_yaw):
            # randomized start yaw per world: its own set-up IK, same grasp
            from wamhand_warp.model.scene import initial_configuration

            for k in range(w):
                ini_k = initial_configuration(dataclasses.replace(scene, palm_yaw=float(rnd["initial_object_yaw"][k])))
                arm_q0[k], object0[k] = ini_k.arm_q, ini_k.object_pose
            self.engine.reset(arm_q=arm_q0, object_pose=object0)
        ctl_cfg = case_study_controller(cfg)  # the keys ExperimentCfg.DERIVED_KEYS declares
        base = np.array([*scene.base_position, 0.0, 0.0, 0.0, 1.0])
        closing = cfg.scenario.grasp.closing
        self.controller = ArmHandController(
            ctl_cfg, w, device=cfg.sim.device, initial_arm_q=arm_q0, initial_hand_q=contact_hand_q(ini) if closing else ini.hand_q,
            initial_hand_q_ref=None if closing else ini.hand_q_ref, base_pose=base,
        )  # fmt: skip
        if closing:  # the hand starts open; the controller closes it (scenario.grasp.closing)
            self.controller.start_closing(cfg.scenario.grasp.closing_start, ini.hand_q, rate=cfg.scenario.grasp.closing_rate)
        from wamhand_warp.model.object_mesh import mass_properties

        #: The whole object's mass per world [kg] (body + handle; what the person holds up while closing).
        self._object_mass = np.full(w, mass_properties(scene)[0])
        from wamhand_warp.control.margin import GraspMargin

        #: The grasp's margin from the controller's sensed state (recorded as ``grasp_margin``, ...).
        self.margin = GraspMargin(w, mu=scene.friction, device=cfg.sim.device, iterations=MARGIN_ITERATIONS)
        from wamhand_warp.control.true_margin import TrueGraspMargin

        #: Ground truth beside it: the margin at the engine's contacts, each pad's friction usage
        #: (recorded as ``true_grasp_margin``, ``true_pad_friction_usage``, ...; metrics only).
        self.true_margin = TrueGraspMargin(w, mu=scene.friction, device=cfg.sim.device, iterations=MARGIN_ITERATIONS)
        # Low-level joint servos: a stage of their own, tracking the controller's references.
        self.servos = JointServos(w, ini.hand_q, arm_q0, ini.hand_q_ref, torqueswitch=scene.torqueswitch,
                                  device=cfg.sim.device)
        self.servos.bind(self.engine.signals, self.controller.arm_q_ref, self.controller.arm_qd_ref,
                         self.controller.hand_q_ref)  # fmt: skip
        self.push_wrench = wp.zeros((w, 6), dtype=wp.float32, device=self.engine.device)
        #: The person's hand target offset from where it grabbed the handle [m] (arm model; recorded).
        self.hand_target_offset = wp.zeros(w, dtype=wp.vec3, device=self.engine.device)
        #: The person's arm per world: endpoint stiffness [N/m], damping [N s/m], peak excursion [m].
        self.person_params = {
            k: wp.full(w, float(getattr(cfg.scenario.person, k)), dtype=wp.float32, device=self.engine.device)
            for k in PERSON_PARAMS
        }
        #: The end of the person's let-go ramp per world [s] (``handover.release[1]``; a sweep
        #: replicate that varies the hand-over draws its own, ``set_world_param("handover.release")``).
        self.handover_end = np.full(w, float(cfg.scenario.handover.release[1]))
        self.engine.bind(EngineInputs(servo_torque=self.servos.tau, handle_wrench=self.push_wrench))
        palm0 = np.stack([o @ np.linalg.inv(np.linalg.inv(ini.palm_pose) @ ini.object_pose) for o in object0])
        self.desired = DesiredWrist.hold(w, np.stack([_pose7(p) for p in palm0]), cfg.sim.device)
        # object-in-palm transform of the grasp (fixed): desired wrist = desired object * inv(this)
        self._palm_in_object = np.linalg.inv(np.linalg.inv(ini.palm_pose) @ ini.object_pose)
        self._object_in_palm = (np.linalg.inv(ini.palm_pose) @ ini.object_pose)[:3, 3]
        self._object_start = np.stack([_pose7(o) for o in object0])
        self.pushes = sc.world_push_profiles(cfg.scenario, w, cfg.sim.seed)
        self._wp = wp
        self.world_params: dict[str, np.ndarray] = {}
        if cfg.scenario.randomize.enabled:
            self.set_world_param("object_mass", scene.object_mass * rnd["object_mass_scale"])
            self.set_world_param("friction", scene.friction * rnd["friction_scale"])
        for name, values in (world_params or {}).items():
            self.set_world_param(name, values)
        #: Desired normal forces per world (world_count, 3) [N] (recorded; the controller has its own copy).
        self.desired_forces = np.tile(np.asarray(cfg.scenario.grasp.desired_normal_forces, dtype=np.float32), (w, 1))
        self.sensors.step(self.engine.signals)

    # ------------------------------------------------------------------------------------------
    def set_world_param(self, name: str, values) -> None:
        """Per-world parameter: an engine parameter (:data:`~wamhand_warp.engines.base.WORLD_PARAMS`), a sensor
        field (``sensors.<field>``), a controller parameter (``controller.<block>.<param>``), the
        person's arm (``person.stiffness`` [N/m], ``person.damping`` [N s/m], ``person.excursion`` [m]) or
        the person's let-go (``handover.release``, (W, 2) [s]: the start equal in every world)."""
        values = np.asarray(values)
        if name in WORLD_PARAMS:
            self.engine.set_world_param(name, values)
            if name == "friction":  # the margins' contact model follows the engine's
                self.margin.set_friction(values)
                self.true_margin.set_friction(values)
            if name == "object_mass":  # the body's mass; the handle keeps its own
                from wamhand_warp.model.object_mesh import mass_properties

                body = np.asarray(values, dtype=np.float64).reshape(self.world_count)
                self._object_mass = np.array([mass_properties(self.scene_cfg, object_mass=float(v))[0] for v in body])
        elif name.startswith("sensors."):
            self.sensors.set_world_param(name.split(".", 1)[1], values)
        elif name.startswith("person.") and name.split(".", 1)[1] in PERSON_PARAMS:
            field = PERSON_PARAMS[name.split(".", 1)[1]]
            arr = np.asarray(values, dtype=np.float64).reshape(self.world_count)
            lo, hi = {"stiffness": (10.0, 5000.0), "damping": (0.0, 200.0), "excursion": (0.0, 0.2)}[name.split(".", 1)[1]]
            if not (np.isfinite(arr).all() and (arr >= lo).all() and (arr <= hi).all()):
                raise ValueError(f"{field}: expected numbers in [{lo:g}, {hi:g}], got {arr.tolist()!r}")
            self.person_params[name.split(".", 1)[1]].assign(arr.astype(np.float32))
        elif name == "handover.release":
            rel = np.asarray(values, dtype=np.float64).reshape(self.world_count, 2)
            lo, end = float(self.cfg.scenario.handover.release[0]), float(self.cfg.scenario.grasp.end)
            if not (np.all(rel[:, 0] == lo) and np.all(rel[:, 1] > lo) and np.all(rel[:, 1] <= end)):
                raise ValueError(f"handover.release: per world the start must be the batch's {lo:g} s (the grasp's "
                                 f"force regulation starts then in every world) and the end in ({lo:g}, {end:g}] s, "
                                 f"got {rel.tolist()!r}")  # fmt: skip
            self.handover_end = rel[:, 1].copy()
        elif name.startswith("controller."):
            self.controller.set_world_param(name.split(".", 1)[1], values)
            if name == "controller.grasp.desired_normal_forces":
                self.desired_forces = np.asarray(values, dtype=np.float32).reshape(self.world_count, 3)
        else:
            raise ValueError(
                f"world parameter: expected {', '.join(WORLD_PARAMS)}, sensors.<field>, "
                f"controller.<block>.<param> or person.(stiffness|damping|excursion), got {name!r}"
            )
        self.world_params[name] = values

    def _desired_block(self, t: np.ndarray):
        """Desired object and wrist trajectories at times ``t`` (T,), all worlds: arrays (T, W, ...)."""
        from wamhand_warp.tasks.case_study import scenario as sc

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
        from wamhand_warp.runtime.rollout import Event

        cfg, ctl, w = self.cfg, self.controller, self.world_count
        selection = np.tile(np.asarray(cfg.scenario.motion.wrist_selection, dtype=np.float64), (w, 1))
        ctl.set_world_param("impedance.selection", np.zeros_like(selection))

        def compliant():
            ctl.tare()
            ctl.set_world_param("impedance.selection", selection)

        return [Event(self.tare_time(), ctl.tare, "tare"), Event(cfg.scenario.motion.start, compliant, "compliance on")]

    def tare_time(self) -> float:
        """Time of the first tare [s] (the grasp is established: with the closing phase, 1 s after the
        person has let go of the object)."""
        from wamhand_warp.tasks.case_study.cfg import tare_time

        return tare_time(self.cfg.scenario)

    def recorder(self, every: int, scene: bool, sink=None):
        """The time series of the case study (see README "Outputs"), derived per block; ``sink(block)``
        gets each derived block as it is made (e.g. :meth:`~wamhand_warp.io.timeseries.TimeseriesWriter.append_block`)."""
        from wamhand_warp.runtime.rollout import BlockRecorder

        s, sens, ctl, eng = self.engine.signals, self.sensors, self.controller, self.engine
        fields = {
            "contact_pad": s.contact_pad, "contact_force_n": s.contact_force_n,
            "tactile_force": sens.tactile_force, "h_h": ctl.h_h, "h_comp": ctl.h_comp, "ft_wrench": sens.ft_wrench,
            "clik_error": ctl.clik.task_error, "object_pose": s.object_pose, "palm_pose": s.palm_pose,
            "push_wrench": self.push_wrench, "hand_target_offset": self.hand_target_offset, "env_force": s.env_force, "arm_q": s.arm_q, "hand_q": s.hand_q,
            "object_p_d": self._trajectory().object_p, "object_q_d": self._trajectory().object_q,
            "grasp_margin": self.margin.margin, "grasp_capacity": self.margin.capacity,
            "grasp_load": self.margin.load, "grasp_worst_axis": self.margin.worst_axis,
            "true_grasp_margin": self.true_margin.margin, "true_grasp_capacity": self.true_margin.capacity,
            "true_grasp_load": self.true_margin.load, "true_pad_friction_usage": self.true_margin.pad_usage,
            "true_worst_pad": self.true_margin.worst_pad,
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
                "hand_target_offset": b["hand_target_offset"].astype(np.float64),
                "env_force": b["env_force"],
                "arm_q": b["arm_q"],
                "hand_q": b["hand_q"],
                "grasp_margin": b["grasp_margin"].astype(np.float64),
                "grasp_capacity": b["grasp_capacity"].astype(np.float64),
                "grasp_load": b["grasp_load"].astype(np.float64),
                "grasp_worst_axis": b["grasp_worst_axis"],
                "true_grasp_margin": b["true_grasp_margin"].astype(np.float64),
                "true_grasp_capacity": b["true_grasp_capacity"].astype(np.float64),
                "true_grasp_load": b["true_grasp_load"].astype(np.float64),
                "true_pad_friction_usage": b["true_pad_friction_usage"].astype(np.float64),
                "true_worst_pad": b["true_worst_pad"],
            }
            if scene:
                out["body_q"] = b["body_q"].reshape(b["body_q"].shape[0], b["body_q"].shape[1], -1, 7)
                out["contact_point"] = b["contact_point"]
                out["contact_force"] = b["contact_force_n"][..., None] * b["contact_normal"] + b["contact_force_t"]
                out["contact_count"] = b["contact_count"]
                out["tactile_pressure"] = b["tactile_pressure"]
            return out

        from wamhand_warp.io.limits import block_rows

        rows = block_rows(self.world_count, scene)
        return BlockRecorder(fields, every, block_rows=rows, derive=derive, before_capture=before, sink=sink)

    def _trajectory(self) -> "DesiredTrajectory":
        """The desired-trajectory stage (one per case: the recorder reads its current desired pose)."""
        if not hasattr(self, "_traj"):
            self._traj = DesiredTrajectory(self)
        return self._traj

    def input_stages(self) -> list:
        """The scenario's per-step inputs: desired trajectory, the person's pushes, and (closing phase)
        the person's support of the object until the hand has it."""
        cfg = self.cfg
        stages = [self._trajectory()]
        push = None
        if cfg.scenario.push.enabled and cfg.scenario.person.model != "none":
            push = PersonArm(self) if cfg.scenario.person.model == "arm" else PersonPush(self)
        if push is not None:
            stages.append(push)
        if cfg.scenario.grasp.closing:
            stages.append(Handover(self, push))
        return stages

    def after_control_hooks(self) -> list:
        """Closing phase (``scenario.grasp.closing``): after the controller, the closing references; at hand
        ticks, once every pad detects the object (or the person starts letting go), force regulation."""
        ctl = self.controller
        every = max(1, int(round(1.0 / (MARGIN_RATE_HZ * self.cfg.sim.dt))))

        def margin(k: int, t: float, every=every) -> None:  # the grasp margin at MARGIN_RATE_HZ
            n = k + 1
            if n % every == 0:
                cap = n % (every * CAPACITY_EVERY) == 0
                self.margin.step(ctl, with_capacity=cap)
                self.true_margin.step(self.engine.signals, ctl, with_capacity=cap)

        fixed = None if self.cfg.controller.force_regulation else self.cfg.controller.fixed_finger_torque
        if not self.cfg.scenario.grasp.closing:
            if fixed is None:
                return [margin]

            def torque_mode(k: int, t: float) -> None:  # force regulation off: the pucks in torque mode
                if k == 0:
                    self.servos.set_fixed_torque(fixed)

            return [torque_mode, margin]
        sens, release = self.sensors, self.cfg.scenario.handover.release[0]

        def closing(k: int, t: float) -> None:
            if ctl.closing:
                ctl.closing_step(sens, t)
                if k % 10 == 9 and (ctl.closing_done() or t >= release):
                    ctl.begin_regulation(sens, t)
                    if fixed is not None:  # force regulation off: from here the pucks hold fixed torques
                        self.servos.set_fixed_torque(fixed)

        return [closing, margin]

    def make_rollout(self, recorders: list):
        """The case study's loop: its input stages, timed events and closing hooks, these recorders."""
        from wamhand_warp.runtime.rollout import Rollout

        return Rollout(self.engine, self.sensors, self.servos, self.controller, desired=self.desired,
                       inputs=self.input_stages(), events=self.events(), recorders=recorders,
                       after_control=self.after_control_hooks())  # fmt: skip

    def run(self, progress=None, should_stop=None, sink=None, keep: Keep | None = None) -> dict:
        """Run the case study; return ``{"record", "summary", "phases"}`` (``summary["interrupted"]``
        is True when Ctrl-C or ``should_stop`` ended it early: what was simulated is kept). ``sink``:
        called with every recorded block as it is made (streaming the time series to disk).

        ``keep``: what of the record stays in memory: "all" (every world), "first" (world 0 only, for
        the figures and the recording) or "none"; the summary is then accumulated block by block
        (:class:`SummaryAccumulator`), so memory does not grow with the run length times the world
        count. Default: "first" when a ``sink`` streams the record and there are several worlds, else
        "all"."""
        from wamhand_warp import phases

        phases.enter("loop")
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
            record["body_names"] = self.body_names()
        phases = self.phases(float(acc.contact_t[0]) if acc.w and np.isfinite(acc.contact_t[0]) else None)
        summary = acc.summary(loop.diverged, out["wall_time_s"], phases)
        summary["interrupted"] = bool(out["interrupted"])
        summary["steps"] = int(out["steps"])
        summary["env_steps_per_s"] = w * out["steps"] / out["wall_time_s"] if out["wall_time_s"] > 0 else None
        return {"record": record, "summary": summary, "phases": phases}

    def body_names(self):
        """The names of the bodies of the record's ``body_q`` (None when the run records no scene)."""
        return np.asarray(self.engine.body_names) if (self.cfg.record_scene and self.world_count <= 4) else None

    def phases(self, table_contact: float | None = None) -> dict[str, float]:
        """Times of the phases drawn in the figures; ``table_contact``: world 0's first recorded table
        force > 0.5 N (from the summary accumulator), if any."""
        sc = self.cfg.scenario
        out = {}
        if sc.grasp.closing:
            out["person lets go"] = float(sc.handover.release[1])
        out["tare"] = self.tare_time()
        out.update({"motion start": float(sc.motion.start), "motion end": float(sc.motion.end)})
        if table_contact is not None:
            out["table contact"] = float(table_contact)
        return out
