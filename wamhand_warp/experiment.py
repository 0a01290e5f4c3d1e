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
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wamhand_warp.controller import ControllerCfg
from wamhand_warp.scenario import ScenarioCfg
from wamhand_warp.scenario import quat_to_matrix as _quat_to_matrix
from wamhand_warp.scene import SceneCfg, SimCfg, contact_hand_q
from wamhand_warp.sensors import SensorCfg
from wamhand_warp.signals import pad_forces
from wamhand_warp.simulation import object_in_palm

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


def _quat_error_vec(q_d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Vector part of q_d * q^-1 (xyzw, shortest), (..., 3)."""
    from wamhand_warp.scenario import quat_multiply

    q_inv = q * np.array([-1.0, -1.0, -1.0, 1.0])
    e = quat_multiply(q_d, q_inv)
    return np.where(e[..., 3:4] < 0, -e[..., :3], e[..., :3])


def _pose7(t: np.ndarray) -> np.ndarray:
    from wamhand_warp.scenario import matrix_to_quat

    return np.concatenate([t[..., :3, 3], matrix_to_quat(t[..., :3, :3])], -1)


class CaseStudy:
    """Builds the worlds of an :class:`ExperimentCfg` and runs the case study."""

    def __init__(self, cfg: ExperimentCfg, world_params: dict[str, np.ndarray] | None = None):
        import warp as wp

        from wamhand_warp import scenario as sc
        from wamhand_warp.controller import ArmHandController, DesiredWrist
        from wamhand_warp.engine import NewtonEngine
        from wamhand_warp.sensors import Sensors

        self.cfg = cfg
        w = cfg.sim.world_count
        self.world_count = w
        scene = sc.scene_for_scenario(cfg.scenario, cfg.scene)
        self.scene_cfg = scene
        self.engine = NewtonEngine(scene, cfg.sim)
        self.sensors = Sensors(cfg.sensors, w, device=cfg.sim.device, seed=cfg.sim.seed)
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
    def run(self, progress=None) -> dict:
        """Run the case study; return ``{"record": ..., "summary": ..., "phases": ...}``."""
        from wamhand_warp import scenario as sc

        wp = self._wp
        cfg = self.cfg
        eng, sens, ctl = self.engine, self.sensors, self.controller
        s = eng.signals
        dt = cfg.sim.dt
        w = self.world_count
        steps = int(round(cfg.run_duration / dt))
        every = max(1, int(round(1.0 / (cfg.record_rate_hz * dt))))
        scene_rec = cfg.record_scene and w <= 4
        push = np.zeros((w, 6))
        push_wp = wp.zeros((w, 6), dtype=wp.float32, device=eng.device)
        rec: dict[str, list] = {}
        cpu = eng.device.is_cpu
        des = self.desired
        # CPU: write the per-step inputs through zero-copy views; elsewhere copy to the device
        views = {k: getattr(des, f"{k}_d").numpy() for k in ("p", "q", "v", "a")} if cpu else None
        push_view = push_wp.numpy() if cpu else None
        handle = np.asarray(cfg.scenario.handle_point, dtype=np.float64)
        times = (np.arange(steps) + 1) * dt
        block_len = 500
        pushing = False

        def add(key, value):
            rec.setdefault(key, []).append(value)

        desired_force = self.desired_forces
        diverged = np.zeros(w, dtype=bool)
        # Grasp phase: the wrist holds its pose (impedance input gated off); at the start of the motion
        # the interaction wrench is tared (the object's weight, carried by friction, is invisible to the
        # tactile pads) and the compliant axes of the scenario are switched on.
        selection = np.tile(np.asarray(cfg.scenario.wrist_selection, dtype=np.float64), (w, 1))
        ctl.set_world_param("impedance.selection", np.zeros_like(selection))
        compliant = False
        tare_time = min(TARE_TIME, cfg.scenario.trajectory_start)
        if cfg.scenario.closing:  # tare once the person has let go of the object
            tare_time = min(cfg.scenario.handover_release[1] + 1.0, cfg.scenario.trajectory_start)
        handover_end = cfg.scenario.handover_release[1] if cfg.scenario.closing else -1.0
        tared = False
        t_start = time.perf_counter()
        for k in range(steps):
            t = float(times[k])
            if k % block_len == 0:
                block_t = times[k : k + block_len]
                block = self._desired_block(block_t)
                block_push = sc.push_force(self.pushes, block_t[:, None]) if cfg.scenario.push_enabled else None
            b = k % block_len
            for key in ("p", "q", "v", "a"):
                if views is not None:
                    views[key][...] = block[key][b]
                else:
                    getattr(des, f"{key}_d").assign(block[key][b])
            p_od, q_od = block["object_p"][b], block["object_q"][b]
            if block_push is not None:
                f = block_push[b]
                if np.any(f) or pushing:
                    obj_now = s.object_pose.numpy().astype(np.float64)
                    palm_now = s.palm_pose.numpy().astype(np.float64)
                    # the person lets go of a handle whose object has left the hand
                    in_grasp = palm_now[:, :3] + np.einsum("wij,j->wi", _quat_to_matrix(palm_now[:, 3:]), self._object_in_palm)
                    away = np.linalg.norm(obj_now[:, :3] - in_grasp, axis=1) > PUSH_RELEASE_DISTANCE
                    f = np.where(away[:, None], 0.0, f)
                    rot = _quat_to_matrix(obj_now[:, 3:])
                    push = np.concatenate([f, np.cross(rot @ handle, f)], 1)
                    if push_view is not None:
                        push_view[...] = push
                    else:
                        push_wp.assign(push.astype(np.float32))
                    eng.set_object_wrench(push_wp)
                    pushing = bool(np.any(f))
            if t <= handover_end + dt:  # closing phase: the person holds the object until the hand has it
                held = sc.handover_wrench(cfg.scenario, t, s.object_pose.numpy(), self._object_start,
                                          s.object_twist.numpy(), self._object_mass)  # fmt: skip
                if pushing:
                    held = held + push  # a push during the hand-over adds to the person's support
                if push_view is not None:
                    push_view[...] = held
                else:
                    push_wp.assign(held.astype(np.float32))
                eng.set_object_wrench(push_wp)
            eng.step()
            sens.step(s)
            if not tared and t >= tare_time - 1e-9:
                ctl.tare()  # the grasp is established: bias the F/T interaction wrench (object weight)
                tared = True
            if not compliant and t >= cfg.scenario.trajectory_start - 1e-9:
                ctl.tare()
                ctl.set_world_param("impedance.selection", selection)
                compliant = True
            ctl.step(sens, t, self.desired)
            if ctl.closing:  # scenario.closing: close until the pads detect the object, then regulate
                ctl.closing_step(sens, t)
                if k % 10 == 9 and (ctl.closing_done() or t >= cfg.scenario.handover_release[0]):
                    ctl.begin_regulation(sens, t)
            eng.set_references(ctl.arm_q_ref, ctl.arm_qd_ref, ctl.hand_q_ref)
            if (k + 1) % every == 0 or k == steps - 1:
                obj = s.object_pose.numpy().astype(np.float64)
                bad = ~np.isfinite(obj).all(axis=1) | (np.abs(obj[:, :3]) > 10.0).any(axis=1)
                diverged |= bad
                add("time", t)
                add("true_force", pad_forces(s))
                add("tactile_force", sens.tactile_force.numpy().copy())
                add("desired_force", desired_force)
                h_h = ctl.h_h.numpy().astype(np.float64)
                add("interaction_wrench", h_h - ctl.h_comp.numpy())
                add("ft_wrench", sens.ft_wrench.numpy().copy())
                add("clik_error", ctl.clik.task_error.numpy().copy())
                err_p = p_od - obj[:, :3]
                add("object_pose_error", np.concatenate([err_p, _quat_error_vec(q_od, obj[:, 3:])], 1))
                add("object_pose", obj)
                add("palm_pose", s.palm_pose.numpy().astype(np.float64))
                add("push_wrench", push.copy())
                add("env_force", s.env_force.numpy().copy())
                add("arm_q", s.arm_q.numpy().copy())
                add("hand_q", s.hand_q.numpy().copy())
                if scene_rec:
                    add("body_q", eng.body_poses())
                    n = s.contact_count.numpy()
                    fn = s.contact_force_n.numpy()[..., None] * s.contact_normal.numpy() + s.contact_force_t.numpy()
                    add("contact_point", s.contact_point.numpy().copy())
                    add("contact_force", fn)
                    add("contact_count", n.copy())
                    add("tactile_pressure", sens.tactile_pressure.numpy().copy())
                if progress is not None:
                    progress(k + 1, steps, time.perf_counter() - t_start, int(diverged.sum()))
        wall = time.perf_counter() - t_start
        record = {k: np.asarray(v) for k, v in rec.items()}
        if scene_rec:
            record["body_names"] = np.asarray(eng.body_names)
        phases = self.phases(record)
        summary = summarize(record, cfg, diverged, wall, phases)
        return {"record": record, "summary": summary, "phases": phases}

    def phases(self, record: dict) -> dict[str, float]:
        sc = self.cfg.scenario
        out = {"motion start": float(sc.trajectory_start), "motion end": float(sc.trajectory_end)}
        env = record["env_force"][:, 0]
        hit = np.nonzero(env > 0.5)[0]
        if hit.size:
            out["table contact"] = float(record["time"][hit[0]])
        return out


def _window(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t <= hi)


def _nanmax(values) -> float:
    arr = np.asarray(values, dtype=np.float64)
    return float(np.nanmax(arr)) if np.isfinite(arr).any() else float("nan")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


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
        "min_normal_force_motion_n": {f: float(np.min(fn[carry, i])) if carry.any() else float("nan") for i, f in enumerate(FINGERS)},
        "steady_orientation_error_deg": float(np.mean(angle[steady])) if steady.any() else float("nan"),
    }


def summarize(record: dict, cfg: ExperimentCfg, diverged: np.ndarray, wall: float, phases: dict) -> dict:
    """Per-world metrics of the case study and their aggregate (the contract of summary.json)."""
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
                "y_error_max_m": float(np.nanmax(np.abs(record["object_pose_error"][carry, w, 1]))) if carry.any() else float("nan"),
                "x_error_max_m": float(np.nanmax(np.abs(record["object_pose_error"][carry, w, 0]))) if carry.any() else float("nan"),
                "z_error_max_m": float(np.nanmax(np.abs(record["object_pose_error"][carry, w, 2]))) if carry.any() else float("nan"),
                "table_contact_time_s": float(t[hit[0]]) if hit.size else None,
                "table_press_force_n": float(np.mean(env[t >= t[-1] - 1.0])) if hit.size else 0.0,
                **_issue9_metrics(record, t, w, carry, hit),
            }
        )
    sim_time = float(t[-1]) if t.size else 0.0
    out = {
        "world_count": len(worlds),
        "duration_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else float("inf"),
        "solver": cfg.sim.resolved_solver(),
        "phases": phases,
    }
    if len(worlds) == 1:
        out.update({k: v for k, v in worlds[0].items() if k != "world"})
    out["worlds"] = worlds
    out["aggregate"] = {
        "held_fraction": float(np.mean([x["held"] for x in worlds])) if worlds else float("nan"),
        "diverged_count": int(sum(x["diverged"] for x in worlds)),
        "object_slip_m_max": _nanmax([x["object_slip_m"] for x in worlds]),
        "y_error_max_m": _nanmax([x["y_error_max_m"] for x in worlds]),
    }
    return out


def write_outputs(out: Path, cfg: ExperimentCfg, result: dict, *, rerun: bool = True, mjcf_text: str | None = None) -> list[Path]:
    """config.toml, manifest.json, summary.json, timeseries.npz, figures/*.png, recording.rrd."""
    from wamhand_warp.config import config_hash, dump_toml
    from wamhand_warp.figures import write_figures
    from wamhand_warp.manifest import write_manifest

    out.mkdir(parents=True, exist_ok=True)
    dump_toml(cfg, out / "config.toml")
    summary = result["summary"]
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    record = result["record"]
    np.savez_compressed(out / "timeseries.npz", **record)
    paths = write_figures(record, out, world=0, phases=result["phases"])
    if rerun and "body_q" in record:
        from wamhand_warp.recording import write_recording

        paths.append(write_recording(record, out / "recording.rrd", mjcf_text, world=0, phases=result["phases"]))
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
PUSH_PATHS = ("scenario.push_amplitude_scale", "scenario.push_yaw")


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
    case = CaseStudy(cfg)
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
    if keys is not None:
        case.sensors.set_noise_keys(np.asarray(keys, dtype=np.int64))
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

    Each variant is one world; its sensor noise stream is its id, so the result of a variant does not
    depend on the chunk it falls in. ``success`` = held and not diverged.
    """
    from wamhand_warp import sweep as sw

    run_base = dataclasses.replace(base, record_scene=False, record_rate_hz=min(base.record_rate_hz, 100.0))
    cfgs = [sw.apply_variant(run_base, v["params"])[0] for v in chunk]
    case = batch_of_variants(run_base, cfgs, keys=[int(v["id"]) for v in chunk])
    result = case.run()
    out = []
    for world in result["summary"]["worlds"]:
        metrics = {k: v for k, v in world.items() if k != "world"}
        metrics["success"] = bool(world["held"] and not world["diverged"])
        out.append(metrics)
    return out
