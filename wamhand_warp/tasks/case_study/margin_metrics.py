"""The case study's grasp-margin summary metrics (owner of the ``grasp_margin_*`` keys of summary.json).

Fed block by block with the recorder's derived blocks (fields ``grasp_margin`` (T, W),
``grasp_worst_axis`` (T, W), see :class:`wamhand_warp.control.margin.GraspMargin`), over the window in
which the grasp alone carries the object (the outcomes' window: from
:func:`~wamhand_warp.tasks.case_study.cfg.grasp_established_time` to the end of the run). Samples without a grasp (margin NaN) are skipped.

Per world: ``grasp_margin_min`` (1 - the largest share of the friction capacity in use; <= 0: the load
exceeded what friction carries at the sensed normal forces), ``grasp_margin_min_time_s`` and
``grasp_margin_worst_axis`` (the grasp axis most loaded then, :data:`~wamhand_warp.control.margin.AXIS_NAMES`);
None when the window holds no grasp sample. Ground truth beside it (engine contacts,
:class:`~wamhand_warp.control.true_margin.TrueGraspMargin`; fields ``true_grasp_margin``,
``true_pad_friction_usage``): ``true_grasp_margin_min``, ``pad_friction_usage_max`` (the largest
pad friction usage, true ``sum |f_t| / (mu sum f_n)``) and ``pad_friction_usage_worst_pad`` (finger1,
finger2 or thumb). Time statistics (what a least value does not see: the twist is accumulated
slip): ``grasp_margin_deficit_s``, the integral of ``max(0, -margin)`` over the window [s] (sensed), and
``pad_saturated_s``, the time some pad's usage is >= :data:`SATURATED_USAGE` [s] (ground truth). Aggregate: the least margin over the worlds, its world and time; the least true
margin and the largest pad usage.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MarginMetrics", "SATURATED_USAGE", "aggregate_margin"]

#: A pad whose friction usage reaches this is at its cone (sliding) for ``pad_saturated_s``.
SATURATED_USAGE = 0.99


class MarginMetrics:
    """Running minimum of the grasp margin per world (see the module docstring)."""

    def __init__(self, cfg, world_count: int) -> None:
        from wamhand_warp.tasks.case_study.cfg import grasp_established_time

        self.t_from = float(grasp_established_time(cfg.scenario))
        self.w = int(world_count)
        self.min = np.full(self.w, np.inf)
        self.time = np.full(self.w, np.nan)
        self.axis = np.full(self.w, -1, dtype=np.int64)
        self.true_min = np.full(self.w, np.inf)
        self.pad_max = np.full(self.w, -np.inf)
        self.pad_worst = np.full(self.w, -1, dtype=np.int64)
        self.deficit = np.zeros(self.w)  # integral of max(0, -margin) dt [s]
        self.saturated = np.zeros(self.w)  # time with a pad at its friction cone [s]
        self._last_t = None

    def _sample_dt(self, t: np.ndarray) -> np.ndarray:
        """Each sample's share of time [s] (the step since the previous sample; the first: none)."""
        prev = np.r_[t[0] if self._last_t is None else self._last_t, t[:-1]]
        self._last_t = float(t[-1])
        return t - prev

    def _truth(self, b: dict, window: np.ndarray, dt: np.ndarray) -> None:
        tm = b.get("true_grasp_margin")
        if tm is not None:
            tm = np.where(window[:, None] & np.isfinite(tm), np.asarray(tm, dtype=np.float64), np.inf)
            if tm.size:
                self.true_min = np.minimum(self.true_min, tm.min(axis=0))
        pu = b.get("true_pad_friction_usage")
        if pu is not None and len(pu):
            pu = np.where(window[:, None, None] & np.isfinite(pu), np.asarray(pu, dtype=np.float64), -np.inf)
            flat = pu.transpose(1, 0, 2).reshape(self.w, -1)  # (W, T * 3)
            j = np.argmax(flat, axis=1)
            best = flat[np.arange(self.w), j]
            better = best > self.pad_max
            self.pad_max[better] = best[better]
            self.pad_worst[better] = (j % pu.shape[2])[better]
            sat = (pu >= SATURATED_USAGE).any(axis=2)  # (T, W)
            self.saturated += (sat * dt[:, None]).sum(axis=0)

    def __call__(self, b: dict) -> None:
        m = b.get("grasp_margin")
        if m is None:
            return
        t = np.asarray(b["time"], dtype=np.float64)
        if t.size == 0:
            return
        dt = self._sample_dt(t)
        self._truth(b, t >= self.t_from, dt)
        m = np.where((t >= self.t_from)[:, None] & np.isfinite(m), np.asarray(m, dtype=np.float64), np.inf)
        self.deficit += (np.clip(-np.where(np.isfinite(m), m, 0.0), 0.0, None) * dt[:, None]).sum(axis=0)
        i = np.argmin(m, axis=0)
        low = m[i, np.arange(self.w)]
        better = low < self.min
        self.min[better] = low[better]
        self.time[better] = t[i[better]]
        axis = np.asarray(b["grasp_worst_axis"])
        self.axis[better] = axis[i[better], np.nonzero(better)[0]]

    def world_metrics(self, w: int) -> dict:
        from wamhand_warp.control.margin import AXIS_NAMES

        pads = ("finger1", "finger2", "thumb")
        truth = {
            "true_grasp_margin_min": float(self.true_min[w]) if np.isfinite(self.true_min[w]) else None,
            "pad_friction_usage_max": float(self.pad_max[w]) if np.isfinite(self.pad_max[w]) else None,
            "pad_friction_usage_worst_pad": pads[int(self.pad_worst[w])] if 0 <= self.pad_worst[w] < 3 else None,
            "pad_saturated_s": float(self.saturated[w]),
        }
        if not np.isfinite(self.min[w]):
            return {"grasp_margin_min": None, "grasp_margin_min_time_s": None, "grasp_margin_worst_axis": None,
                    "grasp_margin_deficit_s": None, **truth}  # fmt: skip
        a = int(self.axis[w])
        return {
            "grasp_margin_min": float(self.min[w]),
            "grasp_margin_min_time_s": float(self.time[w]),
            "grasp_margin_worst_axis": AXIS_NAMES[a] if 0 <= a < len(AXIS_NAMES) else None,
            "grasp_margin_deficit_s": float(self.deficit[w]),
            **truth,
        }


def aggregate_margin(worlds: list[dict]) -> dict:
    """Least margin over the worlds (None if no world has one), with its world, time and axis."""
    vals = [(x["grasp_margin_min"], i) for i, x in enumerate(worlds) if x.get("grasp_margin_min") is not None]
    true_vals = [x["true_grasp_margin_min"] for x in worlds if x.get("true_grasp_margin_min") is not None]
    pad_vals = [x["pad_friction_usage_max"] for x in worlds if x.get("pad_friction_usage_max") is not None]
    truth = {"true_grasp_margin_min": min(true_vals) if true_vals else None,
             "pad_friction_usage_max": max(pad_vals) if pad_vals else None}  # fmt: skip
    if not vals:
        return {"grasp_margin_min": None, "grasp_margin_min_world": None, "grasp_margin_min_time_s": None,
                "grasp_margin_worst_axis": None, **truth}  # fmt: skip
    v, i = min(vals)
    return {"grasp_margin_min": v, "grasp_margin_min_world": worlds[i].get("world", i),
            "grasp_margin_min_time_s": worlds[i]["grasp_margin_min_time_s"],
            "grasp_margin_worst_axis": worlds[i]["grasp_margin_worst_axis"], **truth}  # fmt: skip
