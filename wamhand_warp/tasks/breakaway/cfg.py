"""The breakaway task's configuration."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Literal

from wamhand_warp.config import Bounds, check_fields
from wamhand_warp.control.controller import ControllerCfg
from wamhand_warp.devices.sensors import SensorCfg
from wamhand_warp.model.scene import SceneCfg, SimCfg

#: The named torque axes: the sensed grasp frame's columns (GraspMargin.frame), or the object frame.
AXES = ("grasp", "separation", "normal", "object")


@dataclass(kw_only=True, frozen=True)
class BreakawayCfg:
    """A breakaway run: the case study's scene, sensors, controller and engine; the torque ramp."""

    scene: SceneCfg = field(default_factory=SceneCfg)
    sim: SimCfg = field(default_factory=SimCfg)
    sensors: SensorCfg = field(default_factory=SensorCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    axis: Literal["grasp", "separation", "normal", "object"] = "grasp"
    """Torque axis: the grasp frame's grasp axis (thumb minus the fingers' midpoint), finger-separation
    axis or their normal, as the margin senses them when the ramp starts, or ``object``: ``object_axis``."""
    object_axis: Annotated[tuple[float, float, float], Bounds(ge=-1.0, le=1.0, unit="1")] = (0.0, 0.0, 1.0)
    """With ``axis = "object"``: the torque axis in the object's frame (normalized; not zero)."""
    reverse: bool = False
    """Ramp the torque about the negative axis."""
    settle_s: Annotated[float, Bounds(gt=0.0, le=60.0, unit="s")] = 1.5
    """Time the grasp settles before the ramp [s] (force regulation from t = 0)."""
    predict_window_s: Annotated[float, Bounds(ge=0.0, le=10.0, unit="s")] = 0.5
    """The margin's capacities are averaged over this much time before the ramp [s] (10 samples; the
    sensed contacts are noisy: one sample's capacity spreads by a few percent), < settle_s."""
    ramp_rate: Annotated[float, Bounds(gt=0.0, le=10.0, unit="1/s")] = 0.5
    """Torque rate as a fraction of the margin's predicted breakaway per second [1/s] (0.5: the
    prediction is reached 2 s into the ramp)."""
    turn_deg: Annotated[float, Bounds(gt=0.0, le=45.0, unit="deg")] = 1.0
    """Rotation of the object in the hand since the ramp started that ends it [deg]."""
    max_ramp_s: Annotated[float, Bounds(gt=0.0, le=600.0, unit="s")] = 4.0
    """Longest ramp [s] (a world that has not turned by then reports no breakaway)."""
    record_rate_hz: Annotated[float, Bounds(gt=0.0, le=1000.0, unit="Hz")] = 500.0
    """Rate at which the object's turn is sampled [Hz]."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.axis not in AXES:
            raise ValueError(f"axis: expected one of {', '.join(AXES)}, got {self.axis!r}")
        if not self.predict_window_s < self.settle_s:
            raise ValueError(f"predict_window_s: expected < settle_s = {self.settle_s:g} s, got {self.predict_window_s!r}")
        if math.hypot(*self.object_axis) < 1e-6:
            raise ValueError(f"object_axis: expected a non-zero vector, got {tuple(self.object_axis)!r}")

    @property
    def run_duration(self) -> float:
        """Simulated time of a run [s]: the settling and the longest ramp."""
        return float(self.settle_s + self.max_ramp_s)

    @property
    def record_scene(self) -> bool:
        """The task records no scene (body poses, contacts): its series are the turn and the torque."""
        return False
