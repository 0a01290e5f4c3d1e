"""The case study's summary (summary.json): one implementation, accumulated block by block.

:class:`SummaryAccumulator` consumes the recorder's derived blocks as they are made (maxima, sums of
squares in the metric windows, the table contact, the last second of table force, the outcome's
first-crossing times), so a run's summary never needs its record in memory, and
:meth:`SummaryAccumulator.summary` assembles the per-world metrics and their aggregate (the contract
in notes/CONTRACTS.md). The outcome (held / dropped / twisted, verdict) follows
:mod:`wamhand_warp.tasks.case_study.outcomes`. Every quantity here is engine ground truth, for metrics only.
"""

from __future__ import annotations

import numpy as np

from wamhand_warp.tasks.case_study.outcomes import (
    FINGERS,
    LOST_CONTACT_N,
    LOST_CONTACT_S,
    SLID_OUT_M,
    TWIST_DEG,
    outcome,
)
from wamhand_warp.model.object_mesh import summary as object_summary
from wamhand_warp.tasks.bare_scene import object_in_palm
from wamhand_warp.tasks.case_study.cfg import GRASP_WINDOW, ExperimentCfg, grasp_established_time
from wamhand_warp.tasks.case_study.margin_metrics import MarginMetrics, aggregate_margin

#: After the table contact, the orientation error is "steady" from this long after it [s].
STEADY_AFTER_CONTACT_S = 2.0
#: A table force above this [N] is the table contact.
TABLE_CONTACT_N = 0.5


def _window(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t <= hi)


def _nanmax(values) -> float | None:
    arr = np.asarray([np.nan if v is None else v for v in values], dtype=np.float64)
    return float(np.nanmax(arr)) if np.isfinite(arr).any() else None


def rotation_angle_deg(rel: np.ndarray) -> np.ndarray:
    """Angle [deg] of rotation matrices (..., 3, 3) (:func:`wamhand_warp.spatial.rotation_angle`, the one
    rotation angle)."""
    from wamhand_warp.spatial import rotation_angle

    return np.degrees(rotation_angle(rel))


def _first_time(t: np.ndarray, above: np.ndarray) -> np.ndarray:
    """(W,) first t where ``above`` (T, W) holds, NaN where never."""
    hit = above.any(axis=0)
    return np.where(hit, t[np.argmax(above, axis=0)], np.nan)


class SummaryAccumulator:
    """Accumulates, block by block of the recorder (its ``sink``), everything the summary needs.

    Windows: grasp ``GRASP_WINDOW`` (19-24 s) for the grasp-force error; motion
    ``motion.start``-``motion.end`` (24-40 s) for the carry force error, the pose errors and
    the least normal force; the tactile-estimate error from ``min(1, duration / 2)`` s; the table
    contact (first table force > 0.5 N) and the steady orientation error from 2 s after it; the
    outcome (slip, in-hand rotation, lost contact) from the grasp's establishment
    (:func:`~wamhand_warp.tasks.case_study.cfg.grasp_established_time`), against the object-in-palm
    pose of that first sample.
    """

    def __init__(self, cfg: ExperimentCfg, world_count: int):
        self.cfg = cfg
        self.w = w = world_count
        sc = cfg.scenario
        self.carry = (sc.motion.start, sc.motion.end)
        self.settle_from = min(1.0, 0.5 * cfg.run_duration)
        self.outcome_from = grasp_established_time(sc)
        self.first = None  # (rel_p0 (W, 3), rel_r0 (W, 3, 3)) at the outcome's start
        self.slip_max = np.full(w, -np.inf)
        self.rot_max = np.full(w, -np.inf)
        self.slip_t = np.full(w, np.nan)  # first time above SLID_OUT_M
        self.rot_t = np.full(w, np.nan)  # first time above TWIST_DEG
        self.low_since = np.full((w, 3), np.nan)  # start of the current low-force streak per pad
        self.lost_t = np.full(w, np.nan)  # start of the first streak longer than LOST_CONTACT_S
        self.lost_pad = np.full(w, -1)
        self.finite = np.ones(w, dtype=bool)
        self.sq = {k: np.zeros((w, 3)) for k in ("grasp", "carry", "tactile")}
        self.n = dict.fromkeys(("grasp", "carry", "tactile"), 0)
        self.err_max = np.full((w, 3), -np.inf)
        self.fn_min = np.full((w, 3), np.inf)
        self.force_peak = {k: np.full(w, -np.inf) for k in ("interaction", "push")}
        self.contact_t = np.full(w, np.nan)
        self.steady_sum = np.zeros(w)
        self.steady_n = np.zeros(w, dtype=np.int64)
        self.tail_t: list[np.ndarray] = []
        self.tail_env: list[np.ndarray] = []
        self.t_end = 0.0
        self.rows = 0
        self.margin = MarginMetrics(cfg, world_count)  # grasp_margin_* (wt-margin)

    # ------------------------------------------------------------------------------------------
    def __call__(self, b: dict) -> None:
        """Consume one derived block: ``time`` (T,), ``palm_pose``/``object_pose`` (T, W, 7),
        ``true_force``/``tactile_force`` (T, W, >=3), ``desired_force`` (T, W, 3),
        ``object_pose_error`` (T, W, 6), ``env_force`` (T, W)."""
        t = np.asarray(b["time"], dtype=np.float64)
        if t.size == 0:
            return
        self.margin(b)
        self._outcome(t, b)
        err = b["true_force"][..., :3] - b["desired_force"]
        tact = b["tactile_force"][..., :3] - b["true_force"][..., :3]
        carry = _window(t, *self.carry)
        for key, mask, x in (("grasp", _window(t, *GRASP_WINDOW), err), ("carry", carry, err),
                             ("tactile", t >= self.settle_from, tact)):  # fmt: skip
            self.sq[key] += (np.asarray(x[mask], dtype=np.float64) ** 2).sum(axis=0)
            self.n[key] += int(mask.sum())
        if carry.any():
            self.err_max = np.fmax(self.err_max, np.nanmax(np.abs(b["object_pose_error"][carry][..., :3]), axis=0))
            self.fn_min = np.fmin(self.fn_min, np.min(b["true_force"][carry][..., :3], axis=0))
        free = _window(t, self.carry[0], self.cfg.scenario.table.contact_time)  # the free motion, pushes
        if free.any():
            for key, name in (("interaction", "interaction_wrench"), ("push", "push_wrench")):
                if name in b:  # force part of the wrench (sensed at the wrist / the person's, ground truth)
                    peak = np.nanmax(np.linalg.norm(np.asarray(b[name][free][..., :3], dtype=np.float64), axis=-1), axis=0)
                    self.force_peak[key] = np.fmax(self.force_peak[key], peak)
        self._table(t, b)
        self.t_end = float(t[-1])
        self.rows += t.size

    def _outcome(self, t: np.ndarray, b: dict) -> None:
        rel_p, rel_r = object_in_palm(b["palm_pose"], b["object_pose"])
        self.finite &= np.isfinite(rel_p).all(axis=(0, 2))
        m = t >= self.outcome_from - 1e-9
        if not m.any():
            return
        t, rel_p, rel_r = t[m], rel_p[m], rel_r[m]
        if self.first is None:
            self.first = (rel_p[0].copy(), rel_r[0].copy())
        p0, r0 = self.first
        slip = np.linalg.norm(rel_p - p0[None], axis=2)
        rot = rotation_angle_deg(np.einsum("wji,twjk->twik", r0, rel_r))
        self.slip_max = np.fmax(self.slip_max, np.max(np.where(np.isfinite(slip), slip, -np.inf), axis=0))
        self.rot_max = np.fmax(self.rot_max, np.max(np.where(np.isfinite(rot), rot, -np.inf), axis=0))
        self.slip_t = np.where(np.isnan(self.slip_t), _first_time(t, slip > SLID_OUT_M), self.slip_t)
        self.rot_t = np.where(np.isnan(self.rot_t), _first_time(t, rot > TWIST_DEG), self.rot_t)
        # lost contact: a pad's true normal force below LOST_CONTACT_N for longer than LOST_CONTACT_S
        low = np.asarray(b["true_force"][m][..., :3], dtype=np.float64) < LOST_CONTACT_N  # (T, W, 3)
        idx = np.arange(t.size)[:, None, None]
        last_high = np.maximum.accumulate(np.where(~low, idx, -1), axis=0)
        carried = np.where(np.isnan(self.low_since), t[0], self.low_since)[None]
        start = np.where(last_high >= 0, t[np.minimum(last_high + 1, t.size - 1)], carried)
        lost = low & (t[:, None, None] - start >= LOST_CONTACT_S)  # (T, W, 3)
        hit = lost.any(axis=(0, 2)) & np.isnan(self.lost_t)
        for w in np.nonzero(hit)[0]:
            row, pad = np.argwhere(lost[:, w])[0]
            self.lost_t[w], self.lost_pad[w] = start[row, w, pad], pad
        self.low_since = np.where(low[-1], start[-1], np.nan)

    def _table(self, t: np.ndarray, b: dict) -> None:
        from wamhand_warp.tasks.case_study.figures import rotation_vector

        env = np.asarray(b["env_force"], dtype=np.float64)
        hit = env > TABLE_CONTACT_N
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
        keep_from = float(t[-1]) - 1.0 - 1e-9
        while len(self.tail_t) > 1 and self.tail_t[1][0] < keep_from:
            self.tail_t.pop(0)
            self.tail_env.pop(0)

    # ------------------------------------------------------------------------------------------
    def worlds(self, diverged: np.ndarray) -> list[dict]:
        """Per-world metrics (summary["worlds"])."""
        tail_t = np.concatenate(self.tail_t) if self.tail_t else np.zeros(0)
        tail_env = np.concatenate(self.tail_env) if self.tail_env else np.zeros((0, self.w))
        press = tail_t >= tail_t[-1] - 1.0 if tail_t.size else tail_t.astype(bool)
        rms = lambda key, w, i: float(np.sqrt(self.sq[key][w, i] / self.n[key])) if self.n[key] else None
        num = lambda x: float(x) if np.isfinite(x) else None
        reached = self.first is not None
        out = []
        for w in range(self.w if self.rows else 0):
            bad = bool(diverged[w]) or not bool(self.finite[w])
            slip, rot = (num(self.slip_max[w]), num(self.rot_max[w])) if reached and not bad else (None, None)
            lost = (FINGERS[self.lost_pad[w]], float(self.lost_t[w])) if np.isfinite(self.lost_t[w]) else None
            res = outcome(diverged=bad, reached=reached, end_s=self.t_end, from_s=self.outcome_from, slip_m=slip,
                          slip_t=num(self.slip_t[w]), rot_deg=rot, rot_t=num(self.rot_t[w]), lost=lost)  # fmt: skip
            hit = np.isfinite(self.contact_t[w])
            carry = self.n["carry"] > 0
            out.append({
                "world": w,
                **res,
                "diverged": bad,
                "grasp_force_rms_error_n": {f: rms("grasp", w, i) for i, f in enumerate(FINGERS)},
                "carry_force_rms_error_n": {f: rms("carry", w, i) for i, f in enumerate(FINGERS)},
                "tactile_estimate_rms_error_n": {f: rms("tactile", w, i) for i, f in enumerate(FINGERS)},
                "object_slip_m": slip,
                "object_rotation_deg": rot,
                "object_twist_deg_max": rot,
                "lost_contact": {"pad": lost[0] if lost else None, "time_s": lost[1] if lost else None},
                "y_error_max_m": float(self.err_max[w, 1]) if carry else None,
                "x_error_max_m": float(self.err_max[w, 0]) if carry else None,
                "z_error_max_m": float(self.err_max[w, 2]) if carry else None,
                # free motion (motion.start to table.contact_time): the largest |force| of the wrench the
                # wrist filter sees (h_h - h_comp), and of the person's on the handle (ground truth)
                "interaction_force_peak_n": float(self.force_peak["interaction"][w]) if carry else None,
                "push_force_peak_n": float(self.force_peak["push"][w]) if carry else None,
                "table_contact_time_s": float(self.contact_t[w]) if hit else None,
                "table_press_force_n": float(np.mean(tail_env[press, w])) if hit else 0.0,
                "min_normal_force_motion_n": {f: float(self.fn_min[w, i]) if carry else None for i, f in enumerate(FINGERS)},
                "steady_orientation_error_deg": float(self.steady_sum[w] / self.steady_n[w]) if self.steady_n[w] else None,
                **self.margin.world_metrics(w),
            })  # fmt: skip
        return out

    def summary(self, diverged: np.ndarray, wall: float, phases: dict) -> dict:
        """summary.json: run facts, per-world metrics, a one-world run's metrics at the top level, the
        aggregate (``held`` = every world held, None if any is not judged; drop / twist counts)."""
        cfg, sc = self.cfg, self.cfg.scenario
        worlds = self.worlds(diverged)
        t_end = self.t_end
        out = {
            "world_count": len(worlds),
            "duration_s": t_end,
            "wall_time_s": wall,
            "real_time_factor": t_end / wall if wall > 0 else None,
            "solver": cfg.sim.resolved_solver(),
            "phases": phases,
            "object": object_summary(cfg.scene),
        }
        # why a metric is null: its window was not reached (summary.json stays strict JSON, never NaN)
        reasons = {}
        if self.n["grasp"] == 0:
            reasons["grasp_force_rms_error_n"] = f"grasp window {GRASP_WINDOW[0]:g}-{GRASP_WINDOW[1]:g} s not reached (run ended at {t_end:g} s)"
        if self.n["carry"] == 0:
            why = f"motion window {sc.motion.start:g}-{sc.motion.end:g} s not reached (run ended at {t_end:g} s)"
            reasons.update({k: why for k in ("carry_force_rms_error_n", "x_error_max_m", "y_error_max_m", "z_error_max_m",
                                             "min_normal_force_motion_n", "interaction_force_peak_n",
                                             "push_force_peak_n")})  # fmt: skip
        if self.first is None:
            why = f"run ended at {t_end:g} s, before the grasp is established at {self.outcome_from:g} s"
            reasons.update({k: why for k in ("held", "dropped", "twisted", "object_slip_m", "object_rotation_deg",
                                             "object_twist_deg_max")})  # fmt: skip
        if any(w.get("steady_orientation_error_deg") is None for w in worlds):
            reasons["steady_orientation_error_deg"] = (f"no table contact {STEADY_AFTER_CONTACT_S:g} s before the end of "
                                                       f"the run ({t_end:g} s) in some world(s)")  # fmt: skip
        if reasons:
            out["null_reasons"] = reasons
        agg = _aggregate_outcome(worlds)
        margin = aggregate_margin(worlds)
        if len(worlds) == 1:  # the world's own metrics and verdict at the top level
            out.update({k: v for k, v in worlds[0].items() if k != "world"})
            out.update({k: agg[k] for k in ("dropped_count", "twisted_count")})
        else:
            out.update(agg)
            out.update(margin)
        out["worlds"] = worlds
        judged = [x["held"] for x in worlds if x["held"] is not None]
        out["aggregate"] = {
            **agg,
            "held_fraction": float(np.mean(judged)) if judged else None,
            "diverged_count": int(sum(x["diverged"] for x in worlds)),
            "object_slip_m_max": _nanmax([x["object_slip_m"] for x in worlds]),
            "y_error_max_m": _nanmax([x["y_error_max_m"] for x in worlds]),
            **margin,
        }
        return out


def _aggregate_outcome(worlds: list[dict]) -> dict:
    """``held`` (all held; None if any world is not judged), ``dropped_count``, ``twisted_count``, and
    a verdict line naming the first failing world."""
    if not worlds:
        return {"held": None, "dropped_count": 0, "twisted_count": 0, "held_reason": "no worlds", "verdict": "not judged: no worlds"}
    helds = [w["held"] for w in worlds]
    held = None if any(h is None for h in helds) else all(helds)
    bad = [w for w in worlds if w["held"] is not True]
    n_bad = sum(h is False for h in helds)
    if held:
        verdict, reason = f"held in all {len(worlds)} worlds", None
    elif held is None:
        first = next(w for w in worlds if w["held"] is None)
        reason = f"world {first['world']}: {first['held_reason']}"
        verdict = f"not judged: {reason}"
    else:
        reason = f"world {bad[0]['world']}: {bad[0]['held_reason']}"
        verdict = f"not held in {n_bad} of {len(worlds)} worlds; first {reason}"
    return {"held": held, "dropped_count": int(sum(bool(w["dropped"]) for w in worlds)),
            "twisted_count": int(sum(bool(w["twisted"]) for w in worlds)), "held_reason": reason, "verdict": verdict}  # fmt: skip
