"""The engine a run asks for (``SimCfg.solver``), by name."""

from __future__ import annotations

from wamhand_warp.engines.base import Engine
from wamhand_warp.model.scene import SceneCfg, SimCfg


def make_engine(scene: SceneCfg, sim: SimCfg) -> Engine:
    """The engine ``sim`` asks for: :class:`~wamhand_warp.engines.mujoco_c.MujocoBatchEngine` ("mujoco_c",
    the CPU default for any world count) or :class:`~wamhand_warp.engines.newton.NewtonEngine`
    ("mujoco_warp"; "mujoco_cpu": Newton's own single-world MuJoCo C path, kept as a cross-check)."""
    name = sim.resolved_solver()
    if name == "mujoco_c":
        from wamhand_warp.engines.mujoco_c import MujocoBatchEngine

        return MujocoBatchEngine(scene, sim)
    from wamhand_warp.engines.newton import NewtonEngine

    return NewtonEngine(scene, sim)
