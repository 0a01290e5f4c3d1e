"""The case study's grasp-margin summary metrics (owner of the ``grasp_margin_*`` keys of summary.json).

Fed block by block with the recorder's derived blocks (fields ``grasp_margin`` (T, W),
``grasp_worst_axis`` (T, W), see :class:`wamhand_warp.control.margin.GraspMargin`), over the window in
which the grasp alone carries the object (the outcomes' window: from
:func:`~wamhand_warp.tasks.case_study.cfg.grasp_established_time` to the end of the run). Samples without a grasp (margin NaN) are skipped.

Per world: ``grasp_margin_min`` (1 - the largest share of the friction capacity in use; <= 0: the load
exceeded what friction carries at the sensed normal forces), ``grasp_margin_min_time_s`` and
``grasp_margin_worst_axis`` (the grasp axis most loaded then, :data:`~wamhand_warp.control.margin.AXIS_NAMES`);
None when the window holds no grasp sample. Aggregate: the least over the worlds, its world and time.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MarginMetrics", "aggregate_margin"]


class MarginMetrics:
    """Running minimum of the grasp margin per world (see the module docstring)."""

    def __init__(self, cfg, world_count: int) -> None:
        from wamhand_warp.tasks.case_study.cfg import grasp_established_time

        self.t_from = float(grasp_established_time(cfg.scenario))
        self.w = int(world_count)
        self.min = np.full(self.w, np.inf)
        self.time = np.full(self.w, np.nan)
        self.axis = np.full(self.w, -1, dtype=np.int64)

    def __call__(self, b: dict) -> None:
        m = b.get("grasp_margin")
        if m is None:
            return
        t = np.asarray(b["time"], dtype=np.float64)
        m = np.where((t >= self.t_from)[:, None] & np.isfinite(m), np.asarray(m, dtype=np.float64), np.inf)
        if m.size == 0:
            return
        i = np.argmin(m, axis=0)
        low = m[i, np.arange(self.w)]
        better = low < self.min
        self.min[better] = low[better]
        self.time[better] = t[i[better]]
        axis = np.asarray(b["grasp_worst_axis"])
        self.axis[better] = axis[i[better], np.nonzero(better)[0]]

    def world_metrics(self, w: int) -> dict:
        from wamhand_warp.control.margin import AXIS_NAMES

        if not np.isfinite(self.min[w]):
            return {"grasp_margin_min": None, "grasp_margin_min_time_s": None, "grasp_margin_worst_axis": None}
        a = int(self.axis[w])
        return {
            "grasp_margin_min": float(self.min[w]),
            "grasp_margin_min_time_s": float(self.time[w]),
            "grasp_margin_worst_axis": AXIS_NAMES[a] if 0 <= a < len(AXIS_NAMES) else None,
        }


def aggregate_margin(worlds: list[dict]) -> dict:
    """Least margin over the worlds (None if no world has one), with its world, time and axis."""
    vals = [(x["grasp_margin_min"], i) for i, x in enumerate(worlds) if x.get("grasp_margin_min") is not None]
    if not vals:
        return {"grasp_margin_min": None, "grasp_margin_min_world": None, "grasp_margin_min_time_s": None,
                "grasp_margin_worst_axis": None}  # fmt: skip
    v, i = min(vals)
    return {"grasp_margin_min": v, "grasp_margin_min_world": worlds[i].get("world", i),
            "grasp_margin_min_time_s": worlds[i]["grasp_margin_min_time_s"],
            "grasp_margin_worst_axis": worlds[i]["grasp_margin_worst_axis"]}  # fmt: skip
