"""The case study of the paper (section IV) as a timeline: grasp, quintic transport, pushes, table.

- 0 .. ``grasp_end`` (24 s): grasp. With ``closing`` (default) the hand starts open, the person
  holds the object (:func:`handover_wrench`), the fingers close until their pads detect it, then the
  normal forces are regulated to (5, 5, 10) N, spread 0, and the person lets go (8-10 s).
- ``trajectory_start`` .. ``trajectory_end`` (24 .. 40 s): the object moves by ``displacement``
  (+0.3, 0, -0.5) m in the base frame with the quintic time law ``s = 10 u^3 - 15 u^4 + 6 u^5``; its
  orientation turns about one fixed world axis (axis-angle, same law, over the whole 24-40 s unless
  ``rotation_end``) until its x axis is parallel to the world x axis.
- during the free motion a person pushes and pulls the handle (:mod:`.person`): by default a human
  arm whose hand target makes smooth seeded excursions and pulls the handle through an endpoint
  stiffness and damping (``person = "arm"``), or a pure force source, a sum of smooth bumps of force
  at ``handle_point`` (``person = "force"``; :func:`push_profile`, :func:`push_wrench`).
- at ``table_contact_time`` (about 32 s) the object meets the table (:func:`table_height_for_contact`)
  and is pressed on it to the end.

NumPy only; everything is vectorized over time and, where it matters, over worlds. Quaternions are
(x, y, z, w) like Warp. Poses are (..., 7): position (3) then quaternion (4).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Annotated, Literal, NamedTuple

import numpy as np

from wamhand_warp.config import Bounds, check_fields

#: Phases returned by :func:`phase` (index = code).
PHASES = ("grasp", "move", "press", "hold")
PHASE_GRASP, PHASE_MOVE, PHASE_PRESS, PHASE_HOLD = range(4)

# The person (pulses, force and arm models) lives in person.py; re-exported here for the callers.
from wamhand_warp.tasks.case_study.person import (  # noqa: E402, F401
    PERSON_DAMPING,
    PERSON_EXCURSION,
    PERSON_MODELS,
    PERSON_STIFFNESS,
    PUSH_SHAPES,
    PushProfile,
    PushShape,
    PushPulse,
    _as_pose7,
    bump,
    push_force,
    push_profile,
    push_wrench,
    stack_profiles,
)


@dataclass(kw_only=True, frozen=True)
class ScenarioCfg:
    """Timeline of the paper's case study; defaults are the paper's numbers (ESTIMATE where marked)."""

    duration: Annotated[float, Bounds(gt=0.0, le=86400.0, unit="s")] = 40.0
    """Simulated time of the case study [s], >= trajectory_end."""
    grasp_end: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 24.0
    """End of the grasp phase (forces regulated, object lifted by nothing) [s], <= trajectory_start."""
    desired_normal_forces: Annotated[tuple[float, float, float], Bounds(gt=0.0, le=100.0, unit="N")] = (5.0, 5.0, 10.0)
    """Desired normal force per finger (finger 1, finger 2, thumb) [N], length 3, > 0; internal for
    the symmetric grasp (5 + 5 = 10)."""
    spread: Annotated[float, Bounds(ge=0.0, le=math.pi, unit="rad")] = 0.0
    """Spread of fingers 1 and 2, held during the whole task [rad] (the case study sets
    ``controller.clik.spread`` from it)."""
    trajectory_start: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 24.0
    """Start of the object motion [s]."""
    trajectory_end: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 40.0
    """End of the object motion [s], > trajectory_start."""
    displacement: Annotated[tuple[float, float, float], Bounds(ge=-2.0, le=2.0, unit="m")] = (0.3, 0.0, -0.5)
    """Object displacement over the motion, base frame (x, y, z) [m], length 3."""
    initial_object_yaw: Annotated[float, Bounds(ge=-math.pi, le=math.pi, unit="rad")] = 0.35
    """Yaw of the object (and palm) about world z at t = 0 [rad] (ESTIMATE: the paper shows a rotated
    start, Fig. 4a); the motion turns it so that the object's x axis ends parallel to world x.
    :func:`scene_for_scenario` copies it into ``SceneCfg.palm_yaw``."""
    rotation_end: Annotated[float | None, Bounds(ge=0.0, le=86400.0, unit="s")] = None
    """End of the orientation's quintic [s], in (trajectory_start, trajectory_end]; None: ``trajectory_end``,
    as printed (the turn to world x runs over the whole quintic, 24-40 s, so it goes on while the object
    is pressed on the table). ``table_contact_time`` (32.0) ends it at the table contact instead."""
    table_contact_time: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 32.0
    """Time at which the object's bottom reaches the table top [s], in (trajectory_start, trajectory_end]
    (the paper: "around 32 s")."""
    table_height: Annotated[float | None, Bounds(gt=0.0, le=3.0, unit="m")] = None
    """Table top height [m]; None: :func:`table_height_for_contact` chooses it for ``table_contact_time``."""
    table_tilt: Annotated[tuple[float, float], Bounds(ge=-0.2, le=0.2, unit="rad")] = (0.0, 0.0)
    """Tilt of the table top about the base x and y axes [rad], length 2, each in [-0.2, 0.2] (the paper
    blames its steady orientation error on a surface "not either perfectly horizontal or planar").
    The top still passes through (table centre, table height). Default flat: the paper gives no
    number for the error it shows, so no tilt is chosen to reproduce it."""
    wrist_selection: Annotated[tuple[float, float, float, float, float, float], Bounds(ge=0.0, le=1.0, unit="-")] = (
        1.0, 0.0, 1.0, 1.0, 0.0, 1.0)
    """Wrist impedance selection per base axis (x, y, z, rx, ry, rz): 1 compliant (the measured wrench
    drives the filter), 0 non-compliant; the paper: stiff along and about y."""

    closing: bool = True
    """Closing phase (paper: "a first phase in which the object is grasped"): the hand starts open by
    ``closing_gap`` while the person holds the object (:func:`handover_wrench`), closes each finger at
    ``closing_rate`` until its pad detects contact, then regulates the grasp forces; the person lets go
    over ``handover_release``. False: the fingertips start on the object, squeezed."""
    closing_gap: Annotated[float, Bounds(ge=0.0, le=0.6, unit="rad")] = 0.25
    """Inner-joint opening of the hand at t = 0 with ``closing`` [rad] (~2 cm at the pads)."""
    closing_start: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 0.5
    """Time the fingers start closing [s], >= 0."""
    closing_rate: Annotated[float, Bounds(gt=0.0, le=5.0, unit="rad/s")] = 2.44
    """Closing speed of the inner joints [rad/s], > 0: the real hand's, 140 deg open to closed in 1.0 s
    (Barrett BH8-280 specification sheet: finger open to closed in 1.0 s). The first-contact
    force this gives is in README "What wamhand run does"."""
    handover_release: Annotated[tuple[float, float], Bounds(ge=0.0, le=86400.0, unit="s")] = (8.0, 10.0)
    """The person's support ramps from full to zero over this window [s] (low < high <= grasp_end)."""
    handover_stiffness: Annotated[tuple[float, float], Bounds(ge=0.0, le=1e5)] = (300.0, 3.0)
    """The person's hand holding the object: translational [N/m] and rotational [N m/rad] stiffness
    about its start pose (critically damped for a 0.3 kg box). ESTIMATE."""

    person: Literal["arm", "force"] = "arm"
    """How the person acts on the handle during the free motion, one of "arm", "force". "arm"
    (default): the person's hand is a target making smooth seeded excursions (the pulses' timing and
    directions, peak ``person_excursion``) and pulls the handle through a human endpoint stiffness
    and damping (``person_stiffness``, ``person_damping``): the handle force emerges from the robot's
    compliance. "force": the pulses are forces at the handle (``push_force_range``), a pure force source
    that bypasses the wrist compliance (the grasp carries the whole handle wrench)."""
    person_stiffness: Annotated[float, Bounds(ge=10.0, le=5000.0, unit="N/m")] = PERSON_STIFFNESS
    """Human arm endpoint stiffness [N/m], in [10, 5000] (ESTIMATE 300: posture stiffness is about
    100-800 N/m, Mussa-Ivaldi, Hogan & Bizzi 1985; Tsuji et al. 1995; sweep: person_stiffness)."""
    person_damping: Annotated[float, Bounds(ge=0.0, le=200.0, unit="N s/m")] = PERSON_DAMPING
    """Human arm endpoint damping [N s/m], in [0, 200] (ESTIMATE 15: ~10-20 N s/m, Tsuji et al. 1995)."""
    person_excursion: Annotated[float, Bounds(ge=0.0, le=0.2, unit="m")] = PERSON_EXCURSION
    """Peak excursion of the person's hand target per pulse [m], in [0, 0.2] (calibrated 0.02: the paper
    gives no number; the object is held at 1-2 cm and twists past 5 deg from 2.5 cm, README "What
    wamhand run does"; sweep: person_excursion). Times ``push_axis_scale`` and ``push_amplitude_scale``."""

    push_enabled: bool = True
    """Apply the person's pushes; False: no disturbance."""
    handle_point: Annotated[tuple[float, float, float], Bounds(ge=-1.0, le=1.0, unit="m")] = (0.085, 0.0, 0.0)
    """Where the person's force acts, object frame [m], length 3 (default: the middle of the handle bar
    of the default scene, half the 0.1 m box + handle_offset 0.035)."""
    pushes: tuple[PushPulse, ...] | None = None
    """Explicit pulses ([[scenario.pushes]] tables in TOML); None: generated by :func:`push_profile`."""
    push_seed: Annotated[int, Bounds(ge=0, lt=2**63)] = 0
    """Seed of the generated pulses, >= 0."""
    push_count: Annotated[int, Bounds(ge=0, le=10000)] = 6
    """Number of generated pulses, >= 0; they cycle through +-x, +-y, +-z (seeded order) so 6 cover
    the compliant x/z and the stiff y axis, pushes and pulls."""
    push_window: Annotated[tuple[float, float], Bounds(ge=0.0, le=86400.0, unit="s")] = (24.5, 31.5)
    """Time window of the generated pulses [s], inside the free motion (before the table contact);
    split into ``push_count`` equal slots, one pulse per slot."""
    push_duration_range: Annotated[tuple[float, float], Bounds(gt=0.0, le=86400.0, unit="s")] = (0.8, 2.0)
    """Duration of a generated pulse [s], > 0 (clipped to the slot length)."""
    push_force_range: Annotated[tuple[float, float], Bounds(ge=0.0, le=500.0, unit="N")] = (3.0, 8.0)
    """Peak force of a generated pulse [N], >= 0 (ESTIMATE: a person's gentle push, Fig. 5). The grasp
    holds the object by friction: with 5 + 5 + 10 N of squeeze and mu = 0.8 it carries ~16 N
    tangentially, of which the object's weight takes 3 N; 15 N pushes along the pads slide it out."""
    push_axis_scale: Annotated[tuple[float, float, float], Bounds(ge=0.0, le=100.0, unit="x")] = (1.0, 1.0, 1.0)
    """Factor on a generated pulse's peak force by its dominant base axis (x, y, z), >= 0. Default 1 on
    every axis: the person pushes and pulls along all of them, the compliant x and z included, at the
    same magnitudes. Note: a vertical push on the handle (0.085 m off the centre) twists the object
    about the grasp axis, where this fingertip grasp is weakest (fingers 1 and 2 at +-25 mm: ~0.2 N m at
    mu = 0.8 and 5 N each); (1, 1, 0.3) keeps vertical pushes under ~2.5 N."""
    push_direction_jitter: Annotated[float, Bounds(ge=0.0, le=math.pi / 2, unit="rad")] = 0.15
    """Random tilt of a generated pulse's direction away from its axis [rad], >= 0."""
    push_shape: PushShape = "raised_cosine"
    """Bump shape: "raised_cosine" ``(1 - cos 2 pi u)/2`` or "min_jerk" ``64 u^3 (1 - u)^3``; both
    start and end with zero force and zero force rate."""
    push_amplitude_scale: Annotated[float, Bounds(ge=0.0, le=100.0, unit="x")] = 1.0
    """Factor on every pulse's peak force (generated or explicit), >= 0 (sweep: push_amplitude)."""
    push_yaw: Annotated[float, Bounds(ge=-2 * math.pi, le=2 * math.pi, unit="rad")] = 0.0
    """Rotation of every pulse's direction about base z [rad] (sweep: push_yaw)."""

    randomize: bool = False
    """Per-world randomization of ``wamhand run --world-count N`` copies (:func:`world_randomization`);
    False: every world is the nominal case study."""
    randomize_nominal_first: bool = True
    """With randomize, world 0 keeps the nominal values (a reference run)."""
    object_mass_scale_range: Annotated[tuple[float, float], Bounds(gt=0.0, le=100.0, unit="x")] = (0.7, 1.3)
    """Factor on ``SceneCfg.object_mass`` per world, (low, high), > 0."""
    friction_scale_range: Annotated[tuple[float, float], Bounds(gt=0.0, le=100.0, unit="x")] = (0.75, 1.25)
    """Factor on ``SceneCfg.friction`` per world, (low, high), > 0."""
    push_amplitude_scale_range: Annotated[tuple[float, float], Bounds(ge=0.0, le=100.0, unit="x")] = (0.5, 1.5)
    """Factor on the pulses' peak forces per world, (low, high), >= 0."""
    push_yaw_range: Annotated[tuple[float, float], Bounds(ge=-math.pi, le=math.pi, unit="rad")] = (-0.5, 0.5)
    """Offset of ``push_yaw`` per world [rad], (low, high)."""
    object_yaw_offset_range: Annotated[tuple[float, float], Bounds(ge=-math.pi, le=math.pi, unit="rad")] = (-0.1, 0.1)
    """Offset of ``initial_object_yaw`` per world [rad], (low, high)."""

    def __post_init__(self) -> None:
        check_fields(self)
        if not (self.grasp_end <= self.trajectory_start < self.trajectory_end <= self.duration):
            raise ValueError(
                "trajectory_start: expected grasp_end <= trajectory_start < trajectory_end <= duration, got "
                f"{self.grasp_end}, {self.trajectory_start}, {self.trajectory_end}, {self.duration}"
            )
        if not (self.trajectory_start < self.table_contact_time <= self.trajectory_end):
            raise ValueError(
                f"table_contact_time: expected in ({self.trajectory_start}, {self.trajectory_end}] s, "
                f"got {self.table_contact_time!r}"
            )
        if self.rotation_end is not None and not (self.trajectory_start < self.rotation_end <= self.trajectory_end):
            raise ValueError(
                f"rotation_end: expected in ({self.trajectory_start}, {self.trajectory_end}] s or None, got {self.rotation_end!r}"
            )
        if not self.closing_start <= self.grasp_end:
            raise ValueError(f"closing_start: expected <= grasp_end = {self.grasp_end:g} s, got {self.closing_start!r}")
        if self.closing and not (self.handover_release[0] < self.handover_release[1] <= self.grasp_end):
            raise ValueError(f"handover_release: expected low < high <= grasp_end, got {self.handover_release!r}")
        if any(v not in (0, 1) for v in self.wrist_selection):
            raise ValueError(f"wrist_selection: expected 6 entries of 0 or 1, got {self.wrist_selection!r}")
        if self.pushes is not None:
            if not isinstance(self.pushes, tuple) or not all(isinstance(p, PushPulse) for p in self.pushes):
                raise ValueError(f"pushes: expected a tuple of PushPulse, got {self.pushes!r}")
        if self.push_window[1] <= self.push_window[0] and self.push_count > 0:
            raise ValueError(f"push_window: expected low < high, got {self.push_window!r}")
        for name in ("handover_release", "push_window", "push_duration_range", "push_force_range", "object_mass_scale_range",
                     "friction_scale_range", "push_amplitude_scale_range", "push_yaw_range", "object_yaw_offset_range"):  # fmt: skip
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: expected (low, high) with low <= high, got {getattr(self, name)!r}")

    @property
    def rotation_end_time(self) -> float:
        """End of the orientation's time law [s]."""
        return float(self.trajectory_end if self.rotation_end is None else self.rotation_end)


# ------------------------------------------------------------------------------------ quaternions
# (one home for the host quaternion helpers: wamhand_warp.spatial; re-exported here)
from wamhand_warp.spatial import matrix_to_quat, quat_multiply, quat_to_matrix  # noqa: E402, F401

# ---------------------------------------------------------------------------------------- timeline


def quintic(u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic time law on u in [0, 1] (clipped): s, ds/du, d2s/du2; zero rate and curvature at both ends."""
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


def _time_law(cfg: ScenarioCfg, t, end: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(t), ds/dt [1/s], d2s/dt2 [1/s^2] of the motion (0 before, 1 after, zero rates outside);
    ``end`` replaces ``trajectory_end`` (the orientation's law ends at ``rotation_end``)."""
    t = np.asarray(t, dtype=np.float64)
    length = (cfg.trajectory_end if end is None else end) - cfg.trajectory_start
    u = (t - cfg.trajectory_start) / length
    s, ds, dds = quintic(u)
    inside = (u > 0.0) & (u < 1.0)
    return s, np.where(inside, ds / length, 0.0), np.where(inside, dds / length**2, 0.0)


def phase(cfg: ScenarioCfg, t) -> np.ndarray:
    """Phase code per time (see PHASES): grasp before trajectory_start, move until the table contact,
    press until trajectory_end, hold after."""
    t = np.asarray(t, dtype=np.float64)
    out = np.full(t.shape, PHASE_HOLD, dtype=np.int32)
    out[t < cfg.trajectory_end] = PHASE_PRESS
    out[t < cfg.table_contact_time] = PHASE_MOVE
    out[t < cfg.trajectory_start] = PHASE_GRASP
    return out


def phase_name(cfg: ScenarioCfg, t: float) -> str:
    """Name of the phase at one time t [s]."""
    return PHASES[int(phase(cfg, float(t)))]


class DesiredPose(NamedTuple):
    """Desired object motion, world frame; leading shape = broadcast(t, start_pose[..., 0])."""

    position: np.ndarray  # (..., 3) [m]
    quaternion: np.ndarray  # (..., 4) xyzw
    linear_velocity: np.ndarray  # (..., 3) [m/s]
    angular_velocity: np.ndarray  # (..., 3) [rad/s]
    linear_acceleration: np.ndarray  # (..., 3) [m/s^2]
    angular_acceleration: np.ndarray  # (..., 3) [rad/s^2]


def alignment_rotation(start_quat) -> tuple[np.ndarray, np.ndarray]:
    """Unit axis (..., 3) and angle (...) [rad] of the smallest world-frame rotation that turns the
    object's x axis (first column of its rotation) parallel to the world x axis."""
    x0 = quat_to_matrix(start_quat)[..., :, 0]
    ex = np.array([1.0, 0.0, 0.0])
    cross = np.cross(x0, ex)
    sin = np.linalg.norm(cross, axis=-1)
    cos = np.einsum("...i,i->...", x0, ex)
    angle = np.arctan2(sin, cos)
    safe = sin > 1e-12
    axis = np.where(safe[..., None], cross / np.where(safe, sin, 1.0)[..., None], np.array([0.0, 0.0, 1.0]))
    return axis, angle


def object_desired_pose(cfg: ScenarioCfg, t, start_pose) -> DesiredPose:
    """Desired object pose and its derivatives at time(s) ``t`` [s].

    ``start_pose``: the object's pose at the start of the motion, (..., 7) [p, q xyzw] or (..., 4, 4),
    world frame (a leading world axis gives one trajectory per world). ``t`` broadcasts against the
    leading shape, e.g. t (T, 1) with start_pose (W, 7) gives (T, W, ...). Position: start +
    s(t) * displacement; orientation: q(t) = exp(s(t) theta axis) * q0, with (axis, theta) from
    :func:`alignment_rotation`, so omega = ds/dt theta axis and alpha = d2s/dt2 theta axis (exact).
    """
    pose = _as_pose7(start_pose)
    p0, q0 = pose[..., :3], pose[..., 3:] / np.linalg.norm(pose[..., 3:], axis=-1, keepdims=True)
    s, ds, dds = _time_law(cfg, t)
    s, ds, dds = s[..., None], ds[..., None], dds[..., None]
    so, dso, ddso = _time_law(cfg, t, cfg.rotation_end_time)
    so, dso, ddso = so[..., None], dso[..., None], ddso[..., None]
    d = np.asarray(cfg.displacement, dtype=np.float64)
    axis, angle = alignment_rotation(q0)
    half = 0.5 * so * angle[..., None]
    q_turn = np.concatenate([axis * np.sin(half), np.cos(half)], -1)
    quat = quat_multiply(q_turn, q0)
    rate = axis * angle[..., None]
    position = p0 + s * d
    return DesiredPose(
        position=position,
        quaternion=quat,
        linear_velocity=np.broadcast_to(ds * d, position.shape).copy(),
        angular_velocity=np.broadcast_to(dso * rate, position.shape).copy(),
        linear_acceleration=np.broadcast_to(dds * d, position.shape).copy(),
        angular_acceleration=np.broadcast_to(ddso * rate, position.shape).copy(),
    )



def planned_handle(cfg: ScenarioCfg, t, start_pose) -> tuple[np.ndarray, np.ndarray]:
    """Planned handle point position and velocity [m, m/s], world, on the desired object motion
    (:func:`object_desired_pose`; where the person's hand grabs it): p + R h, v + omega x R h.
    Shapes as ``object_desired_pose`` (t (T, 1) with start_pose (W, 7) gives (T, W, 3))."""
    d = object_desired_pose(cfg, t, start_pose)
    r = np.einsum("...ij,j->...i", quat_to_matrix(d.quaternion), np.asarray(cfg.handle_point, dtype=np.float64))
    return d.position + r, d.linear_velocity + np.cross(d.angular_velocity, r)


def case_study_start_rotation(yaw: float) -> np.ndarray:
    """Object rotation at t = 0 in the scene's convention (object frame = palm frame: z down) [3x3]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])


def table_height_for_contact(cfg: ScenarioCfg, object_start_z: float, object_half_height: float) -> float:
    """Table top height [m] at which the object's bottom (start z + s(t) dz - half height) meets the
    table at ``cfg.table_contact_time`` on the planned motion."""
    s, _, _ = _time_law(cfg, cfg.table_contact_time)
    return float(object_start_z + float(s) * cfg.displacement[2] - object_half_height)


def contact_time(
    cfg: ScenarioCfg, table_height: float, object_start_z: float, object_half_height: float
) -> float:
    """Time [s] at which the planned object bottom reaches ``table_height`` (the quintic solved by
    bisection; it is monotone); inf if it never does."""
    dz = cfg.displacement[2]
    gap = object_start_z - object_half_height - table_height
    if gap <= 0:
        return float(cfg.trajectory_start)
    if dz >= 0 or gap > -dz:
        return math.inf
    lo, hi = 0.0, 1.0  # on u
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if float(quintic(mid)[0]) * -dz < gap:
            lo = mid
        else:
            hi = mid
    return cfg.trajectory_start + 0.5 * (lo + hi) * (cfg.trajectory_end - cfg.trajectory_start)


def scene_for_scenario(cfg: ScenarioCfg, scene):
    """The ``SceneCfg`` of the case study: palm yaw = ``initial_object_yaw`` and the table height
    (``cfg.table_height`` or, when None, the one giving contact at ``table_contact_time``, from the
    set-up IK's object height)."""
    from wamhand_warp.model import scene as scene_mod

    scene = dataclasses.replace(scene, palm_yaw=cfg.initial_object_yaw)
    height = cfg.table_height
    if height is None:
        z0 = float(scene_mod.initial_configuration(scene).object_pose[2, 3])
        height = table_height_for_contact(cfg, z0, 0.5 * scene.object_size[2])
    return dataclasses.replace(scene, table_height=height, table_tilt=tuple(float(a) for a in cfg.table_tilt),
                               closing_gap=float(cfg.closing_gap) if cfg.closing else 0.0)


def handover_weight(cfg: ScenarioCfg, t) -> np.ndarray:
    """Share of the person's support at ``t``: 1 before ``handover_release``, a smooth ramp to 0 over it."""
    lo, hi = cfg.handover_release
    u = np.clip((np.asarray(t, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    return 1.0 - quintic(u)[0]


def handover_wrench(cfg: ScenarioCfg, t: float, object_pose, start_pose, object_twist, mass) -> np.ndarray:
    """The person's hand holding the object during the closing phase, (world_count, 6) [N, N m] world,
    about the object origin: its weight plus a critically damped spring to its start pose, scaled by
    :func:`handover_weight`. Zero without ``cfg.closing``.

    Args:
        object_pose, start_pose: (world_count, 7) [p, quat xyzw]; object_twist: (world_count, 6) [v, omega]
        world; mass: (world_count,) [kg].
    """
    pose = np.asarray(object_pose, dtype=np.float64)
    w = pose.shape[0]
    if not cfg.closing:
        return np.zeros((w, 6))
    share = float(handover_weight(cfg, t))
    if share <= 0.0:
        return np.zeros((w, 6))
    start = np.asarray(start_pose, dtype=np.float64)
    twist = np.asarray(object_twist, dtype=np.float64)
    m = np.broadcast_to(np.asarray(mass, dtype=np.float64), (w,))
    kp, kr = cfg.handover_stiffness
    inertia = m * 0.1**2 / 6.0  # a 0.1 m box, order of magnitude for the damping
    force = (kp * (start[:, :3] - pose[:, :3]) - 2.0 * np.sqrt(kp * m)[:, None] * twist[:, :3])
    force[:, 2] += m * 9.81
    err = quat_multiply(start[:, 3:], pose[:, 3:] * np.array([-1.0, -1.0, -1.0, 1.0]))
    err = np.where(err[:, 3:4] < 0, -err, err)
    torque = kr * 2.0 * err[:, :3] - 2.0 * np.sqrt(kr * inertia)[:, None] * twist[:, 3:]
    return share * np.concatenate([force, torque], axis=1)


# ---------------------------------------------------------------------------------- randomization


def world_randomization(cfg: ScenarioCfg, world_count: int, seed: int) -> dict[str, np.ndarray]:
    """Per-world draws for randomized copies, each (world_count,): object_mass_scale, friction_scale,
    push_amplitude_scale, push_yaw [rad], initial_object_yaw [rad], push_seed. Nominal in every world
    when ``cfg.randomize`` is False (and in world 0 with ``randomize_nominal_first``)."""
    if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
        raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
    w = world_count
    out = {
        "object_mass_scale": np.ones(w),
        "friction_scale": np.ones(w),
        "push_amplitude_scale": np.full(w, cfg.push_amplitude_scale),
        "push_yaw": np.full(w, cfg.push_yaw),
        "initial_object_yaw": np.full(w, cfg.initial_object_yaw),
        "push_seed": np.full(w, cfg.push_seed, dtype=np.int64),
    }
    if not cfg.randomize:
        return out
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5CE7A410]))
    out["object_mass_scale"] = rng.uniform(*cfg.object_mass_scale_range, w)
    out["friction_scale"] = rng.uniform(*cfg.friction_scale_range, w)
    out["push_amplitude_scale"] = cfg.push_amplitude_scale * rng.uniform(*cfg.push_amplitude_scale_range, w)
    out["push_yaw"] = cfg.push_yaw + rng.uniform(*cfg.push_yaw_range, w)
    out["initial_object_yaw"] = cfg.initial_object_yaw + rng.uniform(*cfg.object_yaw_offset_range, w)
    out["push_seed"] = rng.integers(0, 2**31 - 1, w, dtype=np.int64)
    if cfg.randomize_nominal_first:
        nominal = world_randomization(dataclasses.replace(cfg, randomize=False), 1, seed)
        for key, value in nominal.items():
            out[key][0] = value[0]
    return out


def world_push_profiles(cfg: ScenarioCfg, world_count: int, seed: int) -> PushProfile:
    """(W, P) profile of :func:`world_randomization`'s per-world seeds, scales and yaws (a unit
    excursion profile with ``person = "arm"``, forces with "force")."""
    r = world_randomization(cfg, world_count, seed)
    return stack_profiles(
        [
            push_profile(
                cfg, int(r["push_seed"][i]), amplitude_scale=r["push_amplitude_scale"][i],
                yaw=r["push_yaw"][i], unit=cfg.person == "arm",
            )
            for i in range(world_count)
        ]
    )
