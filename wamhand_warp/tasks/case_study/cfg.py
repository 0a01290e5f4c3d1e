"""The case study's run config (:class:`ExperimentCfg`) and the constants its metrics and stages share."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wamhand_warp.control.controller import ControllerCfg
from wamhand_warp.devices.sensors import SensorCfg
from wamhand_warp.model.scene import SceneCfg, SimCfg
from wamhand_warp.runtime.outcomes import FINGERS, HELD_DISPLACEMENT_M, HELD_ROTATION_DEG  # noqa: F401 (one owner)
from wamhand_warp.tasks.case_study.scenario import ScenarioCfg

#: Windows of the force metrics [s] (the paper's Fig. 3: regulated by ~19 s; motion 24-40 s).
GRASP_WINDOW = (19.0, 24.0)
#: The person stops pushing when the object is this far from its place in the grasp [m] (it has been
#: dropped or knocked out of the hand; a hand does not keep pushing a falling handle).
PUSH_RELEASE_DISTANCE = 0.03
#: Time of the first tare of the interaction wrench without the closing phase [s] (grasp established);
#: tared again at motion start.
TARE_TIME = 2.0


def tare_time(sc: ScenarioCfg) -> float:
    """Time of the first tare [s]: with the closing phase 1 s after the person has let go of the
    object, without it :data:`TARE_TIME`; at the latest the motion start."""
    t = min(TARE_TIME, sc.trajectory_start)
    if sc.closing:
        t = min(sc.handover_release[1] + 1.0, sc.trajectory_start)
    return float(t)


def grasp_established_time(sc: ScenarioCfg) -> float:
    """When the grasp is established [s], the start of the outcomes' window (held / dropped /
    twisted): with the closing phase the first tare (1 s after the person has let go; before it the
    hand is still closing on an object the person holds), without it 0 (the fingertips start on the
    object, squeezed)."""
    return tare_time(sc) if sc.closing else 0.0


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
