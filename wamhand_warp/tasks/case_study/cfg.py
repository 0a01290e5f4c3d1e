"""The case study's run config (:class:`ExperimentCfg`) and the constants its metrics and stages share."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Annotated, ClassVar, Literal

from wamhand_warp.config import Bounds, Derived, check_fields
from wamhand_warp.control.controller import ControllerCfg
from wamhand_warp.devices.sensors import SensorCfg
from wamhand_warp.model.scene import SceneCfg, SimCfg
from wamhand_warp.tasks.case_study.outcomes import FINGERS, HELD_DISPLACEMENT_M, HELD_ROTATION_DEG  # noqa: F401 (one owner)
from wamhand_warp.tasks.case_study.scenario import ScenarioCfg

#: What of a run's record stays in memory (CaseStudy.run): every world, world 0 only, or nothing.
Keep = Literal["all", "first", "none"]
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
    t = min(TARE_TIME, sc.motion.start)
    if sc.grasp.closing:
        t = min(sc.handover.release[1] + 1.0, sc.motion.start)
    return float(t)


def grasp_established_time(sc: ScenarioCfg) -> float:
    """When the grasp is established [s], the start of the outcomes' window (held / dropped /
    twisted): with the closing phase the first tare (1 s after the person has let go; before it the
    hand is still closing on an object the person holds), without it 0 (the fingertips start on the
    object, squeezed)."""
    return tare_time(sc) if sc.grasp.closing else 0.0


@dataclass(kw_only=True, frozen=True)
class ExperimentCfg:
    """Everything one run of the case study needs (``config.toml`` of a run is this, resolved)."""

    DERIVED_KEYS: ClassVar[dict[str, Derived]] = {
        "scene.palm_yaw": Derived("scenario.motion.initial_yaw", "the case study"),
        "scene.table_height": Derived("scenario.table.height", "the case study",
                                      "none: the height that gives contact at scenario.table.contact_time"),
        "scene.table_tilt": Derived("scenario.table.tilt", "the case study"),
        "scene.table": Derived("scenario.table.enabled", "the case study"),
        "scene.closing_gap": Derived("scenario.grasp.closing_gap", "the case study", "0 unless scenario.grasp.closing"),
        "controller.grasp.desired_normal_forces": Derived("scenario.grasp.desired_normal_forces", "the case study"),
        "controller.impedance.selection": Derived("scenario.motion.wrist_selection", "the case study",
                                                  "all 0 until scenario.motion.start"),
        "controller.clik.spread": Derived("scenario.grasp.spread", "the case study"),
    }
    """Keys of the tree that the case study sets from another key (``tasks/case_study/study.py`` and
    ``scenario.scene_for_scenario``); not user keys (see :mod:`wamhand_warp.config`)."""

    scene: SceneCfg = field(default_factory=SceneCfg)
    sim: SimCfg = field(default_factory=SimCfg)
    sensors: SensorCfg = field(default_factory=SensorCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    scenario: ScenarioCfg = field(default_factory=ScenarioCfg)
    duration: Annotated[float | None, Bounds(gt=0.0, le=86400.0, unit="s")] = None
    """Simulated time [s], at least one physics step (sim.dt) and at most a day; None: the scenario's
    duration (40 s)."""
    record_rate_hz: Annotated[float, Bounds(gt=0.0, unit="Hz")] = 500.0
    """Rate of the time series [Hz] (default: the arm loop's), > 0 and <= 1/sim.dt."""
    record_scene: bool = True
    """Also record body poses, contacts and tactile pressures (for the rerun recording); only for
    world counts <= 4."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.duration is not None and self.duration < self.sim.dt:
            raise ValueError(f"duration: expected at least one physics step, sim.dt = {self.sim.dt:g} s, got {self.duration!r}")
        if not self.record_rate_hz <= 1.0 / self.sim.dt:
            raise ValueError(f"record_rate_hz: expected 0 < rate <= 1/dt = {1.0 / self.sim.dt:g} Hz, got {self.record_rate_hz!r}")

    @property
    def run_duration(self) -> float:
        return float(self.scenario.duration if self.duration is None else self.duration)


def case_study_controller(cfg: ExperimentCfg) -> ControllerCfg:
    """The controller config the case study runs: ``cfg.controller`` with the keys that
    :attr:`ExperimentCfg.DERIVED_KEYS` names set from the scenario (the scene's are set by
    :func:`~wamhand_warp.tasks.case_study.scenario.scene_for_scenario`)."""
    c, sc = cfg.controller, cfg.scenario
    return dataclasses.replace(
        c,
        grasp=dataclasses.replace(c.grasp, desired_normal_forces=tuple(sc.grasp.desired_normal_forces)),
        impedance=dataclasses.replace(c.impedance, selection=tuple(sc.motion.wrist_selection)),
        clik=dataclasses.replace(c.clik, spread=float(sc.grasp.spread)),
    )
