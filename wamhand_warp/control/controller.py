"""The controller of Fig. 1 (section III): wrist impedance on the arm, force-controlled fingers on the hand.

:class:`ArmHandController` wires the per-world blocks together, all worlds in one launch per block:

* **Arm loop** (``arm_rate_hz``, 500 Hz): F/T reading (sensing frame) -> ``h_h`` in world components
  (the sensing frame has W's origin and axes, W from the FK of the measured arm joints) ->
  ``h_h - h_comp`` (:class:`HandModel`, (25) "static" or the full form) -> :class:`WristImpedance`
  (23)-(24) -> wrist reference ``p_r, Q_r, v_r, a_r`` (world) -> arm frame 0 -> :class:`Clik` (27).
* **Hand loop** (``hand_rate_hz``, 100 Hz): tactile normal forces -> :class:`GraspModel` (internal
  part ``n_i . f_cI,i``) -> :class:`FingerPlanner` (22) -> fingertip references along the normals
  ``s_r = n_j . r_s,j + x_d`` (W components) -> the finger part of :class:`Clik`.

Clocks: :meth:`ArmHandController.step` runs every physics step with the simulation time; each loop
fires when its period has elapsed (the decision is made on the host from that time). Bound to the
engine's clock array (:meth:`ArmHandController.bind`, as the run loop does), every launch of a tick
reads the time from that array and is recorded once and replayed (no argument packing, no host
write per tick; :meth:`is_graphable`). The CLIK
is a single kernel over the stacked 10-joint arm + finger task, so it is integrated at the arm rate
with the finger references held between hand ticks (zero-order hold of ``x_d, nu, nu_dot``); the
published ``hand_q_ref`` is refreshed only at hand ticks (the hand pucks' 100 Hz), ``arm_q_ref`` /
``arm_qd_ref`` at arm ticks.

Contacts (:mod:`wamhand_warp.kernels.tactile`), from sensors only: each fingertip pad's frame is the
forward kinematics of the measured hand joints on W (itself the FK of the measured arm joints); the
point is the pad's centre of pressure and, with ``contact_normals="tactile"``, the normal the pad's
surface normal there (force-weighted mean of the cell normals), for pads whose estimated force is
>= ``normal_force_threshold``. Otherwise the nominal contact point of the initial grasp (fingertip
frame-4 origin at ``initial_hand_q``, held in W) and the nominal normal: the case study's fingers 1
and 2 oppose the thumb, ``n_1 = n_2 = -n_3 = unit(p_3 - (p_1 + p_2)/2)`` projected on W's x-y plane
(from the finger into the object). The CLIK's finger task directions are the nominal normals. The object reference point for the grasp
matrix is the mean of the contact points (the null space of ``G`` does not depend on it). ``h_comp``
uses ``f_c,i = f_n,i n_i`` (tangential forces are not measured: the object's weight, carried by
friction, stays in ``h_h - h_comp``) and zero finger accelerations (the hand encoders give no
acceleration).

Kernels: :mod:`wamhand_warp.kernels.controller`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Annotated, ClassVar, Literal

import numpy as np
import warp as wp

from wamhand_warp.config import Bounds, Derived, check_fields
from wamhand_warp.model import robot
from wamhand_warp.control.clik import Clik, ClikCfg, finger_kinematics
from wamhand_warp.control.grasp import GraspCfg, GraspModel
from wamhand_warp.control.hand_model import HandModel, HandModelCfg
from wamhand_warp.control.impedance import WristImpedance, WristImpedanceCfg
from wamhand_warp.control.planner import FingerPlanner, FingerPlannerCfg
from wamhand_warp.control.desired import DesiredWrist  # noqa: F401  (part of this module's API)
from wamhand_warp.runtime.capture import capturing
from wamhand_warp.kernels.tactile import estimate_pad_contacts_kernel
from wamhand_warp.kernels.controller import (
    copy_rows_kernel,
    finger_reference_kernel,
    rotate_wrist_wrench_kernel,
    world_to_base_kernel,
)

__all__ = ["ArmHandController", "ControllerCfg", "DesiredWrist", "H_COMP_MODES"]

H_COMP_MODES = ("off", "static", "full")
HCompMode = Literal["off", "static", "full"]
#: Wrist impedance of the case study (the paper gives no numbers): compliant along x and z, K_p 30 N/m,
#: *calibrated*: the plan goes 0.25 m into the table and 0.14 m along x on it, so K_p sets the press
#: (7.5 N) and the drag (4.2 N, under the table's friction: the object does not slide), whose moment
#: about base y pitches the palm through the WAM's wrist servo and turns the object about the grasp
#: axis. Measured (pushes off, in-hand rotation in the table phase): 0.71 deg at 25 N/m, 0.90 at 30,
#: 1.09 at 35, 1.38 at 40 (< 1 deg holds for K_p <= ~32 N/m; the least grasp margin in that run is
#: +0.04 at 30 N/m, -0.03 at 25); the default run (pushes on) holds for
#: K_p 15-40 N/m (twist 4.7 / 4.0 / 3.8 / 3.3 deg at 15 / 25 / 30 / 40). About x and z 5 N m/rad
#: (ESTIMATE: a fingertip grasp resists < 1 N m of twist); critically damped; y (along and about) is
#: stiff through the selection, its gains are unused.
CASE_STUDY_IMPEDANCE = {
    "mass": (4.0, 4.0, 4.0, 0.2, 0.2, 0.2),
    "damping": (21.9, 80.0, 21.9, 2.0, 3.6, 2.0),
    "stiffness_p": (30.0, 400.0, 30.0),
    "stiffness_o": (5.0, 20.0, 5.0),
}
_FINGERS = robot.FINGER_COUNT
#: Default arm base (DH frame 0) pose in the world [px, py, pz, qx, qy, qz, qw]: SceneCfg's upright base.
_DEFAULT_BASE = (0.0, 0.0, 0.8, 0.0, 0.0, 0.0, 1.0)


# --------------------------------------------------------------------------------------------------
# config
# --------------------------------------------------------------------------------------------------


def _period_matches(rate_hz: float, dt: float) -> bool:
    return abs(dt * rate_hz - 1.0) <= 1e-9


@dataclass(kw_only=True, frozen=True)
class ControllerCfg:
    """Configuration of :class:`ArmHandController`: the blocks' configs plus the loop rates.

    The blocks' ``dt`` must equal the period of their loop: ``impedance.dt`` and ``clik.dt`` =
    ``1/arm_rate_hz``, ``planner.dt`` = ``1/hand_rate_hz``.
    """

    DERIVED_KEYS: ClassVar[dict[str, Derived]] = {
        "hand_model.compensation": Derived("h_comp_mode", "the controller"),
        "hand_model.with_matrices": Derived(None, "the controller", "False: its loop needs h_comp and g only"),
    }
    """Keys of the blocks that the controller sets itself (not user keys, see :mod:`wamhand_warp.config`)."""

    grasp: GraspCfg = field(default_factory=GraspCfg)
    """Nominal grasp and desired normal forces (default 5, 5, 10 N)."""
    planner: FingerPlannerCfg = field(default_factory=FingerPlannerCfg)
    """Finger planner (22) gains, per finger."""
    impedance: WristImpedanceCfg = field(default_factory=lambda: WristImpedanceCfg(**CASE_STUDY_IMPEDANCE))
    """Wrist impedance (23)-(24) gains and selection vector."""
    clik: ClikCfg = field(default_factory=ClikCfg)
    """Second-order CLIK (27) gains."""
    hand_model: HandModelCfg = field(default_factory=lambda: HandModelCfg(with_matrices=False))
    """Hand model used for h_comp (its ``compensation`` is ``h_comp_mode``; it never builds B and C)."""
    arm_rate_hz: Annotated[float, Bounds(gt=0.0, le=1e4, unit="Hz")] = 500.0
    """Rate of the arm loop (F/T, impedance, CLIK) [Hz], > 0."""
    hand_rate_hz: Annotated[float, Bounds(gt=0.0, le=1e4, unit="Hz")] = 100.0
    """Rate of the hand loop (grasp model, planner, hand references) [Hz], > 0, <= arm_rate_hz."""
    h_comp_mode: HCompMode = "static"
    """Wrist compensation of the hand's own dynamics in the measured wrench: "off" (none: the impedance
    filter sees the tared F/T wrench, hand dynamics included), "static" (eq. (25), what the paper used)
    or "full" (ERRATA item 6)."""
    force_regulation: bool = True
    """Internal-force regulation (grasp block (20)-(21) + finger planner (22)) drives the fingers; false:
    off, once the grasp has closed each finger's puck holds the constant inner-joint torque
    ``fixed_finger_torque`` (torque mode, no force feedback; the outer link coupled at a third)."""
    fixed_finger_torque: Annotated[tuple[float, float, float], Bounds(ge=0.0, le=robot.HAND_TORQUE_LIMIT, unit="N m")] = (0.41, 0.41, 0.82)
    """Inner-joint torques of finger 1, finger 2, thumb with ``force_regulation`` off [N m], in [0, 4.6]
    (the puck's limit). Default: ``J^T f`` of the desired 5 / 5 / 10 N at the planned contact of the
    default grasp (0.0822 m of pad travel per rad of inner joint, outer coupled; ESTIMATE: the outer
    servo shares the load, so the forces that result are measured, not assumed)."""
    normal_force_threshold: Annotated[float, Bounds(ge=0.0, le=100.0, unit="N")] = 0.2
    """Tactile force [N] from which a pad's centroid is used as contact point, >= 0."""
    contact_normals: Literal["tactile", "nominal"] = "tactile"
    """Contact normals of the grasp block and h_comp: "tactile" (the pad's surface normal at the centre
    of pressure, from the pressure distribution and the encoders' forward kinematics) or "nominal"
    (the initial grasp's normals held in W). The CLIK's finger task directions stay nominal either way."""

    def __post_init__(self) -> None:
        for name, typ in (("grasp", GraspCfg), ("planner", FingerPlannerCfg), ("impedance", WristImpedanceCfg),
                          ("clik", ClikCfg), ("hand_model", HandModelCfg)):  # fmt: skip
            val = getattr(self, name)
            if not isinstance(val, typ):
                raise ValueError(f"{name}: expected a {typ.__name__}, got {type(val).__name__}")
        check_fields(self)
        if self.hand_rate_hz > self.arm_rate_hz:
            raise ValueError(
                f"hand_rate_hz: expected <= arm_rate_hz = {self.arm_rate_hz} Hz, got {self.hand_rate_hz!r}"
            )
        for name, rate_name in (("impedance", "arm_rate_hz"), ("clik", "arm_rate_hz"), ("planner", "hand_rate_hz")):
            dt, rate = getattr(self, name).dt, getattr(self, rate_name)
            if not _period_matches(rate, dt):
                raise ValueError(f"{name}.dt: expected 1/{rate_name} = {1.0 / rate:g} s, got {dt!r}")


# --------------------------------------------------------------------------------------------------
# runtime
# --------------------------------------------------------------------------------------------------


class ArmHandController:
    """Batched arm + hand controller of Fig. 1; see the module docstring for the data flow.

    Args:
        cfg: configuration.
        world_count: number of worlds.
        device: Warp device.
        initial_arm_q: (world_count, 7) or (7,) [rad], the measured arm joints at start (CLIK state).
        initial_hand_q: (8,) or (world_count, 8) [rad], the hand joints of the initial grasp (contact):
            define the rest tip positions ``r_s,j`` (x_s = 0), the nominal contact points and normals.
        initial_hand_q_ref: optional (8,) or (world_count, 8), the servo references in force at start
            (the scene's initial squeeze). When given, the planner starts at the displacement of that
            squeeze along the normals (with the integral set so that ``x_f = x_d``) and the CLIK's
            finger state from it, so the grasp is not released at hand-over (bumpless start).
        base_pose: (7,) or (world_count, 7) [p, quat xyzw], arm frame 0 in the world; default the
            scene's upright base at (0, 0, 0.8).

    Outputs (``wp.array`` float32, overwritten by :meth:`step`; bind once): ``arm_q_ref``,
    ``arm_qd_ref`` (world_count, 7), ``hand_q_ref`` (world_count, 8) in ``robot.HAND_JOINT_NAMES``
    order (outer = inner/3, spread = ``cfg.clik.spread``), for ``NewtonEngine.set_references``.
    Intermediate arrays (bindable for logging): ``h_h``, ``h_comp`` (world_count, 6) world;
    ``contact_point``, ``contact_normal`` (world_count, 3) vec3 world; ``grasp``, ``planner``,
    ``impedance``, ``clik``, ``hand_model``: the blocks.
    """

    def __init__(
        self,
        cfg: ControllerCfg,
        world_count: int,
        *,
        device=None,
        initial_arm_q=None,
        initial_hand_q=None,
        initial_hand_q_ref=None,
        base_pose=None,
    ) -> None:
        if not isinstance(cfg, ControllerCfg):
            raise TypeError(f"cfg: expected ControllerCfg, got {type(cfg).__name__}")
        if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
        self.cfg = cfg
        self.world_count = w = world_count
        self.device = d = wp.get_device(device)

        def rows(name, value, n):
            if value is None:
                raise ValueError(f"{name}: required, got None")
            a = np.asarray(value, dtype=np.float64)
            if a.shape == (n,):
                a = np.broadcast_to(a, (w, n))
            if a.shape != (w, n):
                raise ValueError(f"{name}: expected shape ({n},) or ({w}, {n}), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: expected finite values")
            return np.ascontiguousarray(a)

        arm_q0 = rows("initial_arm_q", initial_arm_q, robot.ARM_DOF_COUNT)
        hand_q0 = rows("initial_hand_q", initial_hand_q, robot.HAND_DOF_COUNT)
        hand_ref0 = None if initial_hand_q_ref is None else rows("initial_hand_q_ref", initial_hand_q_ref, robot.HAND_DOF_COUNT)
        base = rows("base_pose", _DEFAULT_BASE if base_pose is None else base_pose, 7).copy()
        base[:, 3:] /= np.linalg.norm(base[:, 3:], axis=1, keepdims=True)

        # Blocks.
        self.grasp = GraspModel(cfg.grasp, w, device=d)
        self.planner = FingerPlanner(cfg.planner, w, device=d)
        self.impedance = WristImpedance(cfg.impedance, w, device=d)
        self.clik = Clik(cfg.clik, w, device=d)
        hm_cfg = dataclasses.replace(cfg.hand_model, compensation="full" if cfg.h_comp_mode == "full" else "static")
        self.hand_model = HandModel(hm_cfg, w, max_contacts=_FINGERS, device=d)

        # Nominal grasp geometry in W (see the module docstring).
        fk = finger_kinematics(hand_q0, device=d)
        tips = fk["frames"][:, :, 3, :3].astype(np.float64)  # (w, 3, 3) frame-4 origins in W
        axis = tips[:, 2] - 0.5 * (tips[:, 0] + tips[:, 1])
        axis[:, 2] = 0.0
        norm = np.linalg.norm(axis, axis=1, keepdims=True)
        if np.any(norm < 1e-6):
            raise ValueError("initial_hand_q: the thumb does not oppose fingers 1 and 2 (no grasp axis)")
        axis /= norm
        normals = np.stack([axis, axis, -axis], axis=1)
        self._nominal_normal_w = wp.array(normals.astype(np.float32), dtype=wp.vec3, device=d)
        self._rest_tip_w = wp.array(tips.astype(np.float32), dtype=wp.vec3, device=d)
        self._nominal_point_w = wp.array(tips.astype(np.float32), dtype=wp.vec3, device=d)
        self._threshold = wp.full((w, _FINGERS), float(cfg.normal_force_threshold), dtype=wp.float32, device=d)
        self._base_pose = wp.array(base.astype(np.float32), dtype=wp.transform, device=d)
        from wamhand_warp.model.tactile import bake_tactile_layout

        self._layout = bake_tactile_layout(d)
        self._use_tactile_normal = 1 if cfg.contact_normals == "tactile" else 0

        # Work arrays (allocated once).
        z = lambda shape, dtype=wp.float32: wp.zeros(shape, dtype=dtype, device=d)  # noqa: E731
        self.h_h = z((w, 6))
        #: Tare of the interaction wrench (world, [N, N m]): subtracted from h_h; see :meth:`tare`.
        self.wrench_offset = z((w, 6))
        # what the wrist filter subtracts: the hand model's term, or zeros with compensation off
        self.h_comp = wp.zeros((w, 6), dtype=wp.float32, device=d) if cfg.h_comp_mode == "off" else self.hand_model.h_comp
        self.contact_point = z((w, _FINGERS), wp.vec3)
        self.contact_normal = z((w, _FINGERS), wp.vec3)
        #: Fingertip pad frames (Barrett frame 3) in the world from the measured joints (world_count, 3).
        self.pad_pose = z((w, _FINGERS), wp.transform)
        self._contact_force = z((w, _FINGERS), wp.vec3)
        self._force_n = z((w, _FINGERS))
        self._object_point = z(w, wp.vec3)
        self._contact_count = z(w, wp.int32)
        self._hand_qdd = z((w, robot.HAND_DOF_COUNT))
        self._time = z(w)
        self._s_r, self._s_r_dot, self._s_r_ddot = z((w, _FINGERS)), z((w, _FINGERS)), z((w, _FINGERS))
        self._p0, self._q0 = z(w, wp.vec3), z(w, wp.quat)
        self._v0, self._a0 = z((w, 6)), z((w, 6))
        # The arm references are the CLIK's outputs (written at arm ticks only); the hand references
        # are published at hand ticks (the pucks' rate) from the CLIK's finger part.
        self.arm_q_ref = self.clik.arm_q_ref
        self.arm_qd_ref = self.clik.arm_qd_ref
        self.hand_q_ref = z((w, robot.HAND_DOF_COUNT))
        #: Shared clock (world_count,) [s] (the engine's time), bound with :meth:`bind`.
        self._clock: wp.array | None = None
        self._replays: dict[str, object] = {}
        self._bound_to = None

        self._arm_q0, self._hand_q0, self._hand_ref0 = arm_q0, hand_q0, hand_ref0
        self._arm_period = 1.0 / float(cfg.arm_rate_hz)
        self._hand_period = 1.0 / float(cfg.hand_rate_hz)
        self.reset()

    # ---------------------------------------------------------------------------------------------
    def reset(self, t0: float = 0.0) -> None:
        """Restart at time ``t0``: CLIK state from the initial joints, planner at the initial squeeze
        (or x_d = 0), impedance error zero; both loops fire at the next :meth:`step`."""
        w = self.world_count
        hand_start = self._hand_q0 if self._hand_ref0 is None else self._hand_ref0
        self.clik.reset(self._arm_q0, hand_start)
        self.impedance.reset()
        self.wrench_offset.zero_()
        self.planner.reset(t0)
        if self._hand_ref0 is not None:
            fk0 = finger_kinematics(self._hand_q0, device=self.device)["frames"][:, :, 3, :3]
            fk1 = finger_kinematics(self._hand_ref0, device=self.device)["frames"][:, :, 3, :3]
            n = self._nominal_normal_w.numpy()
            x0 = np.einsum("wjk,wjk->wj", n, fk1 - fk0)
            x0 = np.clip(x0, np.asarray(self.planner.reference_min.numpy()), self.planner.reference_max.numpy())
            ci = self.planner.integral_gain.numpy()
            z0 = np.divide(x0, ci, out=np.zeros_like(x0), where=ci > 0)  # C_I = 0: no integral to start
            z0 = np.clip(z0, -self.planner.integral_limit.numpy(), self.planner.integral_limit.numpy())
            self.planner.x_d.assign(x0.astype(np.float32))
            self.planner.integral.assign(z0.astype(np.float32))
        self.grasp.reset()
        # Publish the start references until the first ticks overwrite them.
        self.arm_q_ref.assign(self.clik.q_r.numpy()[:, :7])
        self.arm_qd_ref.zero_()
        start = self._hand_q0 if self._hand_ref0 is None else self._hand_ref0
        self.hand_q_ref.assign(np.asarray(start, dtype=np.float32).reshape(w, -1))
        self._replays = {}
        self._bound_to = None
        self._next_arm = float(t0)
        self._next_hand = float(t0)
        self.arm_ticks = 0
        self.hand_ticks = 0

    # ---------------------------------------------------------------------------------------------
    # closing phase (case study: from an open hand until the pads detect the object)
    # ---------------------------------------------------------------------------------------------
    def start_closing(self, t0: float, start_hand_q, *, rate: float = 0.2, threshold: float | None = None,
                      overshoot: float = 0.4) -> None:
        """Begin closing the fingers at ``t0`` from ``start_hand_q`` ((8,) or (world_count, 8)) [rad].

        Until :meth:`begin_regulation`, :meth:`closing_step` overwrites ``hand_q_ref``: each inner joint
        closes at ``rate`` [rad/s] (at most ``overshoot`` rad beyond the nominal contact angle) until its
        pad's force estimate reaches ``threshold`` [N] (default ``cfg.normal_force_threshold``), then
        holds. The arm loop runs as usual (the wrist holds its pose).
        """
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate: expected a finite closing speed > 0 [rad/s], got {rate!r}")
        w, d = self.world_count, self.device
        start = np.broadcast_to(np.asarray(start_hand_q, dtype=np.float64), (w, robot.HAND_DOF_COUNT))
        inner = start[:, list(robot.FINGER_INNER_INDEX)]
        limit = self._hand_q0[:, list(robot.FINGER_INNER_INDEX)] + overshoot
        thr = self.cfg.normal_force_threshold if threshold is None else float(threshold)
        self._closing = {
            "t0": float(t0), "rate": float(rate),
            "start": wp.array(inner.astype(np.float32), device=d),
            "limit": wp.array(limit.astype(np.float32), device=d),
            "threshold": wp.full((w, _FINGERS), thr, dtype=wp.float32, device=d),
            "latched": wp.zeros((w, _FINGERS), dtype=wp.int32, device=d),
            "latched_inner": wp.zeros((w, _FINGERS), dtype=wp.float32, device=d),
            "all": wp.zeros(w, dtype=wp.int32, device=d),
        }  # fmt: skip
        self.hand_q_ref.assign(start.astype(np.float32))

    @property
    def closing(self) -> bool:
        """True between :meth:`start_closing` and :meth:`begin_regulation`."""
        return getattr(self, "_closing", None) is not None

    def closing_step(self, sensors, time_s: float) -> None:
        """Overwrite ``hand_q_ref`` with the closing references at ``time_s`` (call after :meth:`step`)."""
        from wamhand_warp.kernels.closing import close_fingers_kernel

        c = self._closing
        replay = c.get("replay")
        if replay is not None and c["sensors"] is sensors:
            replay()
            return
        time = self._clock
        if time is None:  # no bound clock: the host time, launched eagerly
            self._time.fill_(float(time_s))
            time = self._time

        def launch():
            wp.launch(close_fingers_kernel, dim=self.world_count,
                      inputs=[sensors.tactile_force, c["threshold"], c["start"], c["limit"], c["rate"],
                              time, c["t0"], float(self.cfg.clik.spread)],
                      outputs=[c["latched"], c["latched_inner"], self.hand_q_ref, c["all"]], device=self.device)  # fmt: skip

        if self._clock is None:
            launch()
            return
        with capturing(self.device) as rec:  # the clock is an array: record once, replay every step
            launch()
        c["replay"], c["sensors"] = rec, sensors

    def closing_done(self) -> bool:
        """Whether every pad of every world has detected the object (a host read: call at hand ticks)."""
        return bool(self._closing["all"].numpy().all())

    def begin_regulation(self, sensors, time_s: float) -> None:
        """End the closing: grasp-force regulation from the measured hand joints at ``time_s``.

        The rest fingertip positions ``r_s`` become the measured ones (x_d = 0 there), the CLIK's finger
        state the measured inner joints (its arm state is kept), the planner restarts; so the finger
        references continue from where the fingers stopped. Host-side, once.
        """
        hand_q = sensors.hand_q.numpy().astype(np.float64)
        fk = finger_kinematics(hand_q, device=self.device)
        tips = fk["frames"][:, :, 3, :3].astype(np.float32)
        self._rest_tip_w.assign(tips)
        self.clik.reset(self.clik.q_r.numpy()[:, :7], hand_q)
        self.planner.reset(float(time_s))
        self.grasp.reset()
        self._closing = None
        self._next_hand = float(time_s)

    # ---------------------------------------------------------------------------------------------
    PARAM_BLOCKS = ("grasp", "planner", "impedance", "clik", "hand_model")

    def set_world_param(self, name: str, values) -> None:
        """Set a per-world parameter of a block, named ``"<block>.<param>"``.

        Blocks and parameters: ``grasp.desired_normal_forces`` (world_count, 3) [N];
        ``planner.<FingerPlanner.PARAMS>``; ``impedance.<WristImpedance.PARAMS>``;
        ``clik.kv`` / ``clik.ke`` ((9,) or (world_count, 9)), ``clik.ks``; ``hand_model.body_inertia``
        ((9, 10) or (world_count, 9, 10)), ``hand_model.full_compensation`` (bool or (world_count,)).
        The block validates the values.
        """
        allowed = (
            [f"grasp.{p}" for p in GraspModel.PARAMS]
            + [f"planner.{p}" for p in FingerPlanner.PARAMS]
            + [f"impedance.{p}" for p in WristImpedance.PARAMS]
            + ["clik.kv", "clik.ke", "clik.ks", "hand_model.body_inertia", "hand_model.full_compensation"]
        )
        if not isinstance(name, str) or name not in allowed:
            raise ValueError(f"name: expected one of {allowed}, got {name!r}")
        block, param = name.split(".", 1)
        if block == "clik":
            self.clik.set_gains(**{param: values})
        elif name == "hand_model.body_inertia":
            self.hand_model.set_body_inertia(values)
        elif name == "hand_model.full_compensation":
            self.hand_model.set_compensation(values)
        else:
            getattr(self, block).set_world_param(param, values)

    def tare(self) -> None:
        """Tare the interaction wrench: from now on ``h_h - h_comp`` reads zero for the current load.

        What the tactile pads cannot see stays in ``h_h - h_comp``: the object's weight carried by
        friction (only normal forces enter ``h_comp``). As with a real wrist sensor, the case study
        removes it by a bias taken once the grasp is established (at the start of the motion).
        Host-side, once per run (not in the control loop).
        """
        offset = self.wrench_offset.numpy() + self.h_h.numpy() - self.h_comp.numpy()
        self.wrench_offset.assign(offset.astype(np.float32))

    # ---------------------------------------------------------------------------------------------
    def step(self, sensors, time_s: float, desired: DesiredWrist) -> None:
        """Run the loops whose period has elapsed at ``time_s`` (all worlds share the clock).

        Args:
            sensors: a :class:`wamhand_warp.devices.sensors.Sensors` (or an object with the same output
                arrays: ``arm_q``, ``arm_qd``, ``hand_q``, ``hand_qd``, ``ft_wrench``,
                ``tactile_force``, ``tactile_pressure``, ``tactile_tare``, ``tactile_time``; nothing
                derived from an engine pose).
            time_s: current simulation time [s] (a Python float).
            desired: the desired wrist trajectory at ``time_s`` (world frame).

        No allocation, no host sync: every block is one launch over all worlds.
        """
        t = float(time_s)
        if not math.isfinite(t):
            raise ValueError(f"time_s: expected a finite time [s], got {time_s!r}")
        eps = 1e-9
        arm_due = t + eps >= self._next_arm
        hand_due = t + eps >= self._next_hand
        if not (arm_due or hand_due):
            return
        if self._clock is None or self._bound_to is None or self._bound_to[0] is not sensors or self._bound_to[1] is not desired:
            self._replays = {}
            self._bound_to = (sensors, desired) if self._clock is not None else None
        parts = ["common"]
        if hand_due:
            parts.append("hand")
        if arm_due:
            parts.append("arm")
        if hand_due:
            parts.append("publish")
        for part in parts:
            replay = self._replays.get(part)
            if replay is not None:
                replay()
            elif self._bound_to is not None:
                with capturing(self.device) as rec:
                    self._run_part(part, sensors, t, desired)
                self._replays[part] = rec
            else:
                self._run_part(part, sensors, t, desired)
        if arm_due:
            self._next_arm = _advance(self._next_arm, self._arm_period, t)
            self.arm_ticks += 1
        if hand_due:
            self._next_hand = _advance(self._next_hand, self._hand_period, t)
            self.hand_ticks += 1

    def bind(self, time: wp.array) -> None:
        """Read the current time from ``time`` (world_count,) [s] (e.g. the engine's signals) instead of
        the host float: the loops' launches are then recorded once and replayed (no argument packing,
        no host write per tick)."""
        if time.shape != (self.world_count,) or time.dtype != wp.float32:
            raise ValueError(f"time: expected a float32 array ({self.world_count},), got {time.dtype} {time.shape}")
        self._clock = time
        self._replays = {}
        self._bound_to = None

    def is_graphable(self) -> bool:
        """True when a step is launches only (clock bound): it can be captured in a CUDA graph."""
        return self._clock is not None

    def _run_part(self, part: str, sensors, t: float, desired: DesiredWrist) -> None:
        d, w = self.device, self.world_count
        if part == "common":
            # Palm state and contacts from the latest samples (both loops need them).
            self.hand_model.palm_state_from_arm(sensors.arm_q, sensors.arm_qd, self.clik.arm_qdd_ref, self._base_pose)
            lay = self._layout
            wp.launch(
                estimate_pad_contacts_kernel,
                dim=w,
                inputs=[lay.cell_pos, lay.cell_normal, lay.cell_area_cm2, self.hand_model.palm_pose, sensors.hand_q,
                        sensors.tactile_pressure, sensors.tactile_tare, sensors.tactile_force,
                        self._nominal_point_w, self._nominal_normal_w, self._threshold, self._use_tactile_normal],  # fmt: skip
                outputs=[self.contact_point, self.contact_normal, self._contact_force, self._force_n,
                         self._object_point, self._contact_count, self.pad_pose],  # fmt: skip
                device=d,
            )
        elif part == "hand":
            time = self._clock
            if time is None:
                self._time.fill_(t)
                time = self._time
            self.grasp.step(self._object_point, self.contact_point, self.contact_normal, self._force_n)
            self.planner.step(self.grasp.desired_internal_normal, self.grasp.f_internal_n, self._force_n,
                              sensors.tactile_time, time, self._hand_period)  # fmt: skip
            wp.launch(
                finger_reference_kernel,
                dim=(w, _FINGERS),
                inputs=[self._nominal_normal_w, self._rest_tip_w, self.planner.x_d, self.planner.nu, self.planner.nu_dot],
                outputs=[self._s_r, self._s_r_dot, self._s_r_ddot],
                device=d,
            )
        elif part == "arm":
            wp.launch(rotate_wrist_wrench_kernel, dim=w,
                    inputs=[self.hand_model.palm_pose, sensors.ft_wrench, self.wrench_offset],
                    outputs=[self.h_h], device=d)  # fmt: skip
            self.hand_model.step(
                hand_q=sensors.hand_q, hand_qd=sensors.hand_qd, hand_qdd=self._hand_qdd,
                contact_count=self._contact_count, contact_point=self.contact_point,
                contact_force=self._contact_force, with_matrices=False,
            )  # fmt: skip
            self.impedance.step(desired.p_d, desired.q_d, desired.v_d, desired.a_d, self.h_h, self.h_comp,
                                self._arm_period)  # fmt: skip
            imp = self.impedance
            wp.launch(world_to_base_kernel, dim=w, inputs=[self._base_pose, imp.p_r, imp.q_r, imp.v_r, imp.a_r],
                    outputs=[self._p0, self._q0, self._v0, self._a0], device=d)  # fmt: skip
            self.clik.step(
                wrist_pos_ref=self._p0, wrist_quat_ref=self._q0, wrist_twist_ref=self._v0, wrist_accel_ref=self._a0,
                finger_pos_ref=self._s_r, finger_vel_ref=self._s_r_dot, finger_acc_ref=self._s_r_ddot,
                finger_normal=self._nominal_normal_w, dt=self._arm_period,
            )  # fmt: skip
        else:  # publish the hand references (the pucks' rate)
            wp.launch(copy_rows_kernel, dim=(w, robot.HAND_DOF_COUNT), inputs=[self.clik.hand_q_ref],
                    outputs=[self.hand_q_ref], device=d)  # fmt: skip


def _advance(next_time: float, period: float, now: float) -> float:
    """Next firing time: one period later, skipping missed periods (no burst of catch-up ticks)."""
    next_time += period
    if next_time <= now + 1e-9:
        next_time += period * math.ceil((now + 1e-9 - next_time) / period + 1e-12)
    return next_time
