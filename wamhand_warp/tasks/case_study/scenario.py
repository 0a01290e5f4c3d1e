"""The case study of the paper (section IV) as a timeline: grasp, quintic transport, pushes, table.

- 0 .. ``grasp.end`` (24 s): grasp (the keys are ``scenario.<table>.<key>``, :mod:`.scenario_cfg`). With ``grasp.closing`` (default) the hand starts open, the person
  holds the object (:func:`handover_wrench`), the fingers close until their pads detect it, then the
  normal forces are regulated to (5, 5, 10) N, spread 0, and the person lets go (8-10 s).
- ``motion.start`` .. ``motion.end`` (24 .. 40 s): the object moves by ``motion.displacement``
  (+0.3, 0, -0.5) m in the base frame with the quintic time law ``s = 10 u^3 - 15 u^4 + 6 u^5``; its
  orientation turns about one fixed world axis (axis-angle, same law, over the whole 24-40 s unless
  ``motion.rotation_end``) until its x axis is parallel to the world x axis.
- during the free motion a person pushes and pulls the handle (:mod:`.person`): by default a human
  arm whose hand target makes smooth seeded excursions and pulls the handle through an endpoint
  stiffness and damping (``person.model = "arm"``), or a pure force source, a sum of smooth bumps of force
  at ``person.handle_point`` (``person.model = "force"``; :func:`push_profile`, :func:`push_wrench`).
- at ``table.contact_time`` (about 32 s) the object meets the table (:func:`table_height_for_contact`)
  and is pressed on it to the end.

NumPy only; everything is vectorized over time and, where it matters, over worlds. Quaternions are
(x, y, z, w) like Warp. Poses are (..., 7): position (3) then quaternion (4).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

#: Phases returned by :func:`phase` (index = code).
PHASES = ("grasp", "move", "press", "hold")
PHASE_GRASP, PHASE_MOVE, PHASE_PRESS, PHASE_HOLD = range(4)

# The config lives in scenario_cfg.py, the person (pulses, force and arm models) in person.py;
# re-exported here for the callers.
from wamhand_warp.tasks.case_study.person import (  # noqa: E402, F401
    PushProfile,
    _as_pose7,
    bump,
    push_force,
    push_profile,
    push_wrench,
    stack_profiles,
)
from wamhand_warp.tasks.case_study.scenario_cfg import (  # noqa: E402, F401
    PERSON_DAMPING,
    PERSON_EXCURSION,
    PERSON_MODELS,
    PERSON_STIFFNESS,
    PUSH_SHAPES,
    GraspPhaseCfg,
    HandoverCfg,
    MotionCfg,
    MotionSegment,
    PersonCfg,
    PushCfg,
    PushPulse,
    PushShape,
    RandomizeCfg,
    ScenarioCfg,
    TableCfg,
)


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


def _segment_law(seg: MotionSegment, t, rotation: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(t), ds/dt [1/s], d2s/dt2 [1/s^2] of one segment (0 before, 1 after, zero rates outside); the
    turn's law (``rotation``) ends at the segment's ``rotation_end``."""
    t = np.asarray(t, dtype=np.float64)
    length = (seg.rotation_end_time if rotation else seg.end) - seg.start
    u = (t - seg.start) / length
    s, ds, dds = quintic(u)
    inside = (u > 0.0) & (u < 1.0)
    return s, np.where(inside, ds / length, 0.0), np.where(inside, dds / length**2, 0.0)


def planned_offset(cfg: ScenarioCfg, t) -> np.ndarray:
    """Planned object displacement from its start at time(s) ``t`` [m], base frame, shape t + (3,)."""
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros(t.shape + (3,))
    for seg in cfg.motion.resolved_segments():
        out = out + _segment_law(seg, t)[0][..., None] * np.asarray(seg.displacement, dtype=np.float64)
    return out


def phase(cfg: ScenarioCfg, t) -> np.ndarray:
    """Phase code per time (see PHASES): grasp before motion.start, move until the table contact,
    press until motion.end, hold after."""
    t = np.asarray(t, dtype=np.float64)
    out = np.full(t.shape, PHASE_HOLD, dtype=np.int32)
    out[t < cfg.motion.end] = PHASE_PRESS
    out[t < cfg.table.contact_time] = PHASE_MOVE
    out[t < cfg.motion.start] = PHASE_GRASP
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


_AXIS = {"x": (0, 1.0), "y": (1, 1.0), "z": (2, 1.0), "-x": (0, -1.0), "-y": (1, -1.0), "-z": (2, -1.0)}


def alignment_rotation(start_quat, object_axis: str = "x", world_axis: str = "x") -> tuple[np.ndarray, np.ndarray]:
    """Unit axis (..., 3) and angle (...) [rad] of the smallest world-frame rotation that turns the
    object's axis ``object_axis`` (a column of its rotation) parallel to the world axis ``world_axis``
    (the paper's rule: x onto x)."""
    col, sign = _AXIS[object_axis]
    x0 = sign * quat_to_matrix(start_quat)[..., :, col]
    k, ws = _AXIS[world_axis]
    ex = np.zeros(3)
    ex[k] = ws
    cross = np.cross(x0, ex)
    sin = np.linalg.norm(cross, axis=-1)
    cos = np.einsum("...i,i->...", x0, ex)
    angle = np.arctan2(sin, cos)
    safe = sin > 1e-12
    axis = np.where(safe[..., None], cross / np.where(safe, sin, 1.0)[..., None], np.array([0.0, 0.0, 1.0]))
    return axis, angle


def _segment_turn(seg: MotionSegment, q_start) -> tuple[np.ndarray, np.ndarray]:
    """Axis (..., 3) and angle (...) of a segment's turn from the orientation ``q_start`` (..., 4)."""
    lead = np.shape(q_start)[:-1]
    if seg.rotation == "align":
        return alignment_rotation(q_start, seg.object_axis, seg.world_axis)
    if seg.rotation == "axis_angle":
        a = np.asarray(seg.axis, dtype=np.float64)
        return np.broadcast_to(a / np.linalg.norm(a), lead + (3,)).copy(), np.full(lead, float(seg.angle))
    return np.broadcast_to(np.array([0.0, 0.0, 1.0]), lead + (3,)).copy(), np.zeros(lead)


def _turn_quat(axis: np.ndarray, angle) -> np.ndarray:
    half = 0.5 * np.asarray(angle)[..., None]
    return np.concatenate([axis * np.sin(half), np.cos(half)], -1)


def object_desired_pose(cfg: ScenarioCfg, t, start_pose) -> DesiredPose:
    """Desired object pose and its derivatives at time(s) ``t`` [s].

    ``start_pose``: the object's pose at the start of the motion, (..., 7) [p, q xyzw] or (..., 4, 4),
    world frame (a leading world axis gives one trajectory per world). ``t`` broadcasts against the
    leading shape, e.g. t (T, 1) with start_pose (W, 7) gives (T, W, ...). The segments
    (``motion.resolved_segments``) add up: position start + sum s_i(t) d_i; orientation
    q(t) = exp(s_n theta_n a_n) ... exp(s_1 theta_1 a_1) q0, each (a_i, theta_i) fixed from the
    orientation segment i starts with (:func:`_segment_turn`), so within a segment omega = ds/dt theta
    axis and alpha = d2s/dt2 theta axis (exact: segments do not overlap).
    """
    pose = _as_pose7(start_pose)
    p0, q0 = pose[..., :3], pose[..., 3:] / np.linalg.norm(pose[..., 3:], axis=-1, keepdims=True)
    position = velocity = acceleration = omega = alpha = None
    quat, q_seg = None, q0
    for seg in cfg.motion.resolved_segments():
        s, ds, dds = (x[..., None] for x in _segment_law(seg, t))
        so, dso, ddso = (x[..., None] for x in _segment_law(seg, t, rotation=True))
        d = np.asarray(seg.displacement, dtype=np.float64)
        axis, angle = _segment_turn(seg, q_seg)
        q_turn = _turn_quat(axis, so[..., 0] * angle)
        rate = axis * angle[..., None]
        position = p0 + s * d if position is None else position + s * d
        velocity = ds * d if velocity is None else velocity + ds * d
        acceleration = dds * d if acceleration is None else acceleration + dds * d
        omega = dso * rate if omega is None else omega + dso * rate
        alpha = ddso * rate if alpha is None else alpha + ddso * rate
        quat = quat_multiply(q_turn, q0 if quat is None else quat)
        q_seg = quat_multiply(_turn_quat(axis, angle), q_seg)  # the orientation the next segment starts with
    return DesiredPose(
        position=position,
        quaternion=quat,
        linear_velocity=np.broadcast_to(velocity, position.shape).copy(),
        angular_velocity=np.broadcast_to(omega, position.shape).copy(),
        linear_acceleration=np.broadcast_to(acceleration, position.shape).copy(),
        angular_acceleration=np.broadcast_to(alpha, position.shape).copy(),
    )



def planned_handle(cfg: ScenarioCfg, t, start_pose) -> tuple[np.ndarray, np.ndarray]:
    """Planned handle point position and velocity [m, m/s], world, on the desired object motion
    (:func:`object_desired_pose`; where the person's hand grabs it): p + R h, v + omega x R h.
    Shapes as ``object_desired_pose`` (t (T, 1) with start_pose (W, 7) gives (T, W, 3))."""
    d = object_desired_pose(cfg, t, start_pose)
    r = np.einsum("...ij,j->...i", quat_to_matrix(d.quaternion), np.asarray(cfg.person.handle_point, dtype=np.float64))
    return d.position + r, d.linear_velocity + np.cross(d.angular_velocity, r)


def case_study_start_rotation(yaw: float) -> np.ndarray:
    """Object rotation at t = 0 in the scene's convention (object frame = palm frame: z down) [3x3]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])


def table_height_for_contact(cfg: ScenarioCfg, object_start_z: float, object_half_height: float) -> float:
    """Table top height [m] at which the object's bottom (start z + s(t) dz - half height) meets the
    table at ``cfg.table.contact_time`` on the planned motion."""
    return float(object_start_z + float(planned_offset(cfg, cfg.table.contact_time)[2]) - object_half_height)


def contact_time(
    cfg: ScenarioCfg, table_height: float, object_start_z: float, object_half_height: float
) -> float:
    """First time [s] at which the planned object bottom reaches ``table_height`` (a scan of the motion,
    then bisection on the crossing); inf if it never does."""
    gap = object_start_z - object_half_height - table_height
    if gap <= 0:
        return float(cfg.motion.start)
    ts = np.linspace(cfg.motion.start, cfg.motion.end, 4001)
    below = planned_offset(cfg, ts)[:, 2] <= -gap
    if not below.any():
        return math.inf
    i = int(np.argmax(below))
    lo, hi = float(ts[i - 1]), float(ts[i])
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(planned_offset(cfg, mid)[2]) > -gap else (lo, mid)
    return 0.5 * (lo + hi)


def scene_for_scenario(cfg: ScenarioCfg, scene):
    """The ``SceneCfg`` of the case study: palm yaw = ``motion.initial_yaw`` and the table height
    (``cfg.table.height`` or, when None, the one giving contact at ``table.contact_time``, from the
    set-up IK's object height)."""
    from wamhand_warp.model import scene as scene_mod

    scene = dataclasses.replace(scene, palm_yaw=cfg.motion.initial_yaw)
    height = cfg.table.height
    if height is None:
        z0 = float(scene_mod.initial_configuration(scene).object_pose[2, 3])
        height = table_height_for_contact(cfg, z0, _half_height(scene))
    return dataclasses.replace(scene, table_height=height, table_tilt=tuple(float(a) for a in cfg.table.tilt),
                               table=bool(cfg.table.enabled),
                               closing_gap=float(cfg.grasp.closing_gap) if cfg.grasp.closing else 0.0)


def _half_height(scene) -> float:
    """How far the object's body reaches below its origin at the start [m] (object z points down)."""
    from wamhand_warp.model import object_shape

    return float(object_shape.bounds(scene)[1][2])


def handover_weight(cfg: ScenarioCfg, t, end=None) -> np.ndarray:
    """Share of the person's support at ``t``: 1 before ``handover.release``, a smooth ramp to 0 over it.
    ``end``: the ramp's end instead of ``release[1]``, broadcast with ``t`` (per world: (W,))."""
    lo, hi = cfg.handover.release
    hi = hi if end is None else np.asarray(end, dtype=np.float64)
    u = np.clip((np.asarray(t, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    return 1.0 - quintic(u)[0]


def handover_wrench(cfg: ScenarioCfg, t: float, object_pose, start_pose, object_twist, mass) -> np.ndarray:
    """The person's hand holding the object during the closing phase, (world_count, 6) [N, N m] world,
    about the object origin: its weight plus a critically damped spring to its start pose, scaled by
    :func:`handover_weight`. Zero without ``cfg.grasp.closing``.

    Args:
        object_pose, start_pose: (world_count, 7) [p, quat xyzw]; object_twist: (world_count, 6) [v, omega]
        world; mass: (world_count,) [kg].
    """
    pose = np.asarray(object_pose, dtype=np.float64)
    w = pose.shape[0]
    if not cfg.grasp.closing:
        return np.zeros((w, 6))
    share = float(handover_weight(cfg, t))
    if share <= 0.0:
        return np.zeros((w, 6))
    start = np.asarray(start_pose, dtype=np.float64)
    twist = np.asarray(object_twist, dtype=np.float64)
    m = np.broadcast_to(np.asarray(mass, dtype=np.float64), (w,))
    kp, kr = cfg.handover.stiffness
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
    push_amplitude_scale, push_yaw [rad], initial_object_yaw [rad], push_seed (the keys of the dict). Nominal in every world
    when ``cfg.randomize.enabled`` is False (and in world 0 with ``randomize.nominal_first``)."""
    if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
        raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
    w = world_count
    out = {
        "object_mass_scale": np.ones(w),
        "friction_scale": np.ones(w),
        "push_amplitude_scale": np.full(w, cfg.push.amplitude_scale),
        "push_yaw": np.full(w, cfg.push.yaw),
        "initial_object_yaw": np.full(w, cfg.motion.initial_yaw),
        "push_seed": np.full(w, cfg.push.seed, dtype=np.int64),
    }
    if not cfg.randomize.enabled:
        return out
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5CE7A410]))
    out["object_mass_scale"] = rng.uniform(*cfg.randomize.object_mass_scale_range, w)
    out["friction_scale"] = rng.uniform(*cfg.randomize.friction_scale_range, w)
    out["push_amplitude_scale"] = cfg.push.amplitude_scale * rng.uniform(*cfg.randomize.push_amplitude_scale_range, w)
    out["push_yaw"] = cfg.push.yaw + rng.uniform(*cfg.randomize.push_yaw_range, w)
    out["initial_object_yaw"] = cfg.motion.initial_yaw + rng.uniform(*cfg.randomize.object_yaw_offset_range, w)
    out["push_seed"] = rng.integers(0, 2**31 - 1, w, dtype=np.int64)
    if cfg.randomize.nominal_first:
        nominal = world_randomization(dataclasses.replace(cfg, randomize=dataclasses.replace(cfg.randomize, enabled=False)), 1, seed)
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
                yaw=r["push_yaw"][i], unit=cfg.person.model == "arm",
            )
            for i in range(world_count)
        ]
    )
