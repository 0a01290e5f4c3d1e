"""The case study's summary metrics (per world and aggregated) from the recorded blocks."""

from __future__ import annotations

import numpy as np

from wamhand_warp.tasks.bare_scene import object_in_palm
from wamhand_warp.tasks.case_study.margin_metrics import MarginMetrics, aggregate_margin
from wamhand_warp.tasks.case_study.cfg import (
    FINGERS,
    GRASP_WINDOW,
    HELD_DISPLACEMENT_M,
    HELD_ROTATION_DEG,
    ExperimentCfg,
)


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
    from wamhand_warp.io.figures import rotation_vector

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
    margin = MarginMetrics(cfg, obj.shape[1])
    margin(record)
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
                **margin.world_metrics(w),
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
        **aggregate_margin(worlds),
    }
    return out


#: Samples per time series in the figures (40 s at 100 Hz).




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
        self.margin = MarginMetrics(cfg, world_count)  # grasp_margin_* (wt-margin)

    def __call__(self, b: dict) -> None:
        """Consume one derived block (the recorder's ``sink``)."""
        from wamhand_warp.io.figures import rotation_vector

        t = np.asarray(b["time"], dtype=np.float64)
        if t.size == 0:
            return
        self.margin(b)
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
                **self.margin.world_metrics(w),
            })  # fmt: skip
        return out
