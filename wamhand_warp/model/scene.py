"""The scene of the paper's case study: WAM + F/T + BH8-280, a box with a handle, a table, the floor.

:class:`SceneCfg` holds every number of the set-up; :func:`initial_configuration` computes (NumPy, once)
the arm pose that puts the palm where asked and the finger angles at which the pads touch the object,
so each world starts with the object in a 3-finger fingertip grasp, fingertips symmetric about its
centre (paper Fig. 2). The Newton model itself is built by :mod:`wamhand_warp.engines.newton`.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np

from wamhand_warp.model import grasp_geometry, object_shape

from wamhand_warp.config import Bounds, Pattern, check_fields
from wamhand_warp.model import contact_model, robot

SOLVERS = ("auto", "mujoco_c", "mujoco_rollout", "mujoco_warp", "mujoco_cpu")
Solver = Literal["auto", "mujoco_c", "mujoco_rollout", "mujoco_warp", "mujoco_cpu"]


#: The palm faces down at the set-up: the wrist centre (J5-J7 axes) is this far above the hand base
#: frame W [m] (DH d7 + the F/T sensor between the tool plate and W).
WRIST_TO_PALM = float(robot.WAM_DH[6, 2] + robot.HAND_MOUNT_POS[2])
#: Farthest the wrist centre gets from the shoulder (J1/J2 intersection): upper arm and forearm in line,
#: |(a3, d3)| + |(a4, d5)| [m]. (The set-up IK also checks the joint stops, before any build.)
ARM_REACH = float(math.hypot(robot.WAM_DH[2, 0], robot.WAM_DH[2, 2]) + math.hypot(robot.WAM_DH[3, 0], robot.WAM_DH[4, 2]))


def wrist_centre_distance(cfg: SceneCfg) -> float:
    """Distance [m] from the shoulder to the wrist centre of the set-up pose (palm facing down)."""
    wc = np.asarray(cfg.palm_position, dtype=np.float64) + np.array([0.0, 0.0, WRIST_TO_PALM])
    return float(np.linalg.norm(wc - np.asarray(cfg.base_position, dtype=np.float64)))


def _check_vec(name: str, value, length: int) -> None:
    if len(value) != length or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
        raise ValueError(f"{name}: expected {length} finite numbers, got {value!r}")


_DEFAULT_SIZE = (0.10, 0.10, 0.10)
_DEFAULT_MASS = 0.3


def _check_object(cfg) -> None:
    """The cross-field rules of the object's keys (the file itself is read by the set-up checks)."""
    x, y, z = cfg.object_size
    shape = cfg.object_shape
    if shape == "mesh":
        if not cfg.object_mesh:
            raise ValueError("object_mesh: expected the path of an STL, OBJ or PLY file with object_shape = 'mesh', got ''")
        if tuple(cfg.object_size) != _DEFAULT_SIZE:
            raise ValueError(f"object_size: not used with object_shape = 'mesh' (the file gives the size; scale it with "
                             f"object_mesh_scale), got {tuple(cfg.object_size)!r}")  # fmt: skip
    elif cfg.object_mesh:
        raise ValueError(f"object_mesh: a file needs object_shape = 'mesh', got {cfg.object_mesh!r} with {shape!r}")
    if shape in ("cylinder", "capsule") and x != y:
        raise ValueError(f"object_size: a {shape} has one diameter, object_size[0] = object_size[1], got {x:g} and {y:g}")
    if shape == "capsule" and z < x:
        raise ValueError(f"object_size: a capsule's length object_size[2] includes its caps, expected >= the diameter "
                         f"{x:g} m, got {z:g}")  # fmt: skip
    if shape == "sphere" and not (x == y == z):
        raise ValueError(f"object_size: a sphere has one diameter, expected three equal values, got {tuple(cfg.object_size)!r}")
    if cfg.object_density > 0.0 and cfg.object_mass != _DEFAULT_MASS:
        raise ValueError(f"object_mass: not used with object_density = {cfg.object_density:g} kg/m^3 > 0 (give one of "
                         f"the two), got {cfg.object_mass:g}")  # fmt: skip


@dataclass(kw_only=True, frozen=True)
class SceneCfg:
    """Geometry and physical parameters of one world (every world starts from these values)."""

    base_position: Annotated[tuple[float, float, float], Bounds(ge=-5.0, le=5.0, unit="m")] = (0.0, 0.0, 0.8)
    """World position of the WAM's DH frame 0 (J1/J2 intersection) [m]; the base stands upright."""
    palm_position: Annotated[tuple[float, float, float], Bounds(ge=-5.0, le=5.0, unit="m")] = (0.45, 0.0, 1.0)
    """Initial world position of the hand base frame W [m]; within the arm's reach of ``base_position``
    (the wrist centre, ``WRIST_TO_PALM`` above the palm facing down, at most ``ARM_REACH`` from it)."""
    palm_yaw: Annotated[float, Bounds(ge=-math.pi, le=math.pi, unit="rad")] = 0.0
    """Initial yaw of the hand about the world z axis [rad]; the palm faces down (W z = world -z)."""
    arm_q_guess: Annotated[tuple[float, ...], Bounds(ge=-2 * math.pi, le=2 * math.pi, unit="rad")] = (0.0, 0.9, 0.0, 2.0, 0.7, 0.0, 0.8)
    """Seed of the set-up IK (chooses the elbow-up branch) [rad], length 7."""
    object_shape: Literal["box", "cylinder", "sphere", "capsule", "mesh"] = "box"
    """Shape of the object's body: "box" (the paper's), "cylinder" or "capsule" (axis z, the palm normal;
    diameter object_size[0] = object_size[1], total length object_size[2]), "sphere" (diameter
    object_size, all three equal), or "mesh" (the file ``object_mesh``; ``object_size`` unused, left at
    its default). Mass properties of a uniform solid: closed forms, or trimesh's for a mesh
    (``wamhand_warp.model.object_shape``)."""
    object_mesh: Annotated[str, Pattern(r"|.+\.(?i:stl|obj|ply)", "'' | the path of an .stl, .obj or .ply file")] = ""
    """Path of the mesh file of ``object_shape = "mesh"`` (STL, OBJ or PLY, read with trimesh; watertight);
    '' for a primitive. Its bounding box is centred on the object frame (axes as in the file); convex: it
    collides as itself, else as CoACD's convex parts (cached by the file's content hash)."""
    object_mesh_units: Literal["m", "cm", "mm"] = "m"
    """Unit of the mesh file's coordinates: "m", "cm" or "mm"."""
    object_mesh_scale: Annotated[float, Bounds(gt=0.0, le=1000.0, unit="-")] = 1.0
    """Scale applied to the mesh file's coordinates (after ``object_mesh_units``), in (0, 1000]."""
    object_size: Annotated[tuple[float, float, float], Bounds(ge=0.01, le=0.5, unit="m")] = (0.10, 0.10, 0.10)
    """Bounding-box edge lengths of a primitive along the object's x, y (the grasp axis, between the
    fingers and the thumb), z [m], each in [0.01, 0.5] m (ESTIMATE: under 1 cm the fingertip pads, about
    2.5 cm wide, touch each other; the open hand spans about 0.25 m along y, which the set-up checks
    exactly); ``object_shape`` says which of them must be equal."""
    object_mass: Annotated[float, Bounds(gt=0.0, le=10.0, unit="kg")] = 0.3
    """Mass of the object's body (box, primitive or mesh; uniform density) [kg], in (0, 10] kg (ESTIMATE:
    over twice the WAM's payload, about 4 kg by Barrett's brochure, so any object the arm can carry);
    the handle adds ``handle_mass``. Not used where ``object_density`` > 0."""
    object_density: Annotated[float, Bounds(ge=0.0, le=25000.0, unit="kg/m^3")] = 0.0
    """Density of the object's body [kg/m^3], in [0, 25000] (osmium's 22600 and a margin); 0: the mass is
    ``object_mass``; > 0: the mass is density x volume (``object_mass`` must then stay at its default)."""
    handle: bool = True
    """The handle (two posts and a bar on the body's +x side) is part of the object; false: no handle, the
    person takes the object at ``scenario.person.handle_point``, which must lie on the body's surface."""
    handle_mass: Annotated[float, Bounds(ge=0.0, le=10.0, unit="kg")] = 0.0
    """Mass of the handle (posts + bar, uniform) [kg], >= 0; 0: massless, the paper's object. The object's
    inertial (centre of mass, full inertia) is computed from its geometry (``object_mesh.py``)."""
    handle_length: Annotated[float, Bounds(gt=0.0, le=0.5, unit="m")] = 0.08
    """Length of the handle bar on the object's +x side [m]."""
    handle_offset: Annotated[float, Bounds(gt=0.0, le=0.3, unit="m")] = 0.035
    """Distance of the handle bar beyond the body's largest x (the box's +x face) [m]."""
    friction: Annotated[float, Bounds(ge=0.001, le=5.0, unit="-")] = 0.8
    """Pad/object friction: the sliding coefficient of the three fingertip pads on the object, and with
    it the pads' soft-finger torsional coefficient ``mu_t(mu)`` [m] (``contact_model.pad_friction``);
    the same values whether built or set per world (a sweep)."""
    link_friction: Annotated[float, Bounds(ge=0.001, le=5.0, unit="-")] = 0.8
    """Sliding friction coefficient of the object on the hand's other geoms (palm, knuckles, inner and
    outer links; no torsion). 0.8: the value the pads' key gave these pairs before it had its own
    (ESTIMATE, as the pads')."""
    table_friction: Annotated[float, Bounds(ge=0.001, le=5.0, unit="-")] = 0.8
    """Sliding friction coefficient of the object on the table and the floor (no torsion). 0.8: the
    value the pads' key gave this pair before it had its own (ESTIMATE)."""
    table: bool = True
    """The table collides with the object and is drawn; false: no table (the geom stays in the model, so
    every engine index is the same, without collisions and unseen: contype = conaffinity = 0)."""
    table_height: Annotated[float, Bounds(gt=0.0, le=3.0, unit="m")] = 0.55
    """World height of the table top [m]."""
    table_center_xy: Annotated[tuple[float, float], Bounds(ge=-5.0, le=5.0, unit="m")] = (0.75, 0.0)
    """World x, y of the table centre [m]."""
    table_size: Annotated[tuple[float, float, float], Bounds(gt=0.0, le=10.0, unit="m")] = (0.6, 0.8, 0.04)
    """Table top edge lengths [m]."""
    torqueswitch: Literal["servo", "equality"] = "servo"
    """BarrettHand TorqueSwitch: "servo" (the clutch as a servo law with breakaway, outer joints driven
    by their own servo: wamhand_warp.devices.torqueswitch) or "equality" (a rigid outer = inner/3 coupling)."""
    table_tilt: Annotated[tuple[float, float], Bounds(ge=-0.5, le=0.5, unit="rad")] = (0.0, 0.0)
    """Tilt of the table about world x, then world y [rad], length 2 (ScenarioCfg.table_tilt); the top
    face keeps passing through (table_center_xy, table_height)."""
    grasp_squeeze: Annotated[float, Bounds(ge=0.0, le=0.5, unit="rad")] = 0.03
    """Initial inner-joint servo reference beyond the contact angle [rad] (the planner takes over later)."""
    grasp: bool = True
    """Start with the object in the hand; False: fingers open (inner joints at ``open_inner``) and the
    object resting on the table (used to check the F/T sensor against the hand's weight)."""
    closing_gap: Annotated[float, Bounds(ge=0.0, le=0.6, unit="rad")] = 0.0
    """With ``grasp``: start this much [rad] short of the contact angle on every inner joint (outer =
    inner / 3), servos holding there, the object in place (the case study's closing phase, where the
    person holds the object until the hand has it); 0: fingertips on the object, squeezed."""
    open_inner: Annotated[float, Bounds(ge=robot.INNER_RANGE[0], le=robot.INNER_RANGE[1], unit="rad")] = 0.3
    """Inner-joint angle of the open hand [rad] (outer = inner / 3)."""

    def __post_init__(self) -> None:
        check_fields(self)
        _check_vec("arm_q_guess", self.arm_q_guess, robot.ARM_DOF_COUNT)
        _check_object(self)
        if not (self.table_height < self.base_position[2] + 1.0):
            raise ValueError(f"table_height: expected 0 < height < {self.base_position[2] + 1.0:g} m, got {self.table_height!r}")
        reach = wrist_centre_distance(self)
        if reach > ARM_REACH:
            raise ValueError(
                f"palm_position: expected within the arm's reach (wrist centre <= {ARM_REACH:.3f} m from "
                f"base_position {tuple(self.base_position)}), got {tuple(self.palm_position)} ({reach:.3f} m)"
            )


@dataclass(kw_only=True, frozen=True)
class SimCfg:
    """How the worlds are simulated."""

    world_count: Annotated[int, Bounds(ge=1, lt=2**31)] = 1
    """Number of worlds (variants) stepped together, >= 1."""
    device: Annotated[str, Pattern(r"cpu|cuda(:[0-9]+)?", "cpu | cuda | cuda:N")] = "cpu"
    """Warp device: "cpu" or "cuda[:N]"."""
    solver: Solver = "auto"
    """Engine: "auto" ("mujoco_c" on the CPU, or "mujoco_rollout" where its native library is missing;
    "mujoco_warp" on CUDA); "mujoco_c": Newton's compiled MuJoCo model, one copy per world, stepped by
    MuJoCo C over all cores (any world count); "mujoco_rollout": the same worlds stepped by
    ``mujoco.rollout`` over all cores (the C-free fallback, no compiler needed); "mujoco_warp":
    Newton's SolverMuJoCo on mujoco_warp (the CUDA path, and a cross-check on the CPU); "mujoco_cpu":
    Newton's own single-world MuJoCo C path through ``SolverMuJoCo.step`` (a cross-check)."""
    dt: Annotated[float, Bounds(gt=0.0, le=0.005, unit="s")] = 0.001
    """Physics time step [s]."""
    seed: Annotated[int, Bounds(ge=0, lt=2**31)] = 0
    """Seed of every random draw (sensor noise, randomized variants), in [0, 2**31): the noise kernels
    hash it as an int32."""
    threads: Annotated[int, Bounds(ge=0, le=1024)] = 0
    """Physics threads of the "mujoco_c" engine, >= 0 (0: every core this process may use; the
    results do not depend on it)."""
    impratio: Annotated[float, Bounds(ge=1.0, le=1e4)] = contact_model.IMPRATIO
    """MuJoCo's ratio of frictional to normal constraint impedance, in [1, 1e4] (10: the onset of sliding of
    the held object changes by < 1.5 % from 10 to 1000 once the line search converges; what follows the
    onset does depend on it, see ``wamhand_warp.tools.checks_grasp``)."""
    iterations: Annotated[int, Bounds(ge=1, le=1000)] = 20
    """Iterations of MuJoCo's Newton constraint solver, 1..1000."""
    ls_iterations: Annotated[int, Bounds(ge=1, le=1000)] = contact_model.LS_ITERATIONS
    """Line-search iterations of MuJoCo's Newton solver, 1..1000 (MuJoCo's default 50: at 20 the
    truncated line search let impratio 1000 drop the object at t = 0)."""
    noslip_iterations: Annotated[int, Bounds(ge=0, le=1000)] = contact_model.NOSLIP_ITERATIONS
    """Most iterations of MuJoCo's no-slip post-solver, 0..1000 (0: off, the grasp creeps 1-2 deg/s;
    5, the earlier setting, stops before it converges: 2.5 deg of table-phase rotation against 1.5)."""
    noslip_tolerance: Annotated[float, Bounds(gt=0.0, le=1e-3)] = contact_model.NOSLIP_TOLERANCE
    """Tolerance of the no-slip post-solver, in (0, 1e-3] (1e-6, MuJoCo's: with the spread joints coupled
    it gives the same table-phase rotation as the converged 1e-12, 1.37 vs 1.38 deg, and the same onset of
    sliding within 1 %, at 1.12 x (N = 1) and 1.25 x (N = 16) the speed of the engine step at 1e-12:
    benchmarks/RESULTS.md, "Solver settings")."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.solver == "mujoco_cpu" and (self.world_count != 1 or self.device != "cpu"):
            raise ValueError(
                f"solver: 'mujoco_cpu' runs one world on the CPU, got world_count={self.world_count}, device={self.device!r}"
            )
        if self.solver in ("mujoco_c", "mujoco_rollout") and self.device != "cpu":
            raise ValueError(f"solver: {self.solver!r} runs on the CPU, got device={self.device!r} (use mujoco_warp)")

    def resolved_solver(self) -> str:
        """The concrete solver "auto" stands for, given world count and device."""
        if self.solver != "auto":
            return self.solver
        if self.device != "cpu":
            return "mujoco_warp"
        from wamhand_warp.engines.mjbatch import native_available

        return "mujoco_c" if native_available() else "mujoco_rollout"


@dataclass(frozen=True)
class InitialConfiguration:
    """Joint values and object pose at t = 0 (world frame)."""

    arm_q: np.ndarray  # (7,)
    hand_q: np.ndarray  # (8,) order robot.HAND_JOINT_NAMES
    hand_q_ref: np.ndarray  # (8,) servo references (inner joints squeezed beyond contact)
    palm_pose: np.ndarray  # (4, 4)
    object_pose: np.ndarray  # (4, 4)
    contact_inner: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) contact angles [rad]


def base_pose(cfg: SceneCfg) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = cfg.base_position
    return t


def initial_configuration(cfg: SceneCfg) -> InitialConfiguration:
    """Arm pose with the palm at ``cfg.palm_position`` facing down, fingers touching the object
    (the set-up IK, ~1 s, is solved once per scene config per process; a copy is returned)."""
    return copy.deepcopy(_initial_configuration(cfg))


#: The modules whose source shapes the set-up IK (its disk-cache key, wamhand_warp.model.disk_cache).
_IK_MODULES = ("wamhand_warp.model.scene", "wamhand_warp.model.grasp_geometry", "wamhand_warp.model.robot",
               "wamhand_warp.model.object_shape")  # fmt: skip


@functools.lru_cache(maxsize=64)
def _initial_configuration(cfg: SceneCfg) -> InitialConfiguration:
    from wamhand_warp.model.disk_cache import cached_value

    return cached_value("ik", [repr(cfg), object_shape.asset_digest(cfg)], _IK_MODULES, lambda: _solve_initial_configuration(cfg))


def _solve_initial_configuration(cfg: SceneCfg) -> InitialConfiguration:
    target = np.eye(4)
    # W z points down; W x along the world x rotated by palm_yaw.
    target[:3, :3] = robot.rot_z(cfg.palm_yaw) @ np.diag([1.0, -1.0, -1.0])
    target[:3, 3] = cfg.palm_position
    arm_q = grasp_geometry.solve_arm_ik(target, np.asarray(cfg.arm_q_guess), base_pose(cfg))
    if cfg.object_shape == "box":
        half_width = 0.5 * cfg.object_size[1]
        inner = np.array([grasp_geometry.finger_contact_angle(f, half_width) for f in range(robot.FINGER_COUNT)])
        z_contact = grasp_geometry.contact_height(0, float(inner[0]))
    else:
        inner, z_contact = _contact_on_surface(cfg)
    hand_q = np.zeros(robot.HAND_DOF_COUNT)
    hand_ref = np.zeros(robot.HAND_DOF_COUNT)
    for f in range(robot.FINGER_COUNT):
        hand_q[robot.FINGER_INNER_INDEX[f]] = inner[f]
        hand_q[robot.FINGER_OUTER_INDEX[f]] = inner[f] * robot.FINGER_COUPLING
        hand_ref[robot.FINGER_INNER_INDEX[f]] = inner[f] + cfg.grasp_squeeze
        hand_ref[robot.FINGER_OUTER_INDEX[f]] = (inner[f] + cfg.grasp_squeeze) * robot.FINGER_COUPLING
    obj_in_palm = np.eye(4)
    obj_in_palm[2, 3] = z_contact
    palm = grasp_geometry.hand_base_pose(arm_q, base_pose(cfg))
    if not cfg.grasp:
        for f in range(robot.FINGER_COUNT):
            hand_q[robot.FINGER_INNER_INDEX[f]] = cfg.open_inner
            hand_q[robot.FINGER_OUTER_INDEX[f]] = cfg.open_inner * robot.FINGER_COUPLING
        hand_ref = hand_q.copy()
        rest = np.eye(4)
        rest[:3, 3] = [cfg.table_center_xy[0] + 0.15, cfg.table_center_xy[1], cfg.table_height - object_shape.bounds(cfg)[0][2]]
        return InitialConfiguration(arm_q=arm_q, hand_q=hand_q, hand_q_ref=hand_ref, palm_pose=palm, object_pose=rest)
    if cfg.closing_gap > 0.0:
        for f in range(robot.FINGER_COUNT):
            hand_q[robot.FINGER_INNER_INDEX[f]] = inner[f] - cfg.closing_gap
            hand_q[robot.FINGER_OUTER_INDEX[f]] = (inner[f] - cfg.closing_gap) * robot.FINGER_COUPLING
        hand_ref = hand_q.copy()
    return InitialConfiguration(
        arm_q=arm_q, hand_q=hand_q, hand_q_ref=hand_ref, palm_pose=palm, object_pose=palm @ obj_in_palm, contact_inner=inner
    )


def _contact_on_surface(cfg: SceneCfg) -> tuple[np.ndarray, float]:
    """Contact angles (3,) and the object's height in W for a body that is not a box: the pads touch its
    collision surface (``object_shape.signed_distance``); the object's origin sits at the height of
    finger 1's touching pad end, as the box's does (two passes: that height moves with the angle)."""
    lo, hi = object_shape.bounds(cfg)
    half_width = float(min(-lo[1], hi[1]))
    try:
        z_contact = grasp_geometry.contact_height(0, grasp_geometry.finger_contact_angle(0, half_width))
    except ValueError:
        z_contact = 0.5 * (robot.HAND_D3 + 0.05)  # a start only: the surface decides below
    inner = np.zeros(robot.FINGER_COUNT)
    for _ in range(2):
        def distance(points, z=z_contact):
            return object_shape.signed_distance(cfg, points - np.array([0.0, 0.0, z]), exact_within=0.02)

        inner = np.array([grasp_geometry.finger_contact_angle_on(f, distance) for f in range(robot.FINGER_COUNT)])
        z_contact = grasp_geometry.contact_height(0, float(inner[0]))
    return inner, float(z_contact)


def check_object(cfg: SceneCfg) -> None:
    """Refuse, in one line naming the key, the file and the reason, an object the set-up cannot grasp:
    a bad mesh file (missing, not a mesh, not watertight, no volume), a body out of the size range
    (each bounding-box edge in [0.01, 0.5] m), or one the open hand overlaps or the closed pads miss."""
    key = f"scene.object_mesh: {cfg.object_mesh!r}" if cfg.object_shape == "mesh" else "scene.object_size"
    size = object_shape.extent(cfg)  # reads (and checks) the mesh file first
    if cfg.object_shape == "mesh":
        if np.any(size > 0.5):
            raise ValueError(f"{key}: too big for the open hand (bounding box {_fmt_size(size)} m, each edge <= 0.5 m)")
        if np.any(size < 0.01):
            raise ValueError(f"{key}: too small for the pads (bounding box {_fmt_size(size)} m, each edge >= 0.01 m)")
    if cfg.object_shape == "box":
        return  # a plane face: its width is checked where the fingers close on it (the case study's preflight)
    try:
        _contact_on_surface(cfg)
    except ValueError as exc:
        raise ValueError(f"{key}: {exc} (bounding box {_fmt_size(size)} m)") from None


def _fmt_size(size) -> str:
    return " x ".join(f"{float(s):.3g}" for s in size)


def contact_hand_q(ini: InitialConfiguration) -> np.ndarray:
    """The hand joints of the planned grasp (pads on the object, unsqueezed): inner = contact angles."""
    q = np.array(ini.hand_q, dtype=np.float64)
    for f in range(robot.FINGER_COUNT):
        q[robot.FINGER_INNER_INDEX[f]] = ini.contact_inner[f]
        q[robot.FINGER_OUTER_INDEX[f]] = ini.contact_inner[f] * robot.FINGER_COUPLING
    return q


def object_inertia(mass: float, size) -> np.ndarray:
    """Principal inertia of a solid box [kg m^2]."""
    x, y, z = size
    return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])


#: The modules whose source shapes the scene MJCF (its disk-cache key, wamhand_warp.model.disk_cache).
_MJCF_MODULES = ("wamhand_warp.model.scene", "wamhand_warp.model.mjcf", "wamhand_warp.model.robot",
                 "wamhand_warp.model.object_mesh", "wamhand_warp.model.object_shape", "wamhand_warp.model.contact_model")  # fmt: skip


def scene_mjcf(cfg: SceneCfg) -> str:
    """One world's MJCF: the robot (base at ``cfg.base_position``), the object, the table and the floor.

    One document, so that Newton keeps its contype/conaffinity masks (it only preserves masks that
    all come from a single ``add_mjcf`` call). Kept in the start-up cache (the object's mass properties
    come from its meshes, trimesh), keyed by the config, the committed robot MJCF and the source.
    """
    import hashlib

    from wamhand_warp.model.disk_cache import cached_value
    from wamhand_warp.model.mjcf import asset_path

    asset = hashlib.sha256(asset_path().read_bytes()).hexdigest()
    return cached_value("mjcf", [repr(cfg), asset, object_shape.asset_digest(cfg)], _MJCF_MODULES, lambda: _scene_mjcf(cfg))


def _scene_mjcf(cfg: SceneCfg) -> str:
    from wamhand_warp.model.mjcf import _fmt, asset_path, robot_mjcf

    text = asset_path().read_text() if cfg.torqueswitch == "equality" else robot_mjcf("servo")
    text = text.replace('<body name="wam_base" pos="0 0 0">', f'<body name="wam_base" pos="{_fmt(cfg.base_position)}">', 1)
    env = environment_mjcf(cfg)
    inner = env[env.index("<worldbody>") + len("<worldbody>") : env.index("</worldbody>")]
    if "<asset>" in env:  # a mesh body's convex parts: their own <asset> block, before the world
        block = env[env.index("  <asset>") : env.index("</asset>") + len("</asset>")]
        text = text.replace("  <worldbody>", block + "\n  <worldbody>", 1)
    text = text.replace("  </worldbody>", inner + "  </worldbody>", 1)
    return contact_model.scene_friction_mjcf(text, friction=cfg.friction, link_friction=cfg.link_friction,
                                             table_friction=cfg.table_friction)


def table_rotation(cfg: SceneCfg) -> np.ndarray:
    """Orientation of the table box in the world: ``Ry(tilt_y) Rx(tilt_x)``."""
    ax, ay = cfg.table_tilt
    ry = np.array([[math.cos(ay), 0.0, math.sin(ay)], [0.0, 1.0, 0.0], [-math.sin(ay), 0.0, math.cos(ay)]])
    return ry @ robot.rot_x(ax)


def environment_mjcf(cfg: SceneCfg) -> str:
    """MJCF of the object (free body: its shape and handle), the table and the floor, in world coordinates."""
    from wamhand_warp.model.contact_model import object_geom_attrs
    from wamhand_warp.model.mjcf import ENV_BITS, OBJECT_BITS, _fmt, _quat_wxyz
    from wamhand_warp.model.object_mesh import handle_geometry, mjcf_assets, mjcf_geoms, mjcf_inertial

    tb = cfg.table_size
    table_rot = table_rotation(cfg)
    table_top = np.array([cfg.table_center_xy[0], cfg.table_center_xy[1], cfg.table_height])
    table_pos = table_top - table_rot @ np.array([0.0, 0.0, 0.5 * tb[2]])
    table_quat = _quat_wxyz(table_rot)
    ob = f'contype="{OBJECT_BITS[0]}" conaffinity="{OBJECT_BITS[1]}"'
    env = f'contype="{ENV_BITS[0]}" conaffinity="{ENV_BITS[1]}"'
    table = (f'{env} rgba="0.55 0.4 0.25 1"' if cfg.table else 'contype="0" conaffinity="0" rgba="0.55 0.4 0.25 0"')
    assets = mjcf_assets(cfg)
    asset = f"\n  <asset>\n    {assets}\n  </asset>" if assets else ""
    site = f'\n      <site name="handle" pos="{_fmt([handle_geometry(cfg)[1], 0, 0])}" size="0.004"/>' if cfg.handle else ""
    return f"""<mujoco model="case_study_env">
  <compiler angle="radian" autolimits="true"/>{asset}
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" {env} rgba="0.85 0.85 0.8 1"/>
    <geom name="table" type="box" pos="{_fmt(table_pos)}" quat="{_fmt(table_quat)}" size="{_fmt([0.5 * tb[0], 0.5 * tb[1], 0.5 * tb[2]])}" {table}/>
    <body name="object" pos="0 0 0">
      <freejoint name="object_free"/>
      {mjcf_inertial(cfg, _fmt)}
      {mjcf_geoms(cfg, f"{object_geom_attrs()} {ob}", _fmt)}{site}
    </body>
  </worldbody>
</mujoco>
"""
