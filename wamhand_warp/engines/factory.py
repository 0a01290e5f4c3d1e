"""The engine a run asks for (``SimCfg.solver``), by name, and the fallback when the native library is missing."""

from __future__ import annotations

from wamhand_warp.engines.base import Engine
from wamhand_warp.model.scene import SceneCfg, SimCfg

def make_engine(scene: SceneCfg, sim: SimCfg) -> Engine:
    """The engine ``sim`` asks for: :class:`~wamhand_warp.engines.mujoco_c.MujocoBatchEngine` ("mujoco_c",
    the CPU default for any world count), its C-free fallback
    :class:`~wamhand_warp.engines.mujoco_rollout.MujocoRolloutEngine` ("mujoco_rollout"; what "auto" selects,
    with one warning line, when the native library is missing) or :class:`~wamhand_warp.engines.newton.NewtonEngine` ("mujoco_warp";
    "mujoco_cpu": Newton's own single-world MuJoCo C path, kept as a cross-check).

    Raises:
        ValueError: "mujoco_c" asked for by name and its native library is missing (the reason named).
    """
    name = sim.resolved_solver()
    if name == "mujoco_c":
        from wamhand_warp.engines.mjbatch import NativeBuildError, native_library

        try:
            native_library()
        except NativeBuildError as exc:
            raise ValueError(f"solver: 'mujoco_c' needs its native library ({exc}); "
                             f"use 'auto' or 'mujoco_rollout' (the C-free fallback)") from None  # fmt: skip
        from wamhand_warp.engines.mujoco_c import MujocoBatchEngine

        return MujocoBatchEngine(scene, sim)
    if name == "mujoco_rollout":
        from wamhand_warp.engines.mujoco_rollout import MujocoRolloutEngine

        if sim.solver == "auto":
            _warn_fallback_once()
        return MujocoRolloutEngine(scene, sim)
    from wamhand_warp.engines.newton import NewtonEngine

    return NewtonEngine(scene, sim)


_FALLBACK_WARNED = False


def _warn_fallback_once() -> None:
    """One line on stderr, once per process: "auto" runs the C-free fallback, and why."""
    global _FALLBACK_WARNED
    if _FALLBACK_WARNED:
        return
    _FALLBACK_WARNED = True
    import sys

    from wamhand_warp.engines.mjbatch import native_unavailable_reason

    sys.stderr.write(f"warning: native engine mujoco_c unavailable ({native_unavailable_reason()}); "
                     f"running the C-free fallback mujoco_rollout (mujoco.rollout, slower)\n")  # fmt: skip
