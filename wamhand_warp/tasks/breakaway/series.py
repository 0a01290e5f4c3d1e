"""What the breakaway task records (timeseries.h5) and reports per world (summary.json)."""

from wamhand_warp.tasks.descriptor import Metric, Series

_W = ("time", "world")
SERIES = {
    "turn_deg": Series(dims=_W, unit="deg", doc="the object's rotation in the palm since the ramp started (ground truth)"),
    "applied_torque": Series(dims=_W, unit="N m", doc="the torque the ramp applies to the object about its axis"),
}
_CAP = "at the sensed contacts, averaged over predict_window_s before the ramp"
METRICS = {
    "breakaway_torque": Metric(unit="N m", doc="applied torque when the object has turned turn_deg in the hand", column="breakaway\nN m"),
    "capacity": Metric(unit="N m", doc=f"the margin's torque capacity about the axis on top of the carried load, {_CAP}", column="capacity\nN m"),
    "ratio": Metric(unit="1", doc="breakaway_torque / capacity", column="ratio"),
    "pure_capacity": Metric(unit="N m", doc=f"the margin's torque capacity about the axis without the load, {_CAP}", column="pure cap\nN m"),
    "true_capacity": Metric(unit="N m", doc="capacity at the engine's contacts (ground truth)", column="true cap\nN m"),
    "true_ratio": Metric(unit="1", doc="breakaway_torque / true_capacity", column="true\nratio"),
    "true_pure_capacity": Metric(unit="N m", doc="pure capacity at the engine's contacts (ground truth)"),
    "margin": Metric(unit="1", doc="the sensed grasp margin before the ramp", column="margin"),
    "breakaway_time_s": Metric(unit="s", doc="when the turn reached turn_deg", column="at\ns", spec=".2f"),
}
#: Bytes per world and sample of the derived record (the memory estimate): 2 float64 series.
RECORD_BYTES_PER_WORLD_SAMPLE = 2 * 8
#: Config paths a world may set on its own (the engine's per-world parameters) -> their names.
PER_WORLD = {"scene.object_mass": "object_mass", "scene.friction": "friction", "scene.link_friction": "link_friction",
             "scene.table_friction": "table_friction", "scene.table_height": "table_height"}  # fmt: skip
