"""The engine interface: what every engine takes in, gives out, and the compiled scene it steps.

An engine steps N worlds of the case-study scene. Its inputs are explicit arrays, bound once with
:meth:`Engine.bind` (:class:`EngineInputs`): the servo torques and the handle wrench, both read at
every step (the wrench is always applied; a stage that is not pushing leaves it at zero). Its output
is :attr:`Engine.signals` (:class:`~wamhand_warp.engines.signals.EngineSignals`), refreshed after each
step. Per-world physical parameters (:data:`WORLD_PARAMS`) change between steps without a rebuild.

:class:`CompiledScene` is the one-world MuJoCo model Newton compiles, with the indices of the seam's
joints, bodies and geoms as public fields: the MuJoCo C engine steps copies of it and reads nothing
else of the Newton engine.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

#: Per-world physical parameters every engine sets without a rebuild.
WORLD_PARAMS = ("object_mass", "friction", "link_friction", "table_friction", "table_height")
#: The friction keys among them (``contact_model.FRICTION_KEYS``: pads sliding + torsion, hand links,
#: table and floor), each written as ``contact_model.friction_values`` gives it.
FRICTION_PARAMS = ("friction", "link_friction", "table_friction")
#: Contacts are generated within this distance [m] (Newton's 0.1 m default floods the solver with rows).
CONTACT_GAP = 0.002
#: Roles of the collision shapes in the seam: 0..3 the pads (finger 1, finger 2, thumb, palm), then these.
ROLE_OTHER, ROLE_HAND, ROLE_OBJECT, ROLE_ENV = -1, 4, 5, 6


def apply_solver_options(opt, sim) -> None:
    """Write the no-slip settings of ``sim`` (a ``SimCfg``) into a MuJoCo ``mjOption`` (or mujoco_warp's
    ``Option``); Newton's SolverMuJoCo takes iterations, ls_iterations and impratio as arguments."""
    opt.noslip_iterations = int(sim.noslip_iterations)
    if hasattr(opt, "noslip_tolerance"):
        cur = opt.noslip_tolerance
        if hasattr(cur, "fill_"):  # a device array (mujoco_warp)
            cur.fill_(float(sim.noslip_tolerance))
        else:
            opt.noslip_tolerance = float(sim.noslip_tolerance)


def check_world_param(name: str, values, world_count: int) -> np.ndarray:
    """Validate a per-world physical parameter: a known name, one finite value > 0 per world.

    Raises:
        ValueError: unknown name, wrong length, or a value out of range.
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if name not in WORLD_PARAMS:
        raise ValueError(f"world parameter: expected one of {', '.join(WORLD_PARAMS)}, got {name!r}")
    if values.shape[0] != world_count:
        raise ValueError(f"{name}: expected {world_count} values (one per world), got {values.shape[0]}")
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ValueError(f"{name}: expected finite values > 0, got {values.tolist()}")
    return values


def object_inertial(scene, object_mass: float) -> tuple[float, np.ndarray, np.ndarray]:
    """The object body's inertial for a per-world ``object_mass`` (the mass of its body, as
    ``SceneCfg.object_mass``; the handle keeps ``handle_mass``): ``(mass [kg], centre of mass (3,) [m],
    inertia about it (3, 3) [kg m^2])``, object frame, from the object's own mass properties (the same
    shape and density field, scaled; :func:`wamhand_warp.model.object_mesh.mass_properties`), rounded
    to float32 as Newton's model stores them, so a world equals the object built alone with that mass."""
    from wamhand_warp.model.object_mesh import mass_properties

    mass, com, inertia = mass_properties(scene, object_mass=float(object_mass))
    f32 = lambda x: np.asarray(x, dtype=np.float32).astype(np.float64)  # noqa: E731
    return float(f32(mass)), f32(com), f32(inertia)


def principal_inertia(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(diagonal (3,), quaternion wxyz (4,))`` of a body inertia as MuJoCo's compiler makes them from
    what Newton gives it (``inertia`` when the off-diagonal terms are zero, else ``fullinertia``,
    diagonalised by ``mju_eig3``)."""
    import mujoco

    i = np.asarray(inertia, dtype=np.float64)
    if i[0, 1] == 0.0 and i[0, 2] == 0.0 and i[1, 2] == 0.0:
        return np.diag(i).copy(), np.array([1.0, 0.0, 0.0, 0.0])
    eigval, eigvec, quat = np.zeros(3), np.zeros(9), np.zeros(4)
    mujoco.mju_eig3(eigval, eigvec, quat, i.reshape(-1).copy())
    return eigval, quat


@dataclass(frozen=True)
class EngineInputs:
    """The arrays an engine reads at every step (float32, on the engine's device).

    Attributes:
        servo_torque: joint torques (world_count, 15) [N m], arm 7 then hand 8, from the joint servos.
        handle_wrench: wrench on the object (world_count, 6) [N, N m], world frame, about the object's
            COM: the person (and the hand-over support); zero when nobody acts on the object.
    """

    servo_torque: Any
    handle_wrench: Any


@dataclass(frozen=True)
class CompiledScene:
    """One world of the scene as Newton compiles it into MuJoCo, with the seam's MuJoCo indices.

    Attributes:
        mj_model: the compiled ``mujoco.MjModel`` (one world).
        init: the set-up configuration (:class:`~wamhand_warp.model.scene.InitialConfiguration`).
        body_names: MJCF names of the bodies of one world.
        arm_qpos, arm_dof, hand_qpos, hand_dof: qpos / dof addresses of the 7 arm and 8 hand joints.
        obj_qpos, obj_dof: qpos / dof address of the object's free joint.
        palm_body, obj_body: MuJoCo body ids of the palm and the object.
        pad_bodies: MuJoCo body ids of the four tactile pads (finger 1, finger 2, thumb, palm).
        bodies: MuJoCo body id of each of ``body_names`` (-1 where MuJoCo merged it).
        geom_role: role of each MuJoCo geom (pad id 0..3 or a ``ROLE_*``).
        table_geom: the table's geom id (-1 if none).
        from_cache: loaded from the start-up disk cache, not built by Newton.
        seam_model: ``mj_model`` with the seam's MuJoCo sensors added (contacts, wrist force / torque,
            frames; :mod:`wamhand_warp.engines.rollout_model`), every other field equal to ``mj_model``'s:
            what the ``mujoco_rollout`` engine steps. None where it could not be built.
    """

    mj_model: Any
    init: Any
    body_names: tuple[str, ...]
    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    hand_qpos: np.ndarray
    hand_dof: np.ndarray
    obj_qpos: int
    obj_dof: int
    palm_body: int
    obj_body: int
    pad_bodies: np.ndarray
    bodies: np.ndarray
    geom_role: np.ndarray
    table_geom: int
    #: True when loaded from the start-up cache (:mod:`wamhand_warp.engines.scene_cache`).
    from_cache: bool = False
    seam_model: Any = None

    @property
    def object_geoms(self) -> np.ndarray:
        return np.nonzero(self.geom_role == ROLE_OBJECT)[0]

    @property
    def env_geoms(self) -> np.ndarray:
        return np.nonzero(self.geom_role == ROLE_ENV)[0]


class Engine(Protocol):
    """What the loop, the stages and the tools may use of an engine (both engines implement it)."""

    solver_name: str
    world_count: int
    device: Any
    dt: float
    init: Any
    body_names: tuple[str, ...]
    #: Outputs, refreshed after each step.
    signals: Any
    #: The bound inputs (defaults allocated by the engine, zero).
    inputs: EngineInputs

    def bind(self, inputs: EngineInputs) -> None:
        """Read the servo torques and the handle wrench from these arrays at every step."""

    def step(self) -> int:
        """Advance every world by ``dt``; return the number of worlds flagged diverged."""

    def reset(self, arm_q: np.ndarray | None = None, object_pose: np.ndarray | None = None) -> None:
        """Back to t = 0, optionally with per-world arm joints and object poses."""

    def set_world_param(self, name: str, values) -> None:
        """Set one of :data:`WORLD_PARAMS`, one value per world."""

    def get_world_param(self, name: str) -> np.ndarray:
        """Current values of one of :data:`WORLD_PARAMS`."""

    def body_poses(self) -> np.ndarray:
        """World poses (world_count, B, 7) of the bodies in ``body_names`` (host copy, for recording)."""

    def close(self) -> None:
        """Release what the engine holds (threads)."""
