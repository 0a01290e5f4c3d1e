"""The bare scene: engine + sensors stepped together, with a time-series record and a summary.

No controller: the hand's servos hold the initial squeeze and the arm holds its pose (the "grasp at
rest" experiment, in which the object must stay in the hand and the tactile estimate must track the
engine's true contact forces). ``wamhand bench`` measures this; the controller tests and
``wamhand validate`` close their loops on it. The case study is :mod:`wamhand_warp.experiment`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from wamhand_warp.scenario import quat_to_matrix as _quat_to_matrix
from wamhand_warp.scene import SceneCfg, SimCfg
from wamhand_warp.sensors import SensorCfg

#: Held: object displacement relative to the palm under 1 cm and rotation under 5 degrees.
HELD_DISPLACEMENT_M = 0.01
HELD_ROTATION_DEG = 5.0


@dataclass(kw_only=True, frozen=True)
class RunCfg:
    """Everything one run needs."""

    scene: SceneCfg = field(default_factory=SceneCfg)
    sim: SimCfg = field(default_factory=SimCfg)
    sensors: SensorCfg = field(default_factory=SensorCfg)
    duration: float = 10.0
    """Simulated time [s], > 0."""
    record_rate_hz: float = 100.0
    """Rate of the time-series record [Hz], > 0."""

    def __post_init__(self) -> None:
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration: expected a finite number > 0 s, got {self.duration!r}")
        if not (isinstance(self.record_rate_hz, (int, float)) and self.record_rate_hz > 0):
            raise ValueError(f"record_rate_hz: expected > 0, got {self.record_rate_hz!r}")


def object_in_palm(palm_pose: np.ndarray, object_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Object position (..., 3) and rotation (..., 3, 3) in the palm frame, from (..., 7) world poses."""
    rp = _quat_to_matrix(palm_pose[..., 3:].astype(np.float64))
    ro = _quat_to_matrix(object_pose[..., 3:].astype(np.float64))
    dp = (object_pose[..., :3] - palm_pose[..., :3]).astype(np.float64)
    return np.einsum("...ji,...j->...i", rp, dp), np.einsum("...ji,...jk->...ik", rp, ro)


class Simulation:
    """Engine + sensors for ``cfg.sim.world_count`` worlds."""

    def __init__(self, cfg: RunCfg):
        from wamhand_warp.engine import NewtonEngine
        from wamhand_warp.sensors import Sensors

        self.cfg = cfg
        self.engine = NewtonEngine(cfg.scene, cfg.sim)
        self.sensors = Sensors(cfg.sensors, cfg.sim.world_count, device=cfg.sim.device, seed=cfg.sim.seed)
        self.sensors.step(self.engine.signals)
        self.world_count = cfg.sim.world_count

    def step(self) -> None:
        self.engine.step()
        self.sensors.step(self.engine.signals)

    def true_pad_forces(self) -> np.ndarray:
        """(W, 4) engine normal force per pad [N] (finger 1, finger 2, thumb, palm), summed over contacts."""
        from wamhand_warp.signals import pad_forces

        return pad_forces(self.engine.signals)

    def run(self, progress=None) -> dict:
        """Run ``cfg.duration`` seconds; return the record (dict of arrays) and the summary."""
        cfg = self.cfg
        dt = cfg.sim.dt
        steps = int(round(cfg.duration / dt))
        every = max(1, int(round(1.0 / (cfg.record_rate_hz * dt))))
        s, sn = self.engine.signals, self.sensors
        rows = {k: [] for k in ("time", "object_in_palm_pos", "true_force", "tactile_force", "ft_wrench",
                                "wrist_wrench_world", "arm_q", "hand_q", "object_pose", "palm_pose")}  # fmt: skip
        p0, r0 = object_in_palm(s.palm_pose.numpy(), s.object_pose.numpy())
        diverged = np.zeros(self.world_count, dtype=bool)
        t_start = time.perf_counter()
        for k in range(steps):
            self.step()
            if (k + 1) % every == 0 or k == steps - 1:
                pos, _ = object_in_palm(s.palm_pose.numpy(), s.object_pose.numpy())
                rows["time"].append(s.time.numpy()[0])
                rows["object_in_palm_pos"].append(pos)
                rows["true_force"].append(self.true_pad_forces())
                rows["tactile_force"].append(sn.tactile_force.numpy().copy())
                rows["ft_wrench"].append(sn.ft_wrench.numpy().copy())
                rows["wrist_wrench_world"].append(s.wrist_wrench.numpy().copy())
                rows["arm_q"].append(s.arm_q.numpy().copy())
                rows["hand_q"].append(s.hand_q.numpy().copy())
                rows["object_pose"].append(s.object_pose.numpy().copy())
                rows["palm_pose"].append(s.palm_pose.numpy().copy())
                bad = ~np.isfinite(s.object_pose.numpy()).all(axis=1) | (np.abs(s.object_pose.numpy()[:, :3]) > 10).any(axis=1)
                diverged |= bad
                if progress is not None:
                    progress(k + 1, steps, time.perf_counter() - t_start)
        wall = time.perf_counter() - t_start
        record = {k: np.asarray(v) for k, v in rows.items()}
        summary = summarize(record, p0, r0, diverged, wall, cfg)
        return {"record": record, "summary": summary}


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
        rot_err.append(np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))))
    rot_err = np.asarray(rot_err)
    tactile_err = record["tactile_force"][:, :, :3] - record["true_force"][:, :, :3]
    t = record["time"]
    settled = t >= min(1.0, 0.5 * t[-1])  # skip the first second (squeeze transient, first tactile sample)
    worlds = []
    names = ("finger1", "finger2", "thumb")
    for w in range(pos.shape[1]):
        ok = bool(np.isfinite(slip[:, w]).all() and not diverged[w])
        worlds.append(
            {
                "world": w,
                "held": bool(ok and slip[:, w].max() < HELD_DISPLACEMENT_M and rot_err[:, w].max() < HELD_ROTATION_DEG),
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
