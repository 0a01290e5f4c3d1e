"""The compiled one-world scene of the MuJoCo C engine, cached on disk.

Owns :func:`compiled_scene`: what :class:`~wamhand_warp.engines.mujoco_c.MujocoBatchEngine` takes from
Newton (the compiled ``mj_model`` of one world, the seam's MuJoCo index layout, the body names) and
the set-up IK, and the same model with the seam's sensors (:mod:`wamhand_warp.engines.rollout_model`,
for the ``mujoco_rollout`` engine). Building it imports Newton and mujoco_warp and compiles the scene (seconds); the
result is stored in the start-up cache (:mod:`wamhand_warp.model.disk_cache`) as an MJB binary
(``mujoco.mj_saveModel`` / ``MjModel.from_binary_path``: every model field, bit for bit; a second one
for the sensed model) plus the
pickled layout, keyed by the MJCF text, the scene config, the mujoco / newton / warp versions and the
source of the modules that build it (and a mesh object's file content). A later run with the same scene loads it without importing
Newton. ``WAMHAND_STARTUP_CACHE=0`` builds every time.
"""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

from wamhand_warp.engines.base import CompiledScene

#: The modules whose source shapes the compiled scene and its layout (part of the cache key).
SCENE_MODULES = (
    "wamhand_warp.engines.base", "wamhand_warp.engines.newton", "wamhand_warp.engines.mujoco_c", "wamhand_warp.engines.scene_cache",
    "wamhand_warp.engines.rollout_model",
    "wamhand_warp.model.scene", "wamhand_warp.model.mjcf", "wamhand_warp.model.contact_model",
    "wamhand_warp.model.object_mesh", "wamhand_warp.model.object_shape", "wamhand_warp.model.robot", "wamhand_warp.model.grasp_geometry",
)  # fmt: skip


def _build(scene, sim) -> CompiledScene:
    from wamhand_warp.engines.newton import NewtonEngine
    from wamhand_warp.engines.rollout_model import build_seam_model, capture_compiled_specs

    with capture_compiled_specs() as specs:
        one = NewtonEngine(scene, dataclasses.replace(sim, world_count=1, solver="mujoco_cpu", device="cpu"), compile_only=True)
    built = one.compiled_scene()
    spec = next((s for s, m in specs if m is built.mj_model), None)
    seam = build_seam_model(spec, built) if spec is not None else None
    return dataclasses.replace(built, seam_model=seam)


def scene_key(scene) -> str:
    from wamhand_warp.model import disk_cache
    from wamhand_warp.model.object_shape import asset_digest
    from wamhand_warp.model.scene import scene_mjcf

    # the MJCF holds a mesh body's convex parts; the file's own hash keys what they were cut from
    return disk_cache.key("scene", [scene_mjcf(scene), repr(scene), asset_digest(scene)], SCENE_MODULES)


def compiled_scene(scene, sim) -> CompiledScene:
    """The compiled one-world scene of ``scene`` (from the disk cache when an entry matches)."""
    import mujoco

    from wamhand_warp.model import disk_cache

    if not disk_cache.enabled():
        return _build(scene, sim)
    name = scene_key(scene)
    folder = disk_cache.load(name)
    if folder is not None:
        try:
            fields = pickle.loads((folder / "meta.pkl").read_bytes())
            model = mujoco.MjModel.from_binary_path(str(folder / "model.mjb"))
            seam_path = folder / "seam_model.mjb"
            seam = mujoco.MjModel.from_binary_path(str(seam_path)) if seam_path.is_file() else None
            return dataclasses.replace(fields, mj_model=model, seam_model=seam, from_cache=True)
        except Exception:  # noqa: BLE001 - an unreadable entry: build again
            pass
    built = _build(scene, sim)

    def write(d: Path) -> None:
        mujoco.mj_saveModel(built.mj_model, str(d / "model.mjb"), None)
        if built.seam_model is not None:
            mujoco.mj_saveModel(built.seam_model, str(d / "seam_model.mjb"), None)
        fields = dataclasses.replace(built, mj_model=None, seam_model=None)  # the models are the MJBs
        (d / "meta.pkl").write_bytes(pickle.dumps(fields, protocol=pickle.HIGHEST_PROTOCOL))

    disk_cache.store(name, write)
    return built


__all__ = ["SCENE_MODULES", "compiled_scene", "scene_key"]
