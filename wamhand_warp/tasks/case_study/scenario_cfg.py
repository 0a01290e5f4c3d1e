"""The case study's scenario config: :class:`ScenarioCfg` and its parts, one table each in ``config.toml``.

- ``scenario.grasp`` (:class:`GraspPhaseCfg`): the grasp phase (desired forces, spread, the closing of the hand);
- ``scenario.handover`` (:class:`HandoverCfg`): the person holding the object while the hand closes;
- ``scenario.motion`` (:class:`MotionCfg`): the quintic transport and the wrist's compliant axes;
- ``scenario.table`` (:class:`TableCfg`): when and where the object meets the table;
- ``scenario.person`` (:class:`PersonCfg`): who acts on the handle (a human arm or a force source);
- ``scenario.push`` (:class:`PushCfg`): the person's pulses, generated or given (:class:`PushPulse`);
- ``scenario.randomize`` (:class:`RandomizeCfg`): per-world randomized copies.

Owns the values and their checks only (the timeline is :mod:`.scenario`, the person's models
:mod:`.person`); imports nothing of the task, so that both import it without a circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Literal

from wamhand_warp.config import Bounds, check_fields

PUSH_SHAPES = ("raised_cosine", "min_jerk")
PushShape = Literal["raised_cosine", "min_jerk"]
PERSON_MODELS = ("arm", "force", "none")
#: Axis names of a rotation that aligns an object axis with a world axis (MotionSegment).
AXES = ("x", "y", "z", "-x", "-y", "-z")
Axis = Literal["x", "y", "z", "-x", "-y", "-z"]

#: Human arm endpoint stiffness [N/m]: ESTIMATE, inside the 100-800 N/m measured in posture
#: (Mussa-Ivaldi, Hogan & Bizzi 1985; Tsuji et al. 1995).
PERSON_STIFFNESS = 300.0
#: Human arm endpoint damping [N s/m]: ESTIMATE, inside the ~10-20 N s/m of Tsuji et al. 1995.
PERSON_DAMPING = 15.0
#: Peak excursion of the hand target per pulse [m]: calibrated (the paper gives no number). Measured
#: with the other defaults: held at 1, 1.5 and 2 cm (twist 0.9 / 1.0 / 3.6 deg); 2.5 cm twists the
#: object 6.6 deg, 3 cm 8.7 deg (README "What wamhand run does").
PERSON_EXCURSION = 0.02


def _default(name: str, cls):
    """The default of field ``name`` of dataclass ``cls``."""
    return cls.__dataclass_fields__[name].default


def _ordered(obj, *names: str) -> None:
    """Refuse a (low, high) field with low > high, naming it."""
    for name in names:
        lo, hi = getattr(obj, name)
        if lo > hi:
            raise ValueError(f"{name}: expected (low, high) with low <= high, got {getattr(obj, name)!r}")


@dataclass(kw_only=True, frozen=True)
class PushPulse:
    """One push or pull of the person on the handle: a smooth bump of force."""

    start: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")]
    """Start time [s], >= 0."""
    duration: Annotated[float, Bounds(gt=0.0, le=86400.0, unit="s")]
    """Length of the bump [s], > 0 (generated pulses: 0.8 .. 2 s)."""
    direction: Annotated[tuple[float, float, float], Bounds(unit="-")]
    """Direction of the force (or the hand's excursion) in the base frame, length 3, non-zero
    (normalized when used)."""
    peak_force: Annotated[float | None, Bounds(ge=0.0, le=500.0, unit="N")] = None
    """Force at the middle of the bump [N], >= 0 (a pull is a push along the opposite direction): the
    quantity of ``person.model = "force"``; refused with "arm"."""
    peak_excursion: Annotated[float | None, Bounds(ge=0.0, le=0.2, unit="m")] = None
    """Excursion of the person's hand target at the middle of the bump [m], in [0, 0.2]: the quantity of
    ``person.model = "arm"`` (the handle force emerges from it); refused with "force"."""

    def __post_init__(self) -> None:
        check_fields(self)
        if math.hypot(*self.direction) < 1e-9:
            raise ValueError(f"direction: expected a non-zero vector, got {self.direction!r}")
        if (self.peak_force is None) == (self.peak_excursion is None):
            raise ValueError("peak_force: expected one of peak_force [N] (person.model 'force') or peak_excursion [m] "
                             f"(person.model 'arm'), got {self.peak_force!r} and {self.peak_excursion!r}")  # fmt: skip


@dataclass(kw_only=True, frozen=True)
class GraspPhaseCfg:
    """The grasp phase: the forces regulated, and how the hand closes on the object."""

    end: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 24.0
    """End of the grasp phase (forces regulated, object lifted by nothing) [s], <= motion.start."""
    desired_normal_forces: Annotated[tuple[float, float, float], Bounds(gt=0.0, le=100.0, unit="N")] = (5.0, 5.0, 10.0)
    """Desired normal force per finger (finger 1, finger 2, thumb) [N], length 3, > 0; internal for
    the symmetric grasp (5 + 5 = 10)."""
    spread: Annotated[float, Bounds(ge=0.0, le=math.pi, unit="rad")] = 0.0
    """Spread of fingers 1 and 2, held during the whole task [rad] (the case study sets
    ``controller.clik.spread`` from it)."""
    closing: bool = True
    """Closing phase (paper: "a first phase in which the object is grasped"): the hand starts open by
    ``closing_gap`` while the person holds the object (``scenario.handover``), closes each finger at
    ``closing_rate`` until its pad detects contact, then regulates the grasp forces; the person lets go
    over ``handover.release``. False: the fingertips start on the object, squeezed."""
    closing_gap: Annotated[float, Bounds(ge=0.0, le=0.6, unit="rad")] = 0.25
    """Inner-joint opening of the hand at t = 0 with ``closing`` [rad] (~2 cm at the pads)."""
    closing_start: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 0.5
    """Time the fingers start closing [s], >= 0, <= end."""
    closing_rate: Annotated[float, Bounds(gt=0.0, le=5.0, unit="rad/s")] = 2.44
    """Closing speed of the inner joints [rad/s], > 0: the real hand's, 140 deg open to closed in 1.0 s
    (Barrett BH8-280 specification sheet: finger open to closed in 1.0 s). The first-contact
    force this gives is in README "What wamhand run does"."""

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.closing_start <= self.end:
            raise ValueError(f"closing_start: expected <= grasp.end = {self.end:g} s, got {self.closing_start!r}")


@dataclass(kw_only=True, frozen=True)
class HandoverCfg:
    """The person's hand holding the object while the hand closes (with ``grasp.closing``)."""

    release: Annotated[tuple[float, float], Bounds(ge=0.0, le=86400.0, unit="s")] = (8.0, 10.0)
    """The person's support ramps from full to zero over this window [s] (low < high <= grasp.end)."""
    stiffness: Annotated[tuple[float, float], Bounds(ge=0.0, le=1e5)] = (300.0, 3.0)
    """The person's hand holding the object: translational [N/m] and rotational [N m/rad] stiffness
    about its start pose (critically damped for a 0.3 kg box). ESTIMATE."""
    release_jitter: Annotated[float, Bounds(ge=0.0, le=10.0, unit="s")] = 0.5
    """Half-width [s] of the uniform draw of the let-go end (``release[1]``) in a sweep replicate that
    varies the hand-over (``--vary handover``): a person lets go a little faster or slower each time.
    ESTIMATE (the paper gives no number). A plain run uses ``release`` as given."""

    def __post_init__(self) -> None:
        check_fields(self)
        _ordered(self, "release")


@dataclass(kw_only=True, frozen=True)
class MotionSegment:
    """One piece of the transport: from ``start`` to ``end`` the object moves by ``displacement`` and
    turns by ``rotation``, both on the quintic time law (zero velocity and acceleration at both ends);
    between segments it holds its pose."""

    start: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")]
    """Start of the segment [s]."""
    end: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")]
    """End of the segment [s], > start."""
    displacement: Annotated[tuple[float, float, float], Bounds(ge=-2.0, le=2.0, unit="m")] = (0.0, 0.0, 0.0)
    """Displacement of the object over the segment, base frame (x, y, z) [m]."""
    rotation: Literal["none", "axis_angle", "align"] = "none"
    """The segment's turn: "none", "axis_angle" (``angle`` about the base-frame ``axis``) or "align" (the
    smallest turn that makes the object's axis ``object_axis`` parallel to the world axis
    ``world_axis``, from the orientation the segment starts with; the paper's rule: x onto x)."""
    axis: Annotated[tuple[float, float, float], Bounds(ge=-1.0, le=1.0, unit="-")] = (0.0, 0.0, 1.0)
    """Rotation axis of "axis_angle", base frame, non-zero (normalized)."""
    angle: Annotated[float, Bounds(ge=-2 * math.pi, le=2 * math.pi, unit="rad")] = 0.0
    """Rotation angle of "axis_angle" [rad] (right hand about ``axis``)."""
    object_axis: Axis = "x"
    """The object's axis "align" turns (object frame): x, y, z, -x, -y or -z."""
    world_axis: Axis = "x"
    """The world axis "align" turns it onto: x, y, z, -x, -y or -z."""
    rotation_end: Annotated[float | None, Bounds(ge=0.0, le=86400.0, unit="s")] = None
    """End of the turn's time law [s], in (start, end]; None: ``end``."""

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.end > self.start:
            raise ValueError(f"end: expected > start = {self.start:g} s, got {self.end!r}")
        if self.rotation_end is not None and not (self.start < self.rotation_end <= self.end):
            raise ValueError(f"rotation_end: expected in ({self.start:g}, {self.end:g}] s or None, got {self.rotation_end!r}")
        if self.rotation == "axis_angle" and math.hypot(*self.axis) < 1e-9:
            raise ValueError(f"axis: expected a non-zero vector with rotation = 'axis_angle', got {self.axis!r}")

    @property
    def rotation_end_time(self) -> float:
        return float(self.end if self.rotation_end is None else self.rotation_end)


@dataclass(kw_only=True, frozen=True)
class MotionCfg:
    """The transport: a quintic time law on the object's position and orientation."""

    start: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 24.0
    """Start of the object motion [s]."""
    end: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 40.0
    """End of the object motion [s], > start."""
    displacement: Annotated[tuple[float, float, float], Bounds(ge=-2.0, le=2.0, unit="m")] = (0.3, 0.0, -0.5)
    """Object displacement over the motion, base frame (x, y, z) [m], length 3."""
    initial_yaw: Annotated[float, Bounds(ge=-math.pi, le=math.pi, unit="rad")] = 0.35
    """Yaw of the object (and palm) about world z at t = 0 [rad] (ESTIMATE: the paper shows a rotated
    start, Fig. 4a); the motion turns it so that the object's x axis ends parallel to world x.
    :func:`~wamhand_warp.tasks.case_study.scenario.scene_for_scenario` copies it into ``SceneCfg.palm_yaw``."""
    rotation_end: Annotated[float | None, Bounds(ge=0.0, le=86400.0, unit="s")] = None
    """End of the orientation's quintic [s], in (start, end]; None: ``end``, as printed (the turn to
    world x runs over the whole quintic, 24-40 s, so it goes on while the object is pressed on the
    table). ``table.contact_time`` (32.0) ends it at the table contact instead."""
    wrist_selection: Annotated[tuple[float, float, float, float, float, float], Bounds(ge=0.0, le=1.0, unit="-")] = (
        1.0, 0.0, 1.0, 1.0, 0.0, 1.0)
    """Wrist impedance selection per base axis (x, y, z, rx, ry, rz): 1 compliant (the measured wrench
    drives the filter), 0 non-compliant; the paper: stiff along and about y."""
    segments: tuple[MotionSegment, ...] | None = None
    """The transport as segments (an array of tables in TOML, keys ``segments[].*``: start, end,
    displacement, rotation, ...), in time order, not overlapping, within start .. end; None: one segment, start to
    end, ``displacement``, turning the object's x onto world x until ``rotation_end`` (the paper's)."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.rotation_end is not None and not (self.start < self.rotation_end <= self.end):
            raise ValueError(f"rotation_end: expected in ({self.start}, {self.end}] s or None, got {self.rotation_end!r}")
        if any(v not in (0, 1) for v in self.wrist_selection):
            raise ValueError(f"wrist_selection: expected 6 entries of 0 or 1, got {self.wrist_selection!r}")
        if self.segments is not None:
            if not isinstance(self.segments, tuple) or not all(isinstance(g, MotionSegment) for g in self.segments):
                raise ValueError(f"segments: expected a tuple of MotionSegment, got {self.segments!r}")
            if not self.segments:
                raise ValueError("segments: expected at least one segment (or none: the default transport)")
            last = self.start
            for i, g in enumerate(self.segments):
                if g.start < last - 1e-12:
                    raise ValueError(f"segments[{i}].start: expected >= {last:g} s (motion.start or the previous "
                                     f"segment's end: in time order, no overlap), got {g.start:g}")  # fmt: skip
                last = g.end
            if last > self.end + 1e-12:
                raise ValueError(f"segments[{len(self.segments) - 1}].end: expected <= motion.end = {self.end:g} s, got {last:g}")

    def resolved_segments(self) -> tuple[MotionSegment, ...]:
        """The segments the transport runs: ``segments``, or the paper's one."""
        if self.segments is not None:
            return self.segments
        return (MotionSegment(start=self.start, end=self.end, displacement=self.displacement, rotation="align",
                              object_axis="x", world_axis="x", rotation_end=self.rotation_end),)  # fmt: skip

    @property
    def rotation_end_time(self) -> float:
        """End of the orientation's time law [s]."""
        return float(self.end if self.rotation_end is None else self.rotation_end)


@dataclass(kw_only=True, frozen=True)
class TableCfg:
    """The table the object is pressed on at the end of the motion."""

    contact_time: Annotated[float, Bounds(ge=0.0, le=86400.0, unit="s")] = 32.0
    """Time at which the object's bottom reaches the table top [s], in (motion.start, motion.end]
    (the paper: "around 32 s")."""
    height: Annotated[float | None, Bounds(gt=0.0, le=3.0, unit="m")] = None
    """Table top height [m]; None: :func:`~wamhand_warp.tasks.case_study.scenario.table_height_for_contact`
    chooses it for ``contact_time``."""
    enabled: bool = True
    """There is a table; false: none (its geom stays in the model without collisions and unseen, the
    object is carried in free space). Its pose: ``height`` and ``tilt`` here, ``scene.table_center_xy``
    and ``scene.table_size``; its friction: ``scene.table_friction``."""
    tilt: Annotated[tuple[float, float], Bounds(ge=-0.2, le=0.2, unit="rad")] = (0.0, 0.0)
    """Tilt of the table top about the base x and y axes [rad], length 2, each in [-0.2, 0.2] (the paper
    blames its steady orientation error on a surface "not either perfectly horizontal or planar").
    The top still passes through (table centre, table height). Default flat: the paper gives no
    number for the error it shows, so no tilt is chosen to reproduce it."""

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(kw_only=True, frozen=True)
class PersonCfg:
    """Who acts on the object's handle during the free motion."""

    model: Literal["arm", "force", "none"] = "arm"
    """How the person acts on the handle, one of "arm", "force", "none" (nobody: no pushes). "arm" (default): the person's hand
    is a target making smooth seeded excursions (the pulses' timing and directions, peak
    ``excursion``) and pulls the handle through a human endpoint stiffness and damping
    (``stiffness``, ``damping``): the handle force emerges from the robot's compliance. "force":
    the pulses are forces at the handle (``push.force_range``), a pure force source that bypasses the
    wrist compliance (the grasp carries the whole handle wrench). Explicit ``push.pulses`` take the
    model's quantity: ``peak_excursion`` (metres) with "arm", ``peak_force`` (newtons) with "force"."""
    stiffness: Annotated[float, Bounds(ge=10.0, le=5000.0, unit="N/m")] = PERSON_STIFFNESS
    """Human arm endpoint stiffness [N/m], in [10, 5000] (ESTIMATE 300: posture stiffness is about
    100-800 N/m, Mussa-Ivaldi, Hogan & Bizzi 1985; Tsuji et al. 1995; sweep: person_stiffness)."""
    damping: Annotated[float, Bounds(ge=0.0, le=200.0, unit="N s/m")] = PERSON_DAMPING
    """Human arm endpoint damping [N s/m], in [0, 200] (ESTIMATE 15: ~10-20 N s/m, Tsuji et al. 1995)."""
    excursion: Annotated[float, Bounds(ge=0.0, le=0.2, unit="m")] = PERSON_EXCURSION
    """Peak excursion of the person's hand target per pulse [m], in [0, 0.2] (calibrated 0.02: the paper
    gives no number; the object is held at 1-2 cm and twists past 5 deg from 2.5 cm, README "What
    wamhand run does"; sweep: person_excursion). Times ``push.axis_scale`` and ``push.amplitude_scale``."""
    handle_point: Annotated[tuple[float, float, float], Bounds(ge=-1.0, le=1.0, unit="m")] = (0.085, 0.0, 0.0)
    """Where the person's force acts, object frame [m], length 3 (default: the middle of the handle bar
    of the default scene, half the 0.1 m box + handle_offset 0.035)."""

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(kw_only=True, frozen=True)
class PushCfg:
    """The person's pulses: generated from a seed, or given; scaled and turned as a whole."""

    enabled: bool = True
    """Apply the person's pushes; False: no disturbance."""
    pulses: tuple[PushPulse, ...] | None = None
    """Explicit pulses ([[scenario.push.pulses]] tables in TOML); None: generated
    (:func:`~wamhand_warp.tasks.case_study.person.push_profile`)."""
    seed: Annotated[int, Bounds(ge=0, lt=2**63)] = 0
    """Seed of the generated pulses, >= 0."""
    count: Annotated[int, Bounds(ge=0, le=10000)] = 6
    """Number of generated pulses, >= 0; they cycle through +-x, +-y, +-z (seeded order) so 6 cover
    the compliant x/z and the stiff y axis, pushes and pulls."""
    window: Annotated[tuple[float, float], Bounds(ge=0.0, le=86400.0, unit="s")] = (24.5, 31.5)
    """Time window of the generated pulses [s], inside the free motion (before the table contact);
    split into ``count`` equal slots, one pulse per slot."""
    duration_range: Annotated[tuple[float, float], Bounds(gt=0.0, le=86400.0, unit="s")] = (0.8, 2.0)
    """Duration of a generated pulse [s], > 0 (clipped to the slot length)."""
    force_range: Annotated[tuple[float, float], Bounds(ge=0.0, le=500.0, unit="N")] = (3.0, 8.0)
    """Peak force of a generated pulse [N], >= 0 (ESTIMATE: a person's gentle push, Fig. 5). The grasp
    holds the object by friction: with 5 + 5 + 10 N of squeeze and mu = 0.8 it carries ~16 N
    tangentially, of which the object's weight takes 3 N; 15 N pushes along the pads slide it out."""
    axis_scale: Annotated[tuple[float, float, float], Bounds(ge=0.0, le=100.0, unit="x")] = (1.0, 1.0, 1.0)
    """Factor on a generated pulse's peak force by its dominant base axis (x, y, z), >= 0. Default 1 on
    every axis: the person pushes and pulls along all of them, the compliant x and z included, at the
    same magnitudes. Note: a vertical push on the handle (0.085 m off the centre) twists the object
    about the grasp axis, where this fingertip grasp is weakest (fingers 1 and 2 at +-25 mm: ~0.2 N m at
    mu = 0.8 and 5 N each); (1, 1, 0.3) keeps vertical pushes under ~2.5 N."""
    direction_jitter: Annotated[float, Bounds(ge=0.0, le=math.pi / 2, unit="rad")] = 0.15
    """Random tilt of a generated pulse's direction away from its axis [rad], >= 0."""
    shape: PushShape = "raised_cosine"
    """Bump shape: "raised_cosine" ``(1 - cos 2 pi u)/2`` or "min_jerk" ``64 u^3 (1 - u)^3``; both
    start and end with zero force and zero force rate."""
    amplitude_scale: Annotated[float, Bounds(ge=0.0, le=100.0, unit="x")] = 1.0
    """Factor on every pulse's peak force (generated or explicit), >= 0 (sweep: push_amplitude)."""
    yaw: Annotated[float, Bounds(ge=-2 * math.pi, le=2 * math.pi, unit="rad")] = 0.0
    """Rotation of every pulse's direction about base z [rad] (sweep: push_yaw)."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.pulses is not None:
            if not isinstance(self.pulses, tuple) or not all(isinstance(p, PushPulse) for p in self.pulses):
                raise ValueError(f"pulses: expected a tuple of PushPulse, got {self.pulses!r}")
        if self.window[1] <= self.window[0] and self.count > 0:
            raise ValueError(f"window: expected low < high, got {self.window!r}")
        _ordered(self, "window", "duration_range", "force_range")


@dataclass(kw_only=True, frozen=True)
class RandomizeCfg:
    """Per-world randomized copies of ``wamhand run --world-count N``
    (:func:`~wamhand_warp.tasks.case_study.scenario.world_randomization`)."""

    enabled: bool = False
    """Randomize the worlds; False: every world is the nominal case study."""
    nominal_first: bool = True
    """With ``enabled``, world 0 keeps the nominal values (a reference run)."""
    object_mass_scale_range: Annotated[tuple[float, float], Bounds(gt=0.0, le=100.0, unit="x")] = (0.7, 1.3)
    """Factor on ``SceneCfg.object_mass`` per world, (low, high), > 0."""
    friction_scale_range: Annotated[tuple[float, float], Bounds(gt=0.0, le=100.0, unit="x")] = (0.75, 1.25)
    """Factor on ``SceneCfg.friction`` per world, (low, high), > 0."""
    push_amplitude_scale_range: Annotated[tuple[float, float], Bounds(ge=0.0, le=100.0, unit="x")] = (0.5, 1.5)
    """Factor on the pulses' peak forces per world, (low, high), >= 0."""
    push_yaw_range: Annotated[tuple[float, float], Bounds(ge=-math.pi, le=math.pi, unit="rad")] = (-0.5, 0.5)
    """Offset of ``push.yaw`` per world [rad], (low, high)."""
    object_yaw_offset_range: Annotated[tuple[float, float], Bounds(ge=-math.pi, le=math.pi, unit="rad")] = (-0.1, 0.1)
    """Offset of ``motion.initial_yaw`` per world [rad], (low, high)."""

    def __post_init__(self) -> None:
        check_fields(self)
        _ordered(self, "object_mass_scale_range", "friction_scale_range", "push_amplitude_scale_range",
                 "push_yaw_range", "object_yaw_offset_range")  # fmt: skip


@dataclass(kw_only=True, frozen=True)
class ScenarioCfg:
    """Timeline of the paper's case study; defaults are the paper's numbers (ESTIMATE where marked)."""

    duration: Annotated[float, Bounds(gt=0.0, le=86400.0, unit="s")] = 40.0
    """Simulated time of the case study [s], >= motion.end."""
    grasp: GraspPhaseCfg = field(default_factory=GraspPhaseCfg)
    handover: HandoverCfg = field(default_factory=HandoverCfg)
    motion: MotionCfg = field(default_factory=MotionCfg)
    table: TableCfg = field(default_factory=TableCfg)
    person: PersonCfg = field(default_factory=PersonCfg)
    push: PushCfg = field(default_factory=PushCfg)
    randomize: RandomizeCfg = field(default_factory=RandomizeCfg)

    def __post_init__(self) -> None:
        check_fields(self)
        g, m = self.grasp, self.motion
        if not (g.end <= m.start < m.end <= self.duration):
            raise ValueError("motion.start: expected grasp.end <= motion.start < motion.end <= duration, got "
                             f"{g.end}, {m.start}, {m.end}, {self.duration}")  # fmt: skip
        if not (m.start < self.table.contact_time <= m.end):
            raise ValueError(f"table.contact_time: expected in ({m.start}, {m.end}] s, got {self.table.contact_time!r}")
        if g.closing and not (self.handover.release[0] < self.handover.release[1] <= g.end):
            raise ValueError(f"handover.release: expected low < high <= grasp.end, got {self.handover.release!r}")
        model = getattr(self.person, "model", None)
        for i, p in enumerate(getattr(self.push, "pulses", None) or ()):
            if model == "arm" and p.peak_force is not None:
                raise ValueError(f"push.pulses[{i}].peak_force: a force [N], but person.model = 'arm' moves the person's "
                                 f"hand: give peak_excursion [m] (or set person.model = 'force')")  # fmt: skip
            if model == "force" and p.peak_excursion is not None:
                raise ValueError(f"push.pulses[{i}].peak_excursion: an excursion [m], but person.model = 'force' applies "
                                 f"forces: give peak_force [N] (or set person.model = 'arm')")  # fmt: skip
        push, person = self.push, self.person
        if model == "arm" and isinstance(push, PushCfg) and tuple(push.force_range) != _default("force_range", PushCfg):
            raise ValueError(f"push.force_range: forces [N] of generated pulses, not used by person.model = 'arm' (its "
                             f"pulses are hand excursions, person.excursion [m]), got {tuple(push.force_range)!r}; "
                             "set person.model = 'force' or leave it")  # fmt: skip
        if model == "force" and isinstance(person, PersonCfg):
            for name in ("excursion", "stiffness", "damping"):
                if getattr(person, name) != _default(name, PersonCfg):
                    raise ValueError(f"person.{name}: a parameter of the person's arm, not used by person.model = "
                                     f"'force', got {getattr(person, name)!r}; set person.model = 'arm' or leave it")  # fmt: skip
        if model == "arm" and self.push.pulses and self.person.excursion <= 0.0:
            raise ValueError("person.excursion: expected > 0 with explicit arm pulses (it scales their peak_excursion "
                             "in a sweep of person_excursion), got 0")  # fmt: skip


__all__ = ["AXES", "GraspPhaseCfg", "HandoverCfg", "MotionCfg", "MotionSegment", "PersonCfg", "PushCfg", "PushPulse", "RandomizeCfg",
           "ScenarioCfg", "TableCfg"]  # fmt: skip
