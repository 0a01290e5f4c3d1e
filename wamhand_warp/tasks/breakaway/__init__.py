"""The breakaway task: the torque a held grasp carries before the object turns in the hand.

The hand grasps the object as in the case study (fingertips on the object, the controller regulating
the desired normal forces, the wrist held, gravity on, no person). After ``settle_s`` a pure torque on
the object ramps about a chosen axis (the sensed grasp frame's grasp, separation or normal axis, or
any unit vector in the object frame) until the object has turned ``turn_deg`` in the hand. It reports,
per world: the breakaway torque (the applied torque then), the capacity and breakaway the grasp margin
computes at the sensed contacts (:class:`~wamhand_warp.control.margin.GraspMargin`) and their ratio to
the measured one, and the same at the engine's contacts (ground truth,
:class:`~wamhand_warp.control.true_margin.TrueGraspMargin`).

Its physics is :func:`~wamhand_warp.tasks.breakaway.ramp.run_breakaway` (config
:class:`~wamhand_warp.tasks.breakaway.cfg.BreakawayCfg`), batched over worlds.
"""

from wamhand_warp.tasks.breakaway.cfg import AXES, BreakawayCfg
from wamhand_warp.tasks.breakaway.ramp import run_breakaway

__all__ = ["AXES", "BreakawayCfg", "run_breakaway"]
