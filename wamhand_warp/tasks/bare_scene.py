"""The bare scene: engine + sensors stepped together, with a time-series record and a summary.

No controller: the hand's servos hold the initial squeeze and the arm holds its pose (the "grasp at
rest" experiment, in which the object must stay in the hand and the tactile estimate must track the
engine's true contact forces). ``wamhand bench`` measures this; the controller tests and
``wamhand validate`` close their loops on it. The case study is :mod:`wamhand_warp.tasks.case_study`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

import numpy as np

from wamhand_warp.engines.base import EngineInputs
from wamhand_warp.config import Bounds, check_fields
from wamhand_warp.spatial import quat_to_matrix as _quat_to_matrix
from wamhand_warp.spatial import rotation_angle as _rotation_angle
from wamhand_warp.model.scene import SceneCfg, SimCfg
from wamhand_warp.devices.sensors import SensorCfg

#: Held: object displacement relative to the palm under 1 cm and rotation under 5 degrees (one owner:
#: :mod:`wamhand_warp.tasks.case_study.outcomes`).
from wamhand_warp.tasks.case_study.outcomes import HELD_DISPLACEMENT_M, HELD_ROTATION_DEG  # noqa: E402


@dataclass(kw_only=True, frozen=True)
class RunCfg:
    """Everything one run needs."""

    scene: SceneCfg = field(default_factory=SceneCfg)
    sim: SimCfg = field(default_factory=SimCfg)
    sensors: SensorCfg = field(default_factory=SensorCfg)
    duration: Annotated[float, Bounds(gt=0.0, le=86400.0, unit="s")] = 10.0
    """Simulated time [s], at least one physics step (sim.dt) and at most a day."""
    record_rate_hz: Annotated[float, Bounds(gt=0.0, unit="Hz")] = 100.0
    """Rate of the time-series record [Hz], > 0."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.duration < self.sim.dt:
            raise ValueError(f"duration: expected at least one physics step, sim.dt = {self.sim.dt:g} s, got {self.duration!r}")


def object_in_palm(palm_pose: np.ndarray, object_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Object position (..., 3) and rotation (..., 3, 3) in the palm frame, from (..., 7) world poses."""
    rp = _quat_to_matrix(palm_pose[..., 3:].astype(np.float64))
    ro = _quat_to_matrix(object_pose[..., 3:].astype(np.float64))
    dp = (object_pose[..., :3] - palm_pose[..., :3]).astype(np.float64)
    return np.einsum("...ji,...j->...i", rp, dp), np.einsum("...ji,...jk->...ik", rp, ro)


class Simulation:
    """Engine + sensors + joint servos (holding the initial pose) for ``cfg.sim.world_count`` worlds."""

    def __init__(self, cfg: RunCfg):
        from wamhand_warp.engines.factory import make_engine
        from wamhand_warp.devices.sensors import Sensors
        from wamhand_warp.devices.servos import JointServos

        self.cfg = cfg
        self.engine = make_engine(cfg.scene, cfg.sim)
        self.world_count = w = cfg.sim.world_count
        ini = self.engine.init
        self.servos = JointServos(w, ini.hand_q, ini.arm_q, ini.hand_q_ref, torqueswitch=cfg.scene.torqueswitch,
                                  device=cfg.sim.device)
        self.servos.bind(self.engine.signals)
        self.engine.bind(EngineInputs(servo_torque=self.servos.tau, handle_wrench=self.engine.inputs.handle_wrench))
        self.sensors = Sensors(cfg.sensors, w, device=cfg.sim.device, seed=cfg.sim.seed)
        self.sensors.step(self.engine.signals)

    def reset(self, arm_q: np.ndarray | None = None, object_pose: np.ndarray | None = None) -> None:
        """Every world back at t = 0 (optionally per-world arm joints (W, 7) and object poses (W, 4, 4));
        the servos hold the new arm pose; the sensors restart."""
        self.engine.reset(arm_q=arm_q, object_pose=object_pose)
        hold = np.tile(self.engine.init.arm_q, (self.world_count, 1)) if arm_q is None else np.asarray(arm_q)
        self.servos.arm_q_hold.assign(hold.astype(np.float32))
        self.sensors.reset()
        self.sensors.step(self.engine.signals)

    def rollout(self, controller=None, *, desired=None, recorders=()):
        """The production loop (:class:`~wamhand_warp.runtime.rollout.Rollout`) over this scene, with an
        optional controller (bind the servos to its references first) and recorders."""
        from wamhand_warp.runtime.rollout import Rollout

        return Rollout(self.engine, self.sensors, self.servos, controller, desired=desired, recorders=recorders)

    def advance(self, steps: int) -> dict:
        """Run ``steps`` physics steps from the current state on the production loop (servos hold)."""
        return self.rollout().run(int(steps))

    def true_pad_forces(self) -> np.ndarray:
        """(W, 4) engine normal force per pad [N] (finger 1, finger 2, thumb, palm), summed over contacts."""
        from wamhand_warp.engines.signals import pad_forces

        return pad_forces(self.engine.signals)

    def run(self, progress=None) -> dict:
        """Run ``cfg.duration`` seconds; return the record (dict of arrays) and the summary."""
        from wamhand_warp.runtime.rollout import BlockRecorder
        from wamhand_warp.engines.signals import pad_force_sums

        cfg = self.cfg
        dt = cfg.sim.dt
        steps = int(round(cfg.duration / dt))
        every = max(1, int(round(1.0 / (cfg.record_rate_hz * dt))))
        s, sn = self.engine.signals, self.sensors
        p0, r0 = object_in_palm(s.palm_pose.numpy(), s.object_pose.numpy())
        fields = {"contact_pad": s.contact_pad, "contact_force_n": s.contact_force_n, "tactile_force": sn.tactile_force,
                  "ft_wrench": sn.ft_wrench, "wrist_wrench_world": s.wrist_wrench, "arm_q": s.arm_q, "hand_q": s.hand_q,
                  "object_pose": s.object_pose, "palm_pose": s.palm_pose}  # fmt: skip

        def derive(b):
            out = {k: v for k, v in b.items() if k not in ("contact_pad", "contact_force_n")}
            out["true_force"] = pad_force_sums(b["contact_pad"], b["contact_force_n"])
            out["object_in_palm_pos"], _ = object_in_palm(b["palm_pose"], b["object_pose"])
            return out

        rec = BlockRecorder(fields, every, derive=derive)
        loop = self.rollout(recorders=[rec])
        out = loop.run(steps, progress=(lambda k, n, wall, bad: progress(k, n, wall)) if progress else None)
        record = rec.result()
        summary = summarize(record, p0, r0, loop.diverged, out["wall_time_s"], cfg)
        return {"record": record, "summary": summary}


def _outcome_of(t: np.ndarray, slip: np.ndarray, rot_deg: np.ndarray, *, diverged: bool) -> dict:
    """The grasp outcome rule (:func:`wamhand_warp.tasks.case_study.outcomes.outcome`) from t = 0 (the
    bare scene starts squeezed); lost contact is not tracked here."""
    from wamhand_warp.tasks.case_study.outcomes import outcome

    def first(above: np.ndarray):
        k = np.flatnonzero(above)
        return float(t[k[0]]) if k.size else None

    end = float(t[-1]) if len(t) else 0.0
    return outcome(diverged=diverged, reached=True, end_s=end, from_s=0.0, slip_m=float(np.nanmax(slip)),
                   slip_t=first(slip > HELD_DISPLACEMENT_M), rot_deg=float(np.nanmax(rot_deg)),
                   rot_t=first(rot_deg > HELD_ROTATION_DEG), lost=None)  # fmt: skip


def summarize(record: dict, p0: np.ndarray, r0: np.ndarray, diverged: np.ndarray, wall: float, cfg: RunCfg) -> dict:
    """Per-world metrics of a run (see README "Outputs")."""
    pos = record["object_in_palm_pos"]  # (T, W, 3)
    slip = np.linalg.norm(pos - p0[None], axis=2)  # (T, W)
    poses = record["object_pose"]
    palms = record["palm_pose"]
    rot_err = []
    for t in range(poses.shape[0]):
        _, r = object_in_palm(palms[t], poses[t])
        rel = np.einsum("wji,wjk->wik", r0, r)
        rot_err.append(np.degrees(_rotation_angle(rel)))
    rot_err = np.asarray(rot_err)
    tactile_err = record["tactile_force"][:, :, :3] - record["true_force"][:, :, :3]
    t = record["time"]
    settled = t >= min(1.0, 0.5 * t[-1])  # skip the first second (squeeze transient, first tactile sample)
    worlds = []
    names = ("finger1", "finger2", "thumb")
    for w in range(pos.shape[1]):
        ok = bool(np.isfinite(slip[:, w]).all() and not diverged[w])
        res = _outcome_of(t, slip[:, w], rot_err[:, w], diverged=not ok)
        worlds.append(
            {
                "world": w,
                "held": bool(res["held"]),
                "verdict": res["verdict"],
                "diverged": bool(not ok),
                "object_slip_m": float(np.nanmax(slip[:, w])),
                "object_rotation_deg": float(np.nanmax(rot_err[:, w])),
                "true_force_mean_n": {n: float(record["true_force"][settled, w, i].mean()) for i, n in enumerate(names)},
                "tactile_estimate_rms_error_n": {
                    n: float(np.sqrt(np.mean(tactile_err[settled, w, i] ** 2))) for i, n in enumerate(names)
                },
            }
        )
    sim_time = float(t[-1]) if len(t) else 0.0
    return {
        "world_count": int(pos.shape[1]),
        "duration_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else float("inf"),
        "env_steps_per_s": pos.shape[1] * round(sim_time / cfg.sim.dt) / wall if wall > 0 else float("inf"),
        "solver": cfg.sim.resolved_solver(),
        "held_all": all(w["held"] for w in worlds),
        "worlds": worlds,
    }
